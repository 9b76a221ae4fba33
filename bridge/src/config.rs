//! The bridge's configuration file (TOML): the Zenoh side, the robots it serves, the live
//! Foxglove view. Unknown keys are refused and every error names its key, so a typo in a
//! security setting (`allow_goals`) never passes silently. Every key with its default is in
//! `docs/detour-bridge.example.toml`.

use std::net::SocketAddr;
use std::path::{Path, PathBuf};

use detour_core::config::{ConfigError, TextPosition, require_positive_at_most};
use detour_core::ir_calibration::IrCalibration;
use detour_core::kinematics::RobotGeometry;
use detour_interface::ipc::IpcConfig;
use detour_interface::remote::validate_robot_name;
use serde::{Deserialize, Serialize};

/// The whole file.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BridgeConfig {
    /// `[ipc]`: iceoryx2 root path and prefix, as in detourd's file (env overrides).
    pub ipc: IpcConfig,
    /// `[zenoh]`: how this bridge joins the network.
    pub zenoh: ZenohConfig,
    /// `[foxglove]`: the live view (off unless `listen` or `--foxglove` is given).
    pub foxglove: FoxgloveConfig,
    /// `[[robot]]`: the namespaces served (default: one, namespace "default").
    pub robot: Vec<RobotConfig>,
}

/// `[zenoh]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ZenohConfig {
    /// Endpoints this bridge accepts connections on (default `["tcp/127.0.0.1:7447"]`:
    /// loopback only; a real deployment lists the robot's network address, preferably `tls/…`).
    pub listen: Vec<String>,
    /// Endpoints of other bridges or Zenoh routers to connect to (default none).
    pub connect: Vec<String>,
    /// Zenoh's multicast scouting, which finds peers on the LAN by itself (default false: peers
    /// are only those listed, so a bridge never joins a network by accident).
    pub multicast_scouting: bool,
    /// A Zenoh configuration file (JSON5) read first, for TLS certificates, user/password
    /// authentication and access control; `listen`, `connect` and `multicast_scouting` above
    /// then override its values (default none).
    pub config_file: Option<PathBuf>,
}

impl Default for ZenohConfig {
    fn default() -> Self {
        Self {
            listen: vec!["tcp/127.0.0.1:7447".into()],
            connect: Vec::new(),
            multicast_scouting: false,
            config_file: None,
        }
    }
}

/// `[foxglove]`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FoxgloveConfig {
    /// Address of the Foxglove WebSocket server, e.g. "127.0.0.1:8765" (default none: off;
    /// `--foxglove ADDR` overrides).
    pub listen: Option<SocketAddr>,
    /// `[foxglove.ir]`: the calibration that turns raw IR readings into the rays drawn (default
    /// detourd's default; copy the robot's `[ir]` section from detourd's file).
    pub ir: IrCalibration,
    /// `[foxglove.robot]`: the geometry drawn (default detourd's; copy its `[robot]` section).
    pub robot: RobotGeometry,
}

/// `[[robot]]`: one namespace this bridge serves.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RobotConfig {
    /// The robot's iceoryx2 namespace on this host (default "default").
    pub namespace: String,
    /// Its name on the network, the `<robot>` of `detour/<robot>/…` (default
    /// `<host name>-<namespace>`).
    pub name: Option<String>,
    /// Whether goals from the network are forwarded to the robot (default false: read-only).
    pub allow_goals: bool,
    /// Goals farther than this from the base frame's origin are refused, metres (default 20).
    pub max_goal_distance_m: f64,
    /// Goals (puts and queries together) forwarded at most this often, per second (default 5;
    /// 0.01 to 100). Of the puts within an interval the newest is forwarded at its end; the
    /// others and the queries within it are refused and counted.
    pub max_goals_per_second: GoalsPerSecond,
    /// `[robot.decimate]`: forward every n-th sample per channel (default 1: full rate).
    pub decimate: Decimation,
}

impl Default for RobotConfig {
    fn default() -> Self {
        Self {
            namespace: "default".into(),
            name: None,
            allow_goals: false,
            max_goal_distance_m: 20.0,
            max_goals_per_second: GoalsPerSecond::default(),
            decimate: Decimation::default(),
        }
    }
}

