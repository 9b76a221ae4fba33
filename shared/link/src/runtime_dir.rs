//! The iceoryx2 runtime directory, checked so that no other local user can have planted it.
//!
//! iceoryx2 keeps its node and service files under the root path and trusts whatever it finds
//! there. A directory that another user created or can write (a world-writable directory, a
//! symbolic link to elsewhere, a plain file in its place) would let that user lock the robot
//! out, read its services, or make a root daemon write through planted links. So before
//! iceoryx2 touches it, the directory is created with mode 0750 if it is missing, and then
//! checked without following links (`lstat`): a real directory, owned by the current user,
//! writable by no one else; every ancestor owned by root or the current user and writable by
//! no one else unless sticky (like `/tmp`, where nobody can rename another user's entry), so
//! the checked directory cannot be swapped afterwards. Anything else is refused with a message
//! that says what to remove.
//!
//! ```no_run
//! use detour_link::runtime_dir::RuntimeDir;
//! let dir = RuntimeDir::secure(std::path::Path::new("/tmp/detour-1000/")).unwrap();
//! assert!(dir.verify().is_ok());
//! ```

use std::io;
use std::os::unix::fs::{DirBuilderExt, MetadataExt, PermissionsExt};
use std::path::{Path, PathBuf};

/// Group- or other-writable permission bits.
const WRITABLE_BY_OTHERS: u32 = 0o022;
/// The sticky bit: in such a directory only an entry's owner may rename or remove it.
const STICKY: u32 = 0o1000;
/// The mode a missing runtime directory is created with (as iceoryx2 would).
const CREATE_MODE: u32 = 0o750;

/// Why the runtime directory cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum RuntimeDirError {
    #[error(
        "the runtime directory {path} is a symbolic link: another user may have planted it; remove it (`sudo rm {path}`) or set DETOUR_IPC_ROOT to a directory only you can write"
    )]
    Symlink { path: PathBuf },
    #[error(
        "the runtime directory {path} exists but is not a directory; remove it (`sudo rm {path}`) or set DETOUR_IPC_ROOT to a directory only you can write"
    )]
    NotADirectory { path: PathBuf },
    #[error(
        "the runtime directory {path} belongs to uid {owner}, not to you (uid {uid}): another user may have planted it; have it removed (`sudo rm -r {path}`) or set DETOUR_IPC_ROOT to a directory only you can write"
    )]
    Owner { path: PathBuf, owner: u32, uid: u32 },
    #[error(
        "the runtime directory {path} has mode {mode:04o}: others can write into it; remove it (`rm -r {path}`, it is recreated with mode 0750) or `chmod go-w {path}`"
    )]
    Writable { path: PathBuf, mode: u32 },
    #[error(
        "the runtime directory {path} lies under {ancestor}, which {reason}: another user could replace it; choose a root path (DETOUR_IPC_ROOT or [ipc] root_path) under directories only root or you can write"
    )]
    Ancestor { path: PathBuf, ancestor: PathBuf, reason: String },
    #[error("cannot create the runtime directory {path}: {source} (is its parent writable?)")]
    Create { path: PathBuf, source: io::Error },
    #[error("cannot inspect the runtime directory {path}: {source}")]
    Inspect { path: PathBuf, source: io::Error },
    #[error(
        "the runtime directory {path} was removed or replaced while running: peers can no longer find this process's services"
    )]
    Replaced { path: PathBuf },
}

/// A runtime directory that passed the checks, remembered by device and inode so a later
/// [`RuntimeDir::verify`] notices when it was deleted or replaced.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RuntimeDir {
    path: PathBuf,
    device: u64,
    inode: u64,
}

