//! `detour-sim replay`: a daemon's record fed back through the control loop. Each run starts
//! a fresh [`ControlLoop`] from the run's recorded configuration (or another, as a what-if)
//! and resumed goal; each cycle gets the samples the daemon received in it, runs at the
//! recorded release time and is accounted with the recorded timing, and its command is
//! compared with the recorded one, bit for bit. The inputs are the recorded ones: a what-if
//! shows what the loop would have sent, not how the robot would then have moved.

use std::path::{Path, PathBuf};

use detour_control::config::{DaemonConfig, DaemonConfigError};
use detour_control::control_loop::{ControlLoop, LoopSettings};
use detour_control::memory_ports::MemoryPorts;
use detour_interface::exit::ExitCode;
use detour_interface::messages::WheelCommand;
use detour_record::reader::{ReadError, Run, read_runs};
use detour_record::record::Record;
use nalgebra::Point2;

use crate::replay_trace::{Trace, TraceError, TraceFiles};
use serde::Serialize;
use zerocopy::IntoBytes;

/// Why a record could not be replayed.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    #[error(transparent)]
    Read(#[from] ReadError),
    #[error(
        "run {run}: its recorded configuration does not load in this version ({source}); replay it with --config FILE"
    )]
    RecordedConfig { run: String, source: DaemonConfigError },
    #[error(
        "{}: no run starts here (the first segment of each run was rotated out): its segments open in Foxglove, but a replay starts where its run started",
        .0.display()
    )]
    NoRun(PathBuf),
    #[error(
        "{}: no cycle to compare (none recorded, or none within --from/--to): nothing is shown equal",
        .0.display()
    )]
    NothingCompared(PathBuf),
    #[error(transparent)]
    Trace(#[from] TraceError),
}

impl ReplayError {
    /// The exit code `detour-sim replay` ends with when this error stops it.
    pub fn exit_code(&self) -> ExitCode {
        match self {
            ReplayError::Trace(_) => ExitCode::Software,
            _ => ExitCode::Data,
        }
    }
}

/// What to replay, and how.
#[derive(Debug, Clone, Copy)]
pub struct ReplayOptions<'a> {
    /// The parameters to replay with instead of the recorded ones (a what-if).
    pub what_if: Option<&'a DaemonConfig>,
    /// Compare only the cycles released this long after the run's first, s.
    pub from_s: Option<f64>,
    pub to_s: Option<f64>,
    /// The replayed run drawn as `detour-sim run` draws one (SVG, MCAP).
    pub files: TraceFiles<'a>,
}

/// One cycle whose commands differ.
#[derive(Debug, Clone, Serialize)]
pub struct Divergence {
    /// The cycle's number in its run, from 1.
    pub cycle: u64,
    /// Its release after the run's first, s.
    pub time_s: f64,
    /// `None` when the record lacks the cycle's command (records were dropped).
    pub recorded: Option<Command>,
    pub replayed: Command,
}

/// A command as the report shows it.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Command {
    pub seq: u64,
    pub timestamp_ns: u64,
    pub wheel_rad_s: [f64; 3],
    pub mode: String,
    pub ir_seq: u64,
    pub pose_seq: u64,
}

impl From<&WheelCommand> for Command {
    fn from(c: &WheelCommand) -> Self {
        let mode = detour_interface::mode::Mode::from_wire(c.mode)
            .map_or_else(|| c.mode.to_string(), |m| m.name().to_owned());
        Self {
            seq: c.seq,
            timestamp_ns: c.timestamp_ns,
            wheel_rad_s: c.wheel_rad_s,
            mode,
            ir_seq: c.ir_seq,
            pose_seq: c.pose_seq,
        }
    }
}

/// The replay of one run.
#[derive(Debug, Clone, Serialize)]
pub struct RunReplay {
    pub run: String,
    pub segments: Vec<PathBuf>,
    /// Whether a segment was cut short (a crash): the replay covers it up to its last chunk.
    pub cut_short: bool,
    pub cycles_compared: u64,
    pub cycles_differing: u64,
    pub first_divergence: Option<Divergence>,
    /// The largest difference of one wheel's speed, rad/s, and the cycle it was in.
    pub largest_wheel_difference: Option<(f64, u64)>,
    /// Cycles whose modes differ.
    pub modes_differing: u64,
    /// Where the record first lacks items the daemon dropped: the cycles from the status
    /// before it on are not compared.
    pub incomplete: Option<Gap>,
}

