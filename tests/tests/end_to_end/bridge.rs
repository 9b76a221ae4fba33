//! detour-bridge between two "hosts": two iceoryx2 sandboxes (root path and prefix each)
//! joined only by Zenoh over explicit tcp/127.0.0.1 endpoints, multicast scouting off.

use std::fs::File;
use std::net::TcpListener;
use std::path::PathBuf;
use std::process::{Output, Stdio};
use std::time::Duration;

use detour_interface::mode::Mode;
use detour_testkit::process::{
    Observer, Reaped, Sandbox, TestSandbox, exit_code, last_json_line, repo_root, take_charge, wait_for,
};
use nix::sys::signal::Signal;

/// TLS links, client certificates and access control, as documented.
#[path = "bridge/tls.rs"]
mod tls;

/// A port nobody listens on now (the OS picks it; the bridge binds it right after).
fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}

fn endpoint(port: u16) -> String {
    format!("tcp/127.0.0.1:{port}")
}

/// One host: its sandbox and the port its bridge listens on.
struct Host {
    sandbox: Sandbox,
    port: u16,
}

impl Host {
    fn new(name: &str) -> Self {
        Self { sandbox: Sandbox::new(name), port: free_port() }
    }

    /// Starts this host's bridge serving its namespace as `robot`; its log goes to a file.
    fn bridge(&self, robot: &str, allow_goals: bool, connect: Option<u16>, args: &[&str]) -> Reaped {
        let connect = connect.map(|p| format!("\"{}\"", endpoint(p))).unwrap_or_default();
        let zenoh = format!("listen = [\"{}\"]\nconnect = [{connect}]\n", endpoint(self.port));
        self.bridge_with(robot, allow_goals, &zenoh, args)
    }

    /// Starts this host's bridge with `zenoh` as the body of its `[zenoh]` section.
    fn bridge_with(&self, robot: &str, allow_goals: bool, zenoh: &str, args: &[&str]) -> Reaped {
        self.bridge_configured(robot, &format!("allow_goals = {allow_goals}\n"), zenoh, args)
    }

    /// Starts this host's bridge with `zenoh` as the body of its `[zenoh]` section and
    /// `robot_keys` in its `[[robot]]` section.
    fn bridge_configured(&self, robot: &str, robot_keys: &str, zenoh: &str, args: &[&str]) -> Reaped {
        let config = format!(
            "[zenoh]\n{zenoh}\n[[robot]]\nnamespace = \"{}\"\nname = \"{robot}\"\n{robot_keys}",
            self.sandbox.namespace
        );
        let path = self.sandbox.root.join(format!("bridge-{robot}.toml"));
        std::fs::write(&path, config).unwrap();
        let log = File::create(self.log_path(robot)).unwrap();
        let mut command = self.sandbox.command("detour-bridge");
        command.arg("--config").arg(&path).args(args).stdout(Stdio::null()).stderr(log);
        take_charge(command.spawn().expect("detour-bridge starts"))
    }

    fn log_path(&self, robot: &str) -> PathBuf {
        self.sandbox.root.join(format!("bridge-{robot}.log"))
    }

    /// `detourctl` on this host, either local or `--connect`ed.
    fn ctl(&self, args: &[&str]) -> Output {
        let mut command = self.sandbox.command("detourctl");
        command.arg("--namespace").arg(&self.sandbox.namespace).args(args);
        command.output().expect("detourctl runs")
    }

    /// `detourctl --connect <this host's bridge> ARGS`.
    fn remote_ctl(&self, args: &[&str]) -> Output {
        let mut all = vec!["--connect".to_owned(), endpoint(self.port)];
        all.extend(args.iter().map(|a| a.to_string()));
        self.ctl(&all.iter().map(String::as_str).collect::<Vec<_>>())
    }

    fn demo_sim(&self) -> Reaped {
        self.sandbox.sim(&repo_root().join("scenarios/lab-demo-free.toml"))
    }

    /// Removes what a killed process left in shared memory, then checks nothing is left.
    fn assert_clean(&self) {
        drop(self.sandbox.link("cleanup"));
        assert_eq!(self.sandbox.shm_objects(), Vec::<String>::new(), "shared memory left behind");
    }
}

fn stdout(output: &Output) -> String {
    String::from_utf8_lossy(&output.stdout).into_owned()
}

/// Runs `detourctl` until it succeeds (a new session learns the network in a few round trips).
fn ctl_until_ok(run: impl Fn() -> Output) -> Output {
    wait_for(Duration::from_secs(20), || Some(run()).filter(|o| o.status.success()))
        .unwrap_or_else(|| panic!("detourctl kept failing: {}", String::from_utf8_lossy(&run().stderr)))
}

