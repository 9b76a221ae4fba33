//! A private iceoryx2 world: its own root path, shared-memory prefix and robot namespace,
//! removed when dropped. Tests, benchmarks and the demo run every process they start inside
//! one, so parallel runs never meet and nothing is left in `/dev/shm` afterwards. A process
//! killed before it could drop its sandboxes leaves them behind: the next sandbox removes them.

use std::fs::File;
use std::os::unix::fs::{DirBuilderExt, MetadataExt};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::atomic::{AtomicUsize, Ordering};

use detour_interface::ipc::{IpcConfig, PREFIX_ENV, RECORD_DIR_ENV, ROOT_ENV, current_uid};

use crate::link::{IpcError, Link};

/// The first letters of every sandbox's names, by which a sandbox recognises those left behind.
const TAG: &str = "dt";

pub struct Sandbox {
    pub root: PathBuf,
    pub prefix: String,
    /// The robot namespace for the sandbox's processes: its name, made fit for one.
    pub namespace: String,
    /// `/tmp/<id>.lock`, locked while the sandbox lives: the kernel drops the lock with the
    /// process, however it ends and in whatever PID namespace, so a later sandbox can tell a
    /// live one from one left behind.
    lock: (PathBuf, File),
}

impl Sandbox {
    /// A fresh sandbox for `name` (a test's, a benchmark's), whose namespace is `name` with
    /// every character but ASCII letters and digits replaced by `-`. First removes what
    /// sandboxes left behind when their process died.
    pub fn new(name: &str) -> Self {
        remove_left_behind(TAG);
        static COUNTER: AtomicUsize = AtomicUsize::new(0);
        let id = format!("{TAG}{}x{}", std::process::id(), COUNTER.fetch_add(1, Ordering::Relaxed));
        let (root, prefix, lock) = layout(&id);
        // Locked under another name, then renamed: no one sees the lock file unlocked.
        let unlocked = lock.with_extension("lock.new");
        let file = File::create(&unlocked).expect("/tmp is writable");
        file.try_lock().expect("a new file is not locked");
        std::fs::rename(&unlocked, &lock).expect("/tmp is writable");
        let namespace = name.replace(|c: char| !c.is_ascii_alphanumeric(), "-");
        let sandbox = Self { root, prefix, namespace, lock: (lock, file) };
        let _ = std::fs::remove_dir_all(&sandbox.root);
        // Mode 0750 whatever the umask: a runtime directory others can write is refused.
        std::fs::DirBuilder::new().mode(0o750).create(&sandbox.root).expect("/tmp is writable");
        sandbox
    }

    /// The IPC settings for attaching from this process.
    pub fn ipc(&self) -> IpcConfig {
        IpcConfig {
            namespace: None,
            root_path: Some(self.root.display().to_string()),
            prefix: Some(self.prefix.clone()),
        }
    }

    /// Attaches this process to `namespace` in this sandbox, whatever the environment says.
    pub fn attach(&self, namespace: &str, node_name: &str) -> Result<Link, IpcError> {
        Link::attach_at(&self.root.display().to_string(), &self.prefix, namespace, node_name)
    }

    /// Points a child process at this sandbox, its daemons' records at [`Sandbox::record_dir`].
    pub fn apply(&self, command: &mut Command) {
        command
            .env(ROOT_ENV, &self.root)
            .env(PREFIX_ENV, &self.prefix)
            .env(RECORD_DIR_ENV, self.record_dir());
    }

    /// Where the daemons this sandbox starts keep their record.
    pub fn record_dir(&self) -> PathBuf {
        self.root.join(RECORD_SUBDIR)
    }

    /// Shared-memory objects of this sandbox, apart from iceoryx2's node-counter segment (one
    /// per prefix, kept by design).
    pub fn shm_objects(&self) -> Vec<String> {
        shm_objects_of(&self.prefix).filter(|n| !n.ends_with(".global_mgmt")).collect()
    }

    /// Files (not directories) under the root path, apart from the daemons' saved goals
    /// (`<namespace>.goal`) and records ([`RECORD_SUBDIR`]), kept across restarts by design.
    pub fn runtime_files(&self) -> Vec<PathBuf> {
        fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
            for entry in std::fs::read_dir(dir).into_iter().flatten().flatten() {
                let path = entry.path();
                if path.file_name().is_some_and(|n| n == RECORD_SUBDIR) {
                    continue;
                } else if path.is_dir() {
                    walk(&path, out)
                } else if path.extension().is_none_or(|e| e != "goal") {
                    out.push(path)
                }
            }
        }
        let mut files = Vec::new();
        walk(&self.root, &mut files);
        files
    }
}