/// Items the daemon dropped instead of recording (its ring was full), as the first recorded
/// status that counts them shows. They went missing after the status before it: a replay that
/// lacks them would diverge without the loop having changed, so nothing after that status is
/// compared.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Gap {
    /// Items dropped in the run by then.
    pub dropped: u64,
    /// The status's time after the run's first cycle, s.
    pub time_s: f64,
    /// The last cycle that could be compared (those in --from/--to were), 0 for none.
    pub compared_to_cycle: u64,
}

/// The replay of a record.
#[derive(Debug, Clone, Serialize)]
pub struct ReplayReport {
    pub runs: Vec<RunReplay>,
    /// Segments whose run started in a segment rotated out: not replayed.
    pub not_replayed: Vec<PathBuf>,
    /// Segments that are not a record, with why (a daemon killed before its first chunk).
    pub unreadable: Vec<(PathBuf, String)>,
    pub cycles_compared: u64,
    /// No compared cycle differs.
    pub equal: bool,
    /// A run lacks items the daemon dropped ([`RunReplay::incomplete`]).
    pub incomplete: bool,
}

/// Replays the record at `path` (a segment or a directory).
pub fn replay(path: &Path, options: ReplayOptions<'_>) -> Result<ReplayReport, ReplayError> {
    let record = read_runs(path)?;
    if record.runs.is_empty() {
        return Err(ReplayError::NoRun(path.to_path_buf()));
    }
    let mut trace = (options.files.plot.is_some() || options.files.mcap.is_some()).then(Trace::default);
    let runs = record
        .runs
        .iter()
        .map(|run| replay_run(run, options, trace.as_mut()))
        .collect::<Result<Vec<_>, _>>()?;
    let cycles_compared = runs.iter().map(|r| r.cycles_compared).sum();
    if cycles_compared == 0 {
        return Err(ReplayError::NothingCompared(path.to_path_buf()));
    }
    let equal = runs.iter().all(|r| r.cycles_differing == 0);
    let incomplete = runs.iter().any(|r| r.incomplete.is_some());
    let (not_replayed, unreadable) = (record.orphans, record.unreadable);
    let report = ReplayReport { runs, not_replayed, unreadable, cycles_compared, equal, incomplete };
    if let Some(trace) = trace {
        trace.write(report.title(path), options.files)?;
    }
    Ok(report)
}

fn replay_run(
    run: &Run,
    options: ReplayOptions<'_>,
    mut trace: Option<&mut Trace>,
) -> Result<RunReplay, ReplayError> {
    let config = options.what_if.map_or_else(|| recorded_config(run), |c| Ok(c.clone()))?;
    if let Some(trace) = trace.as_deref_mut() {
        trace.start_run(&config);
    }
    let goal = config.goal.map(|g| Point2::new(g.x, g.y));
    let controller = config.controller().expect("validated when the configuration was loaded");
    let mut control = ControlLoop::new(controller, LoopSettings::from_config(&config), goal);
    if let Some(resumed) = run.start.resumed_goal {
        let (x, y) = resumed.position();
        control.resume_goal(Point2::new(x, y), resumed.timestamp_ns);
    }
    let mut report = RunReplay::new(run);
    let mut cycles = Cycles::new();
    // The cycles since the last status: compared once a status shows nothing dropped meanwhile.
    let mut unconfirmed = Vec::new();
    let in_window =
        |t: f64| options.from_s.is_none_or(|from| t >= from) && options.to_s.is_none_or(|to| t <= to);
    for record in &run.records {
        if let Some(trace) = trace.as_deref_mut() {
            trace.sample(record);
        }
        match cycles.feed(&mut control, record) {
            Fed::Cycle(cycle) if in_window(cycle.time_s) => {
                if let Some(trace) = trace.as_deref_mut() {
                    trace.cycle(cycle.time_s, &mut control, &cycle.replayed);
                }
                unconfirmed.push(cycle);
            }
            Fed::Status { dropping: false, .. } => report.confirm(&mut unconfirmed),
            Fed::Status { dropping: true, time_s } if report.incomplete.is_none() => {
                let compared_to_cycle = cycles.confirmed;
                report.incomplete = Some(Gap { dropped: cycles.dropped, time_s, compared_to_cycle });
            }
            Fed::Cycle(_) | Fed::Status { .. } | Fed::Other => {}
        }
        if report.incomplete.is_some() {
            unconfirmed.clear();
        }
    }
    report.confirm(&mut unconfirmed);
    Ok(report)
}

