//! `detour-bench`: how fast each stage is, every figure beside its baseline, in one run.
//!
//! 1. compute time of the core's `step` ([`compute`]);
//! 2. IPC one-way latency, iceoryx2 against a Unix datagram socket ([`ipc_latency`]), and
//!    the same as iceoryx2's own benchmark measures it, round trip / 2 ([`ipc_pingpong`]),
//!    and the floor of any shared-memory transport here, one cache line ([`ipc_floor`]);
//! 3. timing of the real daemon loop, free and phase-locked, against cyclictest, or a built-in
//!    bare sleep loop where cyclictest is not installed ([`loop_timing`], [`sleep_loop`]);
//! 4. end-to-end sensor-to-actuator latency, free, phase-locked and woken by samples, and
//!    5. cost as work grows ([`daemons`]);
//! 6. the record's cost: the loop thread's time per cycle recording and not ([`record_cost`]),
//!    the daemon's writer CPU and the record's bytes per hour ([`daemons::record_cost`]).
//!
//! `--only` picks stages ([`Stage`]).

pub mod compute;
pub mod daemons;
pub mod ipc_floor;
pub mod ipc_latency;
pub mod ipc_pingpong;
pub mod loop_timing;
pub mod machine;
pub mod plot;
pub mod record_cost;
pub mod round_trip;
pub mod sleep_loop;
pub mod stats;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::atomic::{AtomicBool, Ordering};

use detour_core::avoidance::Strategy;
use serde::Serialize;

use machine::Machine;
use stats::{Distribution, PERCENTILES, human};

/// How a figure compares with its baseline.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Ratio {
    /// Baseline ÷ value: how many times faster than the baseline (IPC).
    BaselineOverValue,
    /// Value ÷ baseline: how far above what the baseline achieves (loop, compute).
    ValueOverBaseline,
}

#[derive(Debug, Clone, Serialize)]
pub struct Baseline {
    pub name: String,
    pub value: Distribution,
    pub ratio: Ratio,
    /// The ratio at each of min, p50, p90, p99, p99.9, max.
    pub ratios: Vec<f64>,
}

/// What a figure measured beside its distribution, one kind per family of figures (serialised
/// as the kind's own object; `{}` for none).
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(untagged)]
pub enum Extra {
    None(NoExtra),
    Clutter(compute::ClutterExtra),
    PingPong(ipc_pingpong::PingPongExtra),
    Floor(ipc_pingpong::FloorExtra),
    Loop(loop_timing::LoopExtra),
    FreeEndToEnd(daemons::FreeExtra),
    LockedEndToEnd(daemons::LockedExtra),
}

/// No extra measurement: `{}`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct NoExtra {}

macro_rules! extra_from {
    ($($variant:ident($kind:ty)),*) => {
        $(impl From<$kind> for Extra {
            fn from(extra: $kind) -> Self {
                Extra::$variant(extra)
            }
        })*
    };
}
extra_from!(
    Clutter(compute::ClutterExtra),
    PingPong(ipc_pingpong::PingPongExtra),
    Floor(ipc_pingpong::FloorExtra),
    Loop(loop_timing::LoopExtra),
    FreeEndToEnd(daemons::FreeExtra),
    LockedEndToEnd(daemons::LockedExtra)
);

/// One measured distribution, its settings, and its baseline where one exists.
#[derive(Debug, Clone, Serialize)]
pub struct Figure {
    pub section: &'static str,
    pub name: String,
    pub settings: String,
    pub value: Distribution,
    pub baseline: Option<Baseline>,
    pub extra: Extra,
    pub note: Option<String>,
}

impl Figure {
    pub fn new(
        section: &'static str,
        name: impl Into<String>,
        settings: impl Into<String>,
        value: Distribution,
    ) -> Self {
        Self {
            section,
            name: name.into(),
            settings: settings.into(),
            value,
            baseline: None,
            extra: Extra::None(NoExtra {}),
            note: None,
        }
    }

