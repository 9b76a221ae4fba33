//! Shared-memory objects under this robot's prefix that another user created.
//!
//! iceoryx2 names a connection's segment after its two port ids, which anyone can read from
//! `/dev/shm`, so another local user can create it before either peer does. Detour's patched
//! iceoryx2-cal (vendor/README.md) refuses such a segment, so the two peers stay unconnected;
//! only root can delete it from the sticky `/dev/shm`. [`planted`] finds them, so the daemon's
//! log can name what to delete.

use std::os::unix::fs::MetadataExt;
use std::path::PathBuf;

/// Where POSIX shared memory lives on Linux.
const SHM_DIR: &str = "/dev/shm";
/// iceoryx2 names every object `<prefix><40 hex digits: a type hash>_…`.
const TYPE_HASH_LEN: usize = 40;

/// What follows the prefix and type hash in `name`, if it is an iceoryx2 object of `prefix`
/// (and not, say, of a longer prefix that starts with it: another user's `detour1001_` for
/// `detour`).
pub(crate) fn after_type_hash<'n>(name: &'n str, prefix: &str) -> Option<&'n str> {
    let rest = name.strip_prefix(prefix)?;
    let hash = rest.get(..TYPE_HASH_LEN)?;
    hash.bytes().all(|b| b.is_ascii_hexdigit()).then(|| &rest[TYPE_HASH_LEN..]).filter(|r| r.starts_with('_'))
}

/// A shared-memory object of the prefix owned by another user.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct Planted {
    pub path: PathBuf,
    pub owner: u32,
}

/// The iceoryx2 objects of `prefix` in /dev/shm, with what follows the prefix and type hash in
/// each name.
pub(crate) fn objects_of(prefix: &str) -> impl Iterator<Item = (std::fs::DirEntry, String)> {
    std::fs::read_dir(SHM_DIR).into_iter().flatten().flatten().filter_map(move |entry| {
        let name = entry.file_name().into_string().ok()?;
        let rest = after_type_hash(&name, prefix)?.to_owned();
        Some((entry, rest))
    })
}

/// Every iceoryx2 object of `prefix` in /dev/shm that another user owns.
pub fn planted(prefix: &str) -> Vec<Planted> {
    let uid = detour_interface::ipc::current_uid();
    objects_of(prefix)
        .filter_map(|(entry, _)| {
            let owner = entry.metadata().ok()?.uid();
            (owner != uid).then(|| Planted { path: entry.path(), owner })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    const HASH: &str = "b9fc73e5c1f646968758453273c6c65cb372831b";

    #[test]
    fn only_objects_of_the_exact_prefix_are_iceoryx2_objects_of_it() {
        assert_eq!(
            after_type_hash(&format!("detour7_{HASH}_1_2.connection"), "detour7_"),
            Some("_1_2.connection")
        );
        assert_eq!(after_type_hash(&format!("detour17_{HASH}_1.data"), "detour"), None, "another prefix");
        assert_eq!(
            after_type_hash(&format!("detour7_{}_1.data", &HASH[1..]), "detour7_"),
            None,
            "short hash"
        );
        assert_eq!(after_type_hash("detour7_", "detour7_"), None);
    }

    #[test]
    fn only_objects_of_the_prefix_that_another_user_owns_are_planted() {
        let prefix = format!("detour-planted-test-{}_", std::process::id());
        let path = |prefix: &str, rest: &str| Path::new(SHM_DIR).join(format!("{prefix}{HASH}{rest}"));
        let other_prefix = format!("{prefix}x");
        let (ours, theirs, not_ours_to_report) =
            (path(&prefix, "_1.data"), path(&prefix, "_2.data"), path(&other_prefix, "_3.data"));
        for file in [&ours, &theirs, &not_ours_to_report] {
            std::fs::write(file, b"").unwrap();
        }
        // Only root can give a file away (CI runs as root); otherwise every file stays ours.
        let given_away = [&theirs, &not_ours_to_report]
            .map(|file| std::os::unix::fs::chown(file, Some(65534), None).is_ok());
        let found = planted(&prefix);
        for file in [&ours, &theirs, &not_ours_to_report] {
            std::fs::remove_file(file).unwrap();
        }
        let expected = if given_away[0] { vec![Planted { path: theirs, owner: 65534 }] } else { Vec::new() };
        assert_eq!(found, expected);
    }
}
