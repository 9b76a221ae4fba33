//! Shared-memory objects under this robot's prefix that another user created.
//!
//! iceoryx2 names a connection's segment after its two port ids, which anyone can read from
//! `/dev/shm`, so another local user can create it before either peer does. Detour's patched
//! iceoryx2-cal (vendor/README.md) refuses such a segment, so the two peers stay unconnected;
//! only root can delete it from the sticky `/dev/shm`. [`planted`] finds them, so the daemon's
//! log can name what to delete.

use std::os::unix::fs::MetadataExt;
use std::path::{Path, PathBuf};

/// Where POSIX shared memory lives on Linux.
const SHM_DIR: &str = "/dev/shm";

/// A shared-memory object of the prefix owned by another user.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct Planted {
    pub path: PathBuf,
    pub owner: u32,
}

/// Every object in /dev/shm whose name starts with `prefix` and that another user owns.
pub fn planted(prefix: &str) -> Vec<Planted> {
    let uid = crate::ipc::current_uid();
    let Ok(entries) = std::fs::read_dir(SHM_DIR) else { return Vec::new() };
    entries
        .flatten()
        .filter(|e| e.file_name().to_str().is_some_and(|name| name.starts_with(prefix)))
        .filter_map(|e| {
            let owner = e.metadata().ok()?.uid();
            (owner != uid).then(|| Planted { path: Path::new(SHM_DIR).join(e.file_name()), owner })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_objects_of_the_prefix_that_another_user_owns_are_planted() {
        let prefix = format!("detour-planted-test-{}_", std::process::id());
        let path = |name: &str| Path::new(SHM_DIR).join(format!("{prefix}{name}"));
        let (ours, theirs, other_prefix) =
            (path("ours"), path("theirs"), path("x").with_file_name("detour-other_x"));
        for file in [&ours, &theirs, &other_prefix] {
            std::fs::write(file, b"").unwrap();
        }
        // Only root can give a file away (CI runs as root); otherwise every file stays ours.
        let given_away =
            [&theirs, &other_prefix].map(|file| std::os::unix::fs::chown(file, Some(65534), None).is_ok());
        let found = planted(&prefix);
        for file in [&ours, &theirs, &other_prefix] {
            std::fs::remove_file(file).unwrap();
        }
        let expected = if given_away[0] { vec![Planted { path: theirs, owner: 65534 }] } else { Vec::new() };
        assert_eq!(found, expected);
    }
}
