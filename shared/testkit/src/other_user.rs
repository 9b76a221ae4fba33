//! A second local user, for tests of what another user on the same host can do to Detour.
//!
//! The tests run as root (CI does) and drop to the user `detour-peer`, created here with
//! `useradd` if it is missing, through `setpriv --reuid --regid --clear-groups` (util-linux).
//! Where that is impossible (not root, no `setpriv`/`useradd`) [`OtherUser::get`] says so on
//! stderr and returns `None`, so the test reports itself as skipped instead of passing
//! silently; with `DETOUR_REQUIRE_HOST_TESTS=1` (set by `.ci/run`) it panics instead.

use std::ffi::OsStr;
use std::process::Command;
use std::sync::OnceLock;

/// The account the tests act as when they play another user.
pub const NAME: &str = "detour-peer";
/// Set to make an unavailable second user a failure rather than a skip.
pub const REQUIRE_ENV: &str = "DETOUR_REQUIRE_HOST_TESTS";

/// Another local user: its ids, and commands run as it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct OtherUser {
    pub uid: u32,
    pub gid: u32,
}

impl OtherUser {
    /// The second user, or `None` (after a loud message naming `test`) when it cannot be had.
    pub fn get(test: &str) -> Option<OtherUser> {
        static USER: OnceLock<Result<OtherUser, String>> = OnceLock::new();
        match USER.get_or_init(find_or_create) {
            Ok(user) => Some(*user),
            Err(why) if std::env::var_os(REQUIRE_ENV).is_some() => {
                panic!("{test} needs a second local user and {REQUIRE_ENV} is set, but {why}")
            }
            Err(why) => {
                eprintln!("\n*** SKIPPED {test}: it needs a second local user, but {why} ***\n");
                None
            }
        }
    }

    /// `program` with `args`, run as this user with no supplementary groups.
    pub fn command(&self, program: impl AsRef<OsStr>) -> Command {
        let mut command = Command::new("setpriv");
        command
            .arg(format!("--reuid={}", self.uid))
            .arg(format!("--regid={}", self.gid))
            .args(["--clear-groups", "--"])
            .arg(program);
        command
    }

    /// Runs `script` with `sh -c` as this user; returns whether it succeeded.
    pub fn sh(&self, script: &str) -> bool {
        let mut command = self.command("sh");
        command.args(["-c", script]);
        command.status().is_ok_and(|s| s.success())
    }
}

fn find_or_create() -> Result<OtherUser, String> {
    if !is_root() {
        return Err("the tests do not run as root".into());
    }
    let available = |tool: &str| Command::new(tool).arg("--version").output().is_ok();
    if !available("setpriv") {
        return Err("setpriv (util-linux) is not installed".into());
    }
    if lookup().is_none() {
        let created = Command::new("useradd")
            .args(["--system", "--no-create-home", "--shell", "/usr/sbin/nologin", NAME])
            .output()
            .map_err(|e| format!("useradd cannot run ({e}); install the passwd package"))?;
        // Another test binary may have created it meanwhile: look again before failing.
        if !created.status.success() && lookup().is_none() {
            return Err(format!("useradd {NAME} failed: {}", String::from_utf8_lossy(&created.stderr)));
        }
    }
    lookup().ok_or_else(|| format!("{NAME} is not in /etc/passwd after useradd"))
}

fn lookup() -> Option<OtherUser> {
    let passwd = std::fs::read_to_string("/etc/passwd").ok()?;
    passwd.lines().find_map(|line| {
        let fields: Vec<&str> = line.split(':').collect();
        (fields.first() == Some(&NAME) && fields.len() > 3)
            .then(|| Some(OtherUser { uid: fields[2].parse().ok()?, gid: fields[3].parse().ok()? }))
            .flatten()
    })
}

fn is_root() -> bool {
    use std::os::unix::fs::MetadataExt;
    std::fs::metadata("/proc/self").is_ok_and(|m| m.uid() == 0)
}
