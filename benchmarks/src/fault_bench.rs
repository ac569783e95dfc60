//! `swarm fault-bench`: kills random robots of a respawning real-time swarm (the pivot among
//! them) again and again, stops some for longer than the liveness deadline, and measures how
//! the swarm finds them, re-forms, takes them back, and whether anything learned was lost.
//!
//! Every time is taken on CLOCK_MONOTONIC, which all processes of a host share: a fault's
//! instant here against the `sent_ns` stamp of the pivot's broadcast that shows its effect.

use std::collections::{BTreeSet, HashMap};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};
use supervisor::observer::Observer;
use supervisor::run_dir::RunDir;
use supervisor::say;

use anyhow::{Context, bail};
use formation::RobotId;
use ipc_types::Namespace;
use ipc_types::messages::{GroupBroadcast, Heartbeat, Note};
use ipc_types::process::{monotonic_ns, pause};
use ipc_types::services::{self, Receiver};

use nix::sys::signal::Signal;
use rand::rngs::ChaCha8Rng;
use rand::seq::SliceRandom;
use rand::{RngExt, SeedableRng};
use robot_mind::persist::{memory_digest, restore};
use serde::Serialize;
use supervisor::rounds::rounds_missing;
use swarm_config::{ClockMode, SwarmConfig};

use supervisor::rounds::Percentiles;
use supervisor::supervise::{Programs, RespawnPolicy, RunningSwarm, SupervisorEvent};

/// What to run.
#[derive(Debug, Clone)]
pub struct FaultBenchOptions {
    /// Configuration laid over the defaults.
    pub config: Option<PathBuf>,
    /// Robots in the swarm.
    pub robots: u16,
    /// Robots to kill with SIGKILL.
    pub kills: usize,
    /// Robots to stop with SIGSTOP past the liveness deadline, then resume.
    pub stops: usize,
    /// Seed of the choice of targets (and of the swarm).
    pub seed: u64,
    /// Directory of the run.
    pub out: PathBuf,
    /// Where the programs are (default: beside this one).
    pub programs: Option<PathBuf>,
    /// Longest a fault may take to be found, re-formed and healed before it counts as failed.
    pub cycle_timeout: Duration,
}

impl Default for FaultBenchOptions {
    fn default() -> Self {
        Self {
            config: None,
            robots: 3,
            kills: 200,
            stops: 20,
            seed: 1,
            out: PathBuf::from("runs/fault-bench"),
            programs: None,
            cycle_timeout: Duration::from_secs(10),
        }
    }
}

/// How a robot was faulted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum FaultKind {
    /// SIGKILL; the supervisor restarts it.
    Kill,
    /// SIGSTOP past the deadline, then SIGCONT.
    Stop,
}

/// One fault and what followed it.
#[derive(Debug, Clone, Serialize)]
pub struct FaultCycle {
    /// Its number, from 1.
    pub n: usize,
    /// Kill or stop.
    pub kind: FaultKind,
    /// The robot faulted.
    pub robot: RobotId,
    /// Whether it was the pivot.
    pub was_pivot: bool,
    /// Fault → the first broadcast of a roster without it, ms.
    pub found_ms: Option<f64>,
    /// Pivot faulted → the first broadcast of another pivot, ms.
    pub new_pivot_ms: Option<f64>,
    /// Kill → the supervisor's restart (or stop → resume), ms.
    pub restart_ms: Option<f64>,
    /// Restart (or resume) → the first broadcast of a roster with it again, ms.
    pub rejoin_ms: Option<f64>,
    /// Decision rounds that no broadcast completed, from the last before the fault to the
    /// first after it was back.
    pub rounds_lost: u64,
    /// What it had learned by its last heartbeat before the kill (journal sequence).
    pub heartbeat_seq: u64,
    /// What its journal held once it was dead.
    pub journal_seq: u64,
    /// The digest of the memory that journal restores to.
    pub journal_digest: Option<u64>,
    /// What its next incarnation said it held, first thing.
    pub restored_seq: Option<u64>,
    /// Whether that incarnation's memory digest equalled the journal's (checked when it
    /// reported the same sequence, before it learned anything new).
    pub digest_equal: Option<bool>,
    /// Learned records lost: acknowledged but not in the journal, or journaled but not
    /// restored.
    pub learned_lost: u64,
    /// Files no living process owns, once it was back.
    pub stale_files: usize,
    /// Their names.
    pub stale_names: Vec<String>,
    /// Why the cycle did not complete, if it did not.
    pub failure: Option<String>,
}