/// `max_goals_per_second`: checked as it is read, so a bad value is named with its line.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "f64", into = "f64")]
pub struct GoalsPerSecond(f64);

impl GoalsPerSecond {
    const RANGE: std::ops::RangeInclusive<f64> = 0.01..=100.0;

    pub fn get(self) -> f64 {
        self.0
    }
}

impl Default for GoalsPerSecond {
    fn default() -> Self {
        Self(5.0)
    }
}

impl TryFrom<f64> for GoalsPerSecond {
    type Error = String;

    fn try_from(value: f64) -> Result<Self, String> {
        if Self::RANGE.contains(&value) {
            Ok(Self(value))
        } else {
            let (min, max) = (Self::RANGE.start(), Self::RANGE.end());
            Err(format!("must be {min} to {max} goals a second, got {value}"))
        }
    }
}

impl From<GoalsPerSecond> for f64 {
    fn from(rate: GoalsPerSecond) -> f64 {
        rate.0
    }
}

/// `[robot.decimate]`: 1 forwards every sample, n every n-th.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Decimation {
    pub status: u32,
    pub wheel_cmd: u32,
    pub ir: u32,
    pub pose: u32,
}

impl Default for Decimation {
    fn default() -> Self {
        Self { status: 1, wheel_cmd: 1, ir: 1, pose: 1 }
    }
}

/// Why the configuration cannot be used; every variant exits with code 78.
#[derive(Debug, thiserror::Error)]
pub enum BridgeConfigError {
    #[error("cannot read config file {path}: {source}")]
    Read { path: String, source: std::io::Error },
    #[error("config {origin}, line {line}: `{key}`: {message}")]
    Parse { origin: String, line: usize, key: String, message: String },
    #[error("config {origin}: {source}")]
    Invalid { origin: String, source: ConfigError },
}

impl BridgeConfig {
    pub fn load(path: &Path) -> Result<Self, BridgeConfigError> {
        let shown = path.display().to_string();
        let text = std::fs::read_to_string(path)
            .map_err(|source| BridgeConfigError::Read { path: shown.clone(), source })?;
        Self::parse(&text, &shown)
    }

    /// Parses and validates TOML text; `origin` names it in error messages.
    pub fn parse(text: &str, origin: &str) -> Result<Self, BridgeConfigError> {
        let mut config: BridgeConfig = toml::from_str(text).map_err(|e| {
            let TextPosition { line, key, .. } = TextPosition::of(text, e.span().map(|span| span.start));
            BridgeConfigError::Parse { origin: origin.to_owned(), line, key, message: e.message().to_owned() }
        })?;
        if config.robot.is_empty() {
            config.robot.push(RobotConfig::default());
        }
        config
            .validate()
            .map_err(|source| BridgeConfigError::Invalid { origin: origin.to_owned(), source })?;
        Ok(config)
    }

    fn validate(&self) -> Result<(), ConfigError> {
        self.ipc.validate()?;
        for (what, endpoints) in
            [("zenoh.listen", &self.zenoh.listen), ("zenoh.connect", &self.zenoh.connect)]
        {
            if let Some(bad) = endpoints.iter().find(|e| !e.contains('/') || e.contains(char::is_whitespace))
            {
                return Err(ConfigError::new(
                    what,
                    format!(
                        "{bad:?} is not a Zenoh endpoint; write e.g. \"tcp/127.0.0.1:7447\" or \"tls/robot.lab:7447\""
                    ),
                ));
            }
        }
        let mut names = std::collections::BTreeSet::new();
        for (i, robot) in self.robot.iter().enumerate() {
            let key = |field: &str| format!("robot[{i}].{field}");
            detour_interface::ipc::validate_namespace(&robot.namespace)
                .map_err(|reason| ConfigError::new(key("namespace"), reason))?;
            if let Some(name) = &robot.name {
                validate_robot_name(name).map_err(|reason| ConfigError::new(key("name"), reason))?;
            }
            require_positive_at_most(&key("max_goal_distance_m"), robot.max_goal_distance_m, 1000.0)?;
            let d = robot.decimate;
            for (field, n) in
                [("status", d.status), ("wheel_cmd", d.wheel_cmd), ("ir", d.ir), ("pose", d.pose)]
            {
                if !(1..=10_000).contains(&n) {
                    return Err(ConfigError::new(
                        key(&format!("decimate.{field}")),
                        format!("must be 1 (every sample) to 10000, got {n}"),
                    ));
                }
            }
            if !names.insert(robot.network_name()) {
                return Err(ConfigError::new(
                    key("name"),
                    format!("{:?} is served twice; give each robot its own name", robot.network_name()),
                ));
            }
        }
        Ok(())
    }
}

