//! A record damaged as a robot damages one: a power cut at any byte, items the daemon dropped,
//! a file system that turns read-only under the writer.

use std::collections::HashMap;
use std::path::Path;
use std::time::Duration;

use detour_interface::messages::{DaemonStatus, RECORD_ON};
use detour_testkit::process::{Observer, Sandbox, TestSandbox, exit_code, wait_for};
use serde_json::Value;

use super::{
    BUSY, SmallDisk, config, daemon_recording_into, record_a_run, record_stopped_while_commands_flow, replay,
    segments,
};

/// `detour-sim replay RECORD --json`: its exit code and, when it printed one, its report.
fn try_replay(sandbox: &Sandbox, record: &Path) -> (i32, Option<Value>, String) {
    let output = sandbox.command("detour-sim").arg("replay").arg(record).arg("--json").output().unwrap();
    let report =
        String::from_utf8_lossy(&output.stdout).lines().last().and_then(|l| serde_json::from_str(l).ok());
    (exit_code(output.status), report, String::from_utf8_lossy(&output.stderr).into_owned())
}

/// Each chunk of a finished segment: where it starts and ends, and its `/record/cycle`
/// messages. Read from the segment's summary (its chunk index), not the way the replay reads.
fn chunks(bytes: &[u8]) -> Vec<(u64, u64, usize)> {
    let summary = mcap::Summary::read(bytes).unwrap().expect("a finished segment has a summary");
    summary
        .chunk_indexes
        .iter()
        .map(|index| {
            let cycles = summary.stream_chunk(bytes, index).unwrap().map(Result::unwrap);
            let cycles = cycles.filter(|m| m.channel.topic == "/record/cycle").count();
            (index.chunk_start_offset, index.chunk_start_offset + index.chunk_length, cycles)
        })
        .collect()
}

#[test]
fn a_power_cut_at_any_byte_reads_at_least_up_to_the_last_whole_chunk_and_replays_equal_to_it() {
    let sandbox = Sandbox::new("record-power-cut");
    record_a_run(&sandbox, 300);
    let bytes = std::fs::read(&segments(&sandbox.record_dir())[0]).unwrap();
    let chunks = chunks(&bytes);
    assert!(chunks.len() >= 3, "a run of several seconds ends a chunk every second: {chunks:?}");
    // Every chunk's end and the bytes beside it, and offsets spread over the whole file.
    let mut cuts: Vec<u64> = chunks.iter().flat_map(|&(_, end, _)| [end - 1, end, end + 1]).collect();
    let mut x: u64 = 0x9e37_79b9_7f4a_7c15;
    for _ in 0..40 {
        x = x.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
        cuts.push((x >> 33) % bytes.len() as u64);
    }
    let cut_path = sandbox.root.join("cut.mcap");
    for cut in cuts {
        std::fs::write(&cut_path, &bytes[..cut as usize]).unwrap();
        // The cycles of the chunks wholly before the cut, and of those begun before it: the
        // reader may also take what of the cut chunk still decompresses.
        let whole: usize = chunks.iter().filter(|c| c.1 <= cut).map(|c| c.2).sum();
        let begun: usize = chunks.iter().filter(|c| c.0 < cut).map(|c| c.2).sum();
        let (code, report, stderr) = try_replay(&sandbox, &cut_path);
        if code == 65 {
            assert_eq!(whole, 0, "cut at {cut}: {whole} whole cycles not replayed: {stderr}");
            continue;
        }
        let report = report.unwrap_or_else(|| panic!("cut at {cut}: no report: {stderr}"));
        assert_eq!(code, 0, "cut at {cut}: {report}");
        let run = &report["runs"][0];
        let compared = run["cycles_compared"].as_u64().unwrap() as usize;
        assert!((whole..=begun).contains(&compared), "cut at {cut}: {whole}..={begun} expected: {report}");
        assert_eq!(run["cut_short"], true, "cut at {cut}: {report}");
    }
}

/// Copies the segment `from` to `to` message by message; `keep` sees each message's topic and
/// bytes, may change the bytes, and says whether to keep it.
fn rewrite(from: &Path, to: &Path, mut keep: impl FnMut(&str, &mut Vec<u8>) -> bool) {
    let bytes = std::fs::read(from).unwrap();
    let file = std::io::BufWriter::new(std::fs::File::create(to).unwrap());
    let mut out = mcap::Writer::new(file).unwrap();
    let mut channels: HashMap<u16, u16> = HashMap::new();
    for message in mcap::MessageStream::new(&bytes).unwrap() {
        let m = message.unwrap();
        let c = &m.channel;
        let id = match channels.get(&c.id) {
            Some(&id) => id,
            None => {
                let schema =
                    c.schema.as_ref().map_or(0, |s| out.add_schema(&s.name, &s.encoding, &s.data).unwrap());
                let id = out.add_channel(schema, &c.topic, &c.message_encoding, &c.metadata).unwrap();
                *channels.entry(c.id).or_insert(id)
            }
        };
        let mut data = m.data.into_owned();
        if keep(&c.topic, &mut data) {
            let header = mcap::records::MessageHeader {
                channel_id: id,
                sequence: m.sequence,
                log_time: m.log_time,
                publish_time: m.publish_time,
            };
            out.write_to_known_channel(&header, &data).unwrap();
        }
    }
    out.finish().unwrap();
}