#[test]
fn a_goal_sent_on_host_b_drives_the_robot_on_host_a_there_and_b_reads_the_same_status() {
    let (a, b) = (Host::new("bridge-goal-a"), Host::new("bridge-goal-b"));
    let observer = Observer::new(&a.sandbox);
    let daemon = a.sandbox.daemon(&[]);
    let _bridge_a = a.bridge("alpha", true, None, &[]);
    let _bridge_b = b.bridge("beta", false, Some(a.port), &[]);
    let _sim = a.demo_sim();
    observer
        .status_where(Duration::from_secs(30), |s| s.mode == Mode::GoToGoal as u32)
        .expect("the simulated robot drives toward its scenario's goal");

    let sent = ctl_until_ok(|| b.remote_ctl(&["--robot", "alpha", "goal", "0.4", "0.5"]));
    assert_eq!(stdout(&sent), "goal set to (0.4, 0.5)\n");
    let reached = observer
        .status_where(Duration::from_secs(60), |s| {
            s.has_goal == 1 && (s.goal_x, s.goal_y) == (0.4, 0.5) && s.mode == Mode::GoalReached as u32
        })
        .expect("the robot on host A reaches the goal sent from host B");
    assert!(reached.goal_distance_m <= 0.01, "{reached:?}");

    // The robot stands still at the goal: both ends read the same state.
    let on_a = last_json_line(&a.ctl(&["status", "--json"]));
    let on_b = last_json_line(&ctl_until_ok(|| b.remote_ctl(&["--robot", "alpha", "status", "--json"])));
    let keys = |v: &serde_json::Value| v.as_object().unwrap().keys().cloned().collect::<Vec<_>>();
    assert_eq!(keys(&on_a), keys(&on_b));
    for key in
        ["namespace", "strategy", "mode", "goal", "target", "nominal_rate_hz", "rejected_ir", "rejected_goal"]
    {
        assert_eq!(on_a[key], on_b[key], "{key}: A {on_a} B {on_b}");
    }
    let table_a = stdout(&a.ctl(&["status"]));
    let table_b = stdout(&ctl_until_ok(|| b.remote_ctl(&["--robot", "alpha", "status"])));
    let head = |t: &str| t.lines().take(5).map(str::to_owned).collect::<Vec<_>>();
    assert_eq!(head(&table_a), head(&table_b), "A:\n{table_a}\nB:\n{table_b}");

    // The fleet seen from B: both robots, alpha at its goal.
    let fleet = wait_for(Duration::from_secs(20), || {
        let out = stdout(&b.remote_ctl(&["fleet"]));
        (out.contains("alpha") && out.contains("beta")).then_some(out)
    })
    .expect("fleet lists both robots");
    let alpha = fleet.lines().find(|l| l.starts_with("alpha")).unwrap();
    assert!(alpha.contains(Mode::GoalReached.name()) && alpha.contains("guarded"), "{fleet}");
    assert!(fleet.lines().any(|l| l.starts_with("beta") && l.contains("no status yet")), "{fleet}");
    assert_eq!(exit_code(daemon.stop().unwrap().status), 0);
}

#[test]
fn a_goal_is_refused_counted_and_not_forwarded_when_the_robot_does_not_allow_goals() {
    let a = Host::new("bridge-refuse");
    let observer = Observer::new(&a.sandbox);
    let daemon = a.sandbox.daemon(&[]);
    let bridge = a.bridge("alpha", false, None, &[]);
    ctl_until_ok(|| a.remote_ctl(&["--robot", "alpha", "status"]));

    let refused = a.remote_ctl(&["--robot", "alpha", "goal", "0.4", "0.5"]);
    assert_eq!(exit_code(refused.status), 77);
    let stderr = String::from_utf8_lossy(&refused.stderr);
    assert!(
        stderr.contains("not allowed for robot \"alpha\"") && stderr.contains("allow_goals = true"),
        "{stderr}"
    );
    let status = observer.status_where(Duration::from_secs(5), |_| true).expect("status");
    assert_eq!((status.has_goal, status.rejected_goal), (0, 0), "nothing reached the daemon");
    assert_eq!(exit_code(bridge.stop().unwrap().status), 0);
    let log = std::fs::read_to_string(a.log_path("alpha")).unwrap();
    assert!(log.contains("goal from the network refused") && log.contains("refused=1"), "{log}");
    assert_eq!(exit_code(daemon.stop().unwrap().status), 0);
    drop(observer);
    a.assert_clean();
}

/// A Zenoh client of `port` on loopback only, multicast scouting off.
fn loopback_client(port: u16) -> zenoh::Session {
    use zenoh::Wait;
    let mut config = zenoh::Config::default();
    for (key, value) in [
        ("mode", "\"client\"".to_owned()),
        ("connect/endpoints", format!("[\"{}\"]", endpoint(port))),
        ("scouting/multicast/enabled", "false".to_owned()),
    ] {
        config.insert_json5(key, &value).unwrap();
    }
    zenoh::open(config).wait().expect("the client connects to the bridge")
}

