//! Atomic file replacement: write a temporary file beside the target, flush it to disk, rename it
//! over the target, then sync the directory. A crash at any point leaves either the old file or
//! the new one, never a torn one.

use std::ffi::OsStr;
use std::fs::{self, File};
use std::io::Write;
use std::path::{Path, PathBuf};

use crate::error::{Error, Result};

/// Checks that `path` names a file in an existing directory, so that a long run can find out
/// before it starts that its checkpoint could not be written (a FileNotFoundError naming the
/// directory).
pub fn check_target(path: &Path) -> Result<()> {
    target(path).map(|_| ())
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

/// Writes `bytes` to `path` atomically.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let (dir, name) = target(path)?;
    let tmp = dir.join(format!(
        ".{}.tmp-{}",
        name.to_string_lossy(),
        std::process::id()
    ));
    let result = (|| {
        let mut f = File::create(&tmp).map_err(|e| Error::io(&tmp, e))?;
        f.write_all(bytes).map_err(|e| Error::io(&tmp, e))?;
        f.sync_all().map_err(|e| Error::io(&tmp, e))?;
        drop(f);
        fs::rename(&tmp, path).map_err(|e| Error::io(path, e))?;
        if let Ok(d) = File::open(&dir) {
            let _ = d.sync_all();
        }
        Ok(())
    })();
    if result.is_err() {
        let _ = fs::remove_file(&tmp);
    }
    result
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

    #[test]
    fn failed_write_keeps_the_previous_file() {
        use std::os::unix::fs::MetadataExt;
        let dir = std::env::temp_dir().join(format!("tglean-atomic-{}", std::process::id()));
        fs::create_dir_all(&dir).unwrap();
        let target = dir.join("ck.bin");
        write_atomic(&target, b"first").unwrap();
        let ino = fs::metadata(&target).unwrap().ino();
        write_atomic(&target, b"second").unwrap();
        assert_eq!(fs::read(&target).unwrap(), b"second");
        // a new file renamed into place, not the old one rewritten in place
        assert_ne!(fs::metadata(&target).unwrap().ino(), ino);
        let tmp_files = || -> Vec<String> {
            fs::read_dir(&dir)
                .unwrap()
                .filter_map(|e| e.ok())
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .filter(|n| n.contains(".tmp-"))
                .collect()
        };
        assert!(tmp_files().is_empty(), "temporary files left behind");
        // The same target's write fails (its temporary's name is taken by a directory): the
        // error names the temporary, the previous content stays.
        let tmp = dir.join(format!(".ck.bin.tmp-{}", std::process::id()));
        fs::create_dir_all(tmp.join("x")).unwrap();
        let err = write_atomic(&target, b"third").unwrap_err().to_string();
        assert!(err.contains(".ck.bin.tmp-"), "{err}");
        assert_eq!(fs::read(&target).unwrap(), b"second");
        fs::remove_dir_all(&tmp).unwrap();
        assert!(tmp_files().is_empty());
        fs::remove_dir_all(&dir).unwrap();
    }
}