    pub fn with_baseline(mut self, name: &str, value: Distribution, ratio: Ratio) -> Self {
        let ratios = PERCENTILES
            .iter()
            .map(|(_, pick)| {
                let (v, b) = (pick(&self.value), pick(&value));
                match ratio {
                    Ratio::BaselineOverValue => b / v,
                    Ratio::ValueOverBaseline => v / b,
                }
            })
            .collect();
        self.baseline = Some(Baseline { name: name.to_owned(), value, ratio, ratios });
        self
    }

    pub fn with_extra(mut self, extra: impl Into<Extra>) -> Self {
        self.extra = extra.into();
        self
    }

    pub fn with_note(mut self, note: String) -> Self {
        self.note = Some(note);
        self
    }
}

pub use detour_link::sandbox::Sandbox;

/// A command for `detourd` or `detour-bench` next to this binary, inside `sandbox`.
pub fn sibling(sandbox: &Sandbox, binary: &str) -> Command {
    let exe = std::env::current_exe().expect("the benchmark knows its own path");
    let mut c = Command::new(exe.with_file_name(binary));
    sandbox.apply(&mut c);
    c
}

/// The stages of a run, in order; `detour-bench --only` picks some.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Stage {
    Compute,
    Ipc,
    Loop,
    E2e,
    Cost,
    Record,
}

impl Stage {
    /// Every stage, in the order a run takes them.
    pub const ALL: [Stage; 6] =
        [Stage::Compute, Stage::Ipc, Stage::Loop, Stage::E2e, Stage::Cost, Stage::Record];
}

/// Sample counts and durations of a run.
#[derive(Debug, Clone, Serialize)]
pub struct Plan {
    pub short: bool,
    /// The stages to run (all by default).
    pub stages: Vec<Stage>,
    pub compute_samples: usize,
    /// Runs of the clutter sweep that `step` is timed along, for each strategy.
    pub compute_sweep_runs: usize,
    pub ipc_samples: usize,
    pub loop_seconds: f64,
    pub e2e_seconds: f64,
    /// How long a locked or woken end-to-end run settles before its latencies count, s (plus
    /// 200 periods; the lock slews 1 % of a period per cycle).
    pub e2e_settle_seconds: f64,
    pub cost_seconds: f64,
    /// How long each rate of the record's cost runs, s.
    pub record_seconds: f64,
}

impl Plan {
    pub fn new(short: bool, stages: Vec<Stage>) -> Self {
        if short {
            Self {
                short,
                stages,
                compute_samples: 20_000,
                compute_sweep_runs: 3,
                ipc_samples: 2_000,
                loop_seconds: 0.5,
                e2e_seconds: 1.0,
                e2e_settle_seconds: 0.5,
                cost_seconds: 1.0,
                record_seconds: 1.0,
            }
        } else {
            Self {
                short,
                stages,
                compute_samples: 1_000_000,
                compute_sweep_runs: 100,
                ipc_samples: 50_000,
                loop_seconds: 30.0,
                e2e_seconds: 20.0,
                e2e_settle_seconds: 3.0,
                cost_seconds: 10.0,
                record_seconds: 20.0,
            }
        }
    }
}

/// Everything a run produced.
#[derive(Debug, Clone, Serialize)]
pub struct Results {
    pub machine: Machine,
    pub plan: Plan,
    pub command: String,
    pub figures: Vec<Figure>,
    pub cost: Vec<daemons::Cost>,
    pub record: Vec<daemons::RecordCost>,
}