impl FaultCycle {
    fn new(n: usize, kind: FaultKind, robot: RobotId, was_pivot: bool) -> Self {
        Self {
            n,
            kind,
            robot,
            was_pivot,
            found_ms: None,
            new_pivot_ms: None,
            restart_ms: None,
            rejoin_ms: None,
            rounds_lost: 0,
            heartbeat_seq: 0,
            journal_seq: 0,
            journal_digest: None,
            restored_seq: None,
            digest_equal: None,
            learned_lost: 0,
            stale_files: 0,
            stale_names: Vec::new(),
            failure: None,
        }
    }
}

/// Lines of the processes' logs that tell of trouble.
#[derive(Debug, Clone, Default, Serialize)]
pub struct LogErrors {
    /// `ERROR` lines.
    pub errors: usize,
    /// Lines naming an iceoryx2 `ExceedsMax…` limit.
    pub exceeds_max: usize,
    /// Lines telling of a corrupted service or file.
    pub corrupted: usize,
    /// The first few such lines, as written.
    pub examples: Vec<String>,
}

impl LogErrors {
    /// Counts the trouble in `text`, one log.
    pub fn scan(&mut self, source: &str, text: &str) {
        for line in text.lines() {
            let error = line.contains(" ERROR ") || line.contains("\"level\":\"ERROR\"");
            let exceeds = line.contains("ExceedsMax");
            let corrupt = line.to_lowercase().contains("corrupt");
            self.errors += usize::from(error);
            self.exceeds_max += usize::from(exceeds);
            self.corrupted += usize::from(corrupt);
            if (error || exceeds || corrupt) && self.examples.len() < 5 {
                self.examples.push(format!("{source}: {line}"));
            }
        }
    }
}

/// The figures of a benchmark, with the targets they are held to.
#[derive(Debug, Clone, Serialize)]
pub struct FaultBenchReport {
    /// Robots.
    pub robots: u16,
    /// Liveness deadline of the configuration, ms.
    pub deadline_ms: u64,
    /// Faults carried out.
    pub faults: usize,
    /// Faults whose cycle did not complete.
    pub failed: usize,
    /// Kill → roster without it, ms.
    pub found_killed_ms: Option<Percentiles>,
    /// Stop → roster without it, ms.
    pub found_stopped_ms: Option<Percentiles>,
    /// Pivot killed → another pivot's broadcast, ms.
    pub new_pivot_ms: Option<Percentiles>,
    /// Restart (resume) → roster with it again, ms.
    pub rejoin_ms: Option<Percentiles>,
    /// Kill → restart, ms.
    pub restart_ms: Option<Percentiles>,
    /// Rounds lost per fault.
    pub rounds_lost: Option<Percentiles>,
    /// Rounds lost in all.
    pub rounds_lost_total: u64,
    /// Learned records lost in all.
    pub learned_lost: u64,
    /// Restores whose digest was compared, and how many of those differed.
    pub digests_compared: usize,
    /// Restores whose memory differed from the journal's.
    pub digests_differing: usize,
    /// Stale files after any cycle, at most.
    pub stale_files_max: usize,
    /// Stale files at the end.
    pub stale_files_end: usize,
    /// Trouble in the logs.
    pub log_errors: LogErrors,
}

/// One target and whether it was met.
#[derive(Debug, Clone, Serialize)]
pub struct TargetCheck {
    /// What is measured.
    pub what: String,
    /// The figure.
    pub measured: String,
    /// The target.
    pub target: String,
    /// Whether the figure meets it.
    pub met: bool,
}

impl FaultBenchReport {
    /// The report of `cycles`, with the logs' trouble and the stale files at the end.
    pub fn of(
        cycles: &[FaultCycle],
        robots: u16,
        deadline_ms: u64,
        log_errors: LogErrors,
        stale_files_end: usize,
    ) -> Self {
        let ms = |pick: &dyn Fn(&FaultCycle) -> Option<f64>| {
            let v: Vec<f64> = cycles.iter().filter_map(pick).collect();
            Percentiles::of(&v)
        };
        let kind = |k: FaultKind| move |c: &FaultCycle| c.kind == k;
        let compared: Vec<bool> = cycles.iter().filter_map(|c| c.digest_equal).collect();
        Self {
            robots,
            deadline_ms,
            faults: cycles.len(),
            failed: cycles.iter().filter(|c| c.failure.is_some()).count(),
            found_killed_ms: ms(&|c| c.found_ms.filter(|_| kind(FaultKind::Kill)(c))),
            found_stopped_ms: ms(&|c| c.found_ms.filter(|_| kind(FaultKind::Stop)(c))),
            new_pivot_ms: ms(&|c| c.new_pivot_ms.filter(|_| kind(FaultKind::Kill)(c))),
            rejoin_ms: ms(&|c| c.rejoin_ms),
            restart_ms: ms(&|c| c.restart_ms.filter(|_| kind(FaultKind::Kill)(c))),
            rounds_lost: ms(&|c| Some(c.rounds_lost as f64)),
            rounds_lost_total: cycles.iter().map(|c| c.rounds_lost).sum(),
            learned_lost: cycles.iter().map(|c| c.learned_lost).sum(),
            digests_compared: compared.len(),
            digests_differing: compared.iter().filter(|&&e| !e).count(),
            stale_files_max: cycles.iter().map(|c| c.stale_files).max().unwrap_or(0),
            stale_files_end,
            log_errors,
        }
    }