/// The run's recorded configuration without its `[realtime]` section: those settings are the
/// recording host's (its CPUs, its stack limit), checked against this one they could refuse a
/// robot's record on a laptop, and none of them changes a command.
fn recorded_config(run: &Run) -> Result<DaemonConfig, ReplayError> {
    let text = &run.start.config_toml;
    let without_realtime = text.parse::<toml::Table>().ok().map(|mut table| {
        table.remove("realtime");
        table.to_string()
    });
    DaemonConfig::parse(without_realtime.as_deref().unwrap_or(text), "recorded")
        .map_err(|source| ReplayError::RecordedConfig { run: run.start.run.clone(), source })
}

/// The cycles of one run as they are replayed: the samples and command of the cycle being
/// read, and the cycles so far.
struct Cycles {
    ports: MemoryPorts,
    command: Option<WheelCommand>,
    count: u64,
    first_ns: Option<u64>,
    /// Items dropped in the run, as the newest status counts them.
    dropped: u64,
    /// The cycles fed when the newest status that counted no new drop was sent.
    confirmed: u64,
}

/// One replayed cycle: its number, time (s after the run's first), recorded and replayed
/// commands.
struct Replayed {
    number: u64,
    time_s: f64,
    recorded: Option<WheelCommand>,
    replayed: WheelCommand,
}

/// What one record was to the replay.
enum Fed {
    Cycle(Replayed),
    /// A status at `time_s`; `dropping`: it counts items dropped since the one before.
    Status {
        dropping: bool,
        time_s: f64,
    },
    Other,
}

impl Cycles {
    fn new() -> Self {
        Self {
            ports: MemoryPorts::unbounded(),
            command: None,
            count: 0,
            first_ns: None,
            dropped: 0,
            confirmed: 0,
        }
    }

    /// Takes the next record; at the end of a cycle, runs it at its recorded time and accounts
    /// it with its recorded timing.
    fn feed(&mut self, control: &mut ControlLoop, record: &Record) -> Fed {
        match record {
            Record::Ir { sample, .. } => self.ports.ir.push(*sample),
            Record::Pose { sample, .. } => self.ports.pose.push(*sample),
            Record::Goal { sample, .. } => self.ports.goal.push(*sample),
            Record::Command(c) => self.command = Some(*c),
            Record::Status(s) => {
                let dropping = s.record_dropped > self.dropped;
                self.dropped = self.dropped.max(s.record_dropped);
                if !dropping {
                    self.confirmed = self.count;
                }
                return Fed::Status { dropping, time_s: self.time_s_of(s.timestamp_ns) };
            }
            Record::Cycle(c) => {
                self.count += 1;
                let replayed = control.cycle(c.timing.wake_ns, &mut self.ports);
                control.account(c.timing);
                self.first_ns.get_or_insert(c.timing.wake_ns);
                let (number, time_s, recorded) =
                    (self.count, self.time_s_of(c.timing.wake_ns), self.command.take());
                return Fed::Cycle(Replayed { number, time_s, recorded, replayed });
            }
        }
        Fed::Other
    }

    fn time_s_of(&self, t_ns: u64) -> f64 {
        t_ns.saturating_sub(self.first_ns.unwrap_or(t_ns)) as f64 * 1e-9
    }
}

impl RunReplay {
    /// A replay of `run` before its first cycle.
    fn new(run: &Run) -> Self {
        Self {
            run: run.start.run.clone(),
            segments: run.segments.clone(),
            cut_short: run.cut_short,
            cycles_compared: 0,
            cycles_differing: 0,
            first_divergence: None,
            largest_wheel_difference: None,
            modes_differing: 0,
            incomplete: None,
        }
    }

