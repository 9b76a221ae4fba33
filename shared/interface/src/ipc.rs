//! The iceoryx2 channels of one robot namespace, with the QoS every peer must use, and where
//! peers meet: the root path and shared-memory prefix.
//!
//! Service names are `detour/<namespace>/<channel>`. Every process that attaches (daemon,
//! simulator, `detourctl`, a Python driver) opens the services with the same settings, listed
//! in [`Channel::qos`] and in `docs/interface.md`. The link that opens them is `detour-link`'s.

use std::fmt::Debug;

use crate::messages::{DaemonStatus, Goal, IrSample, PoseSample, WheelCommand};
use detour_core::config::ConfigError;
use iceoryx2::prelude::ZeroCopySend;
use serde::{Deserialize, Serialize};

/// Environment variable that overrides `ipc.root_path` for every Detour process.
pub const ROOT_ENV: &str = "DETOUR_IPC_ROOT";
/// Environment variable that overrides `ipc.prefix` for every Detour process.
pub const PREFIX_ENV: &str = "DETOUR_IPC_PREFIX";
/// Environment variable that overrides `detourd`'s `[record] directory` (tests and demos point
/// it into their sandbox).
pub const RECORD_DIR_ENV: &str = "DETOUR_RECORD_DIR";
/// The runtime directory systemd creates for the unit (`RuntimeDirectory=detour`): the default
/// root path of the user it belongs to, since only root can create entries in `/run`.
pub const SERVICE_ROOT: &str = "/run/detour/";

/// The channels of one robot.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Channel {
    Ir,
    Pose,
    Goal,
    WheelCmd,
    Status,
}

/// The publish-subscribe settings of a channel.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Qos {
    pub max_publishers: usize,
    pub max_subscribers: usize,
    pub history_size: usize,
    pub subscriber_buffer_size: usize,
}

impl Channel {
    pub const fn name(self) -> &'static str {
        match self {
            Channel::Ir => "ir",
            Channel::Pose => "pose",
            Channel::Goal => "goal",
            Channel::WheelCmd => "wheel_cmd",
            Channel::Status => "status",
        }
    }

    /// Driver channels admit a few publishers (a driver hand-over, a test injector); the
    /// daemon's channels admit exactly one, which makes the daemon the owner of the robot.
    pub const fn qos(self) -> Qos {
        let driver =
            Qos { max_publishers: 4, max_subscribers: 8, history_size: 1, subscriber_buffer_size: 4 };
        match self {
            Channel::Ir | Channel::Pose | Channel::Goal => driver,
            Channel::WheelCmd | Channel::Status => Qos { max_publishers: 1, ..driver },
        }
    }

    pub fn service_name(self, namespace: &str) -> String {
        format!("detour/{namespace}/{}", self.name())
    }

    /// The iceoryx2 event service beside the channel, `detour/<namespace>/<channel>::event::v1`:
    /// a publisher that notifies it after each `send` lets a subscriber sleep until then
    /// instead of polling. Notifying is optional; a subscriber still looks now and then for
    /// publishers that do not.
    pub fn event_service_name(self, namespace: &str) -> String {
        format!("detour/{namespace}/{}::event::v1", self.name())
    }
}

/// The settings of an event service (see [`Channel::event_service_name`]), the same for every
/// peer and every channel.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct EventQos {
    pub max_notifiers: usize,
    pub max_listeners: usize,
}

/// Room for a channel's publishers and a few one-shot ones (`detourctl goal`), and for the
/// daemon's listener and one more.
pub const EVENT_QOS: EventQos = EventQos { max_notifiers: 8, max_listeners: 2 };

/// A payload type and the channel it travels on.
pub trait Payload: ZeroCopySend + Copy + Debug + 'static {
    const CHANNEL: Channel;
}

impl Payload for IrSample {
    const CHANNEL: Channel = Channel::Ir;
}
impl Payload for PoseSample {
    const CHANNEL: Channel = Channel::Pose;
}
impl Payload for Goal {
    const CHANNEL: Channel = Channel::Goal;
}
impl Payload for WheelCommand {
    const CHANNEL: Channel = Channel::WheelCmd;
}
impl Payload for DaemonStatus {
    const CHANNEL: Channel = Channel::Status;
}

/// `[ipc]`: where iceoryx2 keeps its files and how its shared memory is named.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IpcConfig {
    /// The robot namespace of the service names (default `"default"`; `--namespace` overrides).
    pub namespace: Option<String>,
    /// iceoryx2 root directory for sockets and service files (default `/run/detour/` if it
    /// exists and belongs to the current user, else `/tmp/detour-<uid>/`; env `DETOUR_IPC_ROOT`
    /// overrides). It must be a directory of the current user that no one else can write, under
    /// directories only root or that user can write (or sticky ones like `/tmp`).
    pub root_path: Option<String>,
    /// Prefix of every shared-memory object in /dev/shm (default `detour<uid>_`; env
    /// `DETOUR_IPC_PREFIX` overrides).
    pub prefix: Option<String>,
}