    /// The benchmark's targets, each with the figure measured.
    pub fn targets(&self) -> Vec<TargetCheck> {
        let p99 = |p: &Option<Percentiles>| p.map(|p| p.p99);
        let max = |p: &Option<Percentiles>| p.map(|p| p.max);
        let within = |what: &str, v: Option<f64>, stat: &str, limit: f64| TargetCheck {
            what: what.to_string(),
            measured: v.map_or("none measured".to_string(), |v| format!("{stat} {v:.1} ms")),
            target: format!("≤ {limit:.0} ms"),
            met: v.is_some_and(|v| v <= limit),
        };
        let zero = |what: &str, n: u64| TargetCheck {
            what: what.to_string(),
            measured: n.to_string(),
            target: "0".to_string(),
            met: n == 0,
        };
        vec![
            within(
                "killed robot found",
                p99(&self.found_killed_ms),
                "p99",
                30.0,
            ),
            within(
                "stopped robot found",
                max(&self.found_stopped_ms),
                "max",
                self.deadline_ms as f64 + 20.0,
            ),
            within("new pivot", p99(&self.new_pivot_ms), "p99", 300.0),
            within("rejoin after restart", max(&self.rejoin_ms), "max", 1000.0),
            zero("faults not healed", self.failed as u64),
            zero(
                "learned records lost",
                self.learned_lost + self.digests_differing as u64,
            ),
            zero(
                "stale files",
                self.stale_files_max.max(self.stale_files_end) as u64,
            ),
            zero(
                "ExceedsMax or corrupted-service errors",
                (self.log_errors.exceeds_max + self.log_errors.corrupted) as u64,
            ),
        ]
    }
}

/// The learned records a restart lost: acknowledged in a heartbeat but not journaled, plus
/// journaled but not restored.
pub fn learned_lost(heartbeat_seq: u64, journal_seq: u64, restored_seq: u64) -> u64 {
    heartbeat_seq.saturating_sub(journal_seq) + journal_seq.saturating_sub(restored_seq)
}

/// What the observer has heard of the swarm, and what the supervisor did.
struct Watch {
    broadcasts: Receiver<GroupBroadcast>,
    heartbeats: Receiver<Heartbeat>,
    /// Broadcasts since the watch was last cleared.
    recent: Vec<GroupBroadcast>,
    /// Every round a broadcast completed.
    rounds: BTreeSet<u64>,
    last: Option<GroupBroadcast>,
    /// The newest heartbeat of each robot.
    beats: HashMap<RobotId, Heartbeat>,
    /// Heartbeats since the watch was last cleared.
    recent_beats: Vec<Heartbeat>,
    /// What the supervisor did since the watch was last cleared, with when it was seen.
    events: Vec<(u64, SupervisorEvent)>,
}

impl Watch {
    fn pump(&mut self, observer: &Observer, running: &mut RunningSwarm, policy: &RespawnPolicy) {
        for b in observer.take(&self.broadcasts) {
            if b.kind == 0 {
                self.rounds.insert(b.round);
            }
            self.recent.push(b);
            self.last = Some(b);
        }
        for h in observer.take(&self.heartbeats) {
            if let Ok(id) = RobotId::new(h.robot_id) {
                self.beats.insert(id, h);
            }
            self.recent_beats.push(h);
        }
        for e in running.supervise(policy) {
            self.events.push((monotonic_ns(), e));
        }
    }

    fn clear(&mut self) {
        self.recent.clear();
        self.recent_beats.clear();
        self.events.clear();
    }

    fn last_round(&self) -> u64 {
        self.rounds.last().copied().unwrap_or(0)
    }

    /// The first broadcast sent at or after `since_ns` that satisfies `pred`.
    fn first_since(
        &self,
        since_ns: u64,
        pred: impl Fn(&GroupBroadcast) -> bool,
    ) -> Option<&GroupBroadcast> {
        self.recent
            .iter()
            .find(|b| b.sent_ns >= since_ns && pred(b))
    }

    /// When the supervisor did something to `robot` that `pred` picks.
    fn event_of(&self, robot: RobotId, pred: impl Fn(&SupervisorEvent) -> bool) -> Option<u64> {
        self.events
            .iter()
            .find(|(_, e)| pred(e) && e.robot() == robot)
            .map(|(at, _)| *at)
    }
}

