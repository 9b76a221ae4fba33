//! `detour-bench --short` produces every figure with its baseline. No thresholds: figures
//! depend on the machine; this proves the harness.

use std::time::Duration;

use detour_testkit::process::{exit_code, take_charge};

#[test]
fn the_short_benchmark_produces_every_figure_and_its_baseline() {
    // Removed however the test ends.
    let scratch = tempfile::Builder::new().prefix("detour-bench-").tempdir().unwrap();
    let out = scratch.path().join("out");
    let mut command = std::process::Command::new(detour_testkit::process::binary("detour-bench"));
    command.args(["--short", "--json", "--out"]).arg(&out).stdout(std::process::Stdio::piped());
    let output = take_charge(command.spawn().unwrap()).wait_with_timeout(Duration::from_secs(300)).unwrap();
    assert_eq!(exit_code(output.status), 0, "{}", String::from_utf8_lossy(&output.stderr));
    let results = detour_testkit::process::last_json_line(&output);
    let figures = results["figures"].as_array().unwrap();
    for section in ["compute", "ipc", "loop", "period", "e2e"] {
        assert!(figures.iter().any(|f| f["section"] == section), "no {section} figure");
    }
    for f in figures {
        assert!(f["value"]["count"].as_u64().unwrap() > 0, "empty figure {}", f["name"]);
        if let Some(b) = f["baseline"].as_object() {
            assert!(b["value"]["count"].as_u64().unwrap() > 0, "empty baseline of {}", f["name"]);
        }
    }
    let baselines = |section: &str| {
        figures.iter().filter(|f| f["section"] == section && f["baseline"].is_object()).count()
    };
    assert_eq!(baselines("ipc"), 3, "iceoryx2 against the socket: polling, blocking, ping-pong");
    // `step` along the clutter sweep's runs, for both strategies, beside the same calls on warm
    // caches; the guarded strategy's memory fills, the handout's has none.
    for (strategy, remembers) in [("guarded", true), ("handout", false)] {
        let along = figures
            .iter()
            .find(|f| f["name"].as_str().unwrap().ends_with(&format!("clutter-sweep runs, {strategy}")))
            .unwrap_or_else(|| panic!("no compute figure along the clutter sweep for {strategy}"));
        assert!(along["baseline"]["name"].as_str().unwrap().contains("warm caches"));
        let most = along["extra"]["remembered_points"]["max"].as_f64().unwrap();
        assert_eq!(most > 0.0, remembers, "{strategy} remembered at most {most} points");
    }
    // The floor of shared memory on this machine, beside the ping-pong it explains.
    let ipc = |name: &str| {
        figures
            .iter()
            .find(|f| f["section"] == "ipc" && f["name"].as_str().unwrap().starts_with(name))
            .unwrap_or_else(|| panic!("no ipc figure {name}"))
    };
    let floor = ipc("IPC floor");
    assert!(floor["baseline"].is_null(), "the floor is a reference, not a comparison");
    assert!(floor["extra"]["iceoryx2_over_floor_p50"].as_f64().unwrap() > 0.0);
    assert!(floor["extra"]["socket_over_floor_p50"].as_f64().unwrap() > 0.0);
    let ping_pong = ipc("IPC ping-pong");
    for transport in ["iceoryx2", "socket"] {
        assert!(
            ping_pong["extra"]["batch_half_mean_ns"][transport].as_f64().unwrap() > 0.0,
            "upstream's figure (round trips timed together) for {transport}"
        );
    }
    let e2e = |mode: &str| {
        figures
            .iter()
            .filter(|f| f["section"] == "e2e" && f["name"].as_str().unwrap().ends_with(mode))
            .count()
    };
    assert!(
        e2e("phase-locked") >= 2 && e2e("free") >= 2 && e2e("wake-on-sample") >= 2,
        "free, locked and woken at 100 Hz and 1 kHz"
    );
    // Every loop figure has a baseline, installed or not: cyclictest, or the built-in sleep loop.
    let loops: Vec<_> = figures.iter().filter(|f| f["section"] == "loop").collect();
    assert!(loops.len() >= 3, "the loop at every rate");
    assert_eq!(baselines("loop"), loops.len(), "a baseline beside the loop at every rate and policy");
    let cyclictest_installed = results["machine"]["cyclictest"].is_string();
    for f in loops {
        let name = f["baseline"]["name"].as_str().unwrap();
        match cyclictest_installed {
            true => assert!(name.contains("cyclictest latency") || f["note"].is_string(), "{name}"),
            false => assert!(name.contains("bare clock_nanosleep loop"), "{name}"),
        }
    }
    // Idle, polled and notifying at 100 Hz, 1 kHz and 2 kHz; 2, 4 and 8 notified daemons at 100 Hz.
    let cost = results["cost"].as_array().unwrap();
    assert_eq!(cost.len(), 12);
    for rate in [100.0, 1000.0, 2000.0] {
        for feed in ["idle", "polled", "notifying"] {
            assert!(
                cost.iter()
                    .any(|c| c["rate_hz"] == rate && c["feed"] == feed && c["cycles"].as_u64() > Some(0)),
                "no {feed} row of cycles at {rate} Hz"
            );
        }
    }
    assert!(!results["machine"]["cpu_model"].as_str().unwrap().is_empty());
    for svg in ["bench-compute.svg", "bench-ipc.svg", "bench-loop.svg", "bench-e2e.svg", "bench-period.svg"] {
        let text = std::fs::read_to_string(out.join(svg)).unwrap();
        assert!(text.starts_with("<svg"), "{svg}");
    }
    for svg in ["bench-compute.svg", "bench-ipc.svg", "bench-loop.svg"] {
        assert!(
            std::fs::read_to_string(out.join(svg)).unwrap().contains("(baseline)"),
            "{svg} shows no baseline"
        );
    }
}
