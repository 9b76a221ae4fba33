//! Another local user, or a broken peer, on the daemon's host: planted runtime directories and
//! management segments, a peer whose shared memory cannot be mapped, and the runtime
//! directory deleted under a running daemon.

use std::os::unix::fs::{MetadataExt, PermissionsExt};
use std::path::{Path, PathBuf};
use std::process::{Output, Stdio};
use std::time::{Duration, Instant};

use detour_interface::ipc::ROOT_ENV;
use detour_interface::messages::{DaemonStatus, Goal, IrSample, PoseSample, WheelCommand};
use detour_link::management_segment;
use detour_testkit::other_user::OtherUser;
use detour_testkit::process::{Observer, Reaped, Sandbox, TestSandbox, exit_code, take_charge, wait_for};
use nix::sys::signal::Signal;

/// Exit code of a refused runtime directory or management segment (EX_CANTCREAT).
const INSECURE: i32 = 73;
/// Exit code of a daemon whose runtime directory disappeared (EX_OSFILE).
const RUNTIME_DIR_LOST: i32 = 72;

/// Runs `binary args` in the sandbox, with `root` as the runtime directory if given, and
/// returns its output; a process still running after 10 s fails the test.
fn run(sandbox: &Sandbox, root: Option<&Path>, binary: &str, args: &[&str]) -> Output {
    let mut command = sandbox.command(binary);
    command.arg("--namespace").arg(&sandbox.namespace).args(args);
    if let Some(root) = root {
        command.env(ROOT_ENV, root);
    }
    command.stdout(Stdio::piped()).stderr(Stdio::piped());
    take_charge(command.spawn().expect("the binary starts"))
        .wait_with_timeout(Duration::from_secs(10))
        .unwrap()
}

fn stderr(output: &Output) -> String {
    String::from_utf8_lossy(&output.stderr).into_owned()
}

/// The management segment of the sandbox's prefix, created by attaching once.
fn management_segment(sandbox: &Sandbox) -> PathBuf {
    drop(sandbox.link("creator"));
    let segments = management_segment::segments(&sandbox.prefix);
    assert_eq!(segments.len(), 1, "{segments:?}");
    segments[0].clone()
}

/// What the adversarial test wrote over the segment's header.
const CORRUPTION: &[u8] = b"0123456789abcdef";

/// Writes [`CORRUPTION`] over the segment's header.
fn corrupt(segment: &Path) {
    use std::io::Write;
    let mut file = std::fs::OpenOptions::new().write(true).open(segment).unwrap();
    file.write_all(CORRUPTION).unwrap();
}

/// A path beside the sandbox's, removed (as root) when dropped.
struct Planted(PathBuf);

impl Planted {
    fn new(sandbox: &Sandbox, what: &str) -> Self {
        let root = sandbox.root.components().collect::<PathBuf>();
        Self(PathBuf::from(format!("{}-{what}", root.display())))
    }
}

