//! A private iceoryx2 world: its own root path and shared-memory prefix, removed when dropped.
//! Tests and benchmarks run every process they start inside one, so parallel runs never meet
//! and nothing is left in `/dev/shm` afterwards. A process killed before it could drop its
//! sandboxes leaves them behind: the next sandbox of the same kind removes them.

use std::os::unix::fs::{DirBuilderExt, MetadataExt};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::atomic::{AtomicUsize, Ordering};

use crate::ipc::{IpcConfig, PREFIX_ENV, ROOT_ENV, current_uid};

pub struct Sandbox {
    pub root: PathBuf,
    pub prefix: String,
}

impl Sandbox {
    /// A fresh sandbox; `tag` (a few letters) makes its names recognisable. First removes what
    /// sandboxes of the same tag left behind when their process died.
    pub fn new(tag: &str) -> Self {
        remove_left_behind(tag);
        static COUNTER: AtomicUsize = AtomicUsize::new(0);
        let id = format!("{tag}{}x{}", std::process::id(), COUNTER.fetch_add(1, Ordering::Relaxed));
        let sandbox = Self { root: PathBuf::from(format!("/tmp/{id}/")), prefix: format!("{id}_") };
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

    /// Points a child process at this sandbox.
    pub fn apply(&self, command: &mut Command) {
        command.env(ROOT_ENV, &self.root).env(PREFIX_ENV, &self.prefix);
    }

    /// Shared-memory objects of this sandbox, apart from iceoryx2's node-counter segment (one
    /// per prefix, kept by design).
    pub fn shm_objects(&self) -> Vec<String> {
        self.shm_entries().filter(|n| !n.ends_with(".global_mgmt")).collect()
    }

    /// Files (not directories) under the root path, apart from the daemons' saved goals
    /// (`<namespace>.goal`, kept across restarts by design).
    pub fn runtime_files(&self) -> Vec<PathBuf> {
        fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
            for entry in std::fs::read_dir(dir).into_iter().flatten().flatten() {
                let path = entry.path();
                if path.is_dir() {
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

    fn shm_entries(&self) -> impl Iterator<Item = String> + '_ {
        std::fs::read_dir("/dev/shm")
            .into_iter()
            .flatten()
            .flatten()
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .filter(|n| n.starts_with(&self.prefix))
    }
}

/// The process that made the sandbox whose root directory or shared-memory object is `name`
/// (`<tag><pid>x<counter>` then `/` or `_…`), if it is one of `tag`'s.
fn maker(tag: &str, name: &str) -> Option<u32> {
    let (pid, rest) = name.strip_prefix(tag)?.split_once('x')?;
    let counter = rest.split('_').next()?;
    let digits = |s: &str| !s.is_empty() && s.bytes().all(|b| b.is_ascii_digit());
    (digits(pid) && digits(counter)).then(|| pid.parse().ok())?
}

/// Removes the root directories in /tmp and the /dev/shm objects of `tag`'s sandboxes whose
/// process is gone, and only ours: another user's are not ours to judge.
fn remove_left_behind(tag: &str) {
    let uid = current_uid();
    for dir in ["/tmp", "/dev/shm"] {
        for entry in std::fs::read_dir(dir).into_iter().flatten().flatten() {
            let name = entry.file_name().to_string_lossy().into_owned();
            let Some(pid) = maker(tag, &name) else { continue };
            let ours = entry.metadata().is_ok_and(|m| m.uid() == uid);
            if ours && !Path::new(&format!("/proc/{pid}")).exists() {
                let path = entry.path();
                let _ =
                    if path.is_dir() { std::fs::remove_dir_all(&path) } else { std::fs::remove_file(&path) };
            }
        }
    }
}

impl Drop for Sandbox {
    fn drop(&mut self) {
        let names: Vec<String> = self.shm_entries().collect();
        for name in names {
            let _ = std::fs::remove_file(Path::new("/dev/shm").join(name));
        }
        let _ = std::fs::remove_dir_all(&self.root);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_sandbox_names_its_maker() {
        assert_eq!(maker("dt", "dt1234x7"), Some(1234));
        assert_eq!(maker("dt", "dt1234x7_9204dd18_node.0_10_0.global_mgmt"), Some(1234));
        for other in ["dt1234x", "dtx7", "dt12a4x7_", "dtbench1234x7", "xdt1234x7", "detour0_92"] {
            assert_eq!(maker("dt", other), None, "{other}");
        }
    }

    #[test]
    fn what_a_dead_process_left_behind_goes_and_what_a_live_one_holds_stays() {
        let mut child = std::process::Command::new("true").spawn().expect("true runs");
        let dead = child.id();
        child.wait().expect("reaped");
        let live = std::process::id();
        let names =
            |pid: u32| (format!("/tmp/lbtest{pid}x99999"), format!("/dev/shm/lbtest{pid}x99999_segment"));
        for pid in [dead, live] {
            let (root, object) = names(pid);
            std::fs::create_dir_all(Path::new(&root).join("nested")).unwrap();
            std::fs::write(&object, b"left").unwrap();
        }
        let sandbox = Sandbox::new("lbtest");
        let (root, object) = names(dead);
        assert!(!Path::new(&root).exists() && !Path::new(&object).exists(), "the dead process's are removed");
        let (root, object) = names(live);
        assert!(Path::new(&root).is_dir() && Path::new(&object).is_file(), "this process's stay");
        drop(sandbox);
        assert!(Path::new(&object).exists(), "a sandbox removes only its own objects");
        std::fs::remove_dir_all(&root).unwrap();
        std::fs::remove_file(&object).unwrap();
    }
}
