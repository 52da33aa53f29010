//! Atomic file replacement: write a temporary file beside the target, flush it to disk, rename it
//! over the target, then sync the directory. A crash at any point leaves either the old file or
//! the new one, never a torn one.

use std::ffi::OsStr;
use std::fs::{self, File};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use crate::error::{Error, Result};

/// Checks that `path` could be written: a file path in an existing directory that takes new
/// files, and no file there that [`write_atomic`] would refuse. A long run finds out so before
/// it starts (FileNotFoundError naming the directory, PermissionError naming the file or the
/// directory), not at its first checkpoint.
pub fn check_target(path: &Path) -> Result<()> {
    let path = &through_links(path)?;
    let (dir, name) = target(path)?;
    replaced_permissions(path)?;
    let probe = dir.join(temporary_name(name));
    let made = fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(&probe);
    match made {
        Ok(_) => fs::remove_file(&probe).map_err(|e| Error::io(&probe, e)),
        Err(e) => Err(Error::io(dir, e)),
    }
}

/// The permissions of the file at `path` that a write is to replace (None: no file there). A
/// PermissionDenied error naming `path` when the file is read-only (no write permission bit:
/// refused even where the user, root, could write it) or this user cannot open it for
/// writing (someone else's file in a shared directory, which a rename would take over); an
/// InvalidInput error when it is no regular file (a device such as /dev/null, a pipe or a
/// socket, which the rename would replace by a regular file).
fn replaced_permissions(path: &Path) -> Result<Option<fs::Permissions>> {
    let refused = |kind: std::io::ErrorKind, why: &str| {
        let e = std::io::Error::new(kind, why.to_string());
        Err(Error::io(path, e))
    };
    let denied = std::io::ErrorKind::PermissionDenied;
    match fs::metadata(path) {
        Ok(m) if !m.is_file() && !m.is_dir() => refused(
            std::io::ErrorKind::InvalidInput,
            "not a regular file (a device, pipe or socket): not replaced",
        ),
        Ok(m) if m.permissions().readonly() => refused(denied, "a read-only file: not replaced"),
        Ok(m) if m.is_file() => match fs::OpenOptions::new().write(true).open(path) {
            Ok(_) => Ok(Some(m.permissions())),
            Err(e) if e.kind() == denied => {
                refused(denied, "not writable by this user: not replaced")
            }
            Err(e) => Err(Error::io(path, e)),
        },
        Ok(m) => Ok(Some(m.permissions())),
        Err(_) => Ok(None),
    }
}

/// The directory (".", for a bare name) and file name of `path`, once [`check_target`]'s
/// checks pass.
fn target(path: &Path) -> Result<(PathBuf, &OsStr)> {
    // "out/" names a directory even before it exists (file_name() would give "out")
    let dir_like = path
        .as_os_str()
        .to_string_lossy()
        .ends_with(std::path::is_separator);
    let name = match path.file_name() {
        Some(name) if !path.is_dir() && !dir_like => name,
        _ => {
            return Err(Error::InvalidArgument(format!(
                "{} is not a file path",
                path.display()
            )))
        }
    };
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    if !dir.is_dir() {
        let e = std::io::Error::new(std::io::ErrorKind::NotFound, "no such directory");
        return Err(Error::io(dir, e));
    }
    Ok((dir, name))
}

/// Writes `bytes` to `path` atomically. A file that is read-only or not writable by this user
/// is refused (PermissionDenied; see [`replaced_permissions`]), the replaced file's
/// permissions are kept, and a symbolic link is written through (its target is replaced; the
/// link stays). Errors name `path`, not the temporary file.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let path = &through_links(path)?;
    let (dir, name) = target(path)?;
    let kept = replaced_permissions(path)?;
    let tmp = dir.join(temporary_name(name));
    let result = (|| {
        // a new file (not one planted at the name), given the kept mode before any byte
        let mut f = fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&tmp)?;
        if let Some(perm) = kept {
            f.set_permissions(perm)?;
        }
        f.write_all(bytes)?;
        f.sync_all()?;
        drop(f);
        fs::rename(&tmp, path)?;
        if let Ok(d) = File::open(&dir) {
            let _ = d.sync_all();
        }
        Ok(())
    })();
    if result.is_err() {
        let _ = fs::remove_file(&tmp);
    }
    result.map_err(|e| Error::io(path, e))
}

/// The file a symbolic link at `path` leads to (following every link, also a dangling one's
/// last); `path` itself when it is no link.
fn through_links(path: &Path) -> Result<PathBuf> {
    let mut at = path.to_path_buf();
    for _ in 0..40 {
        match fs::symlink_metadata(&at) {
            Ok(m) if m.file_type().is_symlink() => {
                let to = fs::read_link(&at).map_err(|e| Error::io(&at, e))?;
                at = match at.parent() {
                    Some(parent) if to.is_relative() => parent.join(to),
                    _ => to,
                };
            }
            _ => return Ok(at),
        }
    }
    let e = std::io::Error::other("too many levels of symbolic links");
    Err(Error::io(path, e))
}