impl Drop for Planted {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

#[test]
fn another_user_cannot_write_into_the_management_segment() {
    let Some(other) = OtherUser::get("another_user_cannot_write_into_the_management_segment") else { return };
    let sandbox = Sandbox::new("mgmt-private");
    let segment = management_segment(&sandbox);
    let mode = std::fs::metadata(&segment).unwrap().permissions().mode() & 0o777;
    assert_eq!(mode, 0o600, "{} has mode {mode:o}", segment.display());
    let wrote =
        other.sh(&format!("printf 0123456789abcdef | dd of={} conv=notrunc 2>/dev/null", segment.display()));
    assert!(!wrote, "{} accepted a write by uid {}", segment.display(), other.uid);
    assert_eq!(
        exit_code(run(&sandbox, None, "detourctl", &["status"]).status),
        69,
        "no daemon, but attached"
    );
}

#[test]
fn a_corrupted_management_segment_is_recreated_when_no_peer_is_alive() {
    let sandbox = Sandbox::new("mgmt-corrupt");
    let segment = management_segment(&sandbox);
    corrupt(&segment);
    let mut daemon = sandbox.daemon(&[]);
    // Only the daemon attaches: a readable segment in place of the corrupt one, made private
    // (iceoryx2 creates it 0666, the daemon then makes it 0600), is its recovery.
    let recreated = wait_for(Duration::from_secs(10), || {
        let header = std::fs::read(&segment).ok()?;
        let mode = std::fs::metadata(&segment).ok()?.permissions().mode() & 0o777;
        (!header.starts_with(CORRUPTION) && mode == 0o600).then_some(())
    });
    assert!(daemon.is_running(), "{}", stderr(&daemon.stop().unwrap()));
    assert!(recreated.is_some(), "the segment was not recreated private");
    let observer = Observer::new(&sandbox);
    assert!(observer.status_where(Duration::from_secs(10), |_| true).is_some(), "no status from the daemon");
    let output = daemon.stop().unwrap();
    assert_eq!(exit_code(output.status), 0);
    assert!(stderr(&output).contains("management segment was corrupt"), "{}", stderr(&output));
}

#[test]
fn a_corrupted_management_segment_in_use_is_refused_with_the_file_to_delete() {
    let sandbox = Sandbox::new("mgmt-inuse");
    let segment = management_segment(&sandbox);
    let _alive = sandbox.link("peer");
    corrupt(&segment);
    let output = run(&sandbox, None, "detourd", &[]);
    assert_eq!(exit_code(output.status), INSECURE, "{}", stderr(&output));
    let message = stderr(&output);
    assert!(message.contains(&format!("rm {}", segment.display())), "{message}");
    assert!(message.contains("stop every Detour process"), "{message}");
}

#[test]
fn a_management_segment_planted_by_another_user_is_refused_by_name() {
    let Some(other) = OtherUser::get("a_management_segment_planted_by_another_user_is_refused_by_name")
    else {
        return;
    };
    // Learn the segment's name from a sandbox of our own, then plant it for a fresh prefix.
    let ours = Sandbox::new("mgmt-name");
    let name = management_segment(&ours).file_name().unwrap().to_string_lossy().into_owned();
    let suffix = &name[ours.prefix.len()..];
    let sandbox = Sandbox::new("mgmt-planted");
    let planted = PathBuf::from(format!("/dev/shm/{}{suffix}", sandbox.prefix));
    assert!(
        other.sh(&format!("printf 0123456789abcdef > {}", planted.display())),
        "uid {} plants",
        other.uid
    );
    let output = run(&sandbox, None, "detourd", &[]);
    assert_eq!(exit_code(output.status), INSECURE, "{}", stderr(&output));
    let message = stderr(&output);
    assert!(message.contains(&format!("sudo rm {}", planted.display())), "{message}");
    assert!(message.contains(&format!("uid {}", other.uid)), "{message}");
}

#[test]
fn a_file_planted_as_the_runtime_directory_is_refused_by_name() {
    let Some(other) = OtherUser::get("a_file_planted_as_the_runtime_directory_is_refused_by_name") else {
        return;
    };
    let sandbox = Sandbox::new("root-file");
    let planted = Planted::new(&sandbox, "file");
    assert!(other.sh(&format!("echo planted > {}", planted.0.display())));
    let output = run(&sandbox, Some(&planted.0), "detourd", &[]);
    assert_eq!(exit_code(output.status), INSECURE, "{}", stderr(&output));
    assert!(stderr(&output).contains(&format!("{} exists but is not a directory", planted.0.display())));
}

#[test]
fn a_world_writable_runtime_directory_of_another_user_is_refused() {
    let Some(other) = OtherUser::get("a_world_writable_runtime_directory_of_another_user_is_refused") else {
        return;
    };
    let sandbox = Sandbox::new("root-0777");
    let planted = Planted::new(&sandbox, "open");
    assert!(other.sh(&format!("mkdir -m 0777 {}", planted.0.display())));
    let output = run(&sandbox, Some(&planted.0), "detourd", &[]);
    assert_eq!(exit_code(output.status), INSECURE, "{}", stderr(&output));
    assert!(stderr(&output).contains(&format!("belongs to uid {}", other.uid)), "{}", stderr(&output));
    assert_eq!(std::fs::read_dir(&planted.0).unwrap().count(), 0, "the daemon wrote into it");
}

#[test]
fn a_root_daemon_does_not_follow_a_planted_symbolic_link() {
    let Some(other) = OtherUser::get("a_root_daemon_does_not_follow_a_planted_symbolic_link") else { return };
    let sandbox = Sandbox::new("root-link");
    let target = Planted::new(&sandbox, "target");
    std::fs::create_dir(&target.0).unwrap();
    let link = Planted::new(&sandbox, "link");
    assert!(other.sh(&format!("ln -s {} {}", target.0.display(), link.0.display())));
    assert_eq!(std::fs::symlink_metadata(&link.0).unwrap().uid(), other.uid);
    let output = run(&sandbox, Some(&link.0.join("")), "detourd", &[]);
    assert_eq!(exit_code(output.status), INSECURE, "{}", stderr(&output));
    assert!(stderr(&output).contains("is a symbolic link"), "{}", stderr(&output));
    assert_eq!(std::fs::read_dir(&target.0).unwrap().count(), 0, "the daemon wrote through the link");
}

/// The names of the sandbox's shared-memory objects in /dev/shm.
fn shared_memory_of(sandbox: &Sandbox) -> Vec<String> {
    std::fs::read_dir("/dev/shm")
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with(&sandbox.prefix))
        .collect()
}