/// The progress bar's count and message, or a line every 20 faults without a terminal.
fn show_progress(bar: Option<&indicatif::ProgressBar>, cycles: &[FaultCycle]) {
    match bar {
        Some(b) => {
            b.inc(1);
            b.set_message(progress_message(cycles));
        }
        None if cycles.len().is_multiple_of(20) => {
            eprintln!("{} faults: {}", cycles.len(), progress_message(cycles));
        }
        None => {}
    }
}

fn ms_between(from_ns: u64, to_ns: u64) -> f64 {
    to_ns.saturating_sub(from_ns) as f64 / 1e6
}

/// Runs the benchmark, prints its table and writes `fault-bench.json` and `fault-bench.csv`
/// into the run directory.
pub fn fault_bench(options: &FaultBenchOptions) -> anyhow::Result<FaultBenchReport> {
    if options.robots < 2 {
        bail!(
            "--robots {} leaves no swarm to re-form: give 2 or more",
            options.robots
        );
    }
    let config = bench_config(options)?;
    let out = &options.out;
    let (logs, state) = fresh_run_dir(out)?;
    let run = RunDir::at(out);
    run.prepare(&config)?;
    let programs = Programs::in_dir_or_beside(options.programs.as_deref())?;
    let swarm_id = supervisor::launch::fresh_swarm_id();
    let spec = run.spec(&swarm_id, options.robots, Some(state.clone()));
    let ns = Namespace::new(&swarm_id)?;
    let observer = Observer::attach(&ns, "observer-fault-bench", options.robots)?;
    let mut watch = Watch {
        broadcasts: observer.broadcasts()?,
        heartbeats: observer.heartbeats()?,
        recent: Vec::new(),
        rounds: BTreeSet::new(),
        last: None,
        beats: HashMap::new(),
        recent_beats: Vec::new(),
        events: Vec::new(),
    };
    let notes = observer.notes()?;
    let mut running = RunningSwarm::launch(programs, spec)?;
    let bench = Bench {
        config: &config,
        options,
        observer: &observer,
        ns: &ns,
        state: &state,
        policy: RespawnPolicy::default(),
    };
    let outcome = bench.run(&mut running, &mut watch, &notes);
    let stale_end = stale_files_once_settled(&ns);
    running.shutdown(Duration::from_secs(3));
    drop(watch);
    drop(notes);
    drop(observer);
    running.namespace().remove_files()?;
    drop(running);
    let cycles = outcome?;

    let mut log_errors = LogErrors::default();
    for e in std::fs::read_dir(&logs)?.flatten() {
        let text = std::fs::read_to_string(e.path()).unwrap_or_default();
        log_errors.scan(&e.file_name().to_string_lossy(), &text);
    }
    let report = FaultBenchReport::of(
        &cycles,
        options.robots,
        config.liveness().deadline_ms,
        log_errors,
        stale_end,
    );
    write_outputs(out, &report, &cycles)?;
    print_report(&report, out);
    Ok(report)
}

/// The configuration the benchmark runs: the given one, real time, endless, with the
/// benchmark's robots and seed.
fn bench_config(options: &FaultBenchOptions) -> anyhow::Result<SwarmConfig> {
    let mut config = SwarmConfig::load_or_default(options.config.as_deref())?;
    config.swarm.robots = options.robots;
    config.swarm.seed = options.seed;
    config.swarm.duration = 0.0;
    config.swarm.clock = ClockMode::Realtime;
    config
        .validate()
        .context("the benchmark's settings break a rule")?;
    Ok(config)
}