    /// Compares the cycles a status confirmed complete.
    fn confirm(&mut self, cycles: &mut Vec<Replayed>) {
        for c in cycles.drain(..) {
            self.compare(c.number, c.time_s, c.recorded, &c.replayed);
        }
    }

    fn compare(&mut self, cycle: u64, time_s: f64, recorded: Option<WheelCommand>, replayed: &WheelCommand) {
        self.cycles_compared += 1;
        if recorded.is_some_and(|r| r.as_bytes() == replayed.as_bytes()) {
            return;
        }
        self.cycles_differing += 1;
        self.first_divergence.get_or_insert(Divergence {
            cycle,
            time_s,
            recorded: recorded.as_ref().map(Command::from),
            replayed: replayed.into(),
        });
        let Some(recorded) = recorded else { return };
        self.modes_differing += u64::from(recorded.mode != replayed.mode);
        let difference =
            (0..3).map(|i| (recorded.wheel_rad_s[i] - replayed.wheel_rad_s[i]).abs()).fold(0.0, f64::max);
        if self.largest_wheel_difference.is_none_or(|(largest, _)| difference > largest) {
            self.largest_wheel_difference = Some((difference, cycle));
        }
    }
}

impl ReplayReport {
    /// The title of the replay's plot: what was replayed and the verdict.
    fn title(&self, path: &Path) -> String {
        let name =
            path.file_name().map_or_else(|| path.display().to_string(), |n| n.to_string_lossy().into());
        let differing: u64 = self.runs.iter().map(|r| r.cycles_differing).sum();
        format!(
            "replay of {name}: {} run(s), {} cycles, {differing} differ (recorded path; obstacles not recorded)",
            self.runs.len(),
            self.cycles_compared
        )
    }

    /// The report as text: per run, the cycles compared and, if any differ, where first and by
    /// how much.
    pub fn render(&self) -> String {
        let mut text = String::new();
        for run in &self.runs {
            let cut = if run.cut_short { " (cut short: read up to its last whole chunk)" } else { "" };
            text += &format!(
                "run {}: {} segment(s){cut}, {} cycles compared, {} differ\n",
                run.run,
                run.segments.len(),
                run.cycles_compared,
                run.cycles_differing
            );
            if let Some(gap) = &run.incomplete {
                text += &format!(
                    "  record incomplete: {} items dropped at {:.3} s (the daemon's ring was full): compared up to cycle {}, not after\n",
                    gap.dropped, gap.time_s, gap.compared_to_cycle
                );
            }
            if let Some(d) = &run.first_divergence {
                text += &format!("  first divergent cycle: {} at {:.3} s\n", d.cycle, d.time_s);
                text += &format!(
                    "    recorded: {}\n",
                    d.recorded.as_ref().map_or("none (dropped)".into(), Command::line)
                );
                text += &format!("    replayed: {}\n", d.replayed.line());
                if let Some((difference, cycle)) = run.largest_wheel_difference {
                    text += &format!(
                        "  largest wheel difference {difference:.6} rad/s (cycle {cycle}); modes differ in {} cycles\n",
                        run.modes_differing
                    );
                }
            }
        }
        for path in &self.not_replayed {
            text +=
                &format!("not replayed (its run starts in a segment no longer there): {}\n", path.display());
        }
        for (path, why) in &self.unreadable {
            text += &format!("not a record, skipped ({why}): {}\n", path.display());
        }
        let verdict = match (self.equal, self.incomplete) {
            (false, _) => "DIFFERENT",
            (true, true) => "equal, bit for bit, up to where the record is incomplete",
            (true, false) => "equal, bit for bit",
        };
        text + &format!("{} cycles compared: {verdict}\n", self.cycles_compared)
    }
}

impl Command {
    fn line(&self) -> String {
        let [a, b, c] = self.wheel_rad_s;
        format!(
            "seq {} at {} ns, wheels [{a:?}, {b:?}, {c:?}] rad/s, mode {}, ir seq {}, pose seq {}",
            self.seq, self.timestamp_ns, self.mode, self.ir_seq, self.pose_seq
        )
    }
}