/// The segment `from` as `to` without IR samples 100 to 105 (six items); with `counted`, every
/// status after one of them counts those gone by then in `record_dropped`, as the daemon's do.
fn drop_six_samples(from: &Path, to: &Path, counted: bool) {
    let (mut ir, mut missing) = (0, 0u64);
    let at = std::mem::offset_of!(DaemonStatus, record_dropped);
    rewrite(from, to, |topic, data| match topic {
        "/record/ir" => {
            ir += 1;
            let dropped = (100..106).contains(&ir);
            missing += u64::from(dropped);
            !dropped
        }
        "/record/status" if counted && missing > 0 => {
            let count = u64::from_le_bytes(data[at..at + 8].try_into().unwrap()) + missing;
            data[at..at + 8].copy_from_slice(&count.to_le_bytes());
            true
        }
        _ => true,
    });
}

#[test]
fn a_record_lacking_items_the_daemon_dropped_replays_as_incomplete_not_as_diverged() {
    let sandbox = Sandbox::new("record-dropped");
    record_a_run(&sandbox, 300);
    let segment = segments(&sandbox.record_dir())[0].clone();
    let gap = sandbox.root.join("gap");
    std::fs::create_dir_all(&gap).unwrap();
    let damaged = gap.join(segment.file_name().unwrap());
    drop_six_samples(&segment, &damaged, true);

    let (code, report) = replay(&sandbox, &damaged, &[]);
    assert_eq!(code, 6, "{report}");
    assert_eq!(
        (&report["equal"], &report["incomplete"]),
        (&Value::Bool(true), &Value::Bool(true)),
        "{report}"
    );
    let run = &report["runs"][0];
    // The first status after the gap counts those dropped by then: some or all of the six.
    let dropped = run["incomplete"]["dropped"].as_u64().unwrap();
    assert!((1..=6).contains(&dropped), "{report}");
    let compared = run["cycles_compared"].as_u64().unwrap();
    assert!(compared > 50, "the cycles before the gap are compared: {report}");
    assert_eq!(run["incomplete"]["compared_to_cycle"].as_u64(), Some(compared), "{report}");
    let text = sandbox.command("detour-sim").arg("replay").arg(&damaged).output().unwrap();
    let stdout = String::from_utf8_lossy(&text.stdout);
    assert!(stdout.contains(&format!("record incomplete: {dropped} items dropped at")), "{stdout}");

    // The same gap the daemon did not count: a replay cannot tell it from a divergence.
    drop_six_samples(&segment, &damaged, false);
    let (code, report) = replay(&sandbox, &damaged, &[]);
    assert_eq!(code, 5, "{report}");
}

#[test]
fn a_full_disk_rotates_the_oldest_segment_out_before_it_stops_the_record() {
    let sandbox = Sandbox::new("record-full-rotates");
    let Some(disk) = SmallDisk::mount(sandbox.root.join("small-disk"), "size=512k") else {
        eprintln!("skipped: cannot mount a tmpfs (mount -t tmpfs needs root)");
        return;
    };
    // An earlier run's segment holds most of the disk.
    let old = disk.0.join("detour-0000000000001-1-00000.mcap");
    std::fs::write(&old, vec![0u8; 300 * 1024]).unwrap();
    let daemon = daemon_recording_into(&sandbox, &disk.0, &config(&sandbox, "detourd.toml", BUSY));
    let observer = Observer::new(&sandbox);
    let rotated = wait_for(Duration::from_secs(60), || (!old.exists()).then_some(()));
    assert!(rotated.is_some(), "the full disk rotates the oldest segment out");
    let now = observer.status_where(Duration::from_secs(20), |s| s.cycles > 0).unwrap();
    let later = observer.status_where(Duration::from_secs(20), |s| s.cycles > now.cycles + 500).unwrap();
    assert_eq!(later.record_state, RECORD_ON, "the record goes on");
    assert!(later.record_dropped > 0, "what the full disk lost is counted");
    let output = daemon.stop().unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(exit_code(output.status), 0, "{stderr}");
    assert!(stderr.contains("the disk is full: the oldest segment rotated out"), "{stderr}");
    drop(disk);
}

#[test]
fn a_file_system_turned_read_only_stops_the_record_with_its_reason_while_commands_flow() {
    let sandbox = Sandbox::new("record-read-only");
    let dir = sandbox.root.join("record-ro");
    std::fs::create_dir_all(&dir).unwrap();
    let args = config(&sandbox, "detourd.toml", "[record]\nsegment_s = 1.0\n");
    let daemon = daemon_recording_into(&sandbox, &dir, &args);
    let observer = Observer::new(&sandbox);
    observer.status_where(Duration::from_secs(20), |s| s.cycles > 150).expect("the daemon records");
    // A read-only file system over the directory: the open segment's file is still the one
    // below, the next segment cannot be created.
    let Some(read_only) = SmallDisk::mount(dir.clone(), "ro,size=64k") else {
        eprintln!("skipped: cannot mount a tmpfs (mount -t tmpfs needs root)");
        return;
    };
    // The record stops at the next segment.
    let within = Duration::from_secs(20);
    record_stopped_while_commands_flow(&observer, daemon, within, 300, "Read-only file system");
    // What was written before is whole, and replays equal.
    drop(read_only);
    let (code, report) = replay(&sandbox, &dir, &[]);
    assert_eq!(code, 0, "{report}");
    assert_eq!(report["runs"][0]["cut_short"], false, "{report}");
}