/// Empty `logs/` and `state/` in `out`. The benchmark starts from void memories: it clears its
/// own earlier state, never another's.
fn fresh_run_dir(out: &Path) -> anyhow::Result<(PathBuf, PathBuf)> {
    let run = RunDir::at(out);
    let (logs, state) = (run.logs(), run.state());
    if state.exists() && !out.join("fault-bench.json").exists() {
        bail!(
            "{} holds robot state that no fault benchmark wrote: give another --out",
            out.display()
        );
    }
    for dir in [&logs, &state] {
        if dir.exists() {
            std::fs::remove_dir_all(dir).with_context(|| format!("clearing {}", dir.display()))?;
        }
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    Ok((logs, state))
}

/// The files no living process owns, once the world has had up to 2 s to clean up after the
/// last fault.
fn stale_files_once_settled(ns: &Namespace) -> usize {
    let mut stale = 0;
    let settle_end = Instant::now() + Duration::from_secs(2);
    while Instant::now() < settle_end {
        stale = ns.stale_files().map(|f| f.len()).unwrap_or(0);
        if stale == 0 {
            break;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    stale
}

/// What the cycles of a benchmark share.
struct Bench<'a> {
    config: &'a SwarmConfig,
    options: &'a FaultBenchOptions,
    observer: &'a Observer,
    ns: &'a Namespace,
    state: &'a Path,
    policy: RespawnPolicy,
}

impl Bench<'_> {
    fn run(
        &self,
        running: &mut RunningSwarm,
        watch: &mut Watch,
        notes: &services::Sender<Note>,
    ) -> anyhow::Result<Vec<FaultCycle>> {
        let robots = self.options.robots;
        let mut rng = ChaCha8Rng::seed_from_u64(self.options.seed);
        let mut kinds: Vec<FaultKind> = std::iter::repeat_n(FaultKind::Kill, self.options.kills)
            .chain(std::iter::repeat_n(FaultKind::Stop, self.options.stops))
            .collect();
        kinds.shuffle(&mut rng);
        let bar = supervisor::launch::count_bar(kinds.len() as u64);
        let mut kills_at: HashMap<RobotId, Vec<Instant>> = HashMap::new();
        let mut cycles = Vec::new();

        self.until(running, watch, Duration::from_secs(60), |w| {
            w.last
                .is_some_and(|b| b.roster_in_use().len() == usize::from(robots))
                && w.recent.iter().filter(|b| b.kind == 0).count() >= 10
        })
        .context("the swarm never formed with every robot")?;

        for (i, kind) in kinds.into_iter().enumerate() {
            let robot = self.next_target(running, watch, &kills_at, &mut rng)?;
            let now = Instant::now();
            if kind == FaultKind::Kill {
                kills_at.entry(robot).or_default().push(now);
            }
            let cycle = self.cycle(i + 1, kind, robot, running, watch, notes)?;
            if let Some(why) = &cycle.failure {
                let text = format!("fault {}: {why}", cycle.n);
                match &bar {
                    Some(b) => b.println(text),
                    None => eprintln!("{text}"),
                }
            }
            cycles.push(cycle);
            show_progress(bar.as_ref(), &cycles);
            if !pause(self.observer.node(), Duration::ZERO) {
                eprintln!("interrupted: reporting the {} faults done", cycles.len());
                break;
            }
        }
        if let Some(b) = bar {
            b.finish_and_clear();
        }
        Ok(cycles)
    }

    /// The robot to strike next, drawn from `rng` among those the supervisor would not give
    /// up on: it gives up after more than 3 deaths in 5 s, so the benchmark keeps within that
    /// (with a margin), or it would measure giving up. When every robot has used its deaths, it
    /// waits for the oldest to leave the window.
    fn next_target(
        &self,
        running: &mut RunningSwarm,
        watch: &mut Watch,
        kills_at: &HashMap<RobotId, Vec<Instant>>,
        rng: &mut ChaCha8Rng,
    ) -> anyhow::Result<RobotId> {
        let robots = self.options.robots;
        let window = self.policy.window + self.policy.window / 10;
        let in_window = |r: RobotId, now: Instant| -> Vec<Instant> {
            kills_at.get(&r).map_or_else(Vec::new, |v| {
                v.iter()
                    .copied()
                    .filter(|t| now.duration_since(*t) < window)
                    .collect()
            })
        };
        let now = Instant::now();
        let ready = RobotId::all(robots)
            .map(|r| {
                let recent = in_window(r, now);
                match recent.len().checked_sub(self.policy.max_deaths) {
                    None => now,
                    Some(over) => recent[over] + window,
                }
            })
            .min()
            .context("a swarm without robots")?;
        if ready > now {
            self.until(running, watch, ready - now + window, |_| {
                Instant::now() >= ready
            })
            .context("waiting for a robot the supervisor would not give up on")?;
        }
        let now = Instant::now();
        let eligible: Vec<RobotId> = RobotId::all(robots)
            .filter(|&r| in_window(r, now).len() < self.policy.max_deaths)
            .collect();
        if eligible.is_empty() {
            bail!("no robot may be killed without the supervisor giving up on it");
        }
        Ok(eligible[rng.random_range(0..eligible.len())])
    }

    /// Pumps the watch and the supervisor until `done` holds; errs after `timeout`.
    fn until(
        &self,
        running: &mut RunningSwarm,
        watch: &mut Watch,
        timeout: Duration,
        mut done: impl FnMut(&Watch) -> bool,
    ) -> anyhow::Result<()> {
        let end = Instant::now() + timeout;
        loop {
            watch.pump(self.observer, running, &self.policy);
            if done(watch) {
                return Ok(());
            }
            if running.world_exited().is_some() {
                bail!("the world ended");
            }
            if Instant::now() >= end {
                bail!("not within {timeout:?}");
            }
            // a signal-aware pause: Ctrl-C ends the benchmark
            if !pause(self.observer.node(), Duration::from_micros(500)) {
                bail!("interrupted");
            }
        }
    }

    /// One fault: carries it out, times how the swarm finds it and heals, and checks what
    /// the robot came back with.
    fn cycle(
        &self,
        n: usize,
        kind: FaultKind,
        robot: RobotId,
        running: &mut RunningSwarm,
        watch: &mut Watch,
        notes: &services::Sender<Note>,
    ) -> anyhow::Result<FaultCycle> {
        watch.pump(self.observer, running, &self.policy);
        let before = watch.last.context("no broadcast yet")?;
        let was_pivot = before.lead == robot.get();
        let mut c = FaultCycle::new(n, kind, robot, was_pivot);
        let old_beat = watch.beats.get(&robot).copied();
        c.heartbeat_seq = old_beat.map_or(0, |h| h.learned_seq);
        let old_incarnation = old_beat.map(|h| h.incarnation);
        let round_before = watch.last_round();
        watch.clear();
        let timeout = self.options.cycle_timeout;

        let faulted_ns = monotonic_ns();
        let (signal, verb) = match kind {
            FaultKind::Kill => (Signal::SIGKILL, "killed"),
            FaultKind::Stop => (Signal::SIGSTOP, "stopped"),
        };
        running.signal_robot(robot, signal)?;
        let role = if was_pivot { "pivot" } else { "follower" };
        let _ = notes.send_copy(Note::new(
            &format!("fault-bench: {verb} {robot} ({role}), fault {n}"),
            faulted_ns,
        ));
        let outcome = self.follow(&mut c, faulted_ns, old_incarnation, running, watch);
        if kind == FaultKind::Stop {
            running.signal_robot(robot, Signal::SIGCONT)?;
        }
        if let Err(e) = outcome {
            c.failure = Some(format!("{verb} {robot}: {e:#}"));
        }
        // whatever happened, wait for the whole swarm to be back before the next fault
        let robots = usize::from(self.options.robots);
        let mut full_since: Option<u64> = None;
        let healed = self.until(running, watch, timeout, |w| {
            if w.last.is_none_or(|b| b.roster_in_use().len() != robots) {
                full_since = None;
                return false;
            }
            let since = *full_since.get_or_insert(w.last_round());
            w.last_round() >= since + 3
        });
        if let Err(e) = healed {
            c.failure
                .get_or_insert(format!("the swarm did not re-form over every robot: {e:#}"));
        }
        c.rounds_lost = rounds_missing(&watch.rounds, round_before, watch.last_round());
        let stale = self.ns.stale_files().unwrap_or_default();
        c.stale_files = stale.len();
        c.stale_names = stale.iter().map(|p| p.display().to_string()).collect();
        Ok(c)
    }

    /// Follows a fault from the signal to the robot's return, filling in `c`.
    fn follow(
        &self,
        c: &mut FaultCycle,
        faulted_ns: u64,
        old_incarnation: Option<u64>,
        running: &mut RunningSwarm,
        watch: &mut Watch,
    ) -> anyhow::Result<()> {
        let robot = c.robot;
        let timeout = self.options.cycle_timeout;
        let without = |b: &GroupBroadcast| !b.roster_in_use().contains(&robot.get());
        self.until(running, watch, timeout, |w| {
            w.first_since(faulted_ns, without).is_some()
        })
        .context("never left the roster")?;
        c.found_ms = watch
            .first_since(faulted_ns, without)
            .map(|b| ms_between(faulted_ns, b.sent_ns));
        if c.was_pivot {
            let other = |b: &GroupBroadcast| b.pivot != robot.get();
            self.until(running, watch, timeout, |w| {
                w.first_since(faulted_ns, other).is_some()
            })
            .context("no other pivot")?;
            c.new_pivot_ms = watch
                .first_since(faulted_ns, other)
                .map(|b| ms_between(faulted_ns, b.sent_ns));
        }

        let back_ns = match c.kind {
            FaultKind::Kill => self.await_restart(c, faulted_ns, running, watch)?,
            FaultKind::Stop => {
                // hung well past the deadline, then resumed: it must catch up and rejoin
                let deadline = Duration::from_millis(self.config.liveness().deadline_ms);
                let hold = Instant::now() + deadline * 2;
                let _ = self.until(running, watch, deadline * 3, |_| Instant::now() >= hold);
                running.signal_robot(robot, Signal::SIGCONT)?;
                monotonic_ns()
            }
        };
        c.restart_ms = Some(ms_between(faulted_ns, back_ns));

        let with = |b: &GroupBroadcast| b.roster_in_use().contains(&robot.get());
        self.until(running, watch, timeout, |w| {
            w.first_since(back_ns, with).is_some()
        })
        .context("never rejoined")?;
        c.rejoin_ms = watch
            .first_since(back_ns, with)
            .map(|b| ms_between(back_ns, b.sent_ns));
        if c.kind == FaultKind::Kill {
            let first = watch
                .recent_beats
                .iter()
                .find(|h| h.robot_id == robot.get() && Some(h.incarnation) != old_incarnation)
                .context("no heartbeat of its new incarnation")?;
            c.restored_seq = Some(first.learned_seq);
            // compared only while it holds just what it restored, before it learns more
            if first.learned_seq == c.journal_seq {
                c.digest_equal = Some(c.journal_digest == Some(first.memory_digest));
            }
            c.learned_lost = learned_lost(c.heartbeat_seq, c.journal_seq, first.learned_seq);
        }
        Ok(())
    }

    /// A killed robot: waits for the supervisor to see it die, reads its journal while it is
    /// dead, and waits for its restart; when it was restarted (ns).
    fn await_restart(
        &self,
        c: &mut FaultCycle,
        faulted_ns: u64,
        running: &mut RunningSwarm,
        watch: &mut Watch,
    ) -> anyhow::Result<u64> {
        let robot = c.robot;
        let timeout = self.options.cycle_timeout;
        let died = |e: &SupervisorEvent| matches!(e, SupervisorEvent::Died { .. });
        self.until(running, watch, timeout, |w| {
            w.event_of(robot, died).is_some()
        })
        .context("the supervisor never saw it die")?;
        // dead and not yet restarted (the first backoff is 50 ms): the journal is still, and
        // holds everything the robot will come back with
        let restored = restore(self.state, robot).context("its journal")?;
        c.journal_seq = restored.seq;
        c.journal_digest = Some(memory_digest(&restored.memory));
        let restarted = |e: &SupervisorEvent| matches!(e, SupervisorEvent::Restarted { .. });
        self.until(running, watch, timeout, |w| {
            w.event_of(robot, restarted).is_some()
        })
        .context("never restarted")?;
        Ok(watch.event_of(robot, restarted).unwrap_or(faulted_ns))
    }
}

fn progress_message(cycles: &[FaultCycle]) -> String {
    let found: Vec<f64> = cycles
        .iter()
        .filter(|c| c.kind == FaultKind::Kill)
        .filter_map(|c| c.found_ms)
        .collect();
    let failed = cycles.iter().filter(|c| c.failure.is_some()).count();
    match Percentiles::of(&found) {
        Some(p) => format!(
            "killed found p50 {:.1} ms, max {:.1} ms; {failed} failed",
            p.p50, p.max
        ),
        None => format!("{failed} failed"),
    }
}

fn write_outputs(
    out: &Path,
    report: &FaultBenchReport,
    cycles: &[FaultCycle],
) -> anyhow::Result<()> {
    #[derive(Serialize)]
    struct Written<'a> {
        report: &'a FaultBenchReport,
        targets: Vec<TargetCheck>,
        cycles: &'a [FaultCycle],
    }
    let json = serde_json::to_string_pretty(&Written {
        report,
        targets: report.targets(),
        cycles,
    })?;
    let path = out.join("fault-bench.json");
    std::fs::write(&path, json).with_context(|| format!("writing {}", path.display()))?;
    let opt = |v: Option<f64>| v.map_or(String::new(), |v| format!("{v:.3}"));
    let mut csv = String::from(
        "n,kind,robot,was_pivot,found_ms,new_pivot_ms,restart_ms,rejoin_ms,rounds_lost,heartbeat_seq,journal_seq,restored_seq,digest_equal,learned_lost,stale_files,failure\n",
    );
    for c in cycles {
        csv.push_str(&format!(
            "{},{:?},{},{},{},{},{},{},{},{},{},{},{},{},{},{}\n",
            c.n,
            c.kind,
            c.robot,
            c.was_pivot,
            opt(c.found_ms),
            opt(c.new_pivot_ms),
            opt(c.restart_ms),
            opt(c.rejoin_ms),
            c.rounds_lost,
            c.heartbeat_seq,
            c.journal_seq,
            c.restored_seq.map_or(String::new(), |s| s.to_string()),
            c.digest_equal.map_or(String::new(), |d| d.to_string()),
            c.learned_lost,
            c.stale_files,
            c.failure.as_deref().unwrap_or("").replace([',', '\n'], ";"),
        ));
    }
    let path = out.join("fault-bench.csv");
    std::fs::write(&path, csv).with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

/// Prints the benchmark's table and its targets.
pub fn print_report(r: &FaultBenchReport, out: &Path) {
    say!(
        "fault benchmark: {} robots, {} faults ({} did not heal), liveness deadline {} ms",
        r.robots,
        r.faults,
        r.failed,
        r.deadline_ms
    );
    say!(
        "{:34} {:>6} {:>9} {:>9} {:>9} {:>9} {:>9}",
        "",
        "count",
        "p50",
        "p90",
        "p99",
        "p99.9",
        "max"
    );
    let rows: [(&str, &Option<Percentiles>, &str); 6] = [
        ("killed: found (ms)", &r.found_killed_ms, "ms"),
        ("pivot killed: new pivot (ms)", &r.new_pivot_ms, "ms"),
        ("stopped: found (ms)", &r.found_stopped_ms, "ms"),
        ("kill → restart (ms)", &r.restart_ms, "ms"),
        ("restart/resume → rejoin (ms)", &r.rejoin_ms, "ms"),
        ("rounds lost per fault", &r.rounds_lost, ""),
    ];
    for (name, p, _) in rows {
        match p {
            Some(p) => say!("{name:33} {}", p.columns()),
            None => say!("{name:33} {:>7}", 0),
        }
    }
    say!(
        "rounds lost in all: {}; learned records lost: {}; restores compared by digest: {} ({} differed)",
        r.rounds_lost_total,
        r.learned_lost,
        r.digests_compared,
        r.digests_differing
    );
    say!(
        "stale files: at most {} after a fault, {} at the end; log lines: {} ERROR, {} ExceedsMax, {} corrupted",
        r.stale_files_max,
        r.stale_files_end,
        r.log_errors.errors,
        r.log_errors.exceeds_max,
        r.log_errors.corrupted
    );
    for line in &r.log_errors.examples {
        say!("  {line}");
    }
    say!("targets:");
    for t in r.targets() {
        say!(
            "  {} {:38} {:>22}  (target {})",
            if t.met { "met   " } else { "MISSED" },
            t.what,
            t.measured,
            t.target
        );
    }
    say!(
        "written into {}: fault-bench.json, fault-bench.csv, recording.bin, logs/",
        out.display()
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn learned_records_lost_by_hand() {
        assert_eq!(learned_lost(10, 10, 10), 0);
        assert_eq!(
            learned_lost(8, 10, 10),
            0,
            "journaled ahead of the heartbeat"
        );
        assert_eq!(
            learned_lost(12, 10, 10),
            2,
            "acknowledged but not journaled"
        );
        assert_eq!(learned_lost(10, 10, 7), 3, "journaled but not restored");
        assert_eq!(learned_lost(10, 10, 11), 0, "learned more since");
    }

    #[test]
    fn log_scan_counts_each_kind_of_trouble() {
        let mut e = LogErrors::default();
        e.scan(
            "robot-1.log",
            "2026 INFO all well\n2026 ERROR lost: ExceedsMaxSupportedPublishers\n\
             2026 WARN journal tail corrupt, dropped\n",
        );
        assert_eq!((e.errors, e.exceeds_max, e.corrupted), (1, 1, 1));
        assert_eq!(e.examples.len(), 2);
    }

    fn cycle(kind: FaultKind, found: f64) -> FaultCycle {
        let mut c = FaultCycle::new(1, kind, RobotId::new(2).unwrap(), false);
        c.found_ms = Some(found);
        c.rejoin_ms = Some(400.0);
        c
    }

    #[test]
    fn the_report_separates_kills_from_stops_and_checks_the_targets() {
        let mut cycles: Vec<FaultCycle> = (1..=99)
            .map(|i| cycle(FaultKind::Kill, f64::from(i) / 10.0))
            .collect();
        cycles.push(cycle(FaultKind::Kill, 40.0));
        cycles[5].was_pivot = true;
        cycles[5].new_pivot_ms = Some(120.0);
        cycles.push(cycle(FaultKind::Stop, 310.0));
        let r = FaultBenchReport::of(&cycles, 3, 300, LogErrors::default(), 0);
        let killed = r.found_killed_ms.unwrap();
        assert_eq!((killed.count, killed.p99, killed.max), (100, 9.9, 40.0));
        assert_eq!(r.found_stopped_ms.unwrap().max, 310.0);
        let t = r.targets();
        assert!(t.iter().all(|t| t.met), "{t:?}");
        cycles[0].learned_lost = 1;
        cycles.push(cycle(FaultKind::Stop, 321.0));
        let r = FaultBenchReport::of(&cycles, 3, 300, LogErrors::default(), 0);
        let missed: Vec<String> = r
            .targets()
            .into_iter()
            .filter(|t| !t.met)
            .map(|t| t.what)
            .collect();
        assert_eq!(missed, ["stopped robot found", "learned records lost"]);
    }
}
