//! detour-bridge over `tls/127.0.0.1`, configured with the documented files as they are
//! (docs/zenoh-tls.example.json5 for the bridge, docs/zenoh-tls-client.example.json5 for
//! `detourctl --zenoh-config`), their `/etc/detour/` paths and password replaced by this test's:
//! a CA made here, the robot's certificate for 127.0.0.1, an operator's and a viewer's, and an
//! intruder's from another CA. Nothing is read from the network or assumed installed.

use std::path::{Path, PathBuf};
use std::process::Output;
use std::time::Duration;

use detour_testkit::process::{Observer, Reaped, TestSandbox, exit_code, last_json_line};
use rcgen::{BasicConstraints, CertificateParams, CertifiedIssuer, DnType, IsCa, KeyPair, KeyUsagePurpose};

use super::{Host, ctl_until_ok, stdout};

/// The password of every user of the test's dictionary (the documented files say CHANGE-ME).
const PASSWORD: &str = "test-password";

/// The robot's network name, as in the documented files.
const ROBOT: &str = "robot1";

/// A certificate authority made for one test.
struct Ca(CertifiedIssuer<'static, KeyPair>);

impl Ca {
    fn new(name: &str) -> Self {
        let mut params = CertificateParams::new(Vec::<String>::new()).unwrap();
        params.distinguished_name.push(DnType::CommonName, name);
        params.is_ca = IsCa::Ca(BasicConstraints::Unconstrained);
        params.key_usages = vec![KeyUsagePurpose::KeyCertSign, KeyUsagePurpose::DigitalSignature];
        Self(CertifiedIssuer::self_signed(params, KeyPair::generate().unwrap()).unwrap())
    }

    /// Writes `<dir>/<name>.pem` and `<dir>/<name>-key.pem`: a certificate with common name
    /// `name` for 127.0.0.1, usable by a server and a client alike.
    fn issue(&self, dir: &Path, name: &str) {
        let mut params = CertificateParams::new(vec!["127.0.0.1".to_owned()]).unwrap();
        params.distinguished_name.push(DnType::CommonName, name);
        let key = KeyPair::generate().unwrap();
        let certificate = params.signed_by(&key, &self.0).unwrap();
        std::fs::write(dir.join(format!("{name}.pem")), certificate.pem()).unwrap();
        std::fs::write(dir.join(format!("{name}-key.pem")), key.serialize_pem()).unwrap();
    }

    fn write(&self, path: &Path) {
        std::fs::write(path, self.0.pem()).unwrap();
    }
}

/// One of the documented Zenoh files with its paths under `etc` and the test's password.
fn documented(file: &str, etc: &Path) -> String {
    let text = std::fs::read_to_string(detour_testkit::process::repo_root().join("docs").join(file)).unwrap();
    text.replace("/etc/detour/", &format!("{}/", etc.display())).replace("CHANGE-ME", PASSWORD)
}

/// A robot whose bridge listens on `tls/127.0.0.1:PORT` only, with the documented
/// configuration: mTLS, user/password, access control.
struct TlsRobot {
    host: Host,
    /// Stands for /etc/detour/ of the documented files.
    etc: PathBuf,
    observer: Observer,
    daemon: Reaped,
    bridge: Reaped,
}

impl TlsRobot {
    fn start(test: &str, allow_goals: bool) -> Self {
        let host = Host::new(test);
        let etc = host.sandbox.root.join("etc-detour");
        let tls = etc.join("tls");
        std::fs::create_dir_all(&tls).unwrap();
        let ca = Ca::new("Detour test CA");
        ca.write(&tls.join("ca.pem"));
        for name in [ROBOT, "operator", "viewer"] {
            ca.issue(&tls, name);
        }
        Ca::new("Another CA").issue(&tls, "intruder");
        let users: String =
            ["operator", "viewer", "intruder"].iter().map(|u| format!("{u}:{PASSWORD}\n")).collect();
        std::fs::write(etc.join("zenoh-users.txt"), users).unwrap();
        let zenoh_file = etc.join("zenoh.json5");
        std::fs::write(&zenoh_file, documented("zenoh-tls.example.json5", &etc)).unwrap();

        let observer = Observer::new(&host.sandbox);
        let daemon = host.sandbox.daemon(&[]);
        let zenoh = format!(
            "listen = [\"{}\"]\nconfig_file = \"{}\"\n",
            Self::endpoint_of(&host),
            zenoh_file.display()
        );
        let bridge = host.bridge_with(ROBOT, allow_goals, &zenoh, &[]);
        Self { host, etc, observer, daemon, bridge }
    }

    fn endpoint_of(host: &Host) -> String {
        format!("tls/127.0.0.1:{}", host.port)
    }

    /// The documented client file for `user` (its certificate and password), after `edit`.
    fn client(&self, user: &str, edit: impl Fn(String) -> String) -> PathBuf {
        let text = documented("zenoh-tls-client.example.json5", &self.etc).replace("operator", user);
        let path = self.etc.join(format!("client-{user}.json5"));
        std::fs::write(&path, edit(text)).unwrap();
        path
    }

    /// `detourctl --connect tls/… --zenoh-config CLIENT ARGS`.
    fn ctl(&self, client: &Path, args: &[&str]) -> Output {
        let (endpoint, client) = (Self::endpoint_of(&self.host), client.display().to_string());
        let mut all = vec!["--connect", &endpoint, "--zenoh-config", &client, "--robot", ROBOT];
        all.extend(args);
        self.host.ctl(&all)
    }

    /// Stops the bridge and the daemon (both exit 0) and returns the bridge's log.
    fn stop(self) -> String {
        assert_eq!(exit_code(self.bridge.stop().unwrap().status), 0);
        assert_eq!(exit_code(self.daemon.stop().unwrap().status), 0);
        drop(self.observer);
        self.host.assert_clean();
        std::fs::read_to_string(self.host.log_path(ROBOT)).unwrap()
    }
}

fn stderr(output: &Output) -> String {
    String::from_utf8_lossy(&output.stderr).into_owned()
}

#[test]
fn over_tls_a_client_with_a_certificate_of_the_ca_reads_the_status_as_on_the_robot_and_sets_a_goal() {
    let robot = TlsRobot::start("bridge-tls-read", true);
    let operator = robot.client("operator", |t| t);
    let remote = last_json_line(&ctl_until_ok(|| robot.ctl(&operator, &["status", "--json"])));
    let local = last_json_line(&robot.host.ctl(&["status", "--json"]));
    for key in ["namespace", "mode", "goal", "nominal_rate_hz"] {
        assert_eq!(remote[key], local[key], "{key}: remote {remote} local {local}");
    }

    let sent = robot.ctl(&operator, &["goal", "0.4", "0.5"]);
    assert_eq!(
        (exit_code(sent.status), stdout(&sent)),
        (0, "goal set to (0.4, 0.5)\n".into()),
        "{}",
        stderr(&sent)
    );
    let status = robot
        .observer
        .status_where(Duration::from_secs(5), |s| s.has_goal == 1)
        .expect("the goal reached the daemon");
    assert_eq!((status.goal_x, status.goal_y), (0.4, 0.5));
    robot.stop();
}

#[test]
fn over_tls_a_client_without_the_ca_or_with_a_certificate_of_another_ca_is_refused() {
    let robot = TlsRobot::start("bridge-tls-refuse", true);
    let operator = robot.client("operator", |t| t);
    ctl_until_ok(|| robot.ctl(&operator, &["status"]));

    let without_ca = robot.client("operator", |t| {
        t.lines().filter(|l| !l.contains("root_ca_certificate")).map(|l| format!("{l}\n")).collect()
    });
    let intruder = robot.client("intruder", |t| t);
    for (who, client) in [("without the CA", without_ca), ("with another CA's certificate", intruder)] {
        let refused = robot.ctl(&client, &["status"]);
        let message = stderr(&refused);
        assert_eq!(exit_code(refused.status), 69, "a client {who}: {message}");
        assert!(message.contains("cannot reach a bridge at tls/127.0.0.1"), "a client {who}: {message}");
    }
    robot.stop();
}

#[test]
fn the_documented_access_control_lets_a_viewer_read_the_status_and_denies_its_goals() {
    let robot = TlsRobot::start("bridge-tls-acl", true);
    let viewer = robot.client("viewer", |t| t);
    let read = ctl_until_ok(|| robot.ctl(&viewer, &["status", "--json"]));
    assert_eq!(last_json_line(&read)["namespace"], robot.host.sandbox.namespace);

    let denied = robot.ctl(&viewer, &["goal", "0.4", "0.5"]);
    assert_eq!(exit_code(denied.status), 69, "{}", stderr(&denied));
    assert!(stderr(&denied).contains("no bridge answered"), "{}", stderr(&denied));
    // The operator's goal, the same query on the same key, goes through: the deny is the ACL's.
    let operator = robot.client("operator", |t| t);
    let sent = robot.ctl(&operator, &["goal", "0.3", "0.2"]);
    assert_eq!(exit_code(sent.status), 0, "{}", stderr(&sent));
    let status = robot.observer.status_where(Duration::from_secs(5), |s| s.has_goal == 1).expect("status");
    assert_eq!((status.goal_x, status.goal_y), (0.3, 0.2), "only the operator's goal reached the daemon");
    let log = robot.stop();
    assert!(
        !log.contains("goal from the network refused"),
        "the viewer's goal never reached the bridge: {log}"
    );
}