impl RuntimeDir {
    /// Creates `path` (and missing parents, mode 0750) if it does not exist, then checks it and
    /// its ancestors.
    pub fn secure(path: &Path) -> Result<RuntimeDir, RuntimeDirError> {
        // Without its trailing '/': `lstat("link/")` would follow the link.
        let path: &Path = &path.components().collect::<PathBuf>();
        let uid = detour_interface::ipc::current_uid();
        match std::fs::DirBuilder::new().recursive(true).mode(CREATE_MODE).create(path) {
            Ok(()) => {}
            // An entry that is not a directory: refused below with its own message.
            Err(e) if e.kind() == io::ErrorKind::AlreadyExists => {}
            Err(source) => {
                // `recursive` reports a planted non-directory as a generic failure: let the
                // checks below name it.
                if std::fs::symlink_metadata(path).is_err() {
                    return Err(RuntimeDirError::Create { path: path.to_owned(), source });
                }
            }
        }
        let meta = lstat(path)?;
        check_entry(path, &meta, uid)?;
        check_ancestors(path, uid)?;
        Ok(RuntimeDir { path: path.to_owned(), device: meta.dev(), inode: meta.ino() })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Whether the directory is still the one checked at start: not deleted, not replaced, not
    /// made writable by others since.
    pub fn verify(&self) -> Result<(), RuntimeDirError> {
        let meta = match std::fs::symlink_metadata(&self.path) {
            Ok(meta) => meta,
            Err(e) if e.kind() == io::ErrorKind::NotFound => {
                return Err(RuntimeDirError::Replaced { path: self.path.clone() });
            }
            Err(source) => return Err(RuntimeDirError::Inspect { path: self.path.clone(), source }),
        };
        if (meta.dev(), meta.ino()) != (self.device, self.inode) {
            return Err(RuntimeDirError::Replaced { path: self.path.clone() });
        }
        check_entry(&self.path, &meta, detour_interface::ipc::current_uid())
    }
}

fn lstat(path: &Path) -> Result<std::fs::Metadata, RuntimeDirError> {
    std::fs::symlink_metadata(path)
        .map_err(|source| RuntimeDirError::Inspect { path: path.to_owned(), source })
}

/// The directory itself: not a link, a directory, ours, writable by us alone.
fn check_entry(path: &Path, meta: &std::fs::Metadata, uid: u32) -> Result<(), RuntimeDirError> {
    let path = path.to_owned();
    if meta.file_type().is_symlink() {
        return Err(RuntimeDirError::Symlink { path });
    }
    if !meta.is_dir() {
        return Err(RuntimeDirError::NotADirectory { path });
    }
    if meta.uid() != uid {
        return Err(RuntimeDirError::Owner { path, owner: meta.uid(), uid });
    }
    let mode = meta.permissions().mode() & 0o7777;
    if mode & WRITABLE_BY_OTHERS != 0 {
        return Err(RuntimeDirError::Writable { path, mode });
    }
    Ok(())
}

/// Every ancestor (after resolving links, which are then as trustworthy as their targets):
/// owned by root or us, and writable by others only if sticky.
fn check_ancestors(path: &Path, uid: u32) -> Result<(), RuntimeDirError> {
    let parent = path.parent().unwrap_or(Path::new("/"));
    let resolved = parent
        .canonicalize()
        .map_err(|source| RuntimeDirError::Inspect { path: parent.to_owned(), source })?;
    for ancestor in resolved.ancestors() {
        let meta = lstat(ancestor)?;
        let mode = meta.permissions().mode();
        let reason = if meta.uid() != 0 && meta.uid() != uid {
            Some(format!("belongs to uid {}", meta.uid()))
        } else if mode & WRITABLE_BY_OTHERS != 0 && mode & STICKY == 0 {
            Some(format!("has mode {:04o} (writable by others, not sticky)", mode & 0o7777))
        } else {
            None
        };
        if let Some(reason) = reason {
            return Err(RuntimeDirError::Ancestor {
                path: path.to_owned(),
                ancestor: ancestor.to_owned(),
                reason,
            });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("detour-rtdir-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let _ = std::fs::remove_file(&dir);
        dir
    }

    #[test]
    fn a_missing_directory_is_created_private_and_accepted() {
        let dir = scratch("missing");
        let secured = RuntimeDir::secure(&dir.join("ipc/")).unwrap();
        let mode = std::fs::metadata(secured.path()).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode & WRITABLE_BY_OTHERS, 0, "mode {mode:o}");
        assert!(secured.verify().is_ok());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_file_in_place_of_the_directory_is_refused_by_name() {
        let dir = scratch("file");
        std::fs::write(&dir, b"planted").unwrap();
        let err = RuntimeDir::secure(&dir).unwrap_err();
        assert!(matches!(err, RuntimeDirError::NotADirectory { .. }), "{err}");
        assert!(err.to_string().contains(&dir.display().to_string()), "{err}");
        std::fs::remove_file(&dir).unwrap();
    }

    #[test]
    fn a_world_writable_directory_is_refused() {
        let dir = scratch("writable");
        std::fs::create_dir(&dir).unwrap();
        std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o777)).unwrap();
        let err = RuntimeDir::secure(&dir).unwrap_err();
        assert!(matches!(err, RuntimeDirError::Writable { mode: 0o777, .. }), "{err}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_symbolic_link_is_refused_even_to_a_good_directory() {
        let dir = scratch("link");
        let target = scratch("link-target");
        std::fs::create_dir(&target).unwrap();
        std::os::unix::fs::symlink(&target, &dir).unwrap();
        // Root paths are written with a trailing '/', which would make `lstat` follow the link.
        let err = RuntimeDir::secure(&dir.join("")).unwrap_err();
        assert!(matches!(err, RuntimeDirError::Symlink { .. }), "{err}");
        std::fs::remove_file(&dir).unwrap();
        std::fs::remove_dir_all(&target).unwrap();
    }

    #[test]
    fn a_directory_under_a_world_writable_parent_without_sticky_bit_is_refused() {
        let parent = scratch("open-parent");
        std::fs::create_dir(&parent).unwrap();
        std::fs::set_permissions(&parent, std::fs::Permissions::from_mode(0o777)).unwrap();
        let err = RuntimeDir::secure(&parent.join("ipc")).unwrap_err();
        assert!(matches!(err, RuntimeDirError::Ancestor { .. }), "{err}");
        std::fs::remove_dir_all(&parent).unwrap();
    }

    #[test]
    fn a_deleted_or_replaced_directory_fails_verification() {
        let dir = scratch("replaced");
        let secured = RuntimeDir::secure(&dir).unwrap();
        let moved = dir.with_extension("moved");
        std::fs::rename(&dir, &moved).unwrap();
        assert!(matches!(secured.verify(), Err(RuntimeDirError::Replaced { .. })));
        // A new directory under the old name, while the old one still exists (so its inode
        // number cannot be reused).
        std::fs::create_dir(&dir).unwrap();
        assert!(matches!(secured.verify(), Err(RuntimeDirError::Replaced { .. })));
        std::fs::remove_dir_all(&dir).unwrap();
        std::fs::remove_dir_all(&moved).unwrap();
    }
}