/// Makes the shared-memory objects `names` unreadable (mode 0000, which iceoryx2 takes for "not
/// yet initialised"): a peer that no one can map.
fn make_unreadable(names: &[String]) {
    for name in names {
        std::fs::set_permissions(Path::new("/dev/shm").join(name), std::fs::Permissions::from_mode(0o000))
            .unwrap();
    }
}

/// A daemon held stopped while peers were made and spoilt.
struct Stop {
    /// How long the daemon was held.
    held: Duration,
    /// The releases the stop itself covered (the daemon skips them, whatever the peers cost).
    covered: u64,
}

/// Creates peers with `create` while the daemon is stopped and hands the names of the
/// shared-memory objects they created to `spoil`, so that the daemon first sees them spoilt.
fn spoilt_while_stopped<P>(
    sandbox: &Sandbox,
    daemon: &Reaped,
    period_ns: u64,
    create: impl FnOnce() -> P,
    spoil: impl FnOnce(&[String]),
) -> (P, Stop) {
    daemon.signal(Signal::SIGSTOP).unwrap();
    let stopped = Instant::now();
    let existing = shared_memory_of(sandbox);
    let peers = create();
    let created: Vec<String> =
        shared_memory_of(sandbox).into_iter().filter(|n| !existing.contains(n)).collect();
    spoil(&created);
    let held = stopped.elapsed();
    daemon.signal(Signal::SIGCONT).unwrap();
    (peers, Stop { held, covered: held.as_nanos() as u64 / period_ns + 1 })
}

/// Waits until the daemon is past `status_where`, then checks that it missed no more releases
/// and deadlines than `stop` covered, plus a noisy host's allowance (5, and a tenth of the
/// cycles it waited: each fault these tests guard against costs far more, as each says), and
/// that commands keep flowing, one per cycle. Returns the status it waited for.
fn assert_the_loop_kept_its_period(
    observer: &Observer,
    before: &DaemonStatus,
    stop: &Stop,
    status_where: impl Fn(&DaemonStatus) -> bool,
) -> DaemonStatus {
    let after =
        observer.status_where(Duration::from_secs(20), status_where).expect("the daemon keeps running");
    let missed = after.missed_releases - before.missed_releases;
    let late = after.deadline_misses - before.deadline_misses;
    let Stop { held, covered } = stop;
    let allowed = covered + 5 + (after.cycles - before.cycles) / 10;
    let over = format!("the stop covered {covered} ({held:?}), {allowed} allowed");
    assert!(missed <= allowed, "{missed} releases missed; {over}");
    assert!(late <= allowed, "{late} deadline misses; {over}");
    let flowing = observer.command_where(Duration::from_secs(2), |c| c.seq >= after.cycles);
    assert!(flowing.is_some(), "no wheel command after {} cycles", after.cycles);
    after
}

#[test]
fn goal_publishers_whose_memory_cannot_be_mapped_cost_the_loop_nothing() {
    let sandbox = Sandbox::new("unmappable");
    let observer = Observer::new(&sandbox);
    let daemon = sandbox.daemon(&[]);
    let before = observer.status_where(Duration::from_secs(10), |s| s.cycles > 10).expect("the daemon runs");
    let hostile = sandbox.link("unmappable-peer");
    // Three of the goal channel's four publishers: the daemon's goal intake waits iceoryx2's
    // full second for each, on its own thread.
    let (publishers, stop) = spoilt_while_stopped(
        &sandbox,
        &daemon,
        before.period_ns,
        || (0..3).map(|_| hostile.publisher::<Goal>().expect("the peer publishes goals")).collect::<Vec<_>>(),
        make_unreadable,
    );
    // Goals on the loop's thread would add a stall inside iceoryx2's connection set-up: 1 s per
    // unmappable peer with iceoryx2's default (about 300 releases here).
    assert_the_loop_kept_its_period(&observer, &before, &stop, |s| s.cycles > before.cycles + 500);
    // And goals still arrive from a peer that can be mapped, once the intake is past the others.
    let operator_link = sandbox.link("operator");
    let operator = operator_link.publisher::<Goal>().expect("a fourth goal publisher");
    let goal = Goal { seq: 1, timestamp_ns: detour_rt::monotonic_now_ns(), x: 0.25, y: -0.5 };
    let taken = wait_for(Duration::from_secs(20), || {
        operator.update_connections();
        operator.send(goal).unwrap();
        std::thread::sleep(Duration::from_millis(50));
        observer.status.latest().unwrap().filter(|s| s.has_goal == 1 && s.goal_x == 0.25)
    });
    assert!(taken.is_some(), "the daemon never took the operator's goal");
    drop(publishers);
    assert_eq!(exit_code(daemon.stop().unwrap().status), 0);
}

