//! Records the git commit the crate is built from as `TGLEAN_BUILD` ("unknown" outside a git
//! checkout, e.g. from an sdist), so that checkpoints and results files name their build and
//! not only the package version.

use std::process::Command;

fn git(args: &[&str]) -> Option<String> {
    let out = Command::new("git").args(args).output().ok()?;
    let text = String::from_utf8(out.stdout).ok()?;
    (out.status.success() && !text.trim().is_empty()).then(|| text.trim().to_string())
}

fn main() {
    let commit = git(&["rev-parse", "--short=12", "HEAD"]).unwrap_or_else(|| "unknown".into());
    println!("cargo:rustc-env=TGLEAN_BUILD={commit}");
    println!("cargo:rerun-if-changed=build.rs");
    // run again when HEAD moves: a commit, a checkout, a fetch into packed refs
    if let Some(dir) = git(&["rev-parse", "--absolute-git-dir"]) {
        for f in ["HEAD", "refs/heads", "packed-refs"] {
            println!("cargo:rerun-if-changed={dir}/{f}");
        }
    }
}
