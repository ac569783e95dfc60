//! `swarm profile-latency`: the latency of group decisions, hop by hop, against the transport
//! floor, in one invocation on one machine: (a) the real swarm's decision rounds in real time,
//! (b) a bare iceoryx2 relay of the same topology and message sizes, (c) the same relay over
//! iceoryx2 with the semaphore (futex) event instead of the default socket one, (d) the same
//! relay over Unix domain sockets; and (e) the iceoryx2 relay started the way the swarm's is,
//! by a world-like process that wakes every member with a frame and takes their answers, and
//! relaying as the swarm's chains beyond eight members, so that the swarm's sense to act (the
//! world's frames out to the last answer sent) has a floor timed over the same path.
//!
//! Every stamp is CLOCK_MONOTONIC, one clock for all processes of a host. A round's legs are
//! its relay hops (from one member's send to the next one's; the last ends at the pivot's
//! broadcast) and the broadcast (to the last follower's receipt); they add up to the round end
//! to end exactly.

use formation::RobotId;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};
use supervisor::observer::Observer;
use supervisor::run_dir::RunDir;

use anyhow::{Context, bail};
use indicatif::ProgressBar;
use ipc_types::messages::{ActuationFrame, GroupBroadcast, RelayFrame, RoundReport, SensorFrame};
use ipc_types::services;
use nix::sched::{CpuSet, sched_setaffinity};
use nix::unistd::Pid;
use serde::Serialize;
use swarm_config::{ClockMode, RobotScheduling, SwarmConfig, WaitMode};

use crate::floor::{FloorTransport, WorldStart};
use crate::steal::{HostSteal, StealLog, read_steal_ms};
use paper_figures::plot::{PALETTE, Panel, Series, Stroke, write_figure};
use supervisor::rounds::{
    Percentiles, RoundGaps, RoundLegs, RoundTracker, missing_round_times, round_gaps,
};
use supervisor::supervise::{Programs, RunningSwarm, SwarmSpec};
use world_engine::stats::SenseToActReport;

/// What to profile.
#[derive(Debug, Clone)]
pub struct ProfileOptions {
    /// Configuration laid over the defaults.
    pub config: Option<PathBuf>,
    /// Robots (relay members).
    pub robots: u16,
    /// Rounds to measure in each system (after the warm-up).
    pub rounds: u64,
    /// Rounds per second.
    pub rate_hz: f64,
    /// How the members wait.
    pub mode: WaitMode,
    /// CPUs every member is pinned to, if any.
    pub pin: Option<Vec<usize>>,
    /// The robots' scheduling policy; `None` keeps the configuration's.
    pub scheduling: Option<RobotScheduling>,
    /// Output directory.
    pub out: PathBuf,
    /// The end-to-end p99 the swarm must stay under.
    pub budget_p99: Option<Duration>,
    /// Kill the first follower once this many rounds were measured.
    pub kill_at: Option<u64>,
    /// Rounds run and not measured before the measured ones.
    pub warmup: u64,
    /// Also sweep the payload size over the bare relays.
    pub sweep: bool,
    /// Write a Chrome/Perfetto trace of the swarm's first rounds here.
    pub trace: Option<PathBuf>,
    /// The swarm's robots keep their flight records, as a launch's do (its cost, measured).
    pub flight_record: bool,
}

impl Default for ProfileOptions {
    fn default() -> Self {
        Self {
            config: None,
            robots: 3,
            rounds: 5000,
            rate_hz: 1000.0,
            mode: WaitMode::Event,
            pin: None,
            scheduling: None,
            out: PathBuf::from("runs/profile"),
            budget_p99: None,
            kill_at: None,
            warmup: 200,
            sweep: false,
            trace: None,
            flight_record: false,
        }
    }
}

/// The latency of one system, microseconds.
#[derive(Debug, Clone, Serialize)]
pub struct SystemProfile {
    /// `swarm`, `iceoryx2`, `iceoryx2-futex` or `uds`.
    pub system: String,
    /// Rounds measured.
    pub rounds: usize,
    /// Each leg: `hop 1`, `hop 2`, …, `broadcast`.
    pub legs: Vec<(String, Percentiles)>,
    /// End to end.
    pub end_to_end: Percentiles,
}

/// The legs of `rounds` as percentiles, in µs; `None` without a round.
pub fn summarize(system: &str, rounds: &[RoundLegs]) -> Option<SystemProfile> {
    let first = rounds.first()?;
    let us =
        |v: Vec<u64>| Percentiles::of(&v.into_iter().map(|ns| ns as f64 / 1e3).collect::<Vec<_>>());
    let mut legs = Vec::new();
    for hop in 0..first.hops.len() {
        let v: Vec<u64> = rounds
            .iter()
            .filter_map(|r| r.hops.get(hop).copied())
            .collect();
        legs.push((format!("hop {}", hop + 1), us(v)?));
    }
    legs.push((
        "broadcast".to_string(),
        us(rounds.iter().map(|r| r.broadcast).collect())?,
    ));
    Some(SystemProfile {
        system: system.to_string(),
        rounds: rounds.len(),
        legs,
        end_to_end: us(rounds.iter().map(RoundLegs::end_to_end).collect())?,
    })
}

/// What happened around a killed follower.
#[derive(Debug, Clone, Serialize)]
pub struct KillReport {
    /// The follower killed.
    pub robot: RobotId,
    /// Measured rounds before the kill.
    pub at_round: u64,
    /// From the kill to the first round completed over the survivors, ms.
    pub gap_ms: f64,
    /// Rounds measured over the survivors after the kill.
    pub rounds_after: usize,
    /// End to end before the kill, µs.
    pub before: Option<Percentiles>,
    /// End to end over the survivors, µs.
    pub after: Option<Percentiles>,
}

/// One point of the payload sweep: end-to-end p50 of each bare relay, µs.
#[derive(Debug, Clone, Serialize)]
pub struct SweepPoint {
    /// Bytes of every message.
    pub bytes: usize,
    /// iceoryx2.
    pub iceoryx2: Percentiles,
    /// iceoryx2 with the semaphore event.
    pub iceoryx2_futex: Percentiles,
    /// Unix domain sockets.
    pub uds: Percentiles,
}

impl SweepPoint {
    /// The faster iceoryx2 path at p50: its name and figure.
    pub fn best_iceoryx2(&self) -> (&'static str, f64) {
        if self.iceoryx2_futex.p50 < self.iceoryx2.p50 {
            ("iceoryx2-futex", self.iceoryx2_futex.p50)
        } else {
            ("iceoryx2", self.iceoryx2.p50)
        }
    }
}

