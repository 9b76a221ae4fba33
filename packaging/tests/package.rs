//! The Debian package as a new user meets it, on this machine (as root, as CI runs): built with
//! `packaging/build-deb`, lintian-clean, installed with `dpkg -i`, every file with its owner and
//! mode, the configuration checked as the user `detour`, the units verified, the manual pages
//! found, the daemon run as `detour` on its default paths; upgraded over itself, removed (the
//! configuration stays), purged (nothing stays), and installed again after the purge.
//!
//! It installs a real package, so it runs only as root on a machine without Detour installed;
//! elsewhere it says it skipped, and with `DETOUR_REQUIRE_HOST_TESTS=1` (set by `.ci/run`) it
//! fails instead. Whatever happens, a guard purges the package and removes the user it created.

use std::os::unix::fs::{MetadataExt, PermissionsExt};
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::Duration;

use detour_testkit::other_user::REQUIRE_ENV;
use detour_testkit::process::{repo_root, take_charge, wait_for};
use nix::sys::signal::Signal;

/// Every regular file the package installs, with its mode; all belong to root.
const FILES: &[(&str, u32)] = &[
    ("/usr/bin/detourd", 0o755),
    ("/usr/bin/detourctl", 0o755),
    ("/usr/bin/detour-bridge", 0o755),
    ("/usr/lib/systemd/system/detourd.service", 0o644),
    ("/usr/lib/systemd/system/detour-bridge.service", 0o644),
    ("/usr/lib/tmpfiles.d/detour.conf", 0o644),
    ("/etc/detour/detourd.toml", 0o644),
    ("/etc/detour/detour-bridge.toml", 0o644),
    ("/usr/share/man/man1/detourd.1.gz", 0o644),
    ("/usr/share/man/man1/detourctl.1.gz", 0o644),
    ("/usr/share/man/man1/detourctl-status.1.gz", 0o644),
    ("/usr/share/man/man1/detourctl-goal.1.gz", 0o644),
    ("/usr/share/man/man1/detourctl-fleet.1.gz", 0o644),
    ("/usr/share/man/man1/detourctl-calibrate.1.gz", 0o644),
    ("/usr/share/man/man1/detour-bridge.1.gz", 0o644),
    ("/usr/share/bash-completion/completions/detourd", 0o644),
    ("/usr/share/bash-completion/completions/detourctl", 0o644),
    ("/usr/share/bash-completion/completions/detour-bridge", 0o644),
    ("/usr/share/zsh/vendor-completions/_detourd", 0o644),
    ("/usr/share/zsh/vendor-completions/_detourctl", 0o644),
    ("/usr/share/zsh/vendor-completions/_detour-bridge", 0o644),
    ("/usr/share/fish/vendor_completions.d/detourd.fish", 0o644),
    ("/usr/share/fish/vendor_completions.d/detourctl.fish", 0o644),
    ("/usr/share/fish/vendor_completions.d/detour-bridge.fish", 0o644),
    ("/usr/share/doc/detour/copyright", 0o644),
    ("/usr/share/doc/detour/changelog.gz", 0o644),
    ("/usr/share/doc/detour/README.md", 0o644),
    ("/usr/share/doc/detour/interface.md", 0o644),
    ("/usr/share/lintian/overrides/detour", 0o644),
];

const ENABLED_LINK: &str = "/etc/systemd/system/multi-user.target.wants/detourd.service";
const BRIDGE_LINK: &str = "/etc/systemd/system/multi-user.target.wants/detour-bridge.service";

