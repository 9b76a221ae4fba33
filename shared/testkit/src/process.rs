//! The real binaries as child processes: built from the current source, each test in its own
//! iceoryx2 sandbox, every child reaped.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Output, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use detour_interface::messages::{DaemonStatus, WheelCommand};
use detour_link::{Link, Subscriber};

/// The workspace's binaries, which the end-to-end tests start as child processes.
const BINARIES: [&str; 5] = ["detourd", "detourctl", "detour-sim", "detour-bench", "detour-bridge"];

/// The path of a workspace binary, built from the current source in the profile of the
/// running test. The first call builds the workspace's test targets, and with them every
/// binary, as `cargo test --workspace` does (a no-op right after it, and the same features, so
/// nothing is rebuilt), so a test never starts a stale binary left in `target/`. Cargo builds a
/// package's binaries for its integration tests only: each binary's package has at least one.
pub fn binary(name: &str) -> PathBuf {
    assert!(BINARIES.contains(&name), "{name} is not one of the workspace's binaries {BINARIES:?}");
    static BUILT: OnceLock<PathBuf> = OnceLock::new();
    let path = BUILT.get_or_init(build_binaries).join(name);
    assert!(
        path.is_file(),
        "`cargo test --no-run` built no {}: give its package an integration test (tests/*.rs)",
        path.display()
    );
    path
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
    // Cargo gives a test the variables of its package (CARGO_MANIFEST_DIR, CARGO_PKG_*, …). Left
    // in, they reach build scripts that track them (ring's, through cc, tracks
    // CARGO_MANIFEST_DIR): ring, rustls and Zenoh's TLS link would be rebuilt here, and again by
    // the next `cargo build` or `cargo test` from a shell.
    for (name, _) in std::env::vars_os() {
        if name.to_str().is_some_and(is_test_package_variable) {
            build.env_remove(name);
        }
    }
    let status = build.status().expect("cargo runs");
    assert!(status.success(), "building {BINARIES:?} from the current source failed: {status}");
    profile_dir.to_path_buf()
}

/// Whether `name` is one of the variables cargo sets for a test of a package, not for cargo.
fn is_test_package_variable(name: &str) -> bool {
    const SET_FOR_THE_TEST: [&str; 6] = [
        "CARGO_MANIFEST_",
        "CARGO_PKG_",
        "CARGO_CRATE_NAME",
        "CARGO_BIN_",
        "CARGO_PRIMARY_PACKAGE",
        "CARGO_TARGET_TMPDIR",
    ];
    SET_FOR_THE_TEST.iter().any(|prefix| name.starts_with(prefix))
}

/// The repository's top directory.
pub fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .canonicalize()
        .expect("shared/testkit is inside the repository")
}

/// The sandbox of one test (its root directory, shm prefix and namespace): the workspace's one
/// sandbox type, with [`TestSandbox`] to start the workspace's binaries inside it.
pub use detour_link::sandbox::Sandbox;

/// The child process type of every test: always reaped, killed when dropped.
pub use detour_rt::child::Reaped;

/// What a test does in its [`Sandbox`]: start the workspace's binaries, attach itself.
pub trait TestSandbox {
    /// A command for a workspace binary with this sandbox's environment.
    fn command(&self, binary_name: &str) -> Command;

    /// Starts `detourd` on this sandbox's namespace with extra arguments.
    fn daemon(&self, args: &[&str]) -> Reaped;

    /// Starts `detour-sim run SCENARIO --json` on this sandbox's namespace.
    fn sim(&self, scenario: &Path) -> Reaped;

    /// Attaches the test process to the namespace.
    fn link(&self, node: &str) -> Link;
}

impl TestSandbox for Sandbox {
    fn command(&self, binary_name: &str) -> Command {
        let mut c = Command::new(binary(binary_name));
        self.apply(&mut c);
        c.stdin(Stdio::null());
        c
    }

    fn daemon(&self, args: &[&str]) -> Reaped {
        let mut c = self.command("detourd");
        c.arg("--namespace").arg(&self.namespace).args(args).stdout(Stdio::piped()).stderr(Stdio::piped());
        spawn(c)
    }

    fn sim(&self, scenario: &Path) -> Reaped {
        let mut c = self.command("detour-sim");
        c.arg("run").arg(scenario).arg("--namespace").arg(&self.namespace).arg("--json");
        c.stdout(Stdio::piped()).stderr(Stdio::piped());
        spawn(c)
    }

    fn link(&self, node: &str) -> Link {
        Link::attach(&self.ipc(), &self.namespace, node).expect("the test attaches to its sandbox")
    }
}

/// Starts a test's child: killed when the test drops it.
pub fn spawn(mut command: Command) -> Reaped {
    Reaped::spawn(&mut command).expect("the binary starts").killed_on_drop()
}

/// Takes charge of a child started elsewhere: killed when the test drops it.
pub fn take_charge(child: Child) -> Reaped {
    Reaped::from_child(child).killed_on_drop()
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