/// Everything one profile measured.
#[derive(Debug, Clone, Serialize)]
pub struct ProfileReport {
    /// Robots.
    pub robots: u16,
    /// Rounds per second.
    pub rate_hz: f64,
    /// `event` or `spin`.
    pub mode: WaitMode,
    /// CPUs the members ran on, if pinned.
    pub pin: Option<Vec<usize>>,
    /// The robots' scheduling policy (the bare relays keep the profiler's own).
    pub scheduling: RobotScheduling,
    /// Bytes of a relay frame and of a broadcast.
    pub message_bytes: (usize, usize),
    /// The swarm, the iceoryx2 floor, the iceoryx2 floor with the semaphore event, the UDS
    /// floor.
    pub systems: Vec<SystemProfile>,
    /// Swarm / iceoryx2 floor, end to end, at p50 and p99.
    pub swarm_over_floor: Option<(f64, f64)>,
    /// iceoryx2 floor / UDS, end to end, at p50 and p99.
    pub iceoryx2_over_uds: Option<(f64, f64)>,
    /// iceoryx2 floor with the semaphore event / UDS, end to end, at p50 and p99.
    pub futex_over_uds: Option<(f64, f64)>,
    /// The killed follower, with `--kill-at`.
    pub kill: Option<KillReport>,
    /// The swarm's rounds decided while it was measured, and those never decided between the
    /// first and the last decided one of an epoch (see [`round_gaps`]).
    pub swarm_round_gaps: RoundGaps,
    /// Steal time while the swarm's rounds were measured, and how many of the rounds never
    /// decided came just before it grew; `None` where the kernel does not count steal time.
    pub host_steal: Option<HostSteal>,
    /// Ticks the swarm's world started more than half a period late over its whole run (it
    /// moves its schedule on instead of catching up); `None` if its report was not written.
    pub world_late_ticks: Option<u64>,
    /// The payload sweep, with `--sweep`.
    pub sweep: Vec<SweepPoint>,
    /// Sense to act of the swarm (from its world's report) and of the floor started the same
    /// way ([`WORLD_STARTED`]).
    pub sense_to_act: Vec<SenseToActRow>,
    /// Swarm / floor started the same way, sense to act, at p50 and p99.
    pub sense_over_floor: Option<(f64, f64)>,
}

/// The bare iceoryx2 relay started by a world, as a system's name.
pub const WORLD_STARTED: &str = "iceoryx2+world";

/// Sense to act of one system: from the world's frames of a tick to the last answer's
/// publication, over the ticks every member answered.
#[derive(Debug, Clone, Serialize)]
pub struct SenseToActRow {
    /// `swarm` or [`WORLD_STARTED`].
    pub system: String,
    /// Its figures, as the swarm's world reports them.
    #[serde(flatten)]
    pub figures: SenseToActReport,
}

impl SenseToActRow {
    /// The floor's row from its world's ticks `(frames_ns, last_answer_sent_ns, answers)`:
    /// every tick, as the swarm's world counts them, but those not every one of `members`
    /// answered are left out of the percentiles.
    pub fn of_floor(ticks: &[(u64, u64, usize)], members: usize) -> Self {
        let answered: Vec<f64> = ticks
            .iter()
            .filter(|t| t.2 >= members && t.1 >= t.0)
            .map(|t| (t.1 - t.0) as f64 / 1e3)
            .collect();
        let p = Percentiles::of(&answered);
        Self {
            system: WORLD_STARTED.to_string(),
            figures: SenseToActReport {
                answered_ticks: answered.len() as u64,
                unanswered_ticks: (ticks.len() - answered.len()) as u64,
                p50_us: p.map_or(f64::NAN, |p| p.p50),
                p99_us: p.map_or(f64::NAN, |p| p.p99),
                max_us: p.map_or(f64::NAN, |p| p.max),
            },
        }
    }
}

/// Swarm / floor started the same way, sense to act, at p50 and p99.
fn sense_ratio(rows: &[SenseToActRow]) -> Option<(f64, f64)> {
    let find = |name: &str| rows.iter().find(|r| r.system == name);
    let (swarm, floor) = (find("swarm")?, find(WORLD_STARTED)?);
    let (swarm, floor) = (&swarm.figures, &floor.figures);
    Some((swarm.p50_us / floor.p50_us, swarm.p99_us / floor.p99_us))
}

fn ratio(a: Option<&SystemProfile>, b: Option<&SystemProfile>) -> Option<(f64, f64)> {
    let (a, b) = (a?, b?);
    Some((
        a.end_to_end.p50 / b.end_to_end.p50,
        a.end_to_end.p99 / b.end_to_end.p99,
    ))
}

/// Parses `p99=2ms` (also `us`, `µs`, `s`).
pub fn parse_budget(text: &str) -> Result<Duration, String> {
    let value = text
        .strip_prefix("p99=")
        .ok_or_else(|| format!("`{text}`: a budget reads p99=DURATION, e.g. p99=2ms"))?;
    let split = value
        .find(|c: char| !(c.is_ascii_digit() || c == '.'))
        .unwrap_or(value.len());
    let (number, unit) = value.split_at(split);
    let n: f64 = number
        .parse()
        .map_err(|_| format!("`{value}`: the duration needs a number, e.g. 2ms"))?;
    let seconds = match unit {
        "s" => n,
        "ms" => n / 1e3,
        "us" | "µs" => n / 1e6,
        "ns" => n / 1e9,
        _ => return Err(format!("`{unit}`: give the duration in s, ms, us or ns")),
    };
    if !seconds.is_finite() || seconds <= 0.0 {
        return Err(format!("`{value}`: a budget must be positive"));
    }
    Ok(Duration::from_secs_f64(seconds))
}

/// Parses a CPU list: `0`, `0,1`, `0-1`.
pub fn parse_cpus(text: &str) -> Result<Vec<usize>, String> {
    let mut cpus = Vec::new();
    for part in text.split(',').filter(|p| !p.is_empty()) {
        let bad = || format!("`{part}` is not a CPU or a range of them (0, 0-1, 0,2)");
        match part.split_once('-') {
            Some((a, b)) => {
                let (a, b): (usize, usize) =
                    (a.parse().map_err(|_| bad())?, b.parse().map_err(|_| bad())?);
                if b < a {
                    return Err(bad());
                }
                cpus.extend(a..=b);
            }
            None => cpus.push(part.parse().map_err(|_| bad())?),
        }
    }
    if cpus.is_empty() {
        return Err("no CPU given".to_string());
    }
    Ok(cpus)
}

fn pin(pid: u32, cpus: &[usize]) -> anyhow::Result<()> {
    let mut set = CpuSet::new();
    for &c in cpus {
        set.set(c).with_context(|| format!("CPU {c}"))?;
    }
    sched_setaffinity(Pid::from_raw(pid as i32), &set)
        .with_context(|| format!("pinning pid {pid} to CPUs {cpus:?}"))
}

