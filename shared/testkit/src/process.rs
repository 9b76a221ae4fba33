//! The real binaries as child processes: built from the current source, each test in its own
//! iceoryx2 sandbox, every child reaped.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Output, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use detour_interface::ipc::{Link, Subscriber};
use detour_interface::messages::{DaemonStatus, WheelCommand};
use nix::sys::signal::{Signal, kill};
use nix::unistd::Pid;

/// The workspace's binaries, which the end-to-end tests start as child processes.
const BINARIES: [&str; 4] = ["detourd", "detourctl", "detour-sim", "detour-bridge"];

/// The path of a workspace binary, built from the current source in the profile of the
/// running test. The first call builds the workspace's test targets, and with them every
/// binary, as `cargo test --workspace` does (a no-op right after it, and the same features, so
/// nothing is rebuilt), so a test never starts a stale binary left in `target/`.
pub fn binary(name: &str) -> PathBuf {
    assert!(BINARIES.contains(&name), "{name} is not one of the workspace's binaries {BINARIES:?}");
    static BUILT: OnceLock<PathBuf> = OnceLock::new();
    BUILT.get_or_init(build_binaries).join(name)
}

/// Builds the workspace's tests and binaries with the profile and target directory of the
/// running test executable (`<target>/<profile>/deps/<test>`) and returns `<target>/<profile>`.
/// (`cargo build --bin …` alone would resolve features without the dev-dependencies and
/// rebuild the binaries differently from `cargo test`.)
fn build_binaries() -> PathBuf {
    let exe = std::env::current_exe().expect("the test knows its own path");
    let profile_dir = exe.parent().and_then(Path::parent).expect("tests run from <target>/<profile>/deps");
    let target_dir = profile_dir.parent().expect("<target>/<profile>");
    let profile = profile_dir.file_name().and_then(|n| n.to_str()).expect("a UTF-8 profile name");
    let profile = if profile == "debug" { "dev" } else { profile };
    let cargo = std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into());
    let mut build = Command::new(cargo);
    build.current_dir(repo_root()).args(["test", "--workspace", "--no-run", "--quiet", "--profile", profile]);
    build.arg("--target-dir").arg(target_dir);
    let status = build.status().expect("cargo runs");
    assert!(status.success(), "building {BINARIES:?} from the current source failed: {status}");
    profile_dir.to_path_buf()
}

/// The repository's top directory.
pub fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .canonicalize()
        .expect("shared/testkit is inside the repository")
}

/// A private iceoryx2 world for one test: root directory, shm prefix, namespace.
pub struct Sandbox {
    pub namespace: String,
    inner: detour_interface::sandbox::Sandbox,
}

impl std::ops::Deref for Sandbox {
    type Target = detour_interface::sandbox::Sandbox;
    fn deref(&self) -> &Self::Target {
        &self.inner
    }
}

impl Sandbox {
    pub fn new(test: &str) -> Self {
        Self {
            namespace: test.replace(|c: char| !c.is_ascii_alphanumeric(), "-"),
            inner: detour_interface::sandbox::Sandbox::new("dt"),
        }
    }

    /// A command for a workspace binary with this sandbox's environment.
    pub fn command(&self, binary_name: &str) -> Command {
        let mut c = Command::new(binary(binary_name));
        self.inner.apply(&mut c);
        c.stdin(Stdio::null());
        c
    }

    /// Starts `detourd` on this sandbox's namespace with extra arguments.
    pub fn daemon(&self, args: &[&str]) -> Process {
        let mut c = self.command("detourd");
        c.arg("--namespace").arg(&self.namespace).args(args).stdout(Stdio::piped()).stderr(Stdio::piped());
        Process::spawn(c)
    }

    /// Starts `detour-sim run SCENARIO --json` on this sandbox's namespace.
    pub fn sim(&self, scenario: &Path) -> Process {
        let mut c = self.command("detour-sim");
        c.arg("run").arg(scenario).arg("--namespace").arg(&self.namespace).arg("--json");
        c.stdout(Stdio::piped()).stderr(Stdio::piped());
        Process::spawn(c)
    }