#[test]
fn peers_of_the_loops_own_ports_that_cannot_be_mapped_cost_the_loop_nothing_however_often_peers_come_and_go()
{
    let sandbox = Sandbox::new("unmappable-loop-peers");
    let observer = Observer::new(&sandbox);
    let daemon = sandbox.daemon(&[]);
    let before = observer.status_where(Duration::from_secs(10), |s| s.cycles > 10).expect("the daemon runs");
    let hostile = sandbox.link("unmappable-peer");
    // Five of the eight subscribers of each of the daemon's own channels (the observer, the
    // legitimate driver here, holds one, the churn below another, and one stays free for the
    // daemon's own retry, `peer_retry`) and two of the four publishers of each of its inputs.
    let (peers, stop) = spoilt_while_stopped(
        &sandbox,
        &daemon,
        before.period_ns,
        || {
            let commands: Vec<_> =
                (0..5).map(|_| hostile.subscriber::<WheelCommand>().expect("subscribes")).collect();
            let statuses: Vec<_> =
                (0..5).map(|_| hostile.subscriber::<DaemonStatus>().expect("subscribes")).collect();
            let ir: Vec<_> = (0..2).map(|_| hostile.publisher::<IrSample>().expect("publishes IR")).collect();
            let poses: Vec<_> =
                (0..2).map(|_| hostile.publisher::<PoseSample>().expect("publishes poses")).collect();
            (commands, statuses, ir, poses)
        },
        make_unreadable,
    );
    // Every change of a channel's peer list makes iceoryx2 retry each peer it could not connect,
    // inside the loop's `send` and `receive`: a peer coming and going every 20 ms for 3 s, some
    // 150 changes, each a missed release or more if the retries ran on the loop.
    let churn = sandbox.link("churning-peer");
    let until = Instant::now() + Duration::from_secs(3);
    while Instant::now() < until {
        drop((
            churn.subscriber::<WheelCommand>().expect("a seventh wheel_cmd subscriber"),
            churn.subscriber::<DaemonStatus>().expect("a seventh status subscriber"),
            churn.publisher::<IrSample>().expect("a third IR publisher"),
            churn.publisher::<PoseSample>().expect("a third pose publisher"),
        ));
        std::thread::sleep(Duration::from_millis(20));
    }
    let churned = observer.status_where(Duration::from_secs(10), |_| true).expect("status keeps coming");
    // With iceoryx2's waits on the loop: 2 ms per unreadable peer and change, 10 ms per channel
    // each time, a period (10 ms) overrun at every change.
    assert_the_loop_kept_its_period(&observer, &before, &stop, |s| s.cycles > churned.cycles + 50);
    drop(peers);
    assert_eq!(exit_code(daemon.stop().unwrap().status), 0);
}

/// Replaces the connection segment `name` in /dev/shm with one `other` creates: what another
/// user who created it first (its name is two port ids, visible in /dev/shm) would leave. Empty
/// (`copy` false), or a copy of the real one's contents, ready for use.
fn plant_connection(other: &OtherUser, name: &str, copy: bool) {
    use std::io::Write;
    let path = Path::new("/dev/shm").join(name);
    let contents = std::fs::read(&path).unwrap();
    std::fs::remove_file(&path).unwrap();
    let planted = format!("umask 0; : > {0} && chmod 0666 {0}", path.display());
    assert!(other.sh(&planted), "uid {} plants {name}", other.uid);
    if copy {
        // Without O_CREAT: `fs.protected_regular` forbids even root to create-open another
        // user's file in the sticky /dev/shm.
        std::fs::OpenOptions::new().write(true).open(&path).unwrap().write_all(&contents).unwrap();
    }
    assert_eq!(std::fs::metadata(&path).unwrap().uid(), other.uid);
}

