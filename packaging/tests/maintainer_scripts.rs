//! The maintainer scripts' service handling where systemd runs, which this machine (no systemd
//! as PID 1) cannot show with the real package: each script runs in a private mount namespace
//! whose `/run` is a fresh tmpfs (with `/run/systemd/system` when systemd is to seem running),
//! with `systemctl`, `deb-systemd-invoke`, `deb-systemd-helper`, `systemd-tmpfiles` and `getent`
//! replaced by stubs that log their arguments. Nothing on the host changes.
//!
//! It needs root (for the mount namespace) and `unshare`; elsewhere it says it skipped, and with
//! `DETOUR_REQUIRE_HOST_TESTS=1` it fails instead.

use std::os::unix::fs::{MetadataExt, PermissionsExt};
use std::path::{Path, PathBuf};
use std::process::Command;

use detour_testkit::other_user::REQUIRE_ENV;
use detour_testkit::process::repo_root;

const STUBS: [&str; 6] =
    ["systemctl", "deb-systemd-invoke", "deb-systemd-helper", "systemd-tmpfiles", "getent", "adduser"];

#[test]
fn a_first_installation_enables_and_starts_detourd_only() {
    let Some(host) = StubHost::new("a_first_installation_enables_and_starts_detourd_only") else { return };
    let log = host.run("postinst", &["configure"], true);
    assert!(log.contains(&"deb-systemd-helper enable detourd.service".into()), "{log:#?}");
    assert!(log.contains(&"systemctl --system daemon-reload".into()), "{log:#?}");
    assert_eq!(invocations(&log), ["deb-systemd-invoke start detourd.service"], "{log:#?}");
    assert!(!log.iter().any(|l| l.starts_with("adduser")), "the user exists: no adduser; {log:#?}");
}

#[test]
fn an_upgrade_restarts_detourd_and_a_running_bridge() {
    let Some(host) = StubHost::new("an_upgrade_restarts_detourd_and_a_running_bridge") else { return };
    let log = host.run("postinst", &["configure", "0.1.0"], true);
    assert_eq!(
        invocations(&log),
        [
            "deb-systemd-invoke restart detourd.service",
            "deb-systemd-invoke try-restart detour-bridge.service"
        ],
        "{log:#?}"
    );
    assert!(host.run("prerm", &["upgrade", "0.1.0"], true).is_empty(), "an upgrade does not stop");
}

#[test]
fn a_removal_stops_both_services_and_masks_their_units() {
    let Some(host) = StubHost::new("a_removal_stops_both_services_and_masks_their_units") else { return };
    let log = host.run("prerm", &["remove"], true);
    assert_eq!(invocations(&log), ["deb-systemd-invoke stop detour-bridge.service detourd.service"]);
    let log = host.run("postrm", &["remove"], true);
    assert!(log.contains(&"systemctl --system daemon-reload".into()), "{log:#?}");
    assert!(
        log.contains(&"deb-systemd-helper mask detourd.service detour-bridge.service".into()),
        "{log:#?}"
    );
}

#[test]
fn without_systemd_nothing_is_started_or_stopped_but_detourd_is_enabled() {
    let test = "without_systemd_nothing_is_started_or_stopped_but_detourd_is_enabled";
    let Some(host) = StubHost::new(test) else { return };
    for (script, args) in
        [("postinst", &["configure"][..]), ("postinst", &["configure", "0.1.0"]), ("prerm", &["remove"])]
    {
        let log = host.run(script, args, false);
        assert!(invocations(&log).is_empty(), "{script} {args:?}: {log:#?}");
        assert!(!log.iter().any(|l| l.starts_with("systemctl")), "{script} {args:?}: {log:#?}");
    }
    let log = host.run("postinst", &["configure"], false);
    assert!(log.contains(&"deb-systemd-helper enable detourd.service".into()), "{log:#?}");
    assert!(log.contains(&"systemd-tmpfiles --create detour.conf".into()), "{log:#?}");
}

fn invocations(log: &[String]) -> Vec<&str> {
    log.iter().map(String::as_str).filter(|l| l.starts_with("deb-systemd-invoke")).collect()
}

/// A directory of logging stubs; each run gets a fresh log.
struct StubHost {
    dir: PathBuf,
}

impl StubHost {
    fn new(test: &str) -> Option<Self> {
        if let Some(why) = missing_requirement() {
            if std::env::var_os(REQUIRE_ENV).is_some() {
                panic!(
                    "{test} needs root, unshare and deb-systemd-helper and {REQUIRE_ENV} is set, but {why}"
                );
            }
            eprintln!("\n*** SKIPPED {test}: {why} ***\n");
            return None;
        }
        let dir = std::env::temp_dir().join(format!("detour-maintainer-{}-{test}", std::process::id()));
        std::fs::create_dir_all(dir.join("bin")).unwrap();
        for stub in STUBS {
            // The unit is enabled (was-enabled), the bridge never installed by Debian's helper.
            let script = format!(
                "#!/bin/sh\necho \"{stub} $*\" >> \"$STUB_LOG\"\ncase \"$*\" in *debian-installed*) exit 1 ;; esac\nexit 0\n"
            );
            let path = dir.join("bin").join(stub);
            std::fs::write(&path, script).unwrap();
            std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o755)).unwrap();
        }
        Some(Self { dir })
    }

    /// Runs `packaging/debian/<script> args` with `/run/systemd/system` present or not; returns
    /// the stubs' log, one call a line.
    fn run(&self, script: &str, args: &[&str], systemd_running: bool) -> Vec<String> {
        let log = self.dir.join("log");
        let _ = std::fs::remove_file(&log);
        let setup = match systemd_running {
            true => "mount -t tmpfs tmpfs /run && mkdir -p /run/systemd/system && exec \"$@\"",
            false => "mount -t tmpfs tmpfs /run && exec \"$@\"",
        };
        let path =
            format!("{}:{}", self.dir.join("bin").display(), std::env::var("PATH").unwrap_or_default());
        let status = Command::new("unshare")
            .args(["--mount", "--propagation", "private", "sh", "-c", setup, "sh"])
            .arg(repo_root().join("packaging/debian").join(script))
            .args(args)
            .env("PATH", path)
            .env("STUB_LOG", &log)
            .status()
            .expect("unshare runs");
        assert!(status.success(), "{script} {args:?}: {status}");
        std::fs::read_to_string(&log).unwrap_or_default().lines().map(str::to_owned).collect()
    }
}

impl Drop for StubHost {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

fn missing_requirement() -> Option<String> {
    if !is_root() {
        return Some("the tests do not run as root".into());
    }
    if !Path::new("/usr/bin/deb-systemd-helper").exists() {
        return Some("deb-systemd-helper is missing (apt-get install init-system-helpers)".into());
    }
    let unshare = Command::new("unshare").args(["--mount", "true"]).status();
    match unshare {
        Ok(status) if status.success() => None,
        Ok(status) => Some(format!("unshare --mount fails here ({status})")),
        Err(e) => Some(format!("unshare cannot run ({e}; apt-get install util-linux)")),
    }
}

fn is_root() -> bool {
    std::fs::metadata("/proc/self").is_ok_and(|m| m.uid() == 0)
}