/// Runs the profile, prints its table, writes `latency.csv`, `latency.json` and `latency.png`.
pub fn profile(options: &ProfileOptions) -> anyhow::Result<ProfileReport> {
    check_options(options)?;
    // a configuration that does not load fails here, before anything runs
    let config = profile_config(options)?;
    std::fs::create_dir_all(&options.out)
        .with_context(|| format!("creating {}", options.out.display()))?;
    let bytes = (
        std::mem::size_of::<RelayFrame>(),
        std::mem::size_of::<GroupBroadcast>(),
    );
    let steps = 2 + FLOORS.len() as u64 * (1 + u64::from(options.sweep) * SWEEP.len() as u64);
    let bar = supervisor::launch::count_bar(steps);
    let say = |text: &str| match &bar {
        Some(b) => b.set_message(text.to_string()),
        None => eprintln!("{text}"),
    };

    say("the swarm's rounds");
    let swarm = swarm_rounds(options, &config)?;
    tick(&bar);
    let mut all: Vec<(String, Vec<RoundLegs>)> = vec![("swarm".to_string(), swarm.rounds)];
    for transport in FLOORS {
        say(&format!("the bare {} relay", name_of(transport)));
        let rounds = floor_rounds(options, transport, bytes, options.rounds)?;
        all.push((name_of(transport).to_string(), rounds));
        tick(&bar);
    }
    say("the bare iceoryx2 relay, started by a world");
    let (rounds, floor_sense) = world_started_floor(options, bytes)?;
    all.push((WORLD_STARTED.to_string(), rounds));
    tick(&bar);
    let sense_to_act: Vec<SenseToActRow> = swarm
        .sense_to_act
        .as_ref()
        .map(|&figures| SenseToActRow {
            system: "swarm".to_string(),
            figures,
        })
        .into_iter()
        .chain([floor_sense])
        .collect();
    let sweep = if options.sweep {
        payload_sweep(options, &bar, &say)?
    } else {
        Vec::new()
    };
    if let Some(b) = &bar {
        b.finish_and_clear();
    }
    let systems: Vec<SystemProfile> = all
        .iter()
        .filter_map(|(name, rounds)| summarize(name, rounds))
        .collect();
    let find = |name: &str| systems.iter().find(|s| s.system == name);
    let report = ProfileReport {
        robots: options.robots,
        rate_hz: options.rate_hz,
        mode: options.mode,
        pin: options.pin.clone(),
        scheduling: config.swarm.scheduling,
        message_bytes: bytes,
        swarm_over_floor: ratio(find("swarm"), find("iceoryx2")),
        iceoryx2_over_uds: ratio(find("iceoryx2"), find("uds")),
        futex_over_uds: ratio(find("iceoryx2-futex"), find("uds")),
        systems,
        kill: swarm.kill,
        swarm_round_gaps: swarm.gaps,
        host_steal: swarm.host_steal,
        world_late_ticks: swarm.world_late_ticks,
        sweep,
        sense_over_floor: sense_ratio(&sense_to_act),
        sense_to_act,
    };
    write_outputs(&options.out, &report, &all)?;
    print_report(&report, &options.out);
    if let Some(budget) = options.budget_p99 {
        check_budget(&report, budget)?;
    }
    Ok(report)
}

/// Refuses what no profile can run.
fn check_options(options: &ProfileOptions) -> anyhow::Result<()> {
    if options.robots < 2 {
        bail!(
            "--robots {}: a relay needs 2 or more robots",
            options.robots
        );
    }
    if options.rounds == 0 || !(options.rate_hz > 0.0 && options.rate_hz <= 10_000.0) {
        bail!("--rounds must be positive and --rate between 0 and 10000 Hz");
    }
    Ok(())
}

/// The bare relays at every payload size of the sweep.
fn payload_sweep(
    options: &ProfileOptions,
    bar: &Option<indicatif::ProgressBar>,
    say: &dyn Fn(&str),
) -> anyhow::Result<Vec<SweepPoint>> {
    let mut sweep = Vec::new();
    for &size in SWEEP {
        let rounds = options.rounds.min(1000);
        let mut p50s = Vec::new();
        for transport in FLOORS {
            say(&format!("sweep: {size} B over {}", name_of(transport)));
            let r = floor_rounds(options, transport, (size, size), rounds)?;
            tick(bar);
            p50s.push(summarize(name_of(transport), &r).map(|p| p.end_to_end));
        }
        if let [Some(iceoryx2), Some(iceoryx2_futex), Some(uds)] = p50s[..] {
            sweep.push(SweepPoint {
                bytes: size,
                iceoryx2,
                iceoryx2_futex,
                uds,
            });
        }
    }
    Ok(sweep)
}

/// Fails when the swarm's end-to-end p99 exceeds `budget` (`--budget p99=...`).
fn check_budget(report: &ProfileReport, budget: Duration) -> anyhow::Result<()> {
    let swarm = find_system(report, "swarm").context("the swarm completed no round")?;
    let p99 = Duration::from_secs_f64(swarm.end_to_end.p99 / 1e6);
    if p99 > budget {
        bail!(
            "budget exceeded: the swarm's end-to-end p99 is {:.1} µs, over p99={:?}",
            swarm.end_to_end.p99,
            budget
        );
    }
    supervisor::say!(
        "within budget: end-to-end p99 {:.1} µs ≤ {budget:?}",
        swarm.end_to_end.p99
    );
    Ok(())
}

fn find_system<'a>(r: &'a ProfileReport, name: &str) -> Option<&'a SystemProfile> {
    r.systems.iter().find(|s| s.system == name)
}

/// The bare relays, in the order they run.
const FLOORS: [FloorTransport; 3] = [
    FloorTransport::Iceoryx2,
    FloorTransport::Iceoryx2Futex,
    FloorTransport::Uds,
];

/// Payload sizes of the sweep, bytes.
const SWEEP: &[usize] = &[128, 1024, 8 << 10, 64 << 10, 256 << 10, 1 << 20];

fn name_of(t: FloorTransport) -> &'static str {
    match t {
        FloorTransport::Iceoryx2 => "iceoryx2",
        FloorTransport::Iceoryx2Futex => "iceoryx2-futex",
        FloorTransport::Uds => "uds",
    }
}

fn tick(bar: &Option<ProgressBar>) {
    if let Some(b) = bar {
        b.inc(1);
    }
}

/// The swarm's configuration for profiling: real time, a control tick per round at the rate.
fn profile_config(options: &ProfileOptions) -> anyhow::Result<SwarmConfig> {
    let mut config = SwarmConfig::load_or_default(options.config.as_deref())?;
    config.swarm.robots = options.robots;
    config.swarm.clock = ClockMode::Realtime;
    config.swarm.duration = 0.0;
    config.swarm.control_hz = options.rate_hz;
    let dt = 1.0 / options.rate_hz;
    config.swarm.physics_dt = dt / (dt / 0.001).round().max(1.0);
    config.swarm.wait = options.mode;
    if let Some(s) = options.scheduling {
        config.swarm.scheduling = s;
    }
    config.formation.round_ticks = 1;
    config
        .validate()
        .context("the profile's settings break a rule")?;
    Ok(config)
}

/// What the swarm's part of a profile measured.
struct SwarmPhase {
    /// The full roster's rounds (all of them without `--kill-at`).
    rounds: Vec<RoundLegs>,
    /// The killed follower and the rounds around it, with `--kill-at`.
    kill: Option<KillReport>,
    /// Rounds decided and never decided.
    gaps: RoundGaps,
    /// The host's steal time over the measured rounds.
    host_steal: Option<HostSteal>,
    /// The world's late ticks, from its report.
    world_late_ticks: Option<u64>,
    /// The world's sense to act, from its report.
    sense_to_act: Option<SenseToActReport>,
}