impl RobotConfig {
    /// The `<robot>` of its keys: `name`, else `<host name>-<namespace>`.
    pub fn network_name(&self) -> String {
        self.name.clone().unwrap_or_else(|| format!("{}-{}", host_name(), self.namespace))
    }
}

/// This host's name as a key segment: characters Zenoh or a namespace would not take become '-'.
fn host_name() -> String {
    let raw = std::fs::read_to_string("/proc/sys/kernel/hostname").unwrap_or_else(|_| "localhost".into());
    let name: String = raw
        .trim()
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.') { c } else { '-' })
        .take(48)
        .collect();
    if name.is_empty() { "localhost".into() } else { name }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_empty_file_serves_the_default_namespace_read_only_on_loopback() {
        let config = BridgeConfig::parse("", "test").unwrap();
        assert_eq!(config.zenoh.listen, ["tcp/127.0.0.1:7447"]);
        assert!(!config.zenoh.multicast_scouting);
        assert_eq!(config.robot.len(), 1);
        assert!(!config.robot[0].allow_goals);
        assert!(config.robot[0].network_name().ends_with("-default"));
    }

    #[test]
    fn the_documented_example_is_the_default_configuration() {
        let example = include_str!("../../docs/detour-bridge.example.toml");
        assert_eq!(
            BridgeConfig::parse(example, "example").unwrap(),
            BridgeConfig::parse("", "defaults").unwrap()
        );
    }

    #[test]
    fn an_unknown_key_is_named_with_its_line() {
        let err =
            BridgeConfig::parse("[[robot]]\nnamespace = \"lab\"\nallow_goal = true\n", "t").unwrap_err();
        let message = err.to_string();
        assert!(message.contains("line 3") && message.contains("robot.allow_goal"), "{message}");
    }

    #[test]
    fn a_zero_decimation_and_a_duplicate_name_are_refused_by_key() {
        let err =
            BridgeConfig::parse("[[robot]]\nnamespace = \"a\"\n[robot.decimate]\nir = 0\n", "t").unwrap_err();
        assert!(err.to_string().contains("robot[0].decimate.ir"), "{err}");
        let twice =
            "[[robot]]\nnamespace = \"a\"\nname = \"r\"\n[[robot]]\nnamespace = \"b\"\nname = \"r\"\n";
        assert!(BridgeConfig::parse(twice, "t").unwrap_err().to_string().contains("robot[1].name"));
    }

    #[test]
    fn a_goal_rate_out_of_bounds_is_named_with_its_line() {
        for bad in ["0", "-1", "1e9", "nan", "\"fast\""] {
            let text = format!("[[robot]]\nnamespace = \"a\"\nmax_goals_per_second = {bad}\n");
            let message = BridgeConfig::parse(&text, "t").unwrap_err().to_string();
            assert!(
                message.contains("line 3") && message.contains("max_goals_per_second"),
                "{bad}: {message}"
            );
        }
        let ok = BridgeConfig::parse("[[robot]]\nmax_goals_per_second = 2\n", "t").unwrap();
        assert_eq!(ok.robot[0].max_goals_per_second.get(), 2.0);
    }

    #[test]
    fn an_endpoint_without_a_protocol_is_refused() {
        let err = BridgeConfig::parse("[zenoh]\nconnect = [\"127.0.0.1:7447\"]\n", "t").unwrap_err();
        assert!(err.to_string().contains("zenoh.connect"), "{err}");
    }
}
