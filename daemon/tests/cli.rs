//! The `detourd` command line: configuration checks that need no IPC.

use std::process::Command;

fn detourd() -> Command {
    Command::new(env!("CARGO_BIN_EXE_detourd"))
}

#[test]
fn check_config_accepts_the_shipped_example() {
    let example = concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/detourd.example.toml");
    let output = detourd().args(["--check-config", "--config", example]).output().unwrap();
    assert!(output.status.success(), "{}", String::from_utf8_lossy(&output.stderr));
}

#[test]
fn print_config_prints_every_section_with_the_defaults() {
    let output = detourd().arg("--print-config").output().unwrap();
    assert!(output.status.success());
    let text = String::from_utf8(output.stdout).unwrap();
    for section in
        ["[loop]", "[inputs]", "[controller]", "[avoidance]", "[robot]", "[ir]", "[realtime]", "[monitor]"]
    {
        assert!(text.contains(section), "{section} missing from:\n{text}");
    }
    assert!(text.contains("k_rho = 1.0") && text.contains("k_beta = -1.0"), "{text}");
}

/// The shipped example is the configuration's reference: every key `--print-config` prints is
/// there, in its section, with the default as its value (commented out where the default is
/// derived), and it lists nothing else but the keys that have no default.
#[test]
fn the_shipped_example_lists_every_key_print_config_prints_with_its_default() {
    const WITHOUT_DEFAULT: [&str; 7] = [
        "loop.deadline_ms",
        "ipc.namespace",
        "ipc.root_path",
        "ipc.prefix",
        "goal.x",
        "goal.y",
        "robot.max_wheel_accel_rad_s2",
    ];
    let output = detourd().arg("--print-config").output().unwrap();
    let printed = keys(&toml::from_str(&String::from_utf8(output.stdout).unwrap()).unwrap());
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/detourd.example.toml"))
        .unwrap();
    let set = keys(&toml::from_str(&text).unwrap());
    let (mut section, mut commented) = (String::new(), Vec::new());
    for line in text.lines() {
        let uncommented = line.trim_start_matches(['#', ' ']);
        if let Some((name, _)) = uncommented.strip_prefix('[').and_then(|rest| rest.split_once(']')) {
            section = name.to_owned();
        } else if let Some((key, _)) = uncommented.split_once(" =")
            && line.starts_with('#')
            && key.chars().all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_')
        {
            commented.push(format!("{section}.{key}"));
        }
    }
    for (key, default) in &printed {
        match set.iter().find(|(k, _)| k == key) {
            Some((_, value)) => assert_eq!(value, default, "{key} in docs/detourd.example.toml"),
            None => assert!(commented.contains(key), "docs/detourd.example.toml lacks {key}"),
        }
    }
    for key in set.iter().map(|(k, _)| k).chain(&commented) {
        assert!(
            printed.iter().any(|(k, _)| k == key) || WITHOUT_DEFAULT.contains(&key.as_str()),
            "docs/detourd.example.toml lists {key}, which the configuration does not have"
        );
    }
}

/// Every key of `table` by its dotted path, with its value.
fn keys(table: &toml::Table) -> Vec<(String, toml::Value)> {
    let mut keys = Vec::new();
    let mut pending = vec![(String::new(), table)];
    while let Some((prefix, table)) = pending.pop() {
        for (name, value) in table {
            let path = if prefix.is_empty() { name.clone() } else { format!("{prefix}.{name}") };
            match value {
                toml::Value::Table(inner) => pending.push((path, inner)),
                _ => keys.push((path, value.clone())),
            }
        }
    }
    keys
}

