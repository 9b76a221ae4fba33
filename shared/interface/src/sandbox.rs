//! A private iceoryx2 world: its own root path and shared-memory prefix, removed when dropped.
//! Tests and benchmarks run every process they start inside one, so parallel runs never meet
//! and nothing is left in `/dev/shm` afterwards.

use std::os::unix::fs::DirBuilderExt;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::atomic::{AtomicUsize, Ordering};

use crate::ipc::{IpcConfig, PREFIX_ENV, ROOT_ENV};

pub struct Sandbox {
    pub root: PathBuf,
    pub prefix: String,
}

impl Sandbox {
    /// A fresh sandbox; `tag` (a few letters) makes its names recognisable.
    pub fn new(tag: &str) -> Self {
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

impl Drop for Sandbox {
    fn drop(&mut self) {
        let names: Vec<String> = self.shm_entries().collect();
        for name in names {
            let _ = std::fs::remove_file(Path::new("/dev/shm").join(name));
        }
        let _ = std::fs::remove_dir_all(&self.root);
    }
}
