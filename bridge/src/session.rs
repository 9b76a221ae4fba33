//! Opening the Zenoh session from `[zenoh]`: the operator's JSON5 file first (TLS, access
//! control), then this bridge's endpoints and scouting on top, so loopback-only and
//! no-multicast hold unless the config file says otherwise.

use zenoh::{Session, Wait};

use crate::config::ZenohConfig;

/// Why the Zenoh session could not be opened.
#[derive(Debug, thiserror::Error)]
pub enum SessionError {
    #[error("cannot read the Zenoh config file {path}: {source}")]
    ConfigFile { path: String, source: zenoh::Error },
    #[error("invalid Zenoh setting `{key}` = {value}: {source}")]
    Setting { key: &'static str, value: String, source: zenoh::Error },
    #[error(
        "cannot open the Zenoh session (listen {listen:?}, connect {connect:?}): {source}; is another bridge listening on the same endpoint? Change `[zenoh] listen`"
    )]
    Open { listen: Vec<String>, connect: Vec<String>, source: zenoh::Error },
}

/// The Zenoh configuration of a bridge: a peer that listens and connects where `[zenoh]` says.
pub fn zenoh_config(config: &ZenohConfig) -> Result<zenoh::Config, SessionError> {
    let mut z = match &config.config_file {
        Some(path) => zenoh::Config::from_file(path)
            .map_err(|source| SessionError::ConfigFile { path: path.display().to_string(), source })?,
        None => zenoh::Config::default(),
    };
    let json = |v: &[String]| serde_json::to_string(v).expect("strings serialise");
    let settings = [
        ("mode", "\"peer\"".to_owned()),
        ("listen/endpoints", json(&config.listen)),
        ("connect/endpoints", json(&config.connect)),
        ("scouting/multicast/enabled", config.multicast_scouting.to_string()),
    ];
    for (key, value) in settings {
        let skip = config.config_file.is_some() && value == "[]";
        if !skip {
            z.insert_json5(key, &value).map_err(|source| SessionError::Setting { key, value, source })?;
        }
    }
    Ok(z)
}

pub fn open(config: &ZenohConfig) -> Result<Session, SessionError> {
    let z = zenoh_config(config)?;
    zenoh::open(z).wait().map_err(|source| SessionError::Open {
        listen: config.listen.clone(),
        connect: config.connect.clone(),
        source,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn docs(file: &str) -> std::path::PathBuf {
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs").join(file)
    }

    #[test]
    fn the_documented_tls_and_access_control_file_is_valid_zenoh_configuration_for_the_bridge() {
        let config = ZenohConfig {
            listen: vec!["tls/127.0.0.1:7447".into()],
            config_file: Some(docs("zenoh-tls.example.json5")),
            ..ZenohConfig::default()
        };
        let z = zenoh_config(&config).unwrap();
        assert_eq!(z.get_json("listen/endpoints").unwrap(), r#"["tls/127.0.0.1:7447"]"#);
        assert_eq!(z.get_json("access_control/enabled").unwrap(), "true");
        assert_eq!(z.get_json("transport/link/tls/enable_mtls").unwrap(), "true");
        assert_eq!(z.get_json("scouting/multicast/enabled").unwrap(), "false");
    }

    #[test]
    fn the_documented_client_file_is_valid_zenoh_configuration() {
        let z = zenoh::Config::from_file(docs("zenoh-tls-client.example.json5")).unwrap();
        assert_eq!(z.get_json("transport/auth/usrpwd/user").unwrap(), r#""operator""#);
    }
}
