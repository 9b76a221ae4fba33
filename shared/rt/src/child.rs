//! A child process that is always reaped: asked to stop with SIGTERM, killed when it has not
//! exited after a grace period, and waited for — at the latest when dropped, so that no child
//! outlives its owner (a demo's daemon, a benchmark's peer, a test's binary) or stays a zombie.

use std::io;
use std::process::{Child, ChildStdout, Command, ExitStatus, Output};
use std::time::{Duration, Instant};

use nix::sys::signal::{Signal, kill};
use nix::unistd::Pid;

/// How long a child has to exit after SIGTERM before it is killed.
pub const STOP_GRACE: Duration = Duration::from_secs(10);

/// How often a wait polls the child.
const POLL: Duration = Duration::from_millis(10);

/// Why a child's output could not be had. (`Debug` shows the message, stderr and all, for
/// tests that unwrap it.)
#[derive(thiserror::Error)]
pub enum ReapError {
    #[error("the child did not exit within {timeout:?}, so it was killed; its stderr:\n{stderr}")]
    TimedOut { timeout: Duration, stderr: String },
    #[error("cannot wait for the child: {0}")]
    Wait(#[from] io::Error),
}

impl std::fmt::Debug for ReapError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        std::fmt::Display::fmt(self, f)
    }
}

/// A child process, reaped at the latest when dropped: by SIGTERM, [`STOP_GRACE`] and SIGKILL,
/// or at once by SIGKILL after [`Reaped::killed_on_drop`].
#[derive(Debug)]
pub struct Reaped {
    /// `None` once reaped.
    child: Option<Child>,
    kill_on_drop: bool,
}

impl Reaped {
    pub fn spawn(command: &mut Command) -> io::Result<Self> {
        Ok(Self::from_child(command.spawn()?))
    }

    /// Takes charge of a child started elsewhere.
    pub fn from_child(child: Child) -> Self {
        Self { child: Some(child), kill_on_drop: false }
    }

    /// Killed at once when dropped, without the grace period (a test's binaries: a test that
    /// ends or fails leaves nothing running, and one that wants a clean exit asks for it).
    pub fn killed_on_drop(mut self) -> Self {
        self.kill_on_drop = true;
        self
    }

    fn child(&mut self) -> &mut Child {
        self.child.as_mut().expect("a Reaped child is only reaped by methods that consume it")
    }

    pub fn id(&self) -> u32 {
        self.child.as_ref().expect("not yet reaped").id()
    }

    /// Sends `signal` to the child (a child that exited but is not yet reaped still receives it).
    pub fn signal(&self, signal: Signal) -> io::Result<()> {
        kill(Pid::from_raw(self.id() as i32), signal).map_err(io::Error::from)
    }

    /// How it ended, if it already has (a daemon that refused its configuration ends at once).
    pub fn exited(&mut self) -> io::Result<Option<ExitStatus>> {
        self.child().try_wait()
    }

    /// Whether the child is still running.
    pub fn is_running(&mut self) -> bool {
        matches!(self.exited(), Ok(None))
    }

    /// The child's piped stdout, to read while it runs (once).
    pub fn take_stdout(&mut self) -> Option<ChildStdout> {
        self.child().stdout.take()
    }

    /// Waits for the child to exit, however long it takes.
    pub fn wait(mut self) -> io::Result<ExitStatus> {
        self.child.take().expect("not yet reaped").wait()
    }

    /// Waits up to `timeout` for the child to exit, then returns its status and output; kills
    /// it when it has not exited by then.
    pub fn wait_with_timeout(mut self, timeout: Duration) -> Result<Output, ReapError> {
        let exited = wait_until(self.child(), Instant::now() + timeout)?;
        let mut child = self.child.take().expect("not yet reaped");
        if exited.is_none() {
            let _ = child.kill();
            let output = child.wait_with_output()?;
            let stderr = String::from_utf8_lossy(&output.stderr).into_owned();
            return Err(ReapError::TimedOut { timeout, stderr });
        }
        Ok(child.wait_with_output()?)
    }

    /// SIGTERM, then up to [`STOP_GRACE`] for a clean exit (killed after it); the exit status
    /// and output.
    pub fn stop(mut self) -> io::Result<Output> {
        terminate(self.child())?;
        self.child.take().expect("not yet reaped").wait_with_output()
    }
}

impl Drop for Reaped {
    fn drop(&mut self) {
        let Some(mut child) = self.child.take() else { return };
        if self.kill_on_drop {
            let _ = child.kill();
            let _ = child.wait();
        } else {
            let _ = terminate(&mut child);
        }
    }
}

/// Polls `child` until it exits or `deadline` passes.
fn wait_until(child: &mut Child, deadline: Instant) -> io::Result<Option<ExitStatus>> {
    loop {
        if let Some(status) = child.try_wait()? {
            return Ok(Some(status));
        }
        if Instant::now() >= deadline {
            return Ok(None);
        }
        std::thread::sleep(POLL);
    }
}

/// SIGTERM, up to [`STOP_GRACE`] to exit, then SIGKILL; reaps the child.
fn terminate(child: &mut Child) -> io::Result<ExitStatus> {
    if let Some(status) = child.try_wait()? {
        return Ok(status);
    }
    let _ = kill(Pid::from_raw(child.id() as i32), Signal::SIGTERM);
    if let Some(status) = wait_until(child, Instant::now() + STOP_GRACE)? {
        return Ok(status);
    }
    child.kill()?;
    child.wait()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_stopped_child_reports_how_it_ended() {
        let child = Reaped::spawn(Command::new("sleep").arg("30")).unwrap();
        let output = child.stop().unwrap();
        assert_eq!(std::os::unix::process::ExitStatusExt::signal(&output.status), Some(15));
    }

    #[test]
    fn a_child_that_outlives_its_timeout_is_killed_and_its_stderr_kept() {
        let mut command = Command::new("sh");
        command.args(["-c", "echo waiting >&2; exec sleep 30"]).stderr(std::process::Stdio::piped());
        let child = Reaped::spawn(&mut command).unwrap();
        match child.wait_with_timeout(Duration::from_millis(300)) {
            Err(ReapError::TimedOut { stderr, .. }) => assert_eq!(stderr, "waiting\n"),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn a_dropped_child_is_reaped() {
        let mut child = Reaped::spawn(Command::new("sleep").arg("30")).unwrap();
        let pid = Pid::from_raw(child.id() as i32);
        assert!(child.is_running());
        drop(child);
        // Reaped: the pid no longer names a process of ours (not even a zombie).
        assert_eq!(kill(pid, None), Err(nix::errno::Errno::ESRCH));
    }
}