/// Runs the swarm until `rounds` full rounds (after the warm-up) were reported.
fn swarm_rounds(options: &ProfileOptions, config: &SwarmConfig) -> anyhow::Result<SwarmPhase> {
    let dir = RunDir::at(options.out.join("swarm"));
    dir.prepare(config)?;
    let id = supervisor::launch::fresh_swarm_id();
    let ns = ipc_types::Namespace::new(&id)?;
    let observer = Observer::attach(&ns, "observer-profile", options.robots)?;
    let stats = observer.round_reports()?;
    // no world recording: the profile measures the rounds, not what the robots did; flight
    // records only when asked, to measure what they cost
    let spec = SwarmSpec {
        record: None,
        flights: options.flight_record.then(|| dir.flights()),
        ..dir.spec(&id, options.robots, None)
    };
    let mut running = RunningSwarm::launch(Programs::beside_this_program()?, spec)?;
    if let Some(cpus) = &options.pin {
        for r in RobotId::all(options.robots) {
            if let Some(pid) = running.robot_pid(r) {
                pin(pid, cpus)?;
            }
        }
    }
    let outcome = observe_rounds(options, &mut running, &observer, &stats);
    running.shutdown(Duration::from_secs(3));
    drop(stats);
    drop(observer);
    running.namespace().remove_files()?;
    // the world writes its report as it ends (as a launch's does), so it is read once it is gone
    let report = dir.read_world_report();
    outcome.map(|phase| SwarmPhase {
        world_late_ticks: report.as_ref().map(|r| r.late_ticks),
        sense_to_act: report.and_then(|r| r.sense_to_act),
        ..phase
    })
}

fn observe_rounds(
    options: &ProfileOptions,
    running: &mut RunningSwarm,
    observer: &Observer,
    stats: &services::Receiver<RoundReport>,
) -> anyhow::Result<SwarmPhase> {
    let limit = Duration::from_secs_f64((options.warmup + options.rounds) as f64 / options.rate_hz)
        + Duration::from_secs(60);
    let end = Instant::now() + limit;
    let mut watch = RoundWatch::new(options);
    while (watch.measured.len() as u64) < options.rounds {
        for r in observer.take(stats) {
            watch.report(&r);
        }
        watch.take_complete(running)?;
        if running.world_exited().is_some() {
            bail!("the world ended before the rounds were measured");
        }
        if Instant::now() > end {
            bail!(
                "only {} of {} rounds completed within {limit:?}",
                watch.measured.len(),
                options.rounds
            );
        }
        if !ipc_types::process::pause(observer.node(), Duration::from_millis(2)) {
            bail!("interrupted");
        }
    }
    watch.finish()
}

/// What the profile has seen of the swarm's rounds so far.
struct RoundWatch<'a> {
    options: &'a ProfileOptions,
    /// Every decided round after the warm-up: epoch, round, first send.
    decided: Vec<(u64, u64, u64)>,
    steal: StealLog,
    tracker: RoundTracker,
    /// Complete rounds of the tracker already looked at.
    seen: usize,
    warm: u64,
    /// Measured rounds: hops, first send, legs.
    measured: Vec<(u16, u64, RoundLegs)>,
    /// The robot killed, at which measured round, and when (ns).
    kill: Option<(RobotId, u64, u64)>,
    /// The first send of the first round after the kill.
    first_after: Option<u64>,
    last_first_follower: RobotId,
    /// Reports kept for the trace.
    raw: Vec<RoundReport>,
}

impl<'a> RoundWatch<'a> {
    fn new(options: &'a ProfileOptions) -> Self {
        Self {
            options,
            decided: Vec::new(),
            steal: StealLog::default(),
            tracker: RoundTracker::new(),
            seen: 0,
            warm: 0,
            measured: Vec::new(),
            kill: None,
            first_after: None,
            last_first_follower: RobotId::FIRST,
            raw: Vec::new(),
        }
    }

    fn report(&mut self, r: &RoundReport) {
        if let (0, Ok(id)) = (r.position, RobotId::new(r.robot_id)) {
            self.last_first_follower = id;
        }
        self.tracker.observe(r);
        let full = usize::from(self.options.robots);
        if self.options.trace.is_some() && self.raw.len() < TRACE_ROUNDS * 3 * full {
            self.raw.push(*r);
        }
    }

    /// Measures the rounds completed since the last look, and kills the first follower when
    /// the profile asks for it.
    fn take_complete(&mut self, running: &mut RunningSwarm) -> anyhow::Result<()> {
        let options = self.options;
        let full = options.robots;
        let complete = self.tracker.complete();
        for t in &complete[self.seen..] {
            if self.warm >= options.warmup && (self.measured.len() as u64) < options.rounds {
                self.decided.push((t.epoch, t.round, t.first_ns));
            }
            // a roster of chains has no one path of hops: its relay is one leg
            let legs = if formation::runs_one_chain(usize::from(full)) {
                t.legs()
            } else {
                t.relay_and_broadcast()
            };
            let Some(legs) = legs else {
                continue;
            };
            let hops = t.hops;
            let expected = if self.kill.is_some() { full - 1 } else { full };
            if hops != expected {
                continue;
            }
            if self.warm < options.warmup {
                self.warm += 1;
                continue;
            }
            if let Some((_, _, at)) = self.kill
                && self.first_after.is_none()
                && t.first_ns > at
            {
                self.first_after = Some(t.first_ns);
            }
            if (self.measured.len() as u64) < options.rounds {
                self.measured.push((hops, t.first_ns, legs));
            }
            if let Some(k) = options.kill_at
                && self.kill.is_none()
                && self.measured.len() as u64 >= k
            {
                let robot = self.last_first_follower;
                let at = ipc_types::process::monotonic_ns();
                running.kill_robot(robot)?;
                self.kill = Some((robot, self.measured.len() as u64, at));
            }
        }
        self.seen = complete.len();
        if self.warm >= options.warmup {
            self.steal
                .sample(ipc_types::process::monotonic_ns(), read_steal_ms());
        }
        Ok(())
    }

    fn finish(mut self) -> anyhow::Result<SwarmPhase> {
        let full = self.options.robots;
        let kill_report = self.kill_report();
        if let Some(path) = &self.options.trace {
            let first: std::collections::BTreeSet<u64> = self
                .measured
                .iter()
                .take(TRACE_ROUNDS)
                .map(|(_, _, l)| l.round)
                .collect();
            self.raw.retain(|r| first.contains(&r.round));
            write_trace(path, &self.raw)?;
        }
        // the table holds the full roster's rounds; after a kill, the survivors' are reported
        // apart
        let killed = self.kill.is_some();
        let rounds = self
            .measured
            .into_iter()
            .filter(|(h, _, _)| *h == full || !killed)
            .map(|(_, _, l)| l)
            .collect();
        let numbers: Vec<(u64, u64)> = self.decided.iter().map(|&(e, r, _)| (e, r)).collect();
        Ok(SwarmPhase {
            rounds,
            kill: kill_report,
            gaps: round_gaps(&numbers),
            host_steal: self.steal.report(&missing_round_times(&self.decided)),
            world_late_ticks: None,
            sense_to_act: None,
        })
    }