#[test]
fn the_package_installs_upgrades_removes_and_purges_cleanly() {
    if !host_ready("the_package_installs_upgrades_removes_and_purges_cleanly") {
        return;
    }
    let work = WorkDir::new();
    let deb = build(&work.0);
    lintian_is_clean(&deb);
    let guard = Installation::begin();
    dpkg(&["-i"], &deb);
    check_installed();
    let user = user_detour();
    run_daemon_as_detour();
    assert!(!shm_objects(&user).is_empty(), "the daemon ran on the detour user's default prefix");

    // The operator's edit survives an upgrade and a removal.
    let edited = format!("{}# edited by the operator\n", read("/etc/detour/detourd.toml"));
    std::fs::write("/etc/detour/detourd.toml", &edited).unwrap();
    dpkg(&["-i"], &deb);
    check_installed_files();
    assert_eq!(read("/etc/detour/detourd.toml"), edited, "an upgrade keeps a changed conffile");
    assert!(is_link(ENABLED_LINK), "an upgrade keeps detourd enabled");

    dpkg(&["-r"], Path::new("detour"));
    assert_eq!(read("/etc/detour/detourd.toml"), edited, "a removal keeps the configuration");
    for (path, _) in FILES.iter().filter(|(p, _)| !p.starts_with("/etc/")) {
        assert!(!Path::new(path).exists(), "{path} is left after a removal");
    }

    dpkg(&["--purge"], Path::new("detour"));
    check_purged(&user);

    dpkg(&["-i"], &deb);
    check_installed();
    drop(guard);
    check_purged(&user);
}

/// Root, the tools the package and the test need, and no Detour installation to overwrite.
fn missing_requirement() -> Option<String> {
    if !is_root() {
        return Some("the tests do not run as root".into());
    }
    for (tool, package) in [
        ("dpkg-shlibdeps", "dpkg-dev"),
        ("strip", "binutils"),
        ("lintian", "lintian"),
        ("man", "man-db"),
        ("systemd-analyze", "systemd"),
        ("systemd-tmpfiles", "systemd"),
        ("setpriv", "util-linux"),
        ("adduser", "adduser"),
    ] {
        if Command::new("sh")
            .args(["-c", &format!("command -v {tool}")])
            .output()
            .is_ok_and(|o| !o.status.success())
        {
            return Some(format!("{tool} is missing (apt-get install {package})"));
        }
    }
    let installed = Command::new("dpkg-query").args(["-W", "-f=${Status}", "detour"]).output();
    if installed.is_ok_and(|o| String::from_utf8_lossy(&o.stdout).contains("installed")) {
        return Some("the package detour is installed here, and the test would replace it".into());
    }
    if Path::new("/etc/detour").exists() {
        return Some("/etc/detour exists (a hand-made installation?), and a purge would delete it".into());
    }
    None
}

fn host_ready(test: &str) -> bool {
    match missing_requirement() {
        None => true,
        Some(why) if std::env::var_os(REQUIRE_ENV).is_some() => {
            panic!("{test} needs the Debian package tools as root and {REQUIRE_ENV} is set, but {why}")
        }
        Some(why) => {
            eprintln!("\n*** SKIPPED {test}: {why} ***\n");
            false
        }
    }
}

/// A scratch directory for the built package, removed when dropped.
struct WorkDir(PathBuf);

