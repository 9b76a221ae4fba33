//! A scenario or sweep file the simulator refuses: exit 78, naming the key.

use std::process::Command;

fn refused(args: &[&str], file: &str, text: &str) -> String {
    let dir = std::env::temp_dir().join(format!("detour-sim-config-{}-{file}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(file);
    std::fs::write(&path, text).unwrap();
    let mut command = Command::new(env!("CARGO_BIN_EXE_detour-sim"));
    let output = command.args(args).arg(&path).arg("--out").arg(dir.join("out")).output().unwrap();
    std::fs::remove_dir_all(&dir).unwrap();
    assert_eq!(output.status.code(), Some(78), "{output:?}");
    String::from_utf8(output.stderr).unwrap()
}

#[test]
fn a_moving_obstacle_too_fast_exits_78_naming_its_key() {
    let scenario = "name = 'x'\n[start]\nx = 0.0\ny = 0.0\n[goal]\nx = 1.0\ny = 1.0\n\
                    [[obstacles]]\nshape = 'circle'\nx = 0.5\ny = 0.0\nradius = 0.08\n\
                    [obstacles.motion]\nwaypoints = [[0.5, 1.0]]\nspeed_m_s = 5.0\n";
    // `run` takes no --out: the scenario is refused before the arguments matter.
    let mut command = Command::new(env!("CARGO_BIN_EXE_detour-sim"));
    let path = std::env::temp_dir().join(format!("detour-sim-fast-{}.toml", std::process::id()));
    std::fs::write(&path, scenario).unwrap();
    let output = command.arg("run").arg(&path).arg("--in-process").output().unwrap();
    std::fs::remove_file(&path).unwrap();
    assert_eq!(output.status.code(), Some(78), "{output:?}");
    let stderr = String::from_utf8(output.stderr).unwrap();
    assert!(stderr.contains("`obstacles[0].motion.speed_m_s`"), "{stderr}");
}

#[test]
fn a_sweep_file_with_a_bad_fault_kind_exits_78_naming_its_key() {
    let stderr = refused(&["sweep", "--runs", "1", "--sweep"], "bad.toml", "sensor_faults = [\"melted\"]\n");
    assert!(stderr.contains("`sensor_faults`") && stderr.contains("melted"), "{stderr}");
    let stderr = refused(&["sweep", "--runs", "1", "--sweep"], "bad2.toml", "wheel_slip = [0.0, 0.9]\n");
    assert!(stderr.contains("`wheel_slip`"), "{stderr}");
}