/// Runs every benchmark, logging progress to stderr. Returns `None` when `stop` was set
/// (SIGINT/SIGTERM): every stage stops at its next sample, and children are stopped and reaped.
pub fn run(plan: Plan, stop: &AtomicBool) -> Option<Results> {
    let stopped = || stop.load(Ordering::Relaxed);
    let machine = Machine::probe();
    eprintln!("bench: {}", machine.describe());
    let sandbox = Sandbox::new("bench");
    let mut figures = Vec::new();
    let runs = |stage| plan.stages.contains(&stage);
    if runs(Stage::Compute) {
        eprintln!("bench: 1/6 compute time of step");
        figures.extend(compute::measure(plan.compute_samples));
        for strategy in [Strategy::Guarded, Strategy::Handout] {
            figures.push(compute::along_clutter_sweep(plan.compute_sweep_runs, strategy));
        }
    }
    if runs(Stage::Ipc) {
        eprintln!("bench: 2/6 IPC latency");
        figures.extend(ipc_latency::measure(&sandbox, plan.ipc_samples, stop));
    }
    if runs(Stage::Loop) {
        eprintln!(
            "bench: 3/6 loop timing against {}",
            if machine.cyclictest.is_some() {
                "cyclictest"
            } else {
                "a bare clock_nanosleep loop (cyclictest not installed)"
            }
        );
        let rates: Vec<(f64, u64)> =
            [100.0, 1000.0, 2000.0].iter().map(|&r| (r, ((r * plan.loop_seconds) as u64).max(50))).collect();
        figures.extend(loop_timing::measure(
            &rates,
            machine.sched_fifo_permitted,
            machine.cyclictest.is_some(),
            stop,
        ));
    }
    if runs(Stage::E2e) {
        eprintln!("bench: 4/6 end-to-end latency");
        let fifo = if machine.sched_fifo_permitted { vec![false, true] } else { vec![false] };
        for rate in [100.0, 1000.0] {
            for &fifo in &fifo {
                use daemons::Sync::{Free, Locked, Notified, Wake};
                for sync in [Free, Locked, Wake, Notified] {
                    figures.push(daemons::end_to_end(&sandbox, rate, sync, fifo, &plan, stop));
                }
            }
        }
    }
    let mut cost = Vec::new();
    if runs(Stage::Cost) {
        eprintln!("bench: 5/6 cost as work grows");
        use daemons::Feed::{Idle, Notifying, Polled};
        let rows = [(100.0, 1), (1000.0, 1), (2000.0, 1)]
            .into_iter()
            .flat_map(|(rate, n)| [Idle, Polled, Notifying].map(|feed| (rate, n, feed)));
        for (rate, n, feed) in
            rows.chain([(100.0, 2, Notifying), (100.0, 4, Notifying), (100.0, 8, Notifying)])
        {
            cost.push(daemons::cost(&sandbox, rate, n, feed, plan.cost_seconds, stop));
        }
    }
    let mut record = Vec::new();
    if runs(Stage::Record) {
        eprintln!("bench: 6/6 the record's cost");
        let copies = ((1000.0 * plan.record_seconds) as u64).max(50);
        figures.push(record_cost::copies_figure(copies, &sandbox.root.join("copies-record")));
        for rate in [100.0, 1000.0] {
            let cycles = ((rate * plan.record_seconds) as u64).max(50);
            figures.push(record_cost::loop_figure(rate, cycles, &sandbox.root.join("loop-record"), stop));
            record.push(daemons::record_cost(&sandbox, rate, plan.record_seconds, stop));
        }
    }
    if stopped() {
        return None;
    }
    let command = std::env::args().collect::<Vec<_>>().join(" ");
    Some(Results { machine, plan, command, figures, cost, record })
}

