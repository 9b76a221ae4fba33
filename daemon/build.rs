//! Stamps the daemon with the git commit it is built from, for the start of its record:
//! `DETOUR_GIT_COMMIT` when set (a package build from a tarball), else `git rev-parse HEAD` when
//! built in a git checkout, else nothing (the record says "unknown").

use std::path::{Path, PathBuf};
use std::process::Command;

fn main() {
    println!("cargo:rerun-if-env-changed=DETOUR_GIT_COMMIT");
    if std::env::var_os("DETOUR_GIT_COMMIT").is_some() {
        return;
    }
    let Some(commit) = git(&["rev-parse", "HEAD"]) else { return };
    println!("cargo:rustc-env=DETOUR_GIT_COMMIT={commit}");
    // Built again when HEAD moves: a checkout (HEAD itself) or a commit (the branch it names).
    // A path that does not exist would build it again every time: a branch packed into
    // packed-refs has no file of its own until its next commit, which adds one to its directory.
    let branch = git(&["rev-parse", "--symbolic-full-name", "HEAD"]).filter(|b| b.starts_with("refs/"));
    for name in ["HEAD", "packed-refs"].into_iter().map(str::to_owned).chain(branch) {
        let Some(path) = git(&["rev-parse", "--git-path", &name]).map(PathBuf::from) else { continue };
        let watched = if path.exists() || name == "packed-refs" {
            path
        } else {
            path.parent().map(Path::to_path_buf).unwrap_or(path)
        };
        if watched.exists() {
            println!("cargo:rerun-if-changed={}", watched.display());
        }
    }
}

/// What `git ARGS` prints, trimmed, if it succeeds.
fn git(args: &[&str]) -> Option<String> {
    let output = Command::new("git").args(args).output().ok()?;
    output.status.success().then(|| String::from_utf8_lossy(&output.stdout).trim().to_owned())
}