/// The directory under a sandbox's root that holds its daemons' records.
pub const RECORD_SUBDIR: &str = "record";

/// The root directory, shared-memory prefix and lock file of the sandbox `id`.
fn layout(id: &str) -> (PathBuf, String, PathBuf) {
    (PathBuf::from(format!("/tmp/{id}/")), format!("{id}_"), PathBuf::from(format!("/tmp/{id}.lock")))
}

/// The sandbox id of a lock file's name, `<tag><pid>x<counter>.lock`, if it is one of `tag`'s.
fn locked_id<'a>(tag: &str, name: &'a str) -> Option<&'a str> {
    let id = name.strip_suffix(".lock")?;
    let (pid, counter) = id.strip_prefix(tag)?.split_once('x')?;
    let digits = |s: &str| !s.is_empty() && s.bytes().all(|b| b.is_ascii_digit());
    (digits(pid) && digits(counter)).then_some(id)
}

/// Removes, with its root directory and /dev/shm objects, each sandbox of `tag` whose lock no
/// one holds (its process is gone), and only ours: another user's are not ours to judge.
fn remove_left_behind(tag: &str) {
    let uid = current_uid();
    for entry in std::fs::read_dir("/tmp").into_iter().flatten().flatten() {
        let name = entry.file_name().to_string_lossy().into_owned();
        let Some(id) = locked_id(tag, &name) else { continue };
        let ours = entry.metadata().is_ok_and(|m| m.is_file() && m.uid() == uid);
        let Ok(lock) = File::open(entry.path()) else { continue };
        if ours && lock.try_lock().is_ok() {
            let (root, prefix, lock_path) = layout(id);
            remove(&prefix, &root);
            let _ = std::fs::remove_file(lock_path);
        }
    }
}

/// The /dev/shm objects of `prefix`.
fn shm_objects_of(prefix: &str) -> impl Iterator<Item = String> + '_ {
    std::fs::read_dir("/dev/shm")
        .into_iter()
        .flatten()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(move |n| n.starts_with(prefix))
}

/// Removes the /dev/shm objects of `prefix` and the directory `root`.
fn remove(prefix: &str, root: &Path) {
    let names: Vec<String> = shm_objects_of(prefix).collect();
    for name in names {
        let _ = std::fs::remove_file(Path::new("/dev/shm").join(name));
    }
    let _ = std::fs::remove_dir_all(root);
}

impl Drop for Sandbox {
    fn drop(&mut self) {
        remove(&self.prefix, &self.root);
        // Still locked: no other sandbox removes this one meanwhile.
        let _ = std::fs::remove_file(&self.lock.0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_lock_file_names_its_sandbox() {
        assert_eq!(locked_id("dt", "dt1234x7.lock"), Some("dt1234x7"));
        for other in
            ["dt1234x7", "dt1234x7.lock.new", "dt1234x.lock", "dtx7.lock", "dt12a4x7.lock", "dtbench1x7.lock"]
        {
            assert_eq!(locked_id("dt", other), None, "{other}");
        }
    }

    #[test]
    fn a_sandbox_no_one_holds_is_removed_and_a_held_one_stays() {
        // Sandboxes with ids no Sandbox takes (no process has id 0): one whose lock file
        // no one holds, as a killed process leaves it, and one this test holds.
        let make = |id: &str| {
            std::fs::create_dir_all(format!("/tmp/{id}/nested")).unwrap();
            std::fs::write(format!("/dev/shm/{id}_segment"), b"left").unwrap();
            File::create(format!("/tmp/{id}.lock")).unwrap()
        };
        let exists = |id: &str| {
            [format!("/tmp/{id}"), format!("/dev/shm/{id}_segment"), format!("/tmp/{id}.lock")]
                .map(|p| Path::new(&p).exists())
        };
        drop(make("dt0x1"));
        let held = make("dt0x2");
        held.try_lock().unwrap();
        let sandbox = Sandbox::new("left-behind");
        assert_eq!(exists("dt0x1"), [false; 3], "left behind: removed");
        assert_eq!(exists("dt0x2"), [true; 3], "held: kept");
        let own = sandbox.lock.0.clone();
        drop(sandbox);
        assert!(!own.exists(), "a sandbox removes its own lock file");
        assert_eq!(exists("dt0x2"), [true; 3], "and nothing of another's");
        drop(held);
        Sandbox::new("left-behind");
        assert_eq!(exists("dt0x2"), [false; 3], "no longer held: removed");
    }
}