/// The results as a text table.
pub fn table(r: &Results) -> String {
    let mut out =
        format!("machine: {}\nmode: {}\n", r.machine.describe(), if r.plan.short { "short" } else { "full" });
    let header: Vec<&str> = PERCENTILES.iter().map(|(n, _)| *n).collect();
    let mut section = "";
    let mut figures: Vec<&Figure> = r.figures.iter().collect();
    let order = ["compute", "ipc", "loop", "period", "e2e", "record"];
    figures.sort_by_key(|f| order.iter().position(|s| *s == f.section)); // stable: keeps run order within
    for f in figures {
        if f.section != section {
            section = f.section;
            out += &format!(
                "\n{:<44} {:>8} {}\n",
                section,
                "n",
                header.iter().map(|h| format!("{h:>11}")).collect::<String>()
            );
        }
        let row = |name: &str, d: &Distribution| {
            format!(
                "{name:<44} {:>8} {}\n",
                d.count,
                PERCENTILES.iter().map(|(_, p)| format!("{:>11}", human(p(d)))).collect::<String>()
            )
        };
        out += &row(&f.name, &f.value);
        if let Some(b) = &f.baseline {
            out += &row(&format!("  baseline: {}", b.name), &b.value);
            let label = match b.ratio {
                Ratio::BaselineOverValue => "  ratio baseline/value",
                Ratio::ValueOverBaseline => "  ratio value/baseline",
            };
            out += &format!(
                "{label:<44} {:>8} {}\n",
                "",
                b.ratios.iter().map(|x| format!("{x:>11.2}")).collect::<String>()
            );
        }
        out += &format!("  settings: {}\n", f.settings);
        if !matches!(f.extra, Extra::None(_)) {
            out += &format!("  {}\n", serde_json::to_string(&f.extra).expect("extras serialise"));
        }
        if let Some(note) = &f.note {
            out += &format!("  note: {note}\n");
        }
    }
    out += &format!(
        "\ncost\n{:>10} {:>8} {:>10} {:>16} {:>12} {:>14} {:>16}\n",
        "rate Hz", "daemons", "driver", "CPU ns/cycle", "CPU % total", "RSS/daemon", "deadline misses"
    );
    for c in &r.cost {
        out += &format!(
            "{:>10} {:>8} {:>10} {:>16.0} {:>12.2} {:>11.1} MiB {:>16}\n",
            c.rate_hz,
            c.daemons,
            format!("{:?}", c.feed).to_lowercase(),
            c.cpu_ns_per_cycle,
            c.cpu_percent_total,
            c.rss_bytes_per_daemon as f64 / (1024.0 * 1024.0),
            c.deadline_misses
        );
    }
    out += &format!(
        "\nrecord (the real daemon, fed at min(rate, 100 Hz))\n{:>10} {:>18} {:>16} {:>14} {:>14}\n",
        "rate Hz", "writer CPU %", "CPU ns/cycle", "MiB/hour", "items dropped"
    );
    for r in &r.record {
        out += &format!(
            "{:>10} {:>18.3} {:>16.0} {:>14.1} {:>14}\n",
            r.rate_hz,
            r.writer_cpu_percent,
            r.cpu_ns_per_cycle,
            r.bytes_per_hour / (1024.0 * 1024.0),
            r.items_dropped
        );
    }
    out
}

/// Why the results could not be written.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    #[error("cannot write {path}: {source}; choose a writable directory with --out")]
    Write { path: PathBuf, source: std::io::Error },
    #[error(transparent)]
    Plot(#[from] plot::PlotError),
}

/// Writes `bench.json` and one SVG per section into `out_dir`.
pub fn write_outputs(r: &Results, out_dir: &Path) -> Result<Vec<PathBuf>, OutputError> {
    let write_error = |path: &Path| {
        let path = path.to_path_buf();
        move |source| OutputError::Write { path, source }
    };
    std::fs::create_dir_all(out_dir).map_err(write_error(out_dir))?;
    let json_path = out_dir.join("bench.json");
    std::fs::write(&json_path, serde_json::to_string_pretty(r).expect("results serialise"))
        .map_err(write_error(&json_path))?;
    let mut written = vec![json_path];
    for section in ["compute", "ipc", "loop", "period", "e2e", "record"] {
        let figures: Vec<&Figure> = r.figures.iter().filter(|f| f.section == section).collect();
        let path = out_dir.join(format!("bench-{section}.svg"));
        plot::cdf(&path, section, &figures)?;
        written.push(path);
    }
    Ok(written)
}