    /// Attaches the test process to the namespace.
    pub fn link(&self, node: &str) -> Link {
        Link::attach(&self.ipc(), &self.namespace, node).expect("the test attaches to its sandbox")
    }
}

/// A child process that is always reaped: killed and waited for when dropped.
pub struct Process {
    child: Option<Child>,
}

impl Process {
    fn spawn(mut command: Command) -> Self {
        Self::from_child(command.spawn().expect("the binary starts"))
    }

    /// Takes charge of a child started elsewhere.
    pub fn from_child(child: Child) -> Self {
        Self { child: Some(child) }
    }

    pub fn pid(&self) -> Pid {
        Pid::from_raw(self.child.as_ref().expect("running").id() as i32)
    }

    pub fn signal(&self, signal: Signal) {
        kill(self.pid(), signal).expect("the child can be signalled");
    }

    /// Whether the process is still running.
    pub fn is_running(&mut self) -> bool {
        self.child.as_mut().expect("not yet reaped").try_wait().expect("try_wait works").is_none()
    }

    /// Waits up to `timeout` for the exit and returns status and output.
    pub fn wait_with_timeout(mut self, timeout: Duration) -> Output {
        let deadline = Instant::now() + timeout;
        let mut child = self.child.take().expect("not yet reaped");
        while child.try_wait().expect("try_wait works").is_none() {
            if Instant::now() > deadline {
                let _ = child.kill();
                let output = child.wait_with_output().expect("output of the killed child");
                panic!(
                    "child did not exit within {timeout:?}; stderr:\n{}",
                    String::from_utf8_lossy(&output.stderr)
                );
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        child.wait_with_output().expect("output of the exited child")
    }

    /// SIGTERM, then the exit status and output.
    pub fn stop(self) -> Output {
        self.signal(Signal::SIGTERM);
        self.wait_with_timeout(Duration::from_secs(10))
    }
}

impl Drop for Process {
    fn drop(&mut self) {
        if let Some(mut child) = self.child.take() {
            let _ = child.kill();
            let _ = child.wait();
        }
    }
}

/// The exit code of a finished process (panics on death by signal).
pub fn exit_code(status: ExitStatus) -> i32 {
    status.code().unwrap_or_else(|| panic!("killed by a signal: {status:?}"))
}

/// Polls `probe` every 10 ms until it yields a value or `timeout` passes.
pub fn wait_for<T>(timeout: Duration, mut probe: impl FnMut() -> Option<T>) -> Option<T> {
    let deadline = Instant::now() + timeout;
    loop {
        if let Some(v) = probe() {
            return Some(v);
        }
        if Instant::now() > deadline {
            return None;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// Watches a daemon's status and wheel commands from the test process.
pub struct Observer {
    pub status: Subscriber<DaemonStatus>,
    pub commands: Subscriber<WheelCommand>,
    _link: Link,
}

impl Observer {
    pub fn new(sandbox: &Sandbox) -> Self {
        let link = sandbox.link("observer");
        Self {
            status: link.subscriber().expect("status subscriber"),
            commands: link.subscriber().expect("wheel_cmd subscriber"),
            _link: link,
        }
    }

    /// Waits for a status message that satisfies `accept`.
    pub fn status_where(
        &self,
        timeout: Duration,
        accept: impl Fn(&DaemonStatus) -> bool,
    ) -> Option<DaemonStatus> {
        wait_for(timeout, || self.status.latest().expect("status receives").filter(|s| accept(s)))
    }

    /// Waits for a wheel command that satisfies `accept`.
    pub fn command_where(
        &self,
        timeout: Duration,
        accept: impl Fn(&WheelCommand) -> bool,
    ) -> Option<WheelCommand> {
        wait_for(timeout, || self.commands.latest().expect("wheel_cmd receives").filter(|c| accept(c)))
    }
}

/// The JSON object on the last line of a process's stdout.
pub fn last_json_line(output: &Output) -> serde_json::Value {
    let stdout = String::from_utf8_lossy(&output.stdout);
    let line = stdout.lines().last().unwrap_or_else(|| {
        panic!("no output; stderr:\n{}", String::from_utf8_lossy(&output.stderr));
    });
    serde_json::from_str(line).unwrap_or_else(|e| panic!("last line is not JSON ({e}): {line}"))
}
