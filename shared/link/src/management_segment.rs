//! iceoryx2's management segment: guarded against other users, recreated when corrupted.
//!
//! iceoryx2 0.10 keeps one small shared-memory object per prefix,
//! `/dev/shm/<prefix><type hash>_node.<version>.global_mgmt`, holding the counter it draws
//! node ids from. It creates the object with mode 0666 (for domains shared by several users)
//! and never removes it, and a node cannot be created while its header is unreadable: a few
//! bytes written into it by anyone lock every new process on the prefix out
//! (`UnableToGenerateUniqueNodeId`). Detour's prefixes are per user, so:
//!
//! - before and after a node is created, the segment is made `0600` if it is ours, and refused
//!   with a message naming the file if another user owns it (we cannot remove it from the
//!   sticky `/dev/shm`, so root must);
//! - when node creation fails for want of a node id and no node of the domain is alive, the
//!   segment is removed and recreated by the retry. Node ids combine the counter with the
//!   process id and the creation time, so a fresh counter cannot repeat a live node's id; still,
//!   with live peers it is left alone and the refusal names what to delete once they stop.

use std::io;
use std::os::unix::fs::{MetadataExt, PermissionsExt};
use std::path::PathBuf;

use crate::planted::objects_of;

/// The part of the name after the prefix and the 40-hex-digit type hash.
const NAME_INFIX: &str = "_node.";
const NAME_SUFFIX: &str = ".global_mgmt";

/// Why the management segment cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ManagementSegmentError {
    #[error(
        "iceoryx2's management segment {path} belongs to uid {owner}, not to you (uid {uid}): another user planted it; have root delete it (`sudo rm {path}`) or use another DETOUR_IPC_PREFIX"
    )]
    Foreign { path: PathBuf, owner: u32, uid: u32 },
    #[error(
        "iceoryx2's management segment {path} is corrupt and {alive} process(es) still use this domain; stop every Detour process on prefix {prefix:?}, then delete it (`rm {path}`)"
    )]
    CorruptInUse { path: PathBuf, prefix: String, alive: usize },
    #[error("cannot inspect or protect iceoryx2's management segment {path}: {source}")]
    Io { path: PathBuf, source: io::Error },
}

/// The management segments of `prefix` in /dev/shm (one per iceoryx2 version that used it).
pub fn segments(prefix: &str) -> Vec<PathBuf> {
    objects_of(prefix)
        .filter(|(_, rest)| is_management_segment(rest))
        .map(|(entry, _)| entry.path())
        .collect()
}

/// Whether the part of a name after the prefix and type hash is a management segment's.
fn is_management_segment(rest: &str) -> bool {
    rest.starts_with(NAME_INFIX) && rest.ends_with(NAME_SUFFIX)
}

/// Refuses a segment of another user and makes ours readable and writable by us alone.
pub fn protect(prefix: &str) -> Result<(), ManagementSegmentError> {
    let uid = detour_interface::ipc::current_uid();
    for path in segments(prefix) {
        let io_error = |source| ManagementSegmentError::Io { path: path.clone(), source };
        let meta = match std::fs::symlink_metadata(&path) {
            Ok(meta) => meta,
            Err(e) if e.kind() == io::ErrorKind::NotFound => continue,
            Err(e) => return Err(io_error(e)),
        };
        if meta.uid() != uid || !meta.file_type().is_file() {
            return Err(ManagementSegmentError::Foreign { path, owner: meta.uid(), uid });
        }
        if meta.permissions().mode() & 0o777 != 0o600 {
            std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o600)).map_err(io_error)?;
            tracing::debug!(path = %path.display(), "made iceoryx2's management segment private (0600)");
        }
    }
    Ok(())
}

/// Removes the (corrupt) segments of `prefix` when no node of the domain is alive.
pub fn remove_corrupt(prefix: &str, alive: usize) -> Result<(), ManagementSegmentError> {
    for path in segments(prefix) {
        if alive > 0 {
            return Err(ManagementSegmentError::CorruptInUse { path, prefix: prefix.to_owned(), alive });
        }
        match std::fs::remove_file(&path) {
            Ok(()) => tracing::warn!(
                path = %path.display(),
                "iceoryx2's management segment was corrupt and no peer is alive: removed it, it is recreated"
            ),
            Err(e) if e.kind() == io::ErrorKind::NotFound => {}
            Err(source) => return Err(ManagementSegmentError::Io { path, source }),
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn is_segment_of(name: &str, prefix: &str) -> bool {
        crate::planted::after_type_hash(name, prefix).is_some_and(is_management_segment)
    }

    #[test]
    fn only_the_segment_of_the_exact_prefix_matches() {
        let hash = "9204dd183d1c4d8e1ff592a30766ffa6765aa8b5";
        assert!(is_segment_of(&format!("detour0_{hash}_node.0_10_0.global_mgmt"), "detour0_"));
        assert!(!is_segment_of(&format!("detour0_x{hash}_node.0_10_0.global_mgmt"), "detour0_"));
        assert!(!is_segment_of(&format!("detour0_{hash}_node.0_10_0.details"), "detour0_"));
        assert!(!is_segment_of("detour0_short_node.0_10_0.global_mgmt", "detour0_"));
    }
}
