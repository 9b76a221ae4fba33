//! Notices, from a thread of its own, when the runtime directory disappears under the daemon.
//!
//! iceoryx2 finds services through the files in its runtime directory. If someone deletes it
//! (a `/tmp` cleaner, an operator's `rm -r`), the running daemon keeps its shared memory but
//! no peer can find it any more, and a second `detourd` would create the namespace afresh and
//! drive the same robot. Recreating the files behind iceoryx2's back is not possible, so the
//! daemon stops cleanly instead: the watcher asks the loop to shut down (the loop sends its
//! final zero command), and `detourd` exits with [`ExitCode::RuntimeDirLost`] so systemd starts
//! a fresh daemon that announces itself again. The check (an `lstat` and a file lookup every
//! [`WATCH_INTERVAL`]) runs off the loop thread.
//!
//! [`ExitCode::RuntimeDirLost`]: detour_interface::exit::ExitCode::RuntimeDirLost

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{self, RecvTimeoutError, Sender};
use std::thread::{Scope, ScopedJoinHandle};
use std::time::Duration;

use detour_link::{Announcement, AnnouncementError};

/// How often the runtime directory and the announcement are checked.
pub const WATCH_INTERVAL: Duration = Duration::from_millis(500);

/// The watcher thread; [`RuntimeWatch::stop`] ends it and reports what it found.
pub struct RuntimeWatch<'scope> {
    stop: Sender<()>,
    thread: ScopedJoinHandle<'scope, Option<AnnouncementError>>,
}

impl<'scope> RuntimeWatch<'scope> {
    /// Starts checking `announcement`; when it fails, records why and sets `shutdown`.
    pub fn start<'env>(
        scope: &'scope Scope<'scope, 'env>,
        announcement: Announcement,
        shutdown: &'scope AtomicBool,
    ) -> Self {
        let (stop, stopped) = mpsc::channel();
        let thread = std::thread::Builder::new()
            .name("runtime-watch".into())
            .spawn_scoped(scope, move || {
                while let Err(RecvTimeoutError::Timeout) = stopped.recv_timeout(WATCH_INTERVAL) {
                    if let Err(e) = announcement.verify() {
                        tracing::error!("{e}: stopping so that a restarted daemon announces itself again");
                        shutdown.store(true, Ordering::Relaxed);
                        return Some(e);
                    }
                }
                None
            })
            .expect("the runtime-watch thread starts");
        Self { stop, thread }
    }

    /// Stops the thread; returns why the namespace was lost, if it was.
    pub fn stop(self) -> Option<AnnouncementError> {
        drop(self.stop);
        self.thread.join().unwrap_or(None)
    }
}
