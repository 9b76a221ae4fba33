//! `detourctl calibrate`: the fit of Eq. (4.15) to a measured table, from the command line.

use std::process::Command;

fn detourctl() -> Command {
    Command::new(env!("CARGO_BIN_EXE_detourctl"))
}

#[test]
fn calibrate_fits_table_4_2_and_prints_the_ir_section() {
    let table = concat!(env!("CARGO_MANIFEST_DIR"), "/../../shared/core/data/table_4_2.csv");
    let plot = std::env::temp_dir().join(format!("detourctl-fit-{}.svg", std::process::id()));
    let output = detourctl().arg("calibrate").arg(table).arg("--plot").arg(&plot).output().unwrap();
    assert!(output.status.success(), "{}", String::from_utf8_lossy(&output.stderr));
    let text = String::from_utf8(output.stdout).unwrap();
    assert!(text.contains("log-linear") && text.contains("Levenberg-Marquardt"), "{text}");
    assert!(text.contains("RMS 5.28 mm") && text.contains("RMS 2.70 mm"), "{text}");
    // The printed section is valid configuration, and it is the default calibration.
    let section = &text[text.find("[ir]").expect("an [ir] section")..];
    let config = detour_control::config::DaemonConfig::parse(section, "printed").unwrap();
    assert!((config.ir.c1 - detour_core::ir_calibration::DEFAULT_C1).abs() < 1e-12);
    let svg = std::fs::read_to_string(&plot).unwrap();
    std::fs::remove_file(&plot).unwrap();
    assert!(svg.starts_with("<svg") && svg.contains("Levenberg"));
}

#[test]
fn calibrate_names_the_bad_line_and_exits_65() {
    let dir = std::env::temp_dir().join(format!("detourctl-cal-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let cases = [
        ("v_raw,d_m\n3106,0.03\n", "a fit of c1 and c2 needs at least 3"),
        ("v_raw,d_m\n3106,0.03\n2727,-0.04\n1622,0.07\n", "line 3"),
        ("v_raw,d_m\n-5,0.03\n2727,0.04\n1622,0.07\n", "line 2"),
        ("v_raw,d_m\n3106,0.03\n2727;0.04\n1622,0.07\n", "line 3"),
    ];
    for (i, (text, expected)) in cases.iter().enumerate() {
        let path = dir.join(format!("t{i}.csv"));
        std::fs::write(&path, text).unwrap();
        let output = detourctl().arg("calibrate").arg(&path).output().unwrap();
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert_eq!(output.status.code(), Some(65), "{stderr}");
        assert!(stderr.contains(expected), "expected {expected:?} in {stderr}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