/// The bridge's counters of `robot`, asked through `session`.
fn bridge_counters(session: &zenoh::Session, robot: &str) -> serde_json::Value {
    use zenoh::Wait;
    let replies = session.get(detour_interface::remote::bridge_key(robot)).wait().unwrap();
    let reply = replies.recv().expect("the bridge answers");
    let body = reply.result().expect("counters").payload().try_to_string().unwrap().into_owned();
    serde_json::from_str(&body).unwrap()
}

#[test]
fn a_flood_of_goals_is_forwarded_at_the_configured_rate_logged_sparingly_and_the_robot_keeps_its_commands() {
    use detour_interface::messages::Goal;
    use detour_interface::remote::{encode, encoding, key};
    use zenoh::Wait;
    const PER_SECOND: f64 = 50.0;
    let a = Host::new("bridge-flood");
    let observer = Observer::new(&a.sandbox);
    let daemon = a.sandbox.daemon(&[]);
    let zenoh = format!("listen = [\"{}\"]\n", endpoint(a.port));
    let bridge = a.bridge_configured(
        "alpha",
        &format!("allow_goals = true\nmax_goals_per_second = {PER_SECOND}\n"),
        &zenoh,
        &[],
    );
    let sim = a.demo_sim();
    observer
        .status_where(Duration::from_secs(30), |s| s.mode == Mode::GoToGoal as u32)
        .expect("the simulated robot drives");
    ctl_until_ok(|| a.remote_ctl(&["--robot", "alpha", "status"]));
    let client = loopback_client(a.port);
    let publisher = client
        .declare_publisher(key("alpha", detour_interface::ipc::Channel::Goal))
        .encoding(zenoh::bytes::Encoding::APPLICATION_OCTET_STREAM.with_schema(encoding::<Goal>()))
        .wait()
        .unwrap();
    let command_before = observer.command_where(Duration::from_secs(5), |_| true).expect("a command").seq;

    let flood = std::time::Instant::now();
    let mut puts = 0u64;
    while flood.elapsed() < Duration::from_secs(3) {
        // Every goal another, within a centimetre of the start, so each one would be a new goal.
        let goal = Goal { seq: 0, timestamp_ns: 0, x: 0.3 + (puts % 1000) as f64 * 1e-5, y: 0.5 };
        publisher.put(encode(&goal).to_vec()).wait().unwrap();
        puts += 1;
    }
    // The bridge forwards the last pending put within an interval of the flood's end.
    std::thread::sleep(Duration::from_secs_f64(2.0 / PER_SECOND));
    let elapsed_s = flood.elapsed().as_secs_f64();

    let command_after = observer.command_where(Duration::from_secs(5), |_| true).expect("a command").seq;
    let counters = bridge_counters(&client, "alpha");
    let forwarded = counters["goals_forwarded"].as_u64().unwrap();
    let limited = counters["goals_rate_limited"].as_u64().unwrap();
    assert!(
        forwarded >= 1 && forwarded as f64 <= PER_SECOND * elapsed_s + 2.0,
        "{forwarded} in {elapsed_s:.1} s: {counters}"
    );
    assert!(limited > forwarded, "the excess is counted: {counters} of {puts} puts");
    assert!(forwarded + limited <= puts, "{counters} of {puts} puts");
    // The loop kept commanding the robot: a command every cycle, 10 ms apart, over 3 s.
    assert!(command_after >= command_before + 100, "commands {command_before} → {command_after}");
    let status = observer.status_where(Duration::from_secs(5), |_| true).expect("status");
    assert_eq!(status.stale_events, 0, "the loop never went without its inputs");

    drop((publisher, client, sim));
    assert_eq!(exit_code(bridge.stop().unwrap().status), 0);
    let output = daemon.stop().unwrap();
    assert_eq!(exit_code(output.status), 0);
    let log = String::from_utf8_lossy(&output.stderr);
    let goal_lines = log.lines().filter(|l| l.contains("new goal")).count();
    assert!(
        goal_lines as f64 <= elapsed_s + 2.0,
        "{goal_lines} 'new goal' lines for {forwarded} goals forwarded:\n{log}"
    );
    drop(observer);
    a.assert_clean();
}