    fn kill_report(&self) -> Option<KillReport> {
        let full = self.options.robots;
        self.kill.map(|(robot, at_round, at_ns)| {
            let e2e = |hops: u16| {
                let v: Vec<f64> = self
                    .measured
                    .iter()
                    .filter(|(h, _, _)| *h == hops)
                    .map(|(_, _, l)| l.end_to_end() as f64 / 1e3)
                    .collect();
                Percentiles::of(&v)
            };
            KillReport {
                robot,
                at_round,
                gap_ms: self
                    .first_after
                    .map_or(f64::NAN, |f| f.saturating_sub(at_ns) as f64 / 1e6),
                rounds_after: self
                    .measured
                    .iter()
                    .filter(|(h, _, _)| *h == full - 1)
                    .count(),
                before: e2e(full),
                after: e2e(full - 1),
            }
        })
    }
}

/// Rounds a trace shows.
const TRACE_ROUNDS: usize = 200;

/// Writes `reports` as a Chrome trace (JSON, for ui.perfetto.dev or chrome://tracing): a track
/// per robot with, in every round, the span from its sensor frame to its relay hop, then its
/// wait for the broadcast (the pivot: its fold and broadcast).
pub fn write_trace(path: &Path, reports: &[RoundReport]) -> anyhow::Result<()> {
    let origin = reports
        .iter()
        .map(|r| {
            if r.frame_ns > 0 {
                r.frame_ns.min(r.first_ns)
            } else {
                r.first_ns
            }
        })
        .min()
        .unwrap_or(0);
    let us = |ns: u64| ns.saturating_sub(origin) as f64 / 1e3;
    let mut events = Vec::new();
    let mut robots: Vec<u16> = reports.iter().map(|r| r.robot_id).collect();
    robots.sort_unstable();
    robots.dedup();
    for robot in &robots {
        events.push(serde_json::json!({
            "name": "thread_name", "ph": "M", "pid": 1, "tid": robot,
            "args": { "name": format!("robot-{robot}") },
        }));
    }
    let mut slice = |name: &str, r: &RoundReport, from: u64, to: u64| {
        if from > 0 && to >= from {
            events.push(serde_json::json!({
                "name": name, "cat": "round", "ph": "X", "pid": 1, "tid": r.robot_id,
                "ts": us(from), "dur": (to - from) as f64 / 1e3,
                "args": { "round": r.round, "place in relay": r.position, "epoch": r.epoch },
            }));
        }
    };
    for r in reports {
        let pivot = usize::from(r.position) + 1 == usize::from(r.hops);
        // from the sensor frame to its hop: perception, decision, and (past the first
        // member) the wait for the relay
        if pivot {
            slice("sensed, awaiting the relay", r, r.frame_ns, r.sent_ns);
            slice(
                "folding, group gains, broadcasting",
                r,
                r.sent_ns,
                r.broadcast_ns,
            );
        } else {
            slice("sensed, deciding, relaying", r, r.frame_ns, r.sent_ns);
            slice("awaiting the broadcast", r, r.sent_ns, r.received_ns);
        }
    }
    let trace = serde_json::json!({ "traceEvents": events, "displayTimeUnit": "ns" });
    std::fs::write(path, serde_json::to_string(&trace)?)
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

/// Runs a bare relay of `options.robots` members over `transport` and reads its rounds.
fn floor_rounds(
    options: &ProfileOptions,
    transport: FloorTransport,
    bytes: (usize, usize),
    rounds: u64,
) -> anyhow::Result<Vec<RoundLegs>> {
    let relay = BareRelay {
        name: name_of(transport),
        transport,
        bytes,
        world: None,
    };
    let dir = run_floor(options, &relay, rounds)?;
    read_floor_legs(options, &dir, rounds, true)
}

/// The bare iceoryx2 relay started by a world: its rounds, and its sense to act.
fn world_started_floor(
    options: &ProfileOptions,
    bytes: (usize, usize),
) -> anyhow::Result<(Vec<RoundLegs>, SenseToActRow)> {
    let relay = BareRelay {
        name: WORLD_STARTED,
        transport: FloorTransport::Iceoryx2,
        bytes,
        world: Some(WorldStart {
            frame_bytes: std::mem::size_of::<SensorFrame>(),
            answer_bytes: std::mem::size_of::<ActuationFrame>(),
        }),
    };
    let dir = run_floor(options, &relay, options.rounds)?;
    // started by a world, the floor relays as the swarm's chains
    let one_path = formation::runs_one_chain(usize::from(options.robots));
    let rounds = read_floor_legs(options, &dir, options.rounds, one_path)?;
    let path = dir.join("world.csv");
    let text =
        std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    let ticks = parse_world_csv(&text);
    Ok((
        rounds,
        SenseToActRow::of_floor(&ticks, usize::from(options.robots)),
    ))
}

/// One bare relay to run.
struct BareRelay {
    /// Its system's name, and its directory's.
    name: &'static str,
    transport: FloorTransport,
    /// Bytes of a relay frame and of a broadcast.
    bytes: (usize, usize),
    world: Option<WorldStart>,
}

/// Runs `relay` for the warm-up and `rounds` more; the directory its processes wrote in.
fn run_floor(options: &ProfileOptions, relay: &BareRelay, rounds: u64) -> anyhow::Result<PathBuf> {
    let dir = options
        .out
        .join(format!("floor-{}-{}", relay.name, relay.bytes.0));
    if dir.exists() {
        std::fs::remove_dir_all(&dir)?;
    }
    std::fs::create_dir_all(&dir)?;
    let id = supervisor::launch::fresh_swarm_id();
    let total = options.warmup + rounds;
    // a node of its own, for pauses that Ctrl-C and SIGTERM end
    let pause_ns = ipc_types::Namespace::new(&supervisor::launch::fresh_swarm_id())?;
    let pause = pause_ns.create_node("profile-pause")?;
    let mut children: Vec<Child> = Vec::new();
    let spawned = spawn_floor_members(options, relay, total, &dir, &id, &mut children);
    let limit = Duration::from_secs_f64(total as f64 / options.rate_hz) + Duration::from_secs(60);
    let failed = match spawned {
        Err(e) => Some(e),
        Ok(()) => wait_for_members(&mut children, &pause, &dir, limit),
    };
    drop(pause);
    let _ = pause_ns.remove_files();
    let _ = ipc_types::Namespace::new(&id).and_then(|ns| ns.remove_files());
    if let Some(e) = failed {
        for c in &mut children {
            let _ = c.kill();
            let _ = c.wait();
        }
        return Err(e);
    }
    Ok(dir)
}

/// The rounds of the bare relay whose members wrote into `dir`.
fn read_floor_legs(
    options: &ProfileOptions,
    dir: &Path,
    rounds: u64,
    one_path: bool,
) -> anyhow::Result<Vec<RoundLegs>> {
    let mut members_csv: Vec<BTreeMap<u64, (u64, u64)>> = Vec::new();
    for index in 0..usize::from(options.robots) {
        let path = dir.join(format!("member-{index}.csv"));
        let text = std::fs::read_to_string(&path)
            .with_context(|| format!("reading {}", path.display()))?;
        members_csv.push(parse_member_csv(&text));
    }
    Ok(floor_legs(&members_csv, options.warmup, rounds, one_path))
}

/// Starts every member of a bare relay (`swarm relay-node`), pinned as the profile asks, into
/// `children`.
fn spawn_floor_members(
    options: &ProfileOptions,
    relay: &BareRelay,
    total: u64,
    dir: &Path,
    id: &str,
    children: &mut Vec<Child>,
) -> anyhow::Result<()> {
    let me = std::env::current_exe().context("finding this program")?;
    let members = usize::from(options.robots);
    let bytes = relay.bytes;
    for index in 0..members + usize::from(relay.world.is_some()) {
        let mut command = Command::new(&me);
        command.arg("relay-node");
        if let Some(w) = relay.world {
            command
                .arg("--world-start")
                .args(["--frame-bytes", &w.frame_bytes.to_string()])
                .args(["--answer-bytes", &w.answer_bytes.to_string()]);
        }
        let log = if index == members {
            "world.log".to_string()
        } else {
            format!("member-{index}.log")
        };
        let child = command
            .args(["--transport", name_of(relay.transport)])
            .args(["--mode", mode_name(options.mode)])
            .args(["--index", &index.to_string()])
            .args(["--members", &members.to_string()])
            .args(["--relay-bytes", &bytes.0.to_string()])
            .args(["--broadcast-bytes", &bytes.1.to_string()])
            .args(["--rounds", &total.to_string()])
            .args(["--rate", &options.rate_hz.to_string()])
            .arg("--dir")
            .arg(dir)
            .args(["--swarm", id])
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(dir.join(log))?)
            .spawn()
            .context("starting a relay member")?;
        if let Some(cpus) = &options.pin {
            pin(child.id(), cpus)?;
        }
        children.push(child);
    }
    Ok(())
}

