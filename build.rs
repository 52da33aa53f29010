//! Records the git commit the crate is built from as `TGLEAN_BUILD`: 12 hex digits, with
//! "+dirty" when the crate's Rust sources (rust/, build.rs, Cargo.toml, Cargo.lock) differ
//! from that commit; "unknown" when the crate is not the top of a git checkout (an sdist,
//! or a copy inside another repository). Checkpoints and results files record it beside the
//! package version, which does not change between commits.

use std::path::Path;
use std::process::Command;

/// Rust sources whose changes make a build "dirty" (and rerun this script).
const SOURCES: [&str; 4] = ["rust", "build.rs", "Cargo.toml", "Cargo.lock"];

fn git(args: &[&str]) -> Option<String> {
    let out = Command::new("git").args(args).output().ok()?;
    let text = String::from_utf8(out.stdout).ok()?;
    out.status.success().then(|| text.trim().to_string())
}

/// Whether `dir` is the top of the git checkout that `git` sees from here.
fn is_checkout_top(dir: &Path) -> bool {
    let top = git(&["rev-parse", "--show-toplevel"]).map(std::path::PathBuf::from);
    match (top.and_then(|t| t.canonicalize().ok()), dir.canonicalize()) {
        (Some(t), Ok(d)) => t == d,
        _ => false,
    }
}

fn build_id(dir: &Path) -> String {
    if !is_checkout_top(dir) {
        return "unknown".into();
    }
    let Some(commit) = git(&["rev-parse", "HEAD"]).filter(|c| c.len() >= 12) else {
        return "unknown".into();
    };
    let mut args = vec!["status", "--porcelain", "--untracked-files=no", "--"];
    args.extend(SOURCES);
    let dirty = git(&args).is_none_or(|s| !s.is_empty());
    format!("{}{}", &commit[..12], if dirty { "+dirty" } else { "" })
}

fn main() {
    let dir = std::env::var("CARGO_MANIFEST_DIR").unwrap_or_else(|_| ".".into());
    let dir = Path::new(&dir);
    println!("cargo:rustc-env=TGLEAN_BUILD={}", build_id(dir));
    for s in SOURCES {
        println!("cargo:rerun-if-changed={s}");
    }
    // and when HEAD moves (a commit, a checkout): only paths that exist, or cargo reruns
    // this script on every build
    for what in ["HEAD", "refs/heads", "packed-refs"] {
        if let Some(p) = git(&["rev-parse", "--git-path", what]).map(|p| dir.join(p)) {
            if p.exists() {
                println!("cargo:rerun-if-changed={}", p.display());
            }
        }
    }
}
