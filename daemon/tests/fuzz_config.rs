//! The configuration parser never panics, whatever the file holds.

use detour_control::config::DaemonConfig;
use proptest::prelude::*;

/// TOML-looking text: known section and key names, random values and junk.
fn toml_like() -> impl Strategy<Value = String> {
    let section = prop::sample::select(vec![
        "[loop]",
        "[inputs]",
        "[goal]",
        "[ipc]",
        "[realtime]",
        "[controller]",
        "[avoidance]",
        "[robot]",
        "[ir]",
        "[[loop]]",
        "[",
    ]);
    let key = prop::sample::select(vec![
        "rate_hz",
        "deadline_ms",
        "status_rate_hz",
        "k_rho",
        "k_alpha",
        "k_beta",
        "d_min_m",
        "d_free_m",
        "x",
        "y",
        "policy",
        "priority",
        "cpu_affinity",
        "wheel_angles_rad",
        "c1",
        "namespace",
        "prefix",
        "root_path",
        "bogus",
    ]);
    let value = prop_oneof![
        any::<f64>().prop_map(|v| format!("{v:?}")),
        any::<i64>().prop_map(|v| v.to_string()),
        "\"[a-z/]{0,8}\"".prop_map(|s| s),
        Just("[1.0, 2.0, 3.0]".to_owned()),
        Just("nan".to_owned()),
        Just("-inf".to_owned()),
        Just("true".to_owned()),
        "\\PC{0,6}",
    ];
    let line = prop_oneof![
        section.prop_map(str::to_owned),
        (key, value).prop_map(|(k, v)| format!("{k} = {v}")),
        "\\PC{0,12}"
    ];
    prop::collection::vec(line, 0..12).prop_map(|lines| lines.join("\n"))
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(5000))]
    #[test]
    fn parsing_any_toml_like_text_returns_ok_or_a_named_error(text in toml_like()) {
        if let Err(e) = DaemonConfig::parse(&text, "fuzz") {
            prop_assert!(!e.to_string().is_empty());
        }
    }

    #[test]
    fn parsing_arbitrary_bytes_never_panics(bytes in prop::collection::vec(any::<u8>(), 0..256)) {
        let _ = DaemonConfig::parse(&String::from_utf8_lossy(&bytes), "fuzz");
    }
}