/// Waits for every member to end, within `limit`; what went wrong, if anything did.
fn wait_for_members(
    children: &mut [Child],
    pause: &iceoryx2::node::Node<ipc_types::Transport>,
    dir: &Path,
    limit: Duration,
) -> Option<anyhow::Error> {
    let end = Instant::now() + limit;
    let mut failed = None;
    for c in children.iter_mut() {
        while failed.is_none() {
            match c.try_wait() {
                Ok(Some(status)) if !status.success() => {
                    failed = Some(anyhow::anyhow!(
                        "a relay member ended with {status}: see {}",
                        dir.display()
                    ));
                    break;
                }
                Ok(Some(_)) => break,
                _ if Instant::now() > end => {
                    let _ = c.kill();
                    let _ = c.wait();
                    failed = Some(anyhow::anyhow!(
                        "the bare relay did not end within {limit:?}"
                    ));
                    break;
                }
                _ => {
                    if !ipc_types::process::pause(pause, Duration::from_millis(5)) {
                        failed = Some(anyhow::anyhow!("interrupted"));
                    }
                }
            }
        }
    }
    failed
}

fn scheduling_name(s: RobotScheduling) -> &'static str {
    match s {
        RobotScheduling::Batch => "batch",
        RobotScheduling::Normal => "normal",
    }
}

fn mode_name(m: WaitMode) -> &'static str {
    match m {
        WaitMode::Event => "event",
        WaitMode::Spin => "spin",
    }
}

/// `(frames_ns, last_answer_sent_ns, answers)` of each tick of a bare relay's world.
fn parse_world_csv(text: &str) -> Vec<(u64, u64, usize)> {
    text.lines()
        .skip(1)
        .filter_map(|l| {
            let mut f = l.split(',').skip(1).map(|v| v.parse::<u64>().ok());
            Some((f.next()??, f.next()??, usize::try_from(f.next()??).ok()?))
        })
        .collect()
}

/// `round -> (sent_ns, received_ns)` of one member's CSV.
fn parse_member_csv(text: &str) -> BTreeMap<u64, (u64, u64)> {
    text.lines()
        .skip(1)
        .filter_map(|l| {
            let mut f = l.split(',').map(|v| v.parse::<u64>().ok());
            Some((f.next()??, (f.next()??, f.next()??)))
        })
        .collect()
}

/// The legs of the bare relay's rounds from every member's stamps; the first `warmup` rounds
/// and rounds some member missed are left out, and at most `rounds` are kept.
///
/// `one_path`: the members are one chain, each hop a leg; else (chains) the relay is one leg,
/// from the first send to the pivot's broadcast.
pub fn floor_legs(
    members: &[BTreeMap<u64, (u64, u64)>],
    warmup: u64,
    rounds: u64,
    one_path: bool,
) -> Vec<RoundLegs> {
    let Some((first, rest)) = members.split_first() else {
        return Vec::new();
    };
    let n = members.len();
    let mut out = Vec::new();
    for (&round, _) in first.range(warmup..) {
        let Some(stamps) = std::iter::once(first)
            .chain(rest)
            .map(|m| m.get(&round).copied())
            .collect::<Option<Vec<(u64, u64)>>>()
        else {
            continue;
        };
        let receipt = stamps[..n - 1].iter().map(|s| s.1).max().unwrap_or(0);
        let mut points: Vec<u64> = if one_path {
            stamps.iter().map(|s| s.0).collect()
        } else {
            let first_send = stamps[..n - 1].iter().map(|s| s.0).min().unwrap_or(0);
            vec![first_send, stamps[n - 1].0]
        };
        points.push(receipt);
        if points.windows(2).any(|w| w[1] < w[0]) {
            continue;
        }
        let gaps: Vec<u64> = points.windows(2).map(|w| w[1] - w[0]).collect();
        if let Some((broadcast, hops)) = gaps.split_last() {
            out.push(RoundLegs {
                round,
                hops: hops.to_vec(),
                broadcast: *broadcast,
            });
        }
        if out.len() as u64 >= rounds {
            break;
        }
    }
    out
}

fn write_outputs(
    out: &Path,
    report: &ProfileReport,
    all: &[(String, Vec<RoundLegs>)],
) -> anyhow::Result<()> {
    let json = serde_json::to_string_pretty(report)?;
    std::fs::write(out.join("latency.json"), json)?;
    let mut csv = String::from("system,round,leg,ns\n");
    for (system, rounds) in all {
        for r in rounds {
            for (i, h) in r.hops.iter().enumerate() {
                csv.push_str(&format!("{system},{},hop {},{h}\n", r.round, i + 1));
            }
            csv.push_str(&format!("{system},{},broadcast,{}\n", r.round, r.broadcast));
            csv.push_str(&format!(
                "{system},{},end to end,{}\n",
                r.round,
                r.end_to_end()
            ));
        }
    }
    std::fs::write(out.join("latency.csv"), csv)?;
    plot(out, report, all)?;
    Ok(())
}