#[test]
fn connections_planted_by_another_user_are_refused_and_cost_the_loop_nothing() {
    let Some(other) =
        OtherUser::get("connections_planted_by_another_user_are_refused_and_cost_the_loop_nothing")
    else {
        return;
    };
    let sandbox = Sandbox::new("planted-connections");
    let observer = Observer::new(&sandbox);
    // The daemon's log in a file, read while it runs: the retry thread's lines come within a
    // retry interval of the failure.
    let log = Planted::new(&sandbox, "detourd.log");
    let mut command = sandbox.command("detourd");
    command.arg("--namespace").arg(&sandbox.namespace).stdout(Stdio::null());
    command.stderr(std::fs::File::create(&log.0).unwrap());
    let daemon = take_charge(command.spawn().expect("detourd starts"));
    let before = observer.status_where(Duration::from_secs(10), |s| s.cycles > 10).expect("the daemon runs");
    let driver = sandbox.link("driver");
    // A driver's IR publisher and a new command subscriber, each with its connection to the
    // daemon created but not yet opened by the daemon (stopped); then the other user's versions:
    // an empty one (iceoryx2 0.10 waits for its size for ever, inside the loop's `receive`) and
    // a working copy (mapped, its owner could truncate or rewrite it under the loop).
    let mut connections = Vec::new();
    let (ports, stop) = spoilt_while_stopped(
        &sandbox,
        &daemon,
        before.period_ns,
        || {
            let ir = driver.publisher::<IrSample>().expect("publishes IR");
            (ir, driver.subscriber::<WheelCommand>().expect("subscribes"))
        },
        |created| {
            // `<service>_<publisher id>.data`, `<service>_<sender id>_<receiver id>.connection`.
            let data: Vec<&str> = created.iter().filter_map(|n| n.strip_suffix(".data")).collect();
            connections = created.iter().filter(|n| n.ends_with(".connection")).cloned().collect();
            assert!(data.len() == 1 && connections.len() == 2, "{created:?}");
            let ir_publisher = data[0].rsplit('_').next().unwrap();
            for name in &connections {
                let from_the_driver = name.contains(&format!("_{ir_publisher}_"));
                plant_connection(&other, name, !from_the_driver);
            }
        },
    );
    assert_the_loop_kept_its_period(&observer, &before, &stop, |s| s.cycles > before.cycles + 200);
    // Both refused, retried off the loop, and named for root to delete.
    let services =
        ["wheel_cmd", "ir"].map(|channel| format!("service=detour/{}/{channel} ", sandbox.namespace));
    let logged = wait_for(Duration::from_secs(20), || {
        let text = std::fs::read_to_string(&log.0).ok()?;
        let refused = |service: &String| {
            text.lines().any(|l| l.contains("a peer could not be connected") && l.contains(service.as_str()))
        };
        let named = |name: &String| text.contains(&format!("sudo rm /dev/shm/{name}"));
        (services.iter().all(refused) && connections.iter().all(named)).then_some(())
    });
    let text = std::fs::read_to_string(&log.0).unwrap_or_default();
    assert!(logged.is_some(), "{services:?} refused and {connections:?} named, expected in: {text}");
    drop(ports);
    assert_eq!(exit_code(daemon.stop().unwrap().status), 0);
}

#[test]
fn deleting_the_runtime_directory_stops_the_daemon_with_its_own_exit_code() {
    let sandbox = Sandbox::new("root-deleted");
    let observer = Observer::new(&sandbox);
    let daemon = sandbox.daemon(&[]);
    observer.status_where(Duration::from_secs(10), |_| true).expect("the daemon runs");
    std::fs::remove_dir_all(&sandbox.root).unwrap();
    let output = daemon.wait_with_timeout(Duration::from_secs(10)).unwrap();
    assert_eq!(exit_code(output.status), RUNTIME_DIR_LOST, "{}", stderr(&output));
    let message = stderr(&output);
    let root = sandbox.root.components().collect::<PathBuf>();
    assert!(message.contains(&format!("{} was removed or replaced", root.display())), "{message}");
    // A fresh daemon recreates the directory and announces itself again.
    let mut restarted = sandbox.daemon(&[]);
    let fresh = Observer::new(&sandbox);
    assert!(fresh.status_where(Duration::from_secs(10), |_| true).is_some());
    assert!(restarted.is_running());
    assert_eq!(exit_code(restarted.stop().unwrap().status), 0);
}