impl IpcConfig {
    pub fn validate(&self) -> Result<(), ConfigError> {
        if let Some(ns) = &self.namespace {
            validate_namespace(ns).map_err(|reason| ConfigError::new("ipc.namespace", reason))?;
        }
        if let Some(root) = &self.root_path {
            validate_root_path(root).map_err(|reason| ConfigError::new("ipc.root_path", reason))?;
        }
        if let Some(prefix) = &self.prefix {
            validate_prefix(prefix).map_err(|reason| ConfigError::new("ipc.prefix", reason))?;
        }
        Ok(())
    }

    /// Root path and prefix in force: environment, then this config, then the per-user default.
    /// An override in the environment is held to the limits of the key it replaces; the error
    /// names the variable.
    pub fn resolved(&self) -> Result<(String, String), ConfigError> {
        let uid = current_uid();
        let (env_root, env_prefix) = environment_overrides()?;
        let root = env_root.or_else(|| self.root_path.clone()).unwrap_or_else(|| default_root(uid));
        let prefix = env_prefix.or_else(|| self.prefix.clone()).unwrap_or_else(|| format!("detour{uid}_"));
        Ok((root, prefix))
    }
}

/// `DETOUR_IPC_ROOT` and `DETOUR_IPC_PREFIX` if set, checked like `ipc.root_path` and
/// `ipc.prefix`: an overlong value would otherwise reach iceoryx2, which panics on it.
fn environment_overrides() -> Result<(Option<String>, Option<String>), ConfigError> {
    let read = |variable: &'static str, check: fn(&str) -> Result<(), String>| match std::env::var(variable) {
        Ok(value) => check(&value)
            .map(|()| Some(value))
            .map_err(|reason| ConfigError::new(variable, format!("(environment variable) {reason}"))),
        Err(std::env::VarError::NotPresent) => Ok(None),
        Err(std::env::VarError::NotUnicode(_)) => {
            Err(ConfigError::new(variable, "(environment variable) must be valid UTF-8"))
        }
    };
    Ok((read(ROOT_ENV, validate_root_path)?, read(PREFIX_ENV, validate_prefix)?))
}

/// The longest `root_path` accepted, bytes. iceoryx2 0.10 builds its file and socket names
/// under the root and panics (inside the node builder) once they exceed its limits, from about
/// 160 bytes; 100 leaves room for the longest names it appends.
pub const ROOT_PATH_MAX_LEN: usize = 100;
/// The longest `prefix` accepted, bytes: every shared-memory name is the prefix plus a
/// 40-character hash and a suffix, and iceoryx2 panics from a prefix of about 120 bytes.
pub const PREFIX_MAX_LEN: usize = 32;

/// Checks a root path: absolute, at most [`ROOT_PATH_MAX_LEN`] bytes.
pub fn validate_root_path(root: &str) -> Result<(), String> {
    if !root.starts_with('/') {
        return Err(format!("{root:?} must be an absolute path"));
    }
    if root.len() > ROOT_PATH_MAX_LEN {
        return Err(format!("must be at most {ROOT_PATH_MAX_LEN} bytes, got {}", root.len()));
    }
    Ok(())
}

/// Checks a shared-memory prefix: 1 to [`PREFIX_MAX_LEN`] ASCII letters, digits, '_' or '-'.
pub fn validate_prefix(prefix: &str) -> Result<(), String> {
    let ok = !prefix.is_empty()
        && prefix.len() <= PREFIX_MAX_LEN
        && prefix.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
    if ok {
        Ok(())
    } else {
        Err(format!("{prefix:?} must be 1–{PREFIX_MAX_LEN} ASCII letters, digits, '_' or '-'"))
    }
}

/// Checks a namespace: a path segment of letters, digits, '-', '_' or '.'.
pub fn validate_namespace(ns: &str) -> Result<(), String> {
    let ok = !ns.is_empty()
        && ns.len() <= 64
        && ns.chars().all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'));
    if ok { Ok(()) } else { Err(format!("{ns:?} must be 1–64 ASCII letters, digits, '-', '_' or '.'")) }
}

/// `/run/detour/` when systemd made it for this user, else the per-user directory in `/tmp`.
fn default_root(uid: u32) -> String {
    use std::os::unix::fs::MetadataExt;
    let service_root = std::fs::symlink_metadata(SERVICE_ROOT).is_ok_and(|m| m.is_dir() && m.uid() == uid);
    if service_root { SERVICE_ROOT.to_owned() } else { format!("/tmp/detour-{uid}/") }
}

/// The effective user id (the owner of `/proc/self`).
pub fn current_uid() -> u32 {
    use std::os::unix::fs::MetadataExt;
    std::fs::metadata("/proc/self").map(|m| m.uid()).unwrap_or(0)
}

/// Every channel of a robot.
pub const CHANNELS: [Channel; 5] =
    [Channel::Ir, Channel::Pose, Channel::Goal, Channel::WheelCmd, Channel::Status];
