//! detourd as a service: the systemd unit, the sd_notify protocol, real-time settings.

use std::os::unix::net::UnixDatagram;
use std::process::Command;
use std::time::{Duration, Instant};

use detour_testkit::process::{Sandbox, TestSandbox, exit_code, repo_root};
use nix::sys::signal::Signal;

#[test]
fn the_unit_file_passes_systemd_analyze_verify() {
    // A throwaway root with the unit, the binary at its ExecStart path, and systemd's own units.
    let sandbox = Sandbox::new("unit-verify");
    let root = &sandbox.root;
    let unit_dir = root.join("etc/systemd/system");
    std::fs::create_dir_all(&unit_dir).unwrap();
    std::fs::create_dir_all(root.join("usr/local/bin")).unwrap();
    std::fs::create_dir_all(root.join("usr/lib/systemd")).unwrap();
    std::fs::copy(repo_root().join("daemon/systemd/detourd.service"), unit_dir.join("detourd.service"))
        .unwrap();
    std::fs::copy(detour_testkit::process::binary("detourd"), root.join("usr/local/bin/detourd")).unwrap();
    let copied = Command::new("cp")
        .arg("-r")
        .arg("/usr/lib/systemd/system")
        .arg(root.join("usr/lib/systemd/"))
        .status();
    assert!(copied.is_ok_and(|s| s.success()), "systemd's units are missing: apt-get install systemd");
    let output = Command::new("systemd-analyze")
        .arg("verify")
        .arg(format!("--root={}", root.display()))
        .arg("/etc/systemd/system/detourd.service")
        .output()
        .expect("systemd-analyze is installed (apt-get install systemd)");
    assert!(output.status.success(), "{}", String::from_utf8_lossy(&output.stderr));
    assert!(output.stderr.is_empty(), "warnings: {}", String::from_utf8_lossy(&output.stderr));
}

/// The `[Service]` settings of the shipped unit, as `key=value` lines (comments dropped).
fn unit_settings() -> Vec<(String, String)> {
    let unit = std::fs::read_to_string(repo_root().join("daemon/systemd/detourd.service")).unwrap();
    unit.lines()
        .filter(|l| !l.starts_with('#'))
        .filter_map(|l| l.split_once('='))
        .map(|(k, v)| (k.trim().to_owned(), v.trim().to_owned()))
        .collect()
}

#[test]
fn the_unit_keeps_the_runtime_directory_and_shared_memory_across_a_restart() {
    // The restarted daemon resumes the operator's goal from `/run/detour/<namespace>.goal`, and
    // drivers stay attached through the service files in `/run/detour/` and the segments in
    // `/dev/shm`. systemd removes a RuntimeDirectory= whenever the service stops, automatic
    // restarts included, unless RuntimeDirectoryPreserve= is `yes` or `restart`; RemoveIPC=yes
    // would remove the shared memory of the service user.
    let settings = unit_settings();
    let value = |key: &str| settings.iter().find(|(k, _)| k == key).map(|(_, v)| v.as_str());
    assert_eq!(value("RuntimeDirectory"), Some("detour"));
    assert!(matches!(value("RuntimeDirectoryPreserve"), Some("yes" | "restart")), "{settings:?}");
    assert_eq!(value("RemoveIPC"), Some("no"));
    assert_eq!(value("Restart"), Some("on-failure"));
    assert_eq!(detour_interface::ipc::SERVICE_ROOT, "/run/detour/");
}

/// Receives sd_notify datagrams until one contains `needle` or the timeout passes.
fn expect_notification(socket: &UnixDatagram, needle: &str, timeout: Duration) -> String {
    let deadline = Instant::now() + timeout;
    let mut buffer = [0u8; 4096];
    let mut seen = Vec::new();
    while Instant::now() < deadline {
        if let Ok(n) = socket.recv(&mut buffer) {
            let message = String::from_utf8_lossy(&buffer[..n]).into_owned();
            if message.lines().any(|l| l == needle) {
                return message;
            }
            seen.push(message);
        }
    }
    panic!("no {needle} within {timeout:?}; received {seen:?}");
}

#[test]
fn detourd_reports_ready_watchdog_and_stopping_to_systemd() {
    let sandbox = Sandbox::new("sd-notify");
    let socket_path = sandbox.root.join("notify.sock");
    let socket = UnixDatagram::bind(&socket_path).unwrap();
    socket.set_read_timeout(Some(Duration::from_millis(50))).unwrap();
    let mut command = sandbox.command("detourd");
    command
        .arg("--namespace")
        .arg(&sandbox.namespace)
        .env("NOTIFY_SOCKET", &socket_path)
        .env("WATCHDOG_USEC", "200000")
        .stderr(std::process::Stdio::null());
    let mut daemon = command.spawn().unwrap();
    let ready = expect_notification(&socket, "READY=1", Duration::from_secs(10));
    assert!(ready.contains("STATUS=mode waiting"), "{ready}");
    for _ in 0..3 {
        let ping = expect_notification(&socket, "WATCHDOG=1", Duration::from_secs(2));
        assert!(ping.contains("deadline misses"), "{ping}");
    }
    nix::sys::signal::kill(nix::unistd::Pid::from_raw(daemon.id() as i32), Signal::SIGTERM).unwrap();
    expect_notification(&socket, "STOPPING=1", Duration::from_secs(5));
    assert_eq!(exit_code(daemon.wait().unwrap()), 0);
}

/// Runs detourd with a `[realtime]` section, without CAP_SYS_NICE (and so without SCHED_FIFO).
fn detourd_without_sys_nice(sandbox: &Sandbox, realtime: &str) -> Command {
    let config = sandbox.root.join("rt.toml");
    std::fs::write(&config, format!("[realtime]\n{realtime}")).unwrap();
    let mut command = Command::new("setpriv");
    command
        .args(["--bounding-set=-sys_nice", "--inh-caps=-sys_nice", "--"])
        .arg(detour_testkit::process::binary("detourd"))
        .arg("--namespace")
        .arg(&sandbox.namespace)
        .arg("--config")
        .arg(&config);
    sandbox.apply(&mut command);
    command
}

#[test]
fn a_strict_realtime_setting_that_cannot_be_applied_exits_77() {
    let sandbox = Sandbox::new("rt-strict");
    let output = detourd_without_sys_nice(&sandbox, "policy = \"fifo\"\npriority = 50\nstrict = true\n")
        .output()
        .expect("setpriv (util-linux) is installed");
    assert_eq!(exit_code(output.status), 77);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(stderr.contains("cannot apply realtime.policy"), "{stderr}");
}

#[test]
fn a_realtime_setting_that_cannot_be_applied_is_one_warning_without_strict() {
    let sandbox = Sandbox::new("rt-lenient");
    let observer = detour_testkit::process::Observer::new(&sandbox);
    let mut command = detourd_without_sys_nice(&sandbox, "policy = \"fifo\"\npriority = 50\n");
    let child = command.stderr(std::process::Stdio::piped()).spawn().unwrap();
    observer.status_where(Duration::from_secs(10), |_| true).expect("the daemon runs without SCHED_FIFO");
    nix::sys::signal::kill(nix::unistd::Pid::from_raw(child.id() as i32), Signal::SIGTERM).unwrap();
    let output = child.wait_with_output().unwrap();
    assert_eq!(exit_code(output.status), 0);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(stderr.matches("cannot apply realtime.policy").count(), 1, "{stderr}");
    assert!(stderr.contains("detourd running"), "{stderr}");
}