#[test]
fn an_unknown_key_exits_78_and_names_it() {
    let dir = std::env::temp_dir().join(format!("detourd-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("unknown.toml");
    std::fs::write(&path, "[loop]\nrate = 100\n").unwrap();
    let output = detourd().arg("--check-config").arg("--config").arg(&path).output().unwrap();
    std::fs::remove_dir_all(&dir).unwrap();
    assert_eq!(output.status.code(), Some(78));
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(stderr.contains("loop.rate") && stderr.contains("unknown field"), "{stderr}");
}

#[test]
fn a_missing_config_file_exits_78() {
    let output =
        detourd().args(["--check-config", "--config", "/nonexistent/detourd.toml"]).output().unwrap();
    assert_eq!(output.status.code(), Some(78));
    assert!(String::from_utf8_lossy(&output.stderr).contains("cannot read config file"));
}

#[test]
fn every_kind_of_bad_configuration_exits_78_naming_the_key() {
    let long_root = format!("[ipc]\nroot_path = \"/{}\"\n", "r".repeat(5000));
    let long_prefix = format!("[ipc]\nprefix = \"{}\"\n", "p".repeat(300));
    let cases = [
        ("malformed TOML", "[loop\nrate_hz = 100.0\n", "loop"),
        ("unknown key", "[controller]\nk_gamma = 1.0\n", "controller.k_gamma"),
        ("unknown section", "[controler]\nk_rho = 1.0\n", "controler"),
        ("wrong type", "[loop]\nrate_hz = \"fast\"\n", "loop.rate_hz"),
        ("k_rho not positive", "[controller]\nk_rho = 0.0\n", "controller.k_rho"),
        ("k_beta not negative", "[controller]\nk_beta = 0.5\n", "controller.k_beta"),
        ("k_alpha below the bound", "[controller]\nk_alpha = 2.0\n", "controller.k_alpha"),
        ("zero period", "[loop]\nrate_hz = 0.0\n", "loop.rate_hz"),
        ("negative period", "[loop]\nrate_hz = -100.0\n", "loop.rate_hz"),
        (
            "deadline longer than the period",
            "[loop]\nrate_hz = 100.0\ndeadline_ms = 15.0\n",
            "loop.deadline_ms",
        ),
        ("negative timeout", "[inputs]\nir_timeout_ms = -1.0\n", "inputs.ir_timeout_ms"),
        ("bad fifo priority", "[realtime]\npolicy = \"fifo\"\npriority = 0\n", "realtime.priority"),
        (
            "exit before hold",
            "[monitor]\nhold_after_misses = 10\nexit_after_misses = 3\n",
            "monitor.exit_after_misses",
        ),
        ("a goal beyond 10 km", "[goal]\nx = 1e300\ny = 1e300\n", "goal.x"),
        ("a huge gain", "[controller]\nk_rho = 1e300\nk_alpha = 1e300\n", "controller.k_rho"),
        (
            "timer slack that never wakes",
            "[realtime]\ntimer_slack_ns = 18446744073709551615\n",
            "realtime.timer_slack_ns",
        ),
        (
            "prefault beyond the stack limit",
            "[realtime]\nprefault_stack_kib = 1048576\n",
            "realtime.prefault_stack_kib",
        ),
        (
            "a timeout that disables the fail-safe",
            "[inputs]\nir_timeout_ms = 1e300\n",
            "inputs.ir_timeout_ms",
        ),
        ("a timeout nothing can meet", "[inputs]\npose_timeout_ms = 1e-300\n", "inputs.pose_timeout_ms"),
        ("no status ever", "[loop]\nstatus_rate_hz = 1e-300\n", "loop.status_rate_hz"),
        ("a deadline no cycle meets", "[loop]\ndeadline_ms = 1e-12\n", "loop.deadline_ms"),
        ("a 5000-byte root path", long_root.as_str(), "ipc.root_path"),
        ("a 300-byte prefix", long_prefix.as_str(), "ipc.prefix"),
        ("a CPU id this process cannot use", "[realtime]\ncpu_affinity = [1023]\n", "realtime.cpu_affinity"),
    ];
    let dir = std::env::temp_dir().join(format!("detourd-cases-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for (i, (case, text, key)) in cases.iter().enumerate() {
        let path = dir.join(format!("case{i}.toml"));
        std::fs::write(&path, text).unwrap();
        let output = detourd().arg("--check-config").arg("--config").arg(&path).output().unwrap();
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert_eq!(output.status.code(), Some(78), "{case}: {stderr}");
        assert!(stderr.contains(&format!("`{key}`")), "{case}: expected `{key}` in: {stderr}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_malformed_file_names_the_line_and_column() {
    let dir = std::env::temp_dir().join(format!("detourd-syntax-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("syntax.toml");
    std::fs::write(&path, "[loop]\nrate_hz = 100.0\nstatus_rate_hz = = 3\n").unwrap();
    let output = detourd().arg("--check-config").arg("--config").arg(&path).output().unwrap();
    std::fs::remove_dir_all(&dir).unwrap();
    assert_eq!(output.status.code(), Some(78));
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(stderr.contains("line 3, column 18") && stderr.contains("`loop.status_rate_hz`"), "{stderr}");
}

#[test]
fn a_config_that_is_no_file_is_refused_without_reading_it_all() {
    let output = detourd().args(["--check-config", "--config", "/dev/zero"]).output().unwrap();
    assert_eq!(output.status.code(), Some(78));
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(stderr.contains("larger than") && stderr.contains("/dev/zero"), "{stderr}");
}

#[test]
fn overlong_ipc_overrides_in_the_environment_exit_78_naming_the_variable() {
    let long_root = format!("/{}", "r".repeat(5000));
    let long_prefix = "p".repeat(300);
    for (variable, value) in
        [("DETOUR_IPC_ROOT", long_root.as_str()), ("DETOUR_IPC_PREFIX", long_prefix.as_str())]
    {
        for args in [&["--check-config"][..], &["--namespace", "env-check"][..]] {
            let output = detourd().args(args).env(variable, value).output().unwrap();
            let stderr = String::from_utf8_lossy(&output.stderr);
            assert_eq!(output.status.code(), Some(78), "{variable} {args:?}: {stderr}");
            assert!(stderr.contains(&format!("`{variable}`")), "{variable} {args:?}: {stderr}");
        }
    }
}