/// A histogram and a distribution of each system's end-to-end latency.
fn plot(
    out: &Path,
    report: &ProfileReport,
    all: &[(String, Vec<RoundLegs>)],
) -> anyhow::Result<()> {
    let top = report
        .systems
        .iter()
        .map(|s| s.end_to_end.p99)
        .fold(1.0, f64::max)
        * 1.2;
    const BINS: usize = 60;
    let width = top / BINS as f64;
    let mut histogram = Vec::new();
    let mut distribution = Vec::new();
    let mut peak: f64 = 1.0;
    for (i, (system, rounds)) in all.iter().enumerate() {
        if rounds.is_empty() {
            continue;
        }
        let mut us: Vec<f64> = rounds.iter().map(|r| r.end_to_end() as f64 / 1e3).collect();
        us.sort_by(f64::total_cmp);
        let share = histogram_shares(&us, width, BINS);
        peak = share.iter().map(|p| p.1).fold(peak, f64::max);
        let color = PALETTE[i % PALETTE.len()];
        let stroke = if system == "swarm" {
            Stroke::Bold
        } else {
            Stroke::Solid
        };
        histogram.push(Series {
            label: system.clone(),
            points: share,
            color,
            stroke,
        });
        distribution.push(Series {
            label: system.clone(),
            points: distribution_points(&us, top),
            color,
            stroke,
        });
    }
    let title = format!(
        "Group decision latency, end to end: {} robots, {} Hz, {} mode{}",
        report.robots,
        report.rate_hz,
        mode_name(report.mode),
        report
            .pin
            .as_ref()
            .map_or(String::new(), |p| format!(", pinned to CPUs {p:?}"))
    );
    let panels = [
        Panel {
            caption: "Histogram".to_string(),
            x_label: "end to end (µs)".to_string(),
            y_label: "rounds (%)".to_string(),
            x_range: 0.0..top,
            y_range: 0.0..peak * 1.1,
            series: histogram,
        },
        Panel {
            caption: "Distribution (up to 1.2 × the largest p99)".to_string(),
            x_label: "end to end (µs)".to_string(),
            y_label: "rounds at or under (%)".to_string(),
            x_range: 0.0..top,
            y_range: 0.0..100.0,
            series: distribution,
        },
    ];
    write_figure(&out.join("latency"), &title, &panels, (1400, 560))?;
    Ok(())
}

/// The share of `sorted` (µs) in each of `bins` bins of `width`, as (bin centre, %); the last
/// bin holds everything beyond.
fn histogram_shares(sorted: &[f64], width: f64, bins: usize) -> Vec<(f64, f64)> {
    let mut counts = vec![0usize; bins];
    for v in sorted {
        let b = ((v / width) as usize).min(bins - 1);
        counts[b] += 1;
    }
    counts
        .iter()
        .enumerate()
        .map(|(b, &c)| {
            (
                (b as f64 + 0.5) * width,
                100.0 * c as f64 / sorted.len() as f64,
            )
        })
        .collect()
}

/// At most about 400 points of the distribution of `sorted` (µs), cut at `top`: (value, % at
/// or under).
fn distribution_points(sorted: &[f64], top: f64) -> Vec<(f64, f64)> {
    sorted
        .iter()
        .enumerate()
        .filter(|(k, _)| k % (sorted.len() / 400).max(1) == 0)
        .map(|(k, &v)| (v.min(top), 100.0 * (k + 1) as f64 / sorted.len() as f64))
        .collect()
}

/// The size from which the faster iceoryx2 path beats UDS at p50 at every larger size of the
/// sweep, if it does at the largest.
pub fn iceoryx2_ahead_from(sweep: &[SweepPoint]) -> Option<usize> {
    let ahead = |p: &SweepPoint| p.best_iceoryx2().1 < p.uds.p50;
    let first_ahead = sweep.iter().rposition(|p| !ahead(p)).map_or(0, |i| i + 1);
    sweep.get(first_ahead).map(|p| p.bytes)
}

/// Prints the table of a profile.
pub fn print_report(r: &ProfileReport, out: &Path) {
    supervisor::say!(
        "group decision latency: {} robots, {} rounds per s, {} mode{}, robots scheduled {}; relay frame {} B, broadcast {} B",
        r.robots,
        r.rate_hz,
        mode_name(r.mode),
        r.pin
            .as_ref()
            .map_or(String::new(), |p| format!(", pinned to CPUs {p:?}")),
        scheduling_name(r.scheduling),
        r.message_bytes.0,
        r.message_bytes.1
    );
    print_table(r);
    print_ratios(r);
    if let Some(k) = &r.kill {
        supervisor::say!(
            "killed robot-{} after {} rounds: the roster re-formed {:.1} ms later; end to end p50 {} before, {} after ({} rounds over the survivors)",
            k.robot,
            k.at_round,
            k.gap_ms,
            k.before
                .map_or("-".to_string(), |p| format!("{:.1} µs", p.p50)),
            k.after
                .map_or("-".to_string(), |p| format!("{:.1} µs", p.p50)),
            k.rounds_after
        );
    }
    if !r.sweep.is_empty() {
        print_sweep(&r.sweep);
    }
    supervisor::say!(
        "written into {}: latency.csv, latency.json, latency.png, latency.svg",
        out.display()
    );
}

/// Each system's legs and its round end to end, as percentiles.
fn print_table(r: &ProfileReport) {
    supervisor::say!(
        "{:14} {:12} {:>7} {:>9} {:>9} {:>9} {:>9} {:>9}",
        "system",
        "leg (µs)",
        "rounds",
        "p50",
        "p90",
        "p99",
        "p99.9",
        "max"
    );
    for s in &r.systems {
        let shown: Vec<&(String, Percentiles)> = if s.legs.len() <= 5 {
            s.legs.iter().collect()
        } else {
            // many hops: the first two, and the broadcast
            s.legs.iter().take(2).chain(s.legs.last()).collect()
        };
        for (leg, p) in shown
            .into_iter()
            .map(|(l, p)| (l.as_str(), p))
            .chain([("end to end", &s.end_to_end)])
        {
            supervisor::say!("{:14} {:12} {}", s.system, leg, p.columns());
        }
    }
}

/// The ratios between the systems, the rounds never decided and what the host did meanwhile.
fn print_ratios(r: &ProfileReport) {
    if let Some((p50, p99)) = r.swarm_over_floor {
        supervisor::say!("swarm / iceoryx2 floor, end to end: {p50:.2}× at p50, {p99:.2}× at p99");
    }
    let gaps = r.swarm_round_gaps;
    let span = gaps.decided + gaps.missing;
    if span > 0 {
        supervisor::say!(
            "swarm rounds never decided between the measured ones: {} of {span} ({:.2}%)",
            gaps.missing,
            100.0 * gaps.missing as f64 / span as f64
        );
        if let Some(h) = r.host_steal {
            supervisor::say!(
                "host steal time while they ran (the hypervisor held this machine's vCPUs back): {:.0} ms; {} of the {} undecided rounds were due within {} ms before it showed",
                h.stolen_ms,
                h.missing_near_steal,
                gaps.missing,
                crate::steal::STALL_WINDOW_BEFORE_NS / 1_000_000
            );
        }
    }
    if let Some(late) = r.world_late_ticks {
        supervisor::say!("{}", supervisor::launch::late_ticks_line(late));
    }
    print_sense_to_act(r);
    if let Some((p50, p99)) = r.iceoryx2_over_uds {
        supervisor::say!("iceoryx2 / UDS, end to end: {p50:.2}× at p50, {p99:.2}× at p99");
    }
    if let Some((p50, p99)) = r.futex_over_uds {
        supervisor::say!(
            "iceoryx2 with the semaphore event / UDS, end to end: {p50:.2}× at p50, {p99:.2}× at p99"
        );
    }
}

