//! Notices, from a thread of its own, when the runtime directory disappears under the daemon.
//!
//! iceoryx2 finds services through the files in its runtime directory. If someone deletes it
//! (a `/tmp` cleaner, an operator's `rm -r`), the running daemon keeps its shared memory but
//! no peer can find it any more, and a second `detourd` would create the namespace afresh and
//! drive the same robot. Recreating the files behind iceoryx2's back is not possible, so the
//! daemon stops cleanly instead: the watcher asks the loop to shut down (the loop sends its
//! final zero command), and `detourd` exits with [`ExitCode::RuntimeDirLost`] so systemd starts
//! a fresh daemon that announces itself again.
//!
//! The thread sleeps until inotify reports a change to the directory or to its `services`
//! directory (an entry deleted or moved, the directory itself deleted, moved or its mode
//! changed), and only then checks the announcement (an `lstat` and a service lookup): idle, it
//! costs next to nothing. It checks every [`WATCHED_INTERVAL`] too, for what inotify cannot see
//! (a file system mounted over the directory), and every [`UNWATCHED_INTERVAL`] where inotify
//! cannot watch the directory.
//!
//! A change wakes it while the change is still under way: an `rm -r` deletes the service's
//! files first and the directory last. So a service found missing or unreadable while the
//! directory itself is still in place is looked at again every [`SETTLE_STEP`], for up to
//! [`SETTLE_LIMIT`], before it is reported: the report names what was done (the directory
//! removed, or only the service's files), not a moment of it.
//!
//! [`ExitCode::RuntimeDirLost`]: detour_interface::exit::ExitCode::RuntimeDirLost

use std::os::fd::{AsFd, OwnedFd};
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::{Scope, ScopedJoinHandle};
use std::time::Duration;

use detour_link::{Announcement, AnnouncementError};
use nix::poll::{PollFd, PollFlags, PollTimeout, poll};
use nix::sys::inotify::{AddWatchFlags, InitFlags, Inotify};

/// How often the announcement is checked without a change reported.
pub const WATCHED_INTERVAL: Duration = Duration::from_secs(30);
/// How often it is checked where inotify cannot watch the directory.
pub const UNWATCHED_INTERVAL: Duration = Duration::from_millis(500);
/// How often a half-removed announcement is looked at again while it settles.
pub const SETTLE_STEP: Duration = Duration::from_millis(20);
/// How long a missing or unreadable service may settle before it is reported.
pub const SETTLE_LIMIT: Duration = Duration::from_millis(500);

/// The watcher thread; [`RuntimeWatch::stop`] ends it and reports what it found.
pub struct RuntimeWatch<'scope> {
    /// The write end of a pipe the thread polls: dropping it wakes the thread to stop.
    stop: OwnedFd,
    thread: ScopedJoinHandle<'scope, Option<AnnouncementError>>,
}

