//! The goal in force, kept across daemon restarts.
//!
//! A goal set with `detourctl goal` comes from a publisher that exits at once, so a restarted
//! daemon cannot receive it again: the channel's history holds only the goals of publishers
//! still alive (a driver's older one, say). The daemon therefore writes the goal in force to
//! `<root_path>/<namespace>.goal` whenever it changes, and a restarted daemon resumes it with
//! its timestamp; goals stamped earlier, such as that history, do not replace it. Timestamps
//! are CLOCK_MONOTONIC, which restarts at boot, so the file also holds the boot id and a file
//! from an earlier boot is ignored. Writing happens on its own thread, never on the loop's.

use std::path::{Path, PathBuf};
use std::sync::mpsc::{Receiver, SyncSender, TrySendError, sync_channel};
use std::thread::JoinHandle;

use detour_interface::validation::check_goal_position;
use detour_link::Link;
use nalgebra::Point2;

/// A goal and its `timestamp_ns`.
pub type StampedGoal = (Point2<f64>, u64);

/// Where the goal of one namespace is kept, and the boot it belongs to.
#[derive(Debug, Clone)]
pub struct GoalFile {
    path: PathBuf,
    boot_id: String,
}

impl GoalFile {
    /// The goal file of the link's namespace, `<root_path>/<namespace>.goal`. It stays when
    /// the daemon stops, so a restart resumes it.
    pub fn of(link: &Link) -> Self {
        Self::new(link.runtime_dir().path().join(format!("{}.goal", link.namespace())))
    }

    /// The goal file at `path`.
    pub fn new(path: PathBuf) -> Self {
        let boot_id = std::fs::read_to_string("/proc/sys/kernel/random/boot_id").unwrap_or_default();
        Self { path, boot_id: boot_id.trim().to_owned() }
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The goal saved in this boot, if any; a missing, foreign or malformed file is none.
    pub fn load(&self) -> Option<StampedGoal> {
        let text = std::fs::read_to_string(&self.path).ok()?;
        let mut fields = text.split_whitespace();
        if fields.next()? != self.boot_id {
            return None;
        }
        let (x, y): (f64, f64) = (fields.next()?.parse().ok()?, fields.next()?.parse().ok()?);
        let timestamp_ns: u64 = fields.next()?.parse().ok()?;
        check_goal_position(x, y).ok()?;
        Some((Point2::new(x, y), timestamp_ns))
    }

    /// Writes the goal atomically (a temporary file renamed over the old one).
    pub fn save(&self, (goal, timestamp_ns): StampedGoal) -> std::io::Result<()> {
        let temporary = self.path.with_extension("goal.tmp");
        std::fs::write(&temporary, format!("{} {:?} {:?} {timestamp_ns}\n", self.boot_id, goal.x, goal.y))?;
        std::fs::rename(&temporary, &self.path)
    }
}

/// Saves each new goal on a thread of its own: the loop only hands it over, without blocking
/// or allocating (a one-slot channel; a goal that finds the slot full waits for the next cycle).
pub struct GoalSaver {
    sender: SyncSender<StampedGoal>,
    saved: Option<StampedGoal>,
    thread: JoinHandle<()>,
}

impl GoalSaver {
    /// Starts the saving thread; `saved` is the goal already in the file.
    pub fn start(file: GoalFile, saved: Option<StampedGoal>) -> Self {
        let (sender, receiver) = sync_channel(1);
        let thread = std::thread::spawn(move || save_each(&file, &receiver));
        Self { sender, saved, thread }
    }

    /// Called after each cycle with the goal in force; hands over a goal from the channel (one
    /// with a timestamp) that differs from the last one saved.
    pub fn offer(&mut self, goal: Option<StampedGoal>) {
        let Some(goal) = goal.filter(|&(_, timestamp_ns)| timestamp_ns != 0) else { return };
        if self.saved == Some(goal) {
            return;
        }
        match self.sender.try_send(goal) {
            Ok(()) => self.saved = Some(goal),
            Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) => {}
        }
    }

    /// Saves what is pending and stops the thread.
    pub fn stop(self) {
        drop(self.sender);
        let _ = self.thread.join();
    }
}

fn save_each(file: &GoalFile, goals: &Receiver<StampedGoal>) {
    for goal in goals {
        match file.save(goal) {
            Ok(()) => tracing::debug!(path = %file.path().display(), "goal saved"),
            Err(error) => tracing::warn!(
                path = %file.path().display(),
                %error,
                "cannot save the goal; a restarted daemon will not resume it"
            ),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_saved_goal_loads_back_only_in_the_same_boot() {
        let dir = std::env::temp_dir().join(format!("detourd-goal-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = GoalFile::new(dir.join("ns.goal"));
        assert_eq!(file.load(), None);
        file.save((Point2::new(-0.3, -0.4), 42)).unwrap();
        assert_eq!(file.load(), Some((Point2::new(-0.3, -0.4), 42)));
        let other_boot = GoalFile { boot_id: "another-boot".into(), ..file.clone() };
        assert_eq!(other_boot.load(), None);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