/// Sense to act of the swarm and of its floor started the same way, and their ratio.
fn print_sense_to_act(r: &ProfileReport) {
    for SenseToActRow { system, figures: f } in &r.sense_to_act {
        supervisor::say!(
            "{} sense to act (the world's frames out to the last answer sent): p50 {:.1} µs, p99 {:.1} µs, max {:.1} µs over {} ticks every member answered ({} not)",
            system,
            f.p50_us,
            f.p99_us,
            f.max_us,
            f.answered_ticks,
            f.unanswered_ticks
        );
    }
    if let Some((p50, p99)) = r.sense_over_floor {
        supervisor::say!(
            "swarm / {WORLD_STARTED} floor, sense to act: {p50:.2}× at p50, {p99:.2}× at p99"
        );
    }
}

/// The bare relays' p50 at each payload, and where iceoryx2 overtakes UDS.
fn print_sweep(sweep: &[SweepPoint]) {
    supervisor::say!("payload sweep, bare relays, end to end p50 (µs):");
    supervisor::say!(
        "{:>9} {:>10} {:>15} {:>10}  fastest",
        "bytes",
        "iceoryx2",
        "iceoryx2-futex",
        "uds"
    );
    for p in sweep {
        let (best, at) = p.best_iceoryx2();
        supervisor::say!(
            "{:>9} {:>10.1} {:>15.1} {:>10.1}  {}",
            p.bytes,
            p.iceoryx2.p50,
            p.iceoryx2_futex.p50,
            p.uds.p50,
            if at < p.uds.p50 { best } else { "uds" }
        );
    }
    match iceoryx2_ahead_from(sweep) {
        Some(bytes) => supervisor::say!("iceoryx2 beats UDS from {bytes} B on"),
        None => supervisor::say!("iceoryx2 did not stay ahead of UDS up to the largest size"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn point(bytes: usize, iceoryx2: f64, futex: f64, uds: f64) -> SweepPoint {
        let p = |v: f64| Percentiles::of(&[v]).unwrap();
        SweepPoint {
            bytes,
            iceoryx2: p(iceoryx2),
            iceoryx2_futex: p(futex),
            uds: p(uds),
        }
    }

    #[test]
    fn the_sweep_names_the_size_from_which_iceoryx2_stays_ahead() {
        let sweep = [
            point(128, 120.0, 125.0, 110.0),
            point(1024, 100.0, 130.0, 110.0),
            point(8192, 130.0, 125.0, 120.0),
            point(65536, 140.0, 120.0, 165.0),
            point(1 << 20, 500.0, 410.0, 720.0),
        ];
        assert_eq!(sweep[3].best_iceoryx2(), ("iceoryx2-futex", 120.0));
        assert_eq!(sweep[1].best_iceoryx2(), ("iceoryx2", 100.0));
        // ahead at 1 KiB, behind again at 8 KiB: it counts from 64 KiB
        assert_eq!(iceoryx2_ahead_from(&sweep), Some(65536));
        assert_eq!(iceoryx2_ahead_from(&sweep[3..]), Some(65536));
        assert_eq!(iceoryx2_ahead_from(&sweep[..3]), None);
        assert_eq!(iceoryx2_ahead_from(&[]), None);
    }

    #[test]
    fn budgets_and_cpu_lists_parse_or_say_why_not() {
        assert_eq!(parse_budget("p99=2ms"), Ok(Duration::from_millis(2)));
        assert_eq!(parse_budget("p99=150us"), Ok(Duration::from_micros(150)));
        assert!(
            parse_budget("p50=2ms")
                .unwrap_err()
                .contains("p99=DURATION")
        );
        assert!(
            parse_budget("p99=2parsecs")
                .unwrap_err()
                .contains("s, ms, us or ns")
        );
        assert!(parse_budget("p99=0ms").is_err());
        assert_eq!(parse_cpus("0"), Ok(vec![0]));
        assert_eq!(parse_cpus("0-2,5"), Ok(vec![0, 1, 2, 5]));
        assert!(parse_cpus("2-1").is_err());
        assert!(parse_cpus("x").is_err());
    }

    fn member(rows: &[(u64, u64, u64)]) -> BTreeMap<u64, (u64, u64)> {
        rows.iter().map(|&(r, s, g)| (r, (s, g))).collect()
    }

    #[test]
    fn the_floors_sense_to_act_counts_only_ticks_every_member_answered() {
        // (frames_ns, last_answer_sent_ns, answers) of 3 members
        let mut ticks: Vec<(u64, u64, usize)> =
            (0..100).map(|i| (i * 1000, i * 1000 + 10_000, 3)).collect();
        ticks[7] = (7000, 7_000_000, 2);
        ticks[8] = (8000, 0, 0);
        ticks[99].1 = 99_000 + 50_000;
        let row = SenseToActRow::of_floor(&ticks, 3);
        let f = &row.figures;
        assert_eq!((f.answered_ticks, f.unanswered_ticks), (98, 2));
        assert_eq!(f.p50_us, 10.0);
        assert_eq!(f.max_us, 50.0);
        let swarm = SenseToActRow {
            system: "swarm".to_string(),
            figures: SenseToActReport {
                p50_us: 12.0,
                p99_us: 100.0,
                ..row.figures
            },
        };
        assert_eq!(sense_ratio(&[swarm, row]), Some((1.2, 2.0)));
    }

    #[test]
    fn floor_rounds_split_into_legs_that_add_up() {
        // three members: 0 sends at 100, 1 at 250, the pivot broadcasts at 400; 0 has it at
        // 520, 1 at 480
        let members = [
            member(&[(0, 10, 40), (1, 100, 520), (2, 900, 1200)]),
            member(&[(0, 20, 35), (1, 250, 480)]),
            member(&[(0, 30, 30), (1, 400, 400), (2, 950, 950)]),
        ];
        let legs = floor_legs(&members, 1, 10, true);
        assert_eq!(legs.len(), 1, "round 0 is warm-up, member 1 missed round 2");
        assert_eq!(
            (legs[0].hops.as_slice(), legs[0].broadcast),
            ([150, 150].as_slice(), 120)
        );
        assert_eq!(legs[0].end_to_end(), 420);
        let swarm = summarize("iceoryx2", &legs).unwrap();
        assert_eq!(swarm.legs[0].0, "hop 1");
        assert_eq!(swarm.legs[2].0, "broadcast");
        assert_eq!(swarm.end_to_end.p50, 0.42);
        // as chains, member 1 started its own chain at 90, before member 0's send: the relay
        // is one leg from the first send
        let mut chains = members.clone();
        chains[1].insert(1, (90, 480));
        let legs = floor_legs(&chains, 1, 10, false);
        assert_eq!(
            (legs[0].hops.as_slice(), legs[0].broadcast),
            ([310].as_slice(), 120)
        );
        assert!(floor_legs(&chains, 1, 10, true).is_empty(), "no one path");
    }
}
