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
    for section in ["[loop]", "[inputs]", "[controller]", "[avoidance]", "[robot]", "[ir]", "[realtime]"] {
        assert!(text.contains(section), "{section} missing from:\n{text}");
    }
    assert!(text.contains("k_rho = 1.0") && text.contains("k_beta = -1.0"), "{text}");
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
