//! The `detour-bridge` command line, without a network: the shipped example configuration is
//! valid. (An integration test in this package also makes `cargo test` build the binary that
//! the end-to-end tests in `tests/` start.)

use std::process::Command;

#[test]
fn check_config_accepts_the_shipped_example() {
    let example = concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/detour-bridge.example.toml");
    let output = Command::new(env!("CARGO_BIN_EXE_detour-bridge"))
        .args(["--check-config", "--config", example])
        .output()
        .unwrap();
    assert!(output.status.success(), "{}", String::from_utf8_lossy(&output.stderr));
}