/// A hidden temporary file name beside the target, unique within the process (threads saving
/// to the same path at once each get their own) and short enough for any file system's
/// 255-byte limit, whatever the target's name.
fn temporary_name(name: &OsStr) -> String {
    static NEXT: AtomicU64 = AtomicU64::new(0);
    let n = NEXT.fetch_add(1, Ordering::Relaxed);
    let mut stem = name.to_string_lossy().into_owned();
    while stem.len() > 200 {
        stem.pop();
    }
    format!(".{stem}.tmp-{}-{n}", std::process::id())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_missing_directory_is_named() {
        let missing = std::env::temp_dir()
            .join("tglean-no-such-dir")
            .join("ck.tgl");
        let err = write_atomic(&missing, b"x").unwrap_err().to_string();
        assert!(
            err.contains("tglean-no-such-dir") && !err.contains(".tmp-"),
            "{err}"
        );
        assert!(
            check_target(&std::env::temp_dir()).is_err(),
            "a directory is no file path"
        );
        // nor is a path ending in a separator, existing or not
        let not_yet = format!("{}/tglean-not-yet/", std::env::temp_dir().display());
        let err = check_target(Path::new(&not_yet)).unwrap_err().to_string();
        assert!(err.contains("is not a file path"), "{err}");
    }

    /// A fresh directory for one test.
    fn scratch(what: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("tglean-atomic-{what}-{}", std::process::id()));
        let _ = fs::remove_dir_all(&dir);
        fs::create_dir_all(&dir).unwrap();
        dir
    }

    fn tmp_files(dir: &Path) -> Vec<String> {
        fs::read_dir(dir)
            .unwrap()
            .filter_map(|e| e.ok())
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .filter(|n| n.contains(".tmp-"))
            .collect()
    }

    #[test]
    fn a_write_replaces_the_file_whole_and_a_read_only_one_not_at_all() {
        use std::os::unix::fs::{MetadataExt, PermissionsExt};
        let dir = scratch("replace");
        let target = dir.join("ck.bin");
        write_atomic(&target, b"first").unwrap();
        let ino = fs::metadata(&target).unwrap().ino();
        fs::set_permissions(&target, fs::Permissions::from_mode(0o600)).unwrap();
        write_atomic(&target, b"second").unwrap();
        assert_eq!(fs::read(&target).unwrap(), b"second");
        // a new file renamed into place, not the old one rewritten in place; its mode kept
        assert_ne!(fs::metadata(&target).unwrap().ino(), ino);
        assert_eq!(fs::metadata(&target).unwrap().mode() & 0o777, 0o600);
        assert!(tmp_files(&dir).is_empty(), "temporary files left behind");
        // a read-only file is refused (also for root, who could write it), named
        fs::set_permissions(&target, fs::Permissions::from_mode(0o444)).unwrap();
        let err = write_atomic(&target, b"third").unwrap_err();
        let Error::Io { path, source } = &err else {
            panic!("{err}")
        };
        assert_eq!(source.kind(), std::io::ErrorKind::PermissionDenied);
        assert!(
            path == &target && !err.to_string().contains(".tmp-"),
            "{err}"
        );
        assert_eq!(fs::read(&target).unwrap(), b"second");
        assert!(tmp_files(&dir).is_empty());
        // and a long run finds out before it starts
        assert!(check_target(&target).is_err() && check_target(&dir.join("new.bin")).is_ok());
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_link_is_written_through_and_kept() {
        let dir = scratch("link");
        let real = dir.join("real.bin");
        write_atomic(&real, b"old").unwrap();
        std::os::unix::fs::symlink("real.bin", dir.join("link.bin")).unwrap();
        write_atomic(&dir.join("link.bin"), b"new").unwrap();
        assert!(fs::symlink_metadata(dir.join("link.bin"))
            .unwrap()
            .file_type()
            .is_symlink());
        assert_eq!(fs::read(&real).unwrap(), b"new");
        // a dangling link gets its target created
        std::os::unix::fs::symlink("later.bin", dir.join("dangling.bin")).unwrap();
        write_atomic(&dir.join("dangling.bin"), b"x").unwrap();
        assert_eq!(fs::read(dir.join("later.bin")).unwrap(), b"x");
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_device_pipe_or_socket_is_not_replaced() {
        // a socket stands for them all (a FIFO or /dev/null would need mkfifo or root): the
        // rename would have put a regular file in its place
        let dir = scratch("special");
        let sock = dir.join("s.sock");
        let _listener = std::os::unix::net::UnixListener::bind(&sock).unwrap();
        std::os::unix::fs::symlink("s.sock", dir.join("to-sock.bin")).unwrap();
        for target in [sock.clone(), dir.join("to-sock.bin")] {
            let err = write_atomic(&target, b"x").unwrap_err();
            assert!(
                matches!(&err, Error::Io { source, .. } if source.kind() == std::io::ErrorKind::InvalidInput)
            );
            assert!(err.to_string().contains("not a regular file"), "{err}");
            assert!(check_target(&target).is_err());
        }
        assert!(
            !fs::metadata(&sock).unwrap().is_file(),
            "the socket is still there"
        );
        assert!(tmp_files(&dir).is_empty());
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn long_names_and_threads_saving_at_once_get_their_own_temporaries() {
        let dir = scratch("names");
        let long = dir.join("x".repeat(250));
        write_atomic(&long, b"long").unwrap();
        assert_eq!(fs::read(&long).unwrap(), b"long");
        let shared = dir.join("shared.bin");
        std::thread::scope(|s| {
            for t in 0..4u8 {
                let shared = &shared;
                s.spawn(move || {
                    for _ in 0..50 {
                        write_atomic(shared, &[t; 64]).unwrap();
                    }
                });
            }
        });
        let got = fs::read(&shared).unwrap();
        assert!(got.len() == 64 && got.iter().all(|&b| b == got[0]), "torn");
        assert!(tmp_files(&dir).is_empty());
        fs::remove_dir_all(&dir).unwrap();
    }
}