impl<'scope> RuntimeWatch<'scope> {
    /// Starts checking `announcement`; when it fails, records why and sets `shutdown`.
    pub fn start<'env>(
        scope: &'scope Scope<'scope, 'env>,
        announcement: Announcement,
        shutdown: &'scope AtomicBool,
    ) -> Self {
        let (stopped, stop) = nix::unistd::pipe().expect("a pipe for the runtime-watch thread");
        let changes = watch(announcement.root());
        let interval = if changes.is_some() { WATCHED_INTERVAL } else { UNWATCHED_INTERVAL };
        let timeout = PollTimeout::try_from(interval).expect("the interval fits a poll timeout");
        let step = PollTimeout::try_from(SETTLE_STEP).expect("the step fits a poll timeout");
        let thread = std::thread::Builder::new()
            .name("runtime-watch".into())
            .spawn_scoped(scope, move || {
                while wait(changes.as_ref(), &stopped, timeout) {
                    let verdict = settled(|| announcement.verify(), || wait(None, &stopped, step));
                    if let Err(e) = verdict {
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

/// Inotify watches on `root` and its `services` directory, or `None` (logged) where inotify
/// cannot watch them.
fn watch(root: &Path) -> Option<Inotify> {
    let changes = AddWatchFlags::IN_DELETE
        | AddWatchFlags::IN_MOVED_FROM
        | AddWatchFlags::IN_DELETE_SELF
        | AddWatchFlags::IN_MOVE_SELF
        | AddWatchFlags::IN_ATTRIB
        | AddWatchFlags::IN_DONT_FOLLOW
        | AddWatchFlags::IN_ONLYDIR;
    let watched = Inotify::init(InitFlags::IN_CLOEXEC | InitFlags::IN_NONBLOCK).and_then(|inotify| {
        inotify.add_watch(root, changes)?;
        inotify.add_watch(&root.join("services"), changes)?;
        Ok(inotify)
    });
    watched
        .inspect_err(|e| {
            tracing::warn!(
                root = %root.display(),
                error = %e,
                interval_ms = UNWATCHED_INTERVAL.as_millis(),
                "cannot watch the runtime directory for changes: checking it at the interval instead"
            );
        })
        .ok()
}

/// Sleeps until `changes` reports something or `timeout` passes; false once the write end of
/// `stopped` is dropped.
fn wait(changes: Option<&Inotify>, stopped: &OwnedFd, timeout: PollTimeout) -> bool {
    let mut fds = vec![PollFd::new(stopped.as_fd(), PollFlags::POLLIN)];
    fds.extend(changes.map(|inotify| PollFd::new(inotify.as_fd(), PollFlags::POLLIN)));
    // An interrupted or failed poll only brings the next check forward.
    let _ = poll(&mut fds, timeout);
    if fds[0].any().unwrap_or(true) {
        return false;
    }
    if let Some(inotify) = changes {
        // Drained so that the next poll sleeps; what changed does not matter, the check decides.
        let _ = inotify.read_events();
    }
    true
}

/// The verdict of `check` once what it looks at has settled: while the service is missing or
/// unreadable but the directory is in place (a removal may be under way), `pause` and look
/// again, up to [`SETTLE_LIMIT`]. A `pause` that returns false (the thread is stopping) ends
/// the wait with the verdict so far.
fn settled(
    mut check: impl FnMut() -> Result<(), AnnouncementError>,
    mut pause: impl FnMut() -> bool,
) -> Result<(), AnnouncementError> {
    let mut verdict = check();
    let mut waited = Duration::ZERO;
    while unsettled(&verdict) && waited < SETTLE_LIMIT && pause() {
        waited += SETTLE_STEP;
        verdict = check();
    }
    verdict
}

/// Whether `verdict` may be a moment of a removal still under way.
fn unsettled(verdict: &Result<(), AnnouncementError>) -> bool {
    matches!(verdict, Err(AnnouncementError::Missing { .. } | AnnouncementError::Unreadable { .. }))
}

#[cfg(test)]
mod tests {
    use std::path::PathBuf;

    use detour_link::runtime_dir::RuntimeDirError;

    use super::*;

    fn missing() -> Result<(), AnnouncementError> {
        Err(AnnouncementError::Missing { service: "detour/wheel_cmd".into(), root: "/tmp/r".into() })
    }

    fn removed() -> Result<(), AnnouncementError> {
        Err(RuntimeDirError::Replaced { path: PathBuf::from("/tmp/r") }.into())
    }

    /// `settled` over `verdicts` in turn (the last repeated); the verdict and how many looks.
    fn settle(
        verdicts: Vec<fn() -> Result<(), AnnouncementError>>,
    ) -> (Result<(), AnnouncementError>, usize) {
        let mut looks = 0;
        let verdict = settled(
            || {
                looks += 1;
                verdicts[(looks - 1).min(verdicts.len() - 1)]()
            },
            || true,
        );
        (verdict, looks)
    }

    #[test]
    fn a_directory_removed_after_its_services_is_reported_as_removed() {
        let (verdict, looks) = settle(vec![missing, missing, removed]);
        assert!(matches!(verdict, Err(AnnouncementError::RuntimeDir(RuntimeDirError::Replaced { .. }))));
        assert_eq!(looks, 3);
    }

    #[test]
    fn a_service_still_missing_once_settled_is_reported_missing() {
        let (verdict, looks) = settle(vec![missing]);
        assert!(matches!(verdict, Err(AnnouncementError::Missing { .. })));
        assert_eq!(looks, 1 + (SETTLE_LIMIT.as_millis() / SETTLE_STEP.as_millis()) as usize);
    }

    #[test]
    fn a_service_back_in_place_is_no_loss() {
        let (verdict, looks) = settle(vec![missing, || Ok(())]);
        assert!(verdict.is_ok());
        assert_eq!(looks, 2);
    }

    #[test]
    fn a_removed_directory_is_reported_at_once() {
        let (verdict, looks) = settle(vec![removed]);
        assert!(verdict.is_err());
        assert_eq!(looks, 1);
    }

    #[test]
    fn a_stopping_thread_ends_the_wait_with_the_verdict_so_far() {
        let mut looks = 0;
        let verdict = settled(
            || {
                looks += 1;
                missing()
            },
            || false,
        );
        assert!(matches!(verdict, Err(AnnouncementError::Missing { .. })));
        assert_eq!(looks, 1);
    }
}