#[test]
fn killing_the_bridge_leaves_the_robots_run_unaffected() {
    let a = Host::new("bridge-kill");
    let observer = Observer::new(&a.sandbox);
    let daemon = a.sandbox.daemon(&[]);
    let bridge = a.bridge("alpha", true, None, &[]);
    let sim = a.demo_sim();
    ctl_until_ok(|| a.remote_ctl(&["--robot", "alpha", "status"]));
    observer
        .status_where(Duration::from_secs(30), |s| s.mode == Mode::GoToGoal as u32)
        .expect("the robot drives");
    bridge.signal(Signal::SIGKILL).unwrap();
    drop(bridge);
    let output = sim.wait_with_timeout(Duration::from_secs(120)).unwrap();
    let report = last_json_line(&output);
    assert_eq!(report["outcome"], "reached", "{report}");
    assert_eq!(exit_code(output.status), 0);
    let status = observer.status_where(Duration::from_secs(5), |_| true).expect("status");
    assert_eq!(status.stale_events, 0, "the loop never went without its inputs");
    assert_eq!(exit_code(daemon.stop().unwrap().status), 0);
    drop(observer);
    a.assert_clean();
}

#[test]
fn a_websocket_client_receives_the_advertised_foxglove_channels_and_messages() {
    let a = Host::new("bridge-foxglove");
    let port = free_port();
    let daemon = a.sandbox.daemon(&[]);
    let address = format!("127.0.0.1:{port}");
    let _bridge = a.bridge("alpha", false, None, &["--foxglove", &address]);
    let _sim = a.demo_sim();

    let request = || {
        let mut request =
            tungstenite::client::IntoClientRequest::into_client_request(format!("ws://{address}")).unwrap();
        request.headers_mut().insert("Sec-WebSocket-Protocol", "foxglove.sdk.v1".parse().unwrap());
        request
    };
    let (mut socket, _) = wait_for(Duration::from_secs(20), || tungstenite::connect(request()).ok())
        .expect("the Foxglove server accepts a client");
    let mut advertised = std::collections::BTreeMap::new();
    let wanted = ["/tf", "/robot/pose", "/world", "/robot/scene", "/wheel_cmd", "/loop", "/controller"];
    while advertised.len() < wanted.len() {
        if let tungstenite::Message::Text(text) = socket.read().unwrap() {
            let message: serde_json::Value = serde_json::from_str(&text).unwrap();
            if message["op"] == "advertise" {
                for channel in message["channels"].as_array().unwrap() {
                    assert_eq!(channel["encoding"], "json");
                    assert_eq!(channel["schemaEncoding"], "jsonschema");
                    let topic = channel["topic"].as_str().unwrap().to_owned();
                    advertised
                        .insert(topic, (channel["id"].as_u64().unwrap(), channel["schemaName"].clone()));
                }
            }
        }
    }
    assert_eq!(
        advertised.keys().map(String::as_str).collect::<std::collections::BTreeSet<_>>(),
        wanted.into()
    );
    assert_eq!(advertised["/tf"].1, "foxglove.FrameTransform");
    assert_eq!(advertised["/robot/scene"].1, "foxglove.SceneUpdate");
    let subscriptions: Vec<_> = wanted
        .iter()
        .enumerate()
        .map(|(i, topic)| serde_json::json!({"id": i, "channelId": advertised[*topic].0}))
        .collect();
    let subscribe = serde_json::json!({"op": "subscribe", "subscriptions": subscriptions}).to_string();
    socket.send(tungstenite::Message::Text(subscribe.into())).unwrap();
    let mut received = std::collections::BTreeMap::new();
    while received.len() < wanted.len() {
        if let tungstenite::Message::Binary(data) = socket.read().unwrap() {
            assert_eq!(data[0], 1, "message data");
            let subscription = u32::from_le_bytes(data[1..5].try_into().unwrap()) as usize;
            let message: serde_json::Value = serde_json::from_slice(&data[13..]).unwrap();
            received.entry(wanted[subscription]).or_insert(message);
        }
    }
    assert_eq!(received["/tf"]["child_frame_id"], "base_link");
    assert!(received["/wheel_cmd"]["wheel0_rad_s"].is_number());
    assert_eq!(received["/controller"]["strategy"], "guarded");
    let scene = received["/robot/scene"]["entities"].as_array().unwrap();
    assert_eq!(
        scene.iter().map(|e| e["id"].as_str().unwrap()).collect::<Vec<_>>(),
        ["robot", "path", "target", "memory"]
    );
    assert_eq!(scene[0]["lines"].as_array().unwrap().len(), 6, "six IR rays");
    drop(socket);
    assert_eq!(exit_code(daemon.stop().unwrap().status), 0);
}

#[test]
fn a_bad_bridge_config_exits_78_naming_the_key_and_line() {
    let a = Host::new("bridge-bad-config");
    let path = a.sandbox.root.join("bad.toml");
    std::fs::write(&path, "[[robot]]\nnamespace = \"lab\"\nallow_goal = true\n").unwrap();
    let output = a.sandbox.command("detour-bridge").arg("--config").arg(&path).output().unwrap();
    assert_eq!(exit_code(output.status), 78);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(stderr.contains("line 3") && stderr.contains("robot.allow_goal"), "{stderr}");
}