impl WorkDir {
    fn new() -> Self {
        let dir = std::env::temp_dir().join(format!("detour-package-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        Self(dir)
    }
}

impl Drop for WorkDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// The package, built by the README's script from the binaries of this test run.
fn build(out: &Path) -> PathBuf {
    let bin_dir = detour_testkit::process::binary("detourd").parent().unwrap().to_path_buf();
    let docs = Path::new(env!("CARGO_BIN_EXE_detour-package-docs"));
    assert_eq!(docs.parent(), Some(bin_dir.as_path()), "the generator is built beside the programs");
    let output = checked(
        Command::new(repo_root().join("packaging/build-deb"))
            .arg("--bin-dir")
            .arg(&bin_dir)
            .arg("--out")
            .arg(out),
    );
    let deb = PathBuf::from(String::from_utf8_lossy(&output.stdout).lines().last().unwrap_or_default());
    let arch = checked(Command::new("dpkg").arg("--print-architecture"));
    let name =
        format!("detour_{}_{}.deb", env!("CARGO_PKG_VERSION"), String::from_utf8_lossy(&arch.stdout).trim());
    assert!(deb.exists() && deb.ends_with(&name), "the script names {deb:?}, not {name}");
    deb
}

fn lintian_is_clean(deb: &Path) {
    let output = Command::new("lintian")
        .args(["--fail-on", "error,warning", "--no-tag-display-limit"])
        .arg(deb)
        .output();
    let output = output.expect("lintian runs");
    let report = String::from_utf8_lossy(&output.stdout);
    assert!(output.status.success(), "lintian:\n{report}{}", String::from_utf8_lossy(&output.stderr));
    let tags: Vec<&str> = report.lines().filter(|l| l.starts_with(['E', 'W'])).collect();
    assert!(tags.is_empty(), "lintian warns:\n{report}");
}

/// Purges the package and removes the user it created, however the test ends.
struct Installation {
    user_existed: bool,
}

impl Installation {
    fn begin() -> Self {
        Self { user_existed: user_exists() }
    }
}

impl Drop for Installation {
    fn drop(&mut self) {
        let _ = Command::new("dpkg").args(["--purge", "detour"]).stdout(Stdio::null()).status();
        if !self.user_existed && user_exists() {
            let _ = Command::new("userdel").arg("detour").status();
            let _ = Command::new("groupdel").arg("detour").stderr(Stdio::null()).status();
        }
    }
}

fn dpkg(action: &[&str], what: &Path) {
    checked(Command::new("dpkg").env("DEBIAN_FRONTEND", "noninteractive").args(action).arg(what));
}

/// A fresh installation: the files, the shipped configuration, the user, the services.
fn check_installed() {
    check_installed_files();
    let example = std::fs::read_to_string(repo_root().join("docs/detourd.example.toml")).unwrap();
    assert_eq!(read("/etc/detour/detourd.toml"), example, "the conffile is the documented example");
    check_user_and_runtime_directory();
    check_enablement();
    check_config_as_detour();
    check_units();
    check_manual_pages();
}

/// Exactly the files of [`FILES`], with their modes, owned by root; the shipped configuration.
fn check_installed_files() {
    let listed = checked(Command::new("dpkg").args(["-L", "detour"]));
    let mut files: Vec<String> = String::from_utf8_lossy(&listed.stdout)
        .lines()
        .filter(|p| Path::new(p).symlink_metadata().is_ok_and(|m| !m.is_dir()))
        .map(str::to_owned)
        .collect();
    files.sort();
    let mut expected: Vec<String> = FILES.iter().map(|(p, _)| p.to_string()).collect();
    expected.sort();
    assert_eq!(files, expected, "the package's files");
    for (path, mode) in FILES {
        let meta = std::fs::metadata(path).unwrap();
        assert_eq!(meta.permissions().mode() & 0o7777, *mode, "{path}'s mode");
        assert_eq!((meta.uid(), meta.gid()), (0, 0), "{path} belongs to root");
    }
    assert_eq!(mode_of("/etc/detour"), 0o755);
    let example = |name: &str| std::fs::read_to_string(repo_root().join("docs").join(name)).unwrap();
    assert_eq!(read("/etc/detour/detour-bridge.toml"), example("detour-bridge.example.toml"));
    let conffiles = checked(Command::new("dpkg-query").args(["-W", "-f=${Conffiles}", "detour"]));
    let conffiles = String::from_utf8_lossy(&conffiles.stdout);
    for conffile in ["/etc/detour/detourd.toml", "/etc/detour/detour-bridge.toml"] {
        assert!(conffiles.contains(conffile), "{conffile} is a conffile: {conffiles}");
    }
}

/// The system user and group `detour`, and `/run/detour` and `/var/lib/detour` as
/// systemd-tmpfiles makes them.
fn check_user_and_runtime_directory() {
    let user = user_detour();
    assert!(user.uid < 1000, "detour is a system user: {user:?}");
    assert_eq!(user.home, "/nonexistent");
    assert!(user.shell.ends_with("/nologin"), "{user:?}");
    let group = checked(Command::new("getent").args(["group", "detour"]));
    let gid: u32 = String::from_utf8_lossy(&group.stdout).split(':').nth(2).unwrap().parse().unwrap();
    assert_eq!(gid, user.gid, "detour's primary group is detour");
    for path in ["/run/detour", "/var/lib/detour"] {
        let dir =
            std::fs::symlink_metadata(path).unwrap_or_else(|_| panic!("{path} exists after installation"));
        assert!(dir.is_dir(), "{path}");
        assert_eq!(
            (dir.uid(), dir.gid(), dir.permissions().mode() & 0o7777),
            (user.uid, user.gid, 0o750),
            "{path}"
        );
    }
}

/// detourd.service enabled, detour-bridge.service not, the units naming the installed programs.
fn check_enablement() {
    assert!(is_link(ENABLED_LINK), "detourd.service is enabled");
    assert!(!is_link(BRIDGE_LINK), "detour-bridge.service is disabled by default");
    for unit in ["detourd", "detour-bridge"] {
        let text = read(&format!("/usr/lib/systemd/system/{unit}.service"));
        assert!(text.contains(&format!("ExecStart=/usr/bin/{unit} --config /etc/detour/")), "{text}");
        assert!(!text.contains("/usr/local/"), "{text}");
    }
}

fn check_config_as_detour() {
    for (program, config) in [("detourd", "detourd.toml"), ("detour-bridge", "detour-bridge.toml")] {
        let output = checked(as_detour(&format!("/usr/bin/{program}")).args([
            "--check-config",
            "--config",
            &format!("/etc/detour/{config}"),
        ]));
        assert_eq!(String::from_utf8_lossy(&output.stdout), "configuration is valid\n", "{program}");
    }
}

fn check_units() {
    let output = checked(Command::new("systemd-analyze").args([
        "verify",
        "/usr/lib/systemd/system/detourd.service",
        "/usr/lib/systemd/system/detour-bridge.service",
    ]));
    let stderr = String::from_utf8_lossy(&output.stderr);
    let ours: Vec<&str> = stderr.lines().filter(|l| l.contains("detour")).collect();
    assert!(ours.is_empty(), "systemd-analyze verify warns:\n{stderr}");
}

fn check_manual_pages() {
    for page in ["detourd", "detourctl", "detourctl-goal", "detour-bridge"] {
        let output = checked(Command::new("man").args(["-w", page]));
        let path = String::from_utf8_lossy(&output.stdout);
        assert_eq!(path.trim(), format!("/usr/share/man/man1/{page}.1.gz"));
    }
    let page = checked(Command::new("man").args(["-P", "cat", "detourd"]).env("MANWIDTH", "100"));
    let text = String::from_utf8_lossy(&page.stdout);
    assert!(text.contains("--check-config") && text.contains("/etc/detour/detourd.toml"), "{text}");
}

/// Nothing of the package is left: no files, no configuration, no runtime directory, no shared
/// memory of the user, no unit links or deb-systemd-helper state. The user stays (Debian's way).
fn check_purged(user: &User) {
    let status = Command::new("dpkg-query").args(["-W", "-f=${Status}", "detour"]).output().unwrap();
    assert!(!String::from_utf8_lossy(&status.stdout).contains("installed"), "detour is still known to dpkg");
    for (path, _) in FILES {
        assert!(!Path::new(path).exists(), "{path} is left after a purge");
    }
    for path in ["/etc/detour", "/run/detour", "/var/lib/detour", &format!("/tmp/detour-{}", user.uid)] {
        assert!(!Path::new(path).exists(), "{path} is left after a purge");
    }
    assert_eq!(shm_objects(user), Vec::<String>::new(), "shared memory left after a purge");
    // deb-systemd-helper removes its state directories once they are empty.
    let places = [
        "/etc/systemd",
        "/var/lib/systemd/deb-systemd-helper-enabled",
        "/var/lib/systemd/deb-systemd-helper-masked",
    ];
    let existing = places.into_iter().filter(|p| Path::new(p).exists());
    let links = checked(Command::new("find").args(existing).args(["-name", "*detour*"]));
    assert_eq!(String::from_utf8_lossy(&links.stdout), "", "unit links or state left after a purge");
}

/// Starts the installed daemon as `detour` on its default paths, asks it for its status as
/// `detour`, and stops it: it recorded into `/var/lib/detour/record`.
fn run_daemon_as_detour() {
    let mut daemon = as_detour("/usr/bin/detourd");
    daemon.args(["--config", "/etc/detour/detourd.toml"]).stdout(Stdio::null()).stderr(Stdio::piped());
    let daemon = take_charge(daemon.spawn().unwrap());
    let answered = wait_for(Duration::from_secs(20), || {
        let output = as_detour("/usr/bin/detourctl").arg("status").output().unwrap();
        output.status.success().then_some(output)
    });
    assert!(answered.is_some(), "detourctl status as detour gets no answer from the installed detourd");
    assert!(Path::new("/run/detour").read_dir().unwrap().next().is_some(), "detourd uses /run/detour");
    daemon.signal(Signal::SIGTERM).unwrap();
    let output = daemon.wait_with_timeout(Duration::from_secs(10)).unwrap();
    assert!(output.status.success(), "{}", String::from_utf8_lossy(&output.stderr));
    let record = Path::new("/var/lib/detour/record").read_dir().expect("detourd made its record directory");
    assert!(record.flatten().any(|e| e.file_name().to_string_lossy().ends_with(".mcap")), "a segment");
}

#[derive(Debug)]
struct User {
    uid: u32,
    gid: u32,
    home: String,
    shell: String,
}

fn user_detour() -> User {
    let entry = checked(Command::new("getent").args(["passwd", "detour"]));
    let entry = String::from_utf8_lossy(&entry.stdout).trim().to_owned();
    let fields: Vec<&str> = entry.split(':').collect();
    User {
        uid: fields[2].parse().unwrap(),
        gid: fields[3].parse().unwrap(),
        home: fields[5].to_owned(),
        shell: fields[6].to_owned(),
    }
}

fn user_exists() -> bool {
    Command::new("getent").args(["passwd", "detour"]).output().is_ok_and(|o| o.status.success())
}

/// `program` run as the user `detour` with its groups.
fn as_detour(program: &str) -> Command {
    let mut command = Command::new("setpriv");
    command.args(["--reuid=detour", "--regid=detour", "--init-groups", "--", program]).stdin(Stdio::null());
    command.env_remove("DETOUR_IPC_ROOT").env_remove("DETOUR_IPC_PREFIX");
    command
}

/// The user's iceoryx2 objects in /dev/shm (its default prefix `detour<uid>_`).
fn shm_objects(user: &User) -> Vec<String> {
    let prefix = format!("detour{}_", user.uid);
    let entries = std::fs::read_dir("/dev/shm").unwrap().flatten();
    entries.map(|e| e.file_name().to_string_lossy().into_owned()).filter(|n| n.starts_with(&prefix)).collect()
}

fn checked(command: &mut Command) -> Output {
    let output = command.output().unwrap_or_else(|e| panic!("{command:?} cannot run: {e}"));
    assert!(
        output.status.success(),
        "{command:?}: {}\n{}{}",
        output.status,
        String::from_utf8_lossy(&output.stdout),
        String::from_utf8_lossy(&output.stderr)
    );
    output
}

fn read(path: &str) -> String {
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{path}: {e}"))
}

fn mode_of(path: &str) -> u32 {
    std::fs::metadata(path).unwrap().permissions().mode() & 0o7777
}

fn is_link(path: &str) -> bool {
    std::fs::symlink_metadata(path).is_ok_and(|m| m.file_type().is_symlink())
}

fn is_root() -> bool {
    std::fs::metadata("/proc/self").is_ok_and(|m| m.uid() == 0)
}
