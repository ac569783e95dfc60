//! `swarm launch`: runs a swarm of real processes in a fresh namespace, shows its progress,
//! ends it cleanly, and writes what it did into a run directory.

use crate::observer::Observer;
use crate::run_dir::RunDir;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use anyhow::Context;
use formation::RobotId;
use indicatif::{ProgressBar, ProgressStyle};
use ipc_types::messages::{GroupBroadcast, RoundReport, WorldStatus};
use ipc_types::services::{Receiver, Sender};
use serde::Serialize;
use swarm_config::{ClockMode, SwarmConfig};
use world_engine::recording::{Record, read_recording_until_damage};
use world_engine::stats::{RobotSummary, RunStats, SenseToActReport};

use crate::faults::{Injector, ThisHost};
use crate::rounds::{Percentiles, RoundTracker};
use crate::supervise::{Ending, HostPart, Programs, RespawnPolicy, RunningSwarm, SwarmSpec};
use ipc_types::messages::Note;
use ipc_types::process::{monotonic_ns, pause};
use paper_figures::plot::write_trajectory;
use swarm_config::HostLayout;

/// What to launch.
#[derive(Debug, Clone, Default)]
pub struct LaunchOptions {
    /// Configuration laid over the defaults.
    pub config: Option<PathBuf>,
    /// Number of robots (overrides `swarm.robots`).
    pub robots: Option<u16>,
    /// Seed (overrides `swarm.seed`).
    pub seed: Option<u64>,
    /// Simulated seconds (overrides `swarm.duration`; 0 runs until Ctrl-C).
    pub duration: Option<f64>,
    /// Real time instead of lockstep.
    pub realtime: bool,
    /// Run directory (default `runs/<time>-<swarm>`).
    pub out: Option<PathBuf>,
    /// Swarm id (default: a fresh one).
    pub swarm: Option<String>,
    /// Where the programs are (default: beside this one).
    pub programs: Option<PathBuf>,
    /// Hide the progress bar.
    pub quiet: bool,
    /// Restart a robot that dies (with backoff; given up after more than 3 deaths in 5 s).
    pub respawn: bool,
    /// A fault plan to carry out (see [`crate::faults`]).
    pub faults: Option<PathBuf>,
    /// Seed of the plan's `random` targets.
    pub fault_seed: u64,
    /// Where robots keep what they learn (default: `<run>/state`).
    pub state: Option<PathBuf>,
    /// The layout of a swarm that spans hosts; with it, only `host`'s part runs here.
    pub hosts: Option<PathBuf>,
    /// This host's name in the layout.
    pub host: Option<String>,
    /// The network namespace this host's processes run in (hosts that share a machine).
    pub netns: Option<String>,
    /// The swarm's credentials (default: beside the layout, `hosts.credentials`).
    pub credentials: Option<PathBuf>,
    /// Plain TCP between the hosts' gateways: no credentials asked, none shown.
    pub insecure: bool,
    /// No flight records and no `run.mcap` (the world's recording is still written).
    pub no_flight_record: bool,
}

/// One process's resources.
#[derive(Debug, Clone, Serialize)]
pub struct ProcessReport {
    /// `world` or `robot-<id>`.
    pub process: String,
    /// Its pid.
    pub pid: Option<u32>,
    /// Peak resident memory, KiB.
    pub peak_rss_kib: Option<u64>,
    /// Exit code (`None`: ended by a signal).
    pub exit_code: Option<i32>,
    /// Whether it had to be killed.
    pub forced: bool,
}

/// What a launch did: the content of `summary.json`.
#[derive(Debug, Clone, Serialize)]
pub struct LaunchSummary {
    /// The swarm id.
    pub swarm: String,
    /// The seed.
    pub seed: u64,
    /// Robots.
    pub robots: u16,
    /// `lockstep` or `realtime`.
    pub clock: String,
    /// Control ticks per simulated second.
    pub control_hz: f64,
    /// Ticks run.
    pub ticks: u64,
    /// Simulated seconds.
    pub sim_time_s: f64,
    /// Wall seconds from tick 0 to the end.
    pub wall_s: f64,
    /// Simulated seconds per wall second.
    pub real_time_factor: f64,
    /// Real-time ticks the world started more than half a period late, moving its schedule
    /// on (0 in lockstep).
    pub late_ticks: u64,
    /// From the world's first frame of a tick to its last answer (taken in lockstep, published
    /// in real time), as the world timed it.
    pub sense_to_act: Option<SenseToActReport>,
    /// Whether Ctrl-C (or SIGTERM) ended it early.
    pub interrupted: bool,
    /// Per robot.
    pub per_robot: Vec<RobotSummary>,
    /// Per process.
    pub processes: Vec<ProcessReport>,
    /// Files of the namespace removed at the end.
    pub namespace_files_removed: usize,
    /// The decision rounds the observer saw complete.
    pub rounds: RoundsSummary,
    /// Every epoch: `(first tick seen, epoch number, pivot)`.
    pub epochs: Vec<(u64, u32, u16)>,
    /// What the fault plan did and the supervisor saw, in order.
    pub faults: Vec<String>,
    /// Files a killed launch of this swarm had left, removed before it started.
    pub cleared_before_start: usize,
    /// How it ended (and so the exit code).
    pub end: RunEnd,
    /// How the world died, if it did.
    pub world_died: Option<String>,
    /// Robots the supervisor gave up on.
    pub given_up: Vec<RobotId>,
    /// Where the recording stopped being readable, if it did (a world killed mid-write).
    pub recording_damage: Option<String>,
    /// What `run.mcap` holds.
    pub mcap: Option<McapWritten>,
    /// Why `run.mcap` could not be written, if it could not.
    pub mcap_error: Option<String>,
}

/// The run's MCAP file, as the launch wrote it.
#[derive(Debug, Clone, Serialize)]
pub struct McapWritten {
    /// Its size.
    pub bytes: u64,
    /// Messages in it.
    pub messages: u64,
    /// Its channels and their messages.
    pub channels: Vec<swarm_export::ChannelCount>,
    /// Seconds writing it took, after the run.
    pub export_s: f64,
}

/// Writes the run's MCAP file from what its processes recorded.
fn write_mcap(out: &RunDir) -> Result<McapWritten, String> {
    let started = Instant::now();
    let s = swarm_export::export_run(out.path())
        .map_err(|e| format!("{:#}", anyhow::Error::from(e)))?;
    Ok(McapWritten {
        bytes: s.bytes,
        messages: s.messages,
        channels: s.channels,
        export_s: started.elapsed().as_secs_f64(),
    })
}

/// The decision rounds of a launch, as their members reported them.
#[derive(Debug, Clone, Serialize, Default)]
pub struct RoundsSummary {
    /// Rounds every member reported.
    pub complete: usize,
    /// Rounds some member's report never reached the observer.
    pub incomplete: usize,
    /// From the first member's send to the last member's receipt of the broadcast, µs.
    pub end_to_end_us: Option<Percentiles>,
    /// From the first member's send to the pivot's broadcast, µs.
    pub relay_us: Option<Percentiles>,
    /// Each leg of the relay, between the two robots that ran it, over every round that did.
    pub legs: Vec<LegSummary>,
}

/// One leg of the relay between two robots, over every round that ran it.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct LegSummary {
    /// The robot that sent: a member, or the pivot for the broadcast.
    pub from: u16,
    /// The robot the hop went to; `None`: the broadcast, to the last follower's receipt.
    pub to: Option<u16>,
    /// Rounds that ran it.
    pub rounds: usize,
    /// How long it took, µs.
    pub us: Option<Percentiles>,
}

/// The legs of `rounds`, by the robots at either end (the broadcast by its pivot).
pub fn legs_of(rounds: &[crate::rounds::RoundTiming]) -> Vec<LegSummary> {
    let mut by: std::collections::BTreeMap<(u16, Option<u16>), Vec<f64>> = Default::default();
    for r in rounds {
        let Some(legs) = r.legs() else { continue };
        let at = |k: usize| r.robots.get(k).copied().filter(|&id| id != 0);
        for (k, &ns) in legs.hops.iter().enumerate() {
            if let (Some(from), Some(to)) = (at(k), at(k + 1)) {
                by.entry((from, Some(to)))
                    .or_default()
                    .push(ns as f64 / 1e3);
            }
        }
        if let Some(pivot) = r.robots.len().checked_sub(1).and_then(at) {
            by.entry((pivot, None))
                .or_default()
                .push(legs.broadcast as f64 / 1e3);
        }
    }
    by.into_iter()
        .map(|((from, to), v)| LegSummary {
            from,
            to,
            rounds: v.len(),
            us: Percentiles::of(&v),
        })
        .collect()
}

impl RoundsSummary {
    /// The summary of what `tracker` gathered.
    pub fn of(tracker: &RoundTracker) -> Self {
        let us = |f: fn(&crate::rounds::RoundTiming) -> u64| {
            let v: Vec<f64> = tracker
                .complete()
                .iter()
                .map(|r| f(r) as f64 / 1e3)
                .collect();
            Percentiles::of(&v)
        };
        Self {
            complete: tracker.complete().len(),
            incomplete: tracker.incomplete(),
            end_to_end_us: us(|r| r.end_to_end_ns()),
            relay_us: us(|r| r.relay_ns()),
            legs: legs_of(tracker.complete()),
        }
    }
}

/// A fresh swarm id: short enough for iceoryx2's socket paths.
pub fn fresh_swarm_id() -> String {
    let nanos = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_nanos())
        .unwrap_or_default();
    let mix = swarm_config::derive_seed(nanos as u64, u64::from(std::process::id()));
    format!("s{:08x}", mix as u32)
}

/// The configuration of a launch: the file (or the defaults) with the command line's overrides.
pub fn resolve_config(options: &LaunchOptions) -> anyhow::Result<SwarmConfig> {
    let mut config = SwarmConfig::load_or_default(options.config.as_deref())?;
    if let Some(n) = options.robots {
        config.swarm.robots = n;
    }
    if let Some(s) = options.seed {
        config.swarm.seed = s;
    }
    if let Some(d) = options.duration {
        config.swarm.duration = d;
    }
    if options.realtime {
        config.swarm.clock = ClockMode::Realtime;
    }
    config
        .validate()
        .context("the command line's overrides break a rule")?;
    Ok(config)
}

/// How a launch ended, and the exit code `swarm launch` gives it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum RunEnd {
    /// It ran its duration (or until Ctrl-C): exit 0.
    Finished,
    /// The world process died: exit 3.
    WorldDied,
    /// The supervisor gave up on a robot (it died too often, or refused its memory): exit 4.
    GaveUp,
    /// A swarm of two or more robots decided no round at all: exit 5.
    NoRounds,
}

impl std::fmt::Display for RunEnd {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            RunEnd::Finished => "finished",
            RunEnd::WorldDied => "world_died",
            RunEnd::GaveUp => "gave_up",
            RunEnd::NoRounds => "no_rounds",
        })
    }
}

impl RunEnd {
    /// How a launch of `robots` robots ended: the worst of what happened comes first, and a
    /// launch stopped by Ctrl-C before its first round still ended as asked.
    pub fn of(
        world_died: bool,
        given_up: bool,
        robots: u16,
        rounds_complete: u64,
        interrupted: bool,
    ) -> Self {
        if world_died {
            RunEnd::WorldDied
        } else if given_up {
            RunEnd::GaveUp
        } else if robots >= 2 && rounds_complete == 0 && !interrupted {
            RunEnd::NoRounds
        } else {
            RunEnd::Finished
        }
    }

    /// The exit code of `swarm launch` for this end.
    pub fn exit_code(self) -> u8 {
        match self {
            RunEnd::Finished => 0,
            RunEnd::WorldDied => 3,
            RunEnd::GaveUp => 4,
            RunEnd::NoRounds => 5,
        }
    }
}

/// What the launcher saw while the swarm ran.
struct Watched {
    tracker: RoundTracker,
    faults: Vec<String>,
    peaks: Vec<(String, Option<u32>, Option<u64>)>,
    interrupted: bool,
    endings: Vec<Ending>,
    removed: usize,
    /// How the world ended, if it ended by itself, and the last tick it reported.
    world_exit: Option<std::process::ExitStatus>,
    last_tick: u64,
    given_up: Vec<RobotId>,
    /// Whether the world ran on this host (else there is no recording here).
    world_here: bool,
    /// Whether the robots kept flight records (and so the run gets its `run.mcap`).
    flight_records: bool,
}

/// The fault plan of `options`, checked against the swarm's size.
fn read_plan(options: &LaunchOptions, robots: u16) -> anyhow::Result<Vec<crate::faults::Fault>> {
    let Some(path) = &options.faults else {
        return Ok(Vec::new());
    };
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("reading the fault plan {}", path.display()))?;
    crate::faults::parse_plan(&text, robots).with_context(|| format!("in {}", path.display()))
}

/// The run directory: `--out`, or `runs/<unix time>-<swarm id>`.
fn run_dir(options: &LaunchOptions, swarm: &str) -> PathBuf {
    options.out.clone().unwrap_or_else(|| {
        let secs = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map(|d| d.as_secs())
            .unwrap_or_default();
        PathBuf::from("runs").join(format!("{secs}-{swarm}"))
    })
}

/// Makes the run directory and what the processes need in it; returns what to start.
fn prepare(
    out: &RunDir,
    config: &SwarmConfig,
    swarm: &str,
    options: &LaunchOptions,
    host: Option<HostPart>,
) -> anyhow::Result<SwarmSpec> {
    out.prepare(config)?;
    let state = options.state.clone().unwrap_or_else(|| out.state());
    let world_here = host.as_ref().is_none_or(|h| h.world);
    let spec = out.spec(swarm, config.swarm.robots, Some(state));
    Ok(SwarmSpec {
        record: world_here.then(|| out.recording()),
        report: world_here.then(|| out.world_report()),
        flights: (!options.no_flight_record).then(|| out.flights()),
        host,
        ..spec
    })
}

/// The host a launch runs as, for its fault plan.
fn this_host(host: &HostPart) -> ThisHost {
    ThisHost {
        name: host.name.clone(),
        netns: host.netns.clone(),
    }
}

/// Checks the plan's cuts against the layout (`None`: one host) and this host, before
/// anything starts.
fn check_plan_hosts(
    plan: &[crate::faults::Fault],
    layout: Option<&HostLayout>,
    host: Option<&HostPart>,
) -> anyhow::Result<()> {
    let names: Vec<&str> = layout
        .iter()
        .flat_map(|l| l.host.iter().map(|h| h.name.as_str()))
        .collect();
    crate::faults::check_hosts(plan, &names, host.map(this_host).as_ref())
}

/// The layout of `--hosts`, if given.
fn read_layout(
    options: &LaunchOptions,
    config: &SwarmConfig,
) -> anyhow::Result<Option<HostLayout>> {
    match &options.hosts {
        Some(path) => Ok(Some(HostLayout::load(path, config.swarm.robots)?)),
        None => Ok(None),
    }
}

/// This host's part of a swarm that spans hosts, from `--hosts` (read into `layout`) and
/// `--host`.
fn host_part(
    options: &LaunchOptions,
    layout: Option<&HostLayout>,
) -> anyhow::Result<Option<HostPart>> {
    let (Some(path), Some(layout)) = (&options.hosts, layout) else {
        return Ok(None);
    };
    let names: Vec<&str> = layout.host.iter().map(|h| h.name.as_str()).collect();
    let name = options
        .host
        .as_deref()
        .with_context(|| format!("--hosts needs --host, one of {}", names.join(", ")))?;
    let entry = layout.get(name).with_context(|| {
        format!(
            "--host {name} is not in {} ({})",
            path.display(),
            names.join(", ")
        )
    })?;
    let hosts = std::path::absolute(path)?;
    let credentials = match options.insecure {
        true => None,
        false => {
            let dir = match &options.credentials {
                Some(dir) => std::path::absolute(dir)?,
                None => swarm_credentials::default_dir(&hosts),
            };
            // checked here, so that a host without them stops before anything starts
            swarm_credentials::HostCredentials::in_dir(&dir, name)
                .with_context(|| format!("the credentials of host {name} (or --insecure)"))?;
            Some(dir)
        }
    };
    Ok(Some(HostPart::of(
        entry,
        hosts,
        options.netns.clone(),
        credentials,
    )?))
}

/// Runs a swarm to its end (or to Ctrl-C) and writes the run directory. Every argument is
/// checked before anything is made; what a killed launch of the same swarm left is removed
/// first (a swarm that still runs is refused).
pub fn launch(options: &LaunchOptions) -> anyhow::Result<(PathBuf, LaunchSummary)> {
    let config = resolve_config(options)?;
    let plan = read_plan(options, config.swarm.robots)?;
    if options.hosts.is_some() && options.swarm.is_none() {
        anyhow::bail!("--hosts needs --swarm: every host of the swarm must name the same id");
    }
    let layout = read_layout(options, &config)?;
    let host = host_part(options, layout.as_ref())?;
    check_plan_hosts(&plan, layout.as_ref(), host.as_ref())?;
    let swarm = options.swarm.clone().unwrap_or_else(fresh_swarm_id);
    let ns_id = crate::supervise::namespace_id(&swarm, host.as_ref());
    let ns = ipc_types::Namespace::new(&ns_id).context("--swarm (and --host)")?;
    let programs = Programs::in_dir_or_beside(options.programs.as_deref())?;
    let cleared = ns.clear_if_abandoned()?;
    let out = RunDir::at(run_dir(options, &ns_id));
    let spec = prepare(&out, &config, &swarm, options, host)?;
    ns.write_config(&out.iceoryx2_config())?;
    if !options.quiet {
        crate::say!(
            "swarm {swarm} (iceoryx2 namespace {ns_id}): look in with iceoryx2's own tools, `cd {} && iox2 service list`",
            out.path().display()
        );
    }
    let watched = watch(&ns, &config, options, plan, programs, spec)?;
    let summary = summarize(&out, &config, swarm, cleared, watched)?;
    let json = serde_json::to_string_pretty(&summary)?;
    std::fs::write(out.summary(), json)?;
    Ok((out.path().to_path_buf(), summary))
}

/// Starts the swarm, carries out the plan, restarts the dead when asked, and watches until the
/// world ends (or Ctrl-C); then ends every process and removes the namespace's files.
fn watch(
    ns: &ipc_types::Namespace,
    config: &SwarmConfig,
    options: &LaunchOptions,
    plan: Vec<crate::faults::Fault>,
    programs: Programs,
    spec: SwarmSpec,
) -> anyhow::Result<Watched> {
    let robots = config.swarm.robots;
    let mut observer = LaunchView::open(ns, robots)?;
    let mut injector = Injector::new(plan, robots, options.fault_seed);
    if let Some(host) = &spec.host {
        injector = injector.on_host(this_host(host));
    }
    let policy = RespawnPolicy::default();
    let mut running = RunningSwarm::launch(programs, spec)?;
    let progress = Progress::new(config.swarm.duration, options.quiet);
    let mut w = Watched::of(&running);
    let mut last_peaks = Instant::now() - Duration::from_secs(1);
    loop {
        observer.take(&mut w.tracker, &progress);
        w.last_tick = observer.tick;
        let did = injector.step(
            observer.sim_time,
            observer.lead,
            |r| running.robot_pid(r),
            Some(&observer.notes),
        );
        for d in did {
            progress.say(&d);
            w.faults.push(d);
        }
        tend(
            &mut running,
            options.respawn,
            &policy,
            &observer,
            &progress,
            &mut w,
        );
        if !options.respawn && running.no_robot_left() {
            progress.say("every robot has ended: stopping the world");
            break;
        }
        if last_peaks.elapsed() >= Duration::from_millis(200) {
            last_peaks = Instant::now();
            record_peaks(&mut w.peaks, &running);
            if !w.world_here {
                observer.look_for_the_world(running.namespace(), &progress);
            }
        }
        if let Some(status) = running.world_exited() {
            w.world_exit = Some(status);
            break;
        }
        if !running.spec().runs_world() && observer.world_ended {
            progress.say("the world has ended on its host");
            break;
        }
        // a signal-aware sleep: Ctrl-C or SIGTERM ends the run
        if !pause(observer.observer.node(), Duration::from_millis(20)) {
            w.interrupted = true;
            break;
        }
    }
    progress.finish();
    injector.resume_all();
    w.given_up = running.given_up();
    w.endings = running.shutdown(shutdown_grace(config.swarm.robots));
    observer.take(&mut w.tracker, &progress);
    drop(observer);
    w.removed = running.namespace().remove_files()?;
    Ok(w)
}

impl Watched {
    /// Nothing watched yet of `running`: its processes, with no peak yet.
    fn of(running: &RunningSwarm) -> Self {
        let spec = running.spec();
        let peaks = spec
            .runs_world()
            .then(|| ipc_types::WORLD_PROCESS.to_string())
            .into_iter()
            .chain(spec.local_robots().iter().map(RobotId::to_string))
            .map(|p| (p, None, None))
            .collect();
        Self {
            tracker: RoundTracker::new(),
            faults: Vec::new(),
            peaks,
            interrupted: false,
            endings: Vec::new(),
            removed: 0,
            world_exit: None,
            last_tick: 0,
            given_up: Vec::new(),
            world_here: spec.runs_world(),
            flight_records: spec.flights.is_some(),
        }
    }
}

/// Reaps the robots that died, restarting them when asked (`respawn`) by `policy`, and
/// restarts a dead gateway; says what it did, and writes it into the recording and `w`.
fn tend(
    running: &mut RunningSwarm,
    respawn: bool,
    policy: &RespawnPolicy,
    observer: &LaunchView,
    progress: &Progress,
    w: &mut Watched,
) {
    let events = if respawn {
        running.supervise(policy)
    } else {
        running.reap_robots()
    };
    let mut said: Vec<String> = events.iter().map(|e| format!("supervisor: {e}")).collect();
    match running.restart_gateway_if_dead() {
        Ok(Some(status)) => said.push(format!(
            "supervisor: the gateway ended ({status}); restarted"
        )),
        Ok(None) => {}
        Err(e) => said.push(format!("supervisor: cannot restart the gateway: {e}")),
    }
    for text in said {
        let _ = observer.notes.send_copy(Note::new(&text, monotonic_ns()));
        progress.say(&text);
        w.faults.push(text);
    }
}

fn record_peaks(peaks: &mut [(String, Option<u32>, Option<u64>)], running: &RunningSwarm) {
    for (process, pid, peak) in peaks.iter_mut() {
        *pid = match ipc_types::robot_of_process(process).map(RobotId::new) {
            Some(Ok(id)) => running.robot_pid(id),
            _ => running.world_pid(),
        };
        if let Some(kib) = pid.and_then(RunningSwarm::peak_rss_kib) {
            *peak = Some(kib);
        }
    }
}

/// The launcher's view of a running swarm: the world's progress, the round reports and the
/// lead, each sample taken only from the identity it claims; and a sender of notes.
struct LaunchView {
    // the ports go before their node
    status: Receiver<WorldStatus>,
    stats: Receiver<RoundReport>,
    broadcasts: Receiver<GroupBroadcast>,
    notes: Sender<Note>,
    observer: Observer,
    sim_time: f64,
    tick: u64,
    lead: Option<RobotId>,
    /// The world said it stopped (on a host without the world, it says so over the gateway).
    world_ended: bool,
    /// On a host without the world: its stand-in node was seen.
    world_seen: bool,
    /// On a host without the world: since when its host has been out of reach.
    world_unreachable: Option<Instant>,
}

/// How long a host without the world goes on while the world's host is out of reach.
const WORLD_UNREACHABLE_PATIENCE: Duration = Duration::from_secs(60);

impl LaunchView {
    fn open(ns: &ipc_types::Namespace, robots: u16) -> anyhow::Result<Self> {
        let observer = Observer::attach(ns, "observer-launch", robots)?;
        Ok(Self {
            status: observer.world_status()?,
            stats: observer.round_reports()?,
            broadcasts: observer.broadcasts()?,
            notes: observer.notes()?,
            observer,
            sim_time: 0.0,
            tick: 0,
            lead: None,
            world_ended: false,
            world_seen: false,
            world_unreachable: None,
        })
    }

    /// On a host without the world: the world's stand-in node shows it lives on its host;
    /// once seen, its going while the hosts are joined ends the run here too (its last status
    /// may not come). While the hosts are apart (a cut, a gateway restarting) the world may
    /// come back, and the run goes on, for [`WORLD_UNREACHABLE_PATIENCE`] at most.
    fn look_for_the_world(&mut self, ns: &ipc_types::Namespace, progress: &Progress) {
        let Ok(nodes) = ns.nodes() else { return };
        let alive = |name: &str| {
            nodes
                .iter()
                .any(|n| n.alive && n.name.as_deref() == Some(name))
        };
        let (world, joined) = (
            alive(ipc_types::WORLD_PROCESS),
            alive(ipc_types::GATEWAY_JOINED_NODE),
        );
        let gone = self.world_seen && !world;
        match (gone, joined) {
            (true, true) => self.world_ended = true,
            (true, false) => {
                let since = *self.world_unreachable.get_or_insert_with(|| {
                    progress.say("the world's host is unreachable: going on until it is back");
                    Instant::now()
                });
                if since.elapsed() >= WORLD_UNREACHABLE_PATIENCE {
                    progress.say(&format!(
                        "the world's host has been unreachable for {} s: stopping",
                        WORLD_UNREACHABLE_PATIENCE.as_secs()
                    ));
                    self.world_ended = true;
                }
            }
            (false, _) => self.world_unreachable = None,
        }
        self.world_seen |= world;
    }

    fn take(&mut self, tracker: &mut RoundTracker, progress: &Progress) {
        for s in self.observer.take(&self.status) {
            self.sim_time = s.sim_time;
            self.tick = s.tick;
            self.world_ended |= s.tick > 0 && !ipc_types::messages::is_set(s.running);
            progress.show(s.sim_time, s.robots_present);
        }
        for r in self.observer.take(&self.stats) {
            tracker.observe(&r);
        }
        if let Some(b) = self.observer.take(&self.broadcasts).last() {
            self.lead = RobotId::new(b.lead).ok();
        }
    }
}

/// How the world ended, in words, when it died.
fn world_death(status: std::process::ExitStatus, tick: u64) -> Option<String> {
    use std::os::unix::process::ExitStatusExt as _;
    if status.success() {
        return None;
    }
    Some(match (status.signal(), status.code()) {
        (Some(sig), _) => format!("the world process died (signal {sig}) at tick {tick}"),
        (None, Some(code)) => format!(
            "the world process ended with exit code {code} at tick {tick} (its log says why)"
        ),
        _ => format!("the world process ended at tick {tick}"),
    })
}

/// Puts together what the launch did, from the world's report and recording (read up to any
/// damage: a world killed while it wrote leaves a torn end), and draws the trajectory.
fn summarize(
    out: &RunDir,
    config: &SwarmConfig,
    swarm: String,
    cleared: usize,
    w: Watched,
) -> anyhow::Result<LaunchSummary> {
    let recording = out.recording();
    let world_report = out.read_world_report();
    let world_died = w.world_exit.and_then(|s| world_death(s, w.last_tick));
    let world_here = w.world_here;
    let (records, damage) = match read_recording_until_damage(&recording) {
        Ok(read) => read,
        Err(_) if !world_here => (Vec::new(), None),
        Err(e) if world_died.is_some() => (Vec::new(), Some(e)),
        Err(e) => return Err(e.into()),
    };
    let run = RunStats::of_records(&records);
    let processes = w
        .peaks
        .into_iter()
        .map(|(process, pid, peak)| {
            let ending: Option<&Ending> = w.endings.iter().find(|e| e.process == process);
            ProcessReport {
                exit_code: ending.and_then(|e| e.code),
                forced: ending.is_some_and(|e| e.forced),
                process,
                pid,
                peak_rss_kib: peak,
            }
        })
        .collect();
    let rounds = RoundsSummary::of(&w.tracker);
    let end = RunEnd::of(
        world_died.is_some(),
        !w.given_up.is_empty(),
        config.swarm.robots,
        rounds.complete as u64,
        w.interrupted,
    );
    if !records.is_empty() {
        write_trajectory(&out.trajectory(), config, &paths_of(&records))?;
    }
    let (mcap, mcap_error) = match w.flight_records.then(|| write_mcap(out)) {
        Some(Ok(m)) => (Some(m), None),
        Some(Err(e)) => (None, Some(e)),
        None => (None, None),
    };
    Ok(LaunchSummary {
        swarm,
        seed: config.swarm.seed,
        robots: config.swarm.robots,
        clock: config.swarm.clock.to_string(),
        control_hz: config.swarm.control_hz,
        ticks: run.as_ref().map_or(0, |r| r.ticks),
        sim_time_s: run.as_ref().map_or(0.0, |r| r.sim_time),
        wall_s: world_report.as_ref().map_or(0.0, |r| r.wall_s),
        real_time_factor: world_report.as_ref().map_or(0.0, |r| r.real_time_factor),
        late_ticks: world_report.as_ref().map_or(0, |r| r.late_ticks),
        sense_to_act: world_report.as_ref().and_then(|r| r.sense_to_act),
        interrupted: w.interrupted,
        per_robot: run.map(|r| r.robots).unwrap_or_default(),
        processes,
        namespace_files_removed: w.removed,
        cleared_before_start: cleared,
        rounds,
        epochs: crate::analysis::epochs(&records)
            .into_iter()
            .map(|(tick, e)| (tick, e.number, e.pivot.get()))
            .collect(),
        faults: w.faults,
        end,
        world_died,
        given_up: w.given_up,
        recording_damage: damage.map(|e| e.to_string()),
        mcap,
        mcap_error,
    })
}

/// Each robot's path, from the frames of a recording.
pub fn paths_of(records: &[Record]) -> Vec<(u16, Vec<(f64, f64)>)> {
    let mut paths: Vec<(u16, Vec<(f64, f64)>)> = Vec::new();
    for r in records {
        let Record::Tick(t) = r else { continue };
        for f in &t.frames {
            match paths.iter_mut().find(|(id, _)| *id == f.robot) {
                Some((_, p)) => p.push((f.x, f.y)),
                None => paths.push((f.robot, vec![(f.x, f.y)])),
            }
        }
    }
    paths.sort_by_key(|(id, _)| *id);
    paths
}

/// The line that tells how many ticks the world started more than half a period late.
pub fn late_ticks_line(late: u64) -> String {
    format!(
        "the world started {late} of its ticks more than half a period late (the machine held it back) and moved its schedule on after each"
    )
}

/// How long the processes of a swarm of `robots` have to end once asked: each lets go of ports
/// toward every other robot, and they do so all at once on two cores.
fn shutdown_grace(robots: u16) -> Duration {
    Duration::from_secs(3) + Duration::from_millis(50) * u32::from(robots)
}

/// Epochs the leads line names at either end when there are more than twice as many; the
/// others are counted (`summary.json` lists every one).
const LEADS_SHOWN_AT_EACH_END: usize = 4;

/// Who led from when: each epoch's pivot and the simulated second of the first tick it was
/// seen, at `control_hz` ticks a second; `None` without epochs. Of a long list, the first and
/// last few, and how many between.
fn leads_line(epochs: &[(u64, u32, u16)], control_hz: f64) -> Option<String> {
    let lead = |(tick, n, pivot): &(u64, u32, u16)| {
        format!(
            "epoch {n}: robot-{pivot} from {:.2} s",
            *tick as f64 / control_hz.max(f64::MIN_POSITIVE)
        )
    };
    let ends = LEADS_SHOWN_AT_EACH_END;
    let leads: Vec<String> = if epochs.len() > 2 * ends {
        let between = format!("… {} more …", epochs.len() - 2 * ends);
        let first = epochs[..ends].iter().map(lead);
        let last = epochs[epochs.len() - ends..].iter().map(lead);
        first.chain(std::iter::once(between)).chain(last).collect()
    } else {
        epochs.iter().map(lead).collect()
    };
    (!leads.is_empty()).then(|| format!("leads: {}", leads.join("; ")))
}

/// Prints the summary as a table.
pub fn print_launch_summary(out: &Path, s: &LaunchSummary) {
    say!(
        "swarm {} ({} robots, {}, seed {}): {} ticks, {:.1} simulated s in {:.2} wall s, real-time factor {:.1}{}",
        s.swarm,
        s.robots,
        s.clock,
        s.seed,
        s.ticks,
        s.sim_time_s,
        s.wall_s,
        s.real_time_factor,
        if s.interrupted { " (interrupted)" } else { "" }
    );
    if s.cleared_before_start > 0 {
        say!(
            "removed {} files an earlier, killed launch of swarm {} had left",
            s.cleared_before_start,
            s.swarm
        );
    }
    if let Some(died) = &s.world_died {
        say!("{died}");
    }
    if let Some(damage) = &s.recording_damage {
        say!("the recording is read up to its damage: {damage}");
    }
    if s.late_ticks > 0 {
        say!("{}", late_ticks_line(s.late_ticks));
    }
    print_robot_table(&s.per_robot);
    print_rounds_and_faults(s);
    print_process_table(&s.processes);
    say!("\nwritten into {}:", out.display());
    for f in [
        "summary.json",
        "recording.bin",
        "trajectory.png",
        "config.toml",
        "logs/",
    ] {
        // a host without the world has no recording of its own
        if out.join(f).exists() {
            say!("  {f}");
        }
    }
    if out.join(flight::run::FLIGHT_DIR).exists() {
        say!(
            "  flight/ (each robot's flight record; `swarm replay {}` runs them again)",
            out.display()
        );
    }
    if let Some(m) = &s.mcap {
        say!(
            "  run.mcap ({:.1} MiB, {} channels; open it in Foxglove)",
            m.bytes as f64 / (1024.0 * 1024.0),
            m.channels.len()
        );
    }
    if let Some(e) = &s.mcap_error {
        say!("run.mcap was not written: {e}");
    }
}

/// The decision rounds, faults, leads and how the run ended.
fn print_rounds_and_faults(s: &LaunchSummary) {
    let r = &s.rounds;
    match (&r.end_to_end_us, &r.relay_us) {
        (Some(e2e), Some(relay)) => say!(
            "decision rounds: {} complete ({} not fully reported); end to end p50 {:.0} µs, p99 {:.0} µs, max {:.0} µs (relay alone p50 {:.0} µs)",
            r.complete,
            r.incomplete,
            e2e.p50,
            e2e.p99,
            e2e.max,
            relay.p50
        ),
        _ => say!("decision rounds: none (a lone robot decides alone)"),
    }
    if let Some(t) = &s.sense_to_act {
        say!(
            "sense to act (a tick's first frame to the world's last answer): p50 {:.0} µs, p99 {:.0} µs, max {:.0} µs over {} ticks ({} gone on without an answer)",
            t.p50_us,
            t.p99_us,
            t.max_us,
            t.answered_ticks,
            t.unanswered_ticks
        );
    }
    if !s.faults.is_empty() {
        say!("faults and restarts:");
        for f in &s.faults {
            say!("  {f}");
        }
    }
    if let Some(leads) = leads_line(&s.epochs, s.control_hz) {
        say!("{leads}");
    }
    if !s.given_up.is_empty() {
        let robots: Vec<String> = s.given_up.iter().map(RobotId::to_string).collect();
        say!("the supervisor gave up on {}", robots.join(", "));
    }
    match s.end {
        RunEnd::Finished => {}
        RunEnd::NoRounds => say!("no decision round was decided by the whole swarm"),
        end => say!("the run ended badly: {end} (exit code {})", end.exit_code()),
    }
}

/// Each process's peak memory and how it exited.
fn print_process_table(processes: &[ProcessReport]) {
    say!("process     peak RSS   exit");
    for p in processes {
        say!(
            "{:10}  {:>7}  {}",
            p.process,
            p.peak_rss_kib
                .map_or("-".to_string(), |k| format!("{:.1} MiB", k as f64 / 1024.0)),
            match (p.exit_code, p.forced) {
                (_, true) => "killed after the grace period".to_string(),
                (Some(c), false) => c.to_string(),
                (None, false) => "signal".to_string(),
            }
        );
    }
}

/// Prints what each robot did, one line a robot.
pub fn print_robot_table(robots: &[RobotSummary]) {
    say!(
        "robot  fed (light+home)  calls answered  P_exp_light  P_exp_call  kp, kd at most-visited place   final pose (x, y, theta)"
    );
    for r in robots {
        let place = match (r.most_visited, r.gains_at_most_visited) {
            (Some(((ix, iy), n)), Some((kp, kd))) => {
                format!("{kp:.2}, {kd:.2} ({n} visits to ({ix},{iy}))")
            }
            _ => "-".to_string(),
        };
        say!(
            "{:5}  {:4} ({:2}+{:2})     {:14}  {:11.1}  {:10.1}  {:30}  ({:.2}, {:.2}, {:+.2})",
            r.robot,
            r.times_fed,
            r.light_feedings,
            r.home_meals,
            r.calls_answered,
            r.p_exp_light,
            r.p_exp_call,
            place,
            r.final_pose.0,
            r.final_pose.1,
            r.final_pose.2
        );
    }
}

/// A bar counting `len` steps of long work on a terminal; `None` when stderr is not one (the
/// caller then prints a line now and then).
pub fn count_bar(len: u64) -> Option<ProgressBar> {
    std::io::stderr().is_terminal().then(|| {
        let bar = ProgressBar::new(len);
        let style = ProgressStyle::with_template("[{elapsed_precise}] {bar:30} {pos}/{len} {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar());
        bar.set_style(style);
        bar.enable_steady_tick(Duration::from_millis(200));
        bar
    })
}

/// Progress on the terminal: a bar over simulated time, or a line now and then when stderr is
/// not a terminal.
struct Progress {
    bar: Option<ProgressBar>,
    duration: f64,
    last_line: std::cell::Cell<Option<Instant>>,
    quiet: bool,
}

impl Progress {
    fn new(duration: f64, quiet: bool) -> Self {
        let bar = (!quiet && std::io::stderr().is_terminal()).then(|| {
            let bar = if duration > 0.0 {
                ProgressBar::new((duration * 10.0) as u64)
            } else {
                ProgressBar::new_spinner()
            };
            let style =
                ProgressStyle::with_template("{spinner} [{elapsed_precise}] {bar:40} {msg}")
                    .unwrap_or_else(|_| ProgressStyle::default_bar());
            bar.set_style(style);
            bar.enable_steady_tick(Duration::from_millis(200));
            bar
        });
        Self {
            bar,
            duration,
            last_line: std::cell::Cell::new(None),
            quiet,
        }
    }

    fn show(&self, sim_time: f64, present: u16) {
        let msg = if self.duration > 0.0 {
            format!(
                "{sim_time:.1} / {:.1} simulated s, {present} robots",
                self.duration
            )
        } else {
            format!("{sim_time:.1} simulated s, {present} robots (Ctrl-C ends)")
        };
        match &self.bar {
            Some(bar) => {
                bar.set_position((sim_time * 10.0) as u64);
                bar.set_message(msg);
            }
            None if !self.quiet => {
                let due = self
                    .last_line
                    .get()
                    .is_none_or(|t| t.elapsed() >= Duration::from_secs(5));
                if due {
                    self.last_line.set(Some(Instant::now()));
                    eprintln!("running: {msg}");
                }
            }
            None => {}
        }
    }

    fn finish(&self) {
        if let Some(bar) = &self.bar {
            bar.finish_and_clear();
        }
    }

    /// A line about the run, above the bar.
    fn say(&self, text: &str) {
        match &self.bar {
            Some(bar) => bar.println(text),
            None if !self.quiet => eprintln!("{text}"),
            None => {}
        }
    }
}

/// The median of `values` (the mean of the middle two for an even count).
pub fn median(values: &mut [f64]) -> Option<f64> {
    if values.is_empty() {
        return None;
    }
    values.sort_by(f64::total_cmp);
    let n = values.len();
    Some(if n % 2 == 1 {
        values[n / 2]
    } else {
        0.5 * (values[n / 2 - 1] + values[n / 2])
    })
}

/// Launches `runs` times with `options` (each into its own directory under `out`) and prints
/// every run's real-time factor and each process's peak memory, with their medians.
pub fn bench_launch(options: &LaunchOptions, runs: u32, out: &Path) -> anyhow::Result<()> {
    let mut factors = Vec::new();
    let mut rss: Vec<(String, Vec<f64>)> = Vec::new();
    for i in 1..=runs {
        let mut o = options.clone();
        o.out = Some(out.join(format!("run-{i}")));
        o.quiet = true;
        let (_, s) = launch(&o)?;
        say!(
            "run {i}: {} ticks in {:.3} wall s, real-time factor {:.1}",
            s.ticks,
            s.wall_s,
            s.real_time_factor
        );
        factors.push(s.real_time_factor);
        for p in &s.processes {
            let kib = p.peak_rss_kib.unwrap_or(0) as f64;
            match rss.iter_mut().find(|(name, _)| *name == p.process) {
                Some((_, v)) => v.push(kib),
                None => rss.push((p.process.clone(), vec![kib])),
            }
        }
    }
    let spread = |v: &[f64]| {
        let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        (lo, hi)
    };
    let (lo, hi) = spread(&factors);
    say!(
        "real-time factor: median {:.1} (min {lo:.1}, max {hi:.1}) over {runs} runs",
        median(&mut factors).unwrap_or(0.0)
    );
    say!("peak resident memory, median over the runs:");
    for (name, mut v) in rss {
        say!(
            "  {name:10} {:6.1} MiB",
            median(&mut v).unwrap_or(0.0) / 1024.0
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_run_end_prints_as_summary_json_spells_it() {
        for end in [
            RunEnd::Finished,
            RunEnd::WorldDied,
            RunEnd::GaveUp,
            RunEnd::NoRounds,
        ] {
            let json = serde_json::to_value(end).expect("serializes");
            assert_eq!(json.as_str(), Some(end.to_string().as_str()));
        }
    }

    #[test]
    fn leads_are_timed_by_the_control_rate_of_the_run() {
        let epochs = [(0, 1, 3), (5_000, 2, 1)];
        assert_eq!(
            leads_line(&epochs, 1000.0).as_deref(),
            Some("leads: epoch 1: robot-3 from 0.00 s; epoch 2: robot-1 from 5.00 s")
        );
        assert_eq!(
            leads_line(&epochs, 100.0).as_deref(),
            Some("leads: epoch 1: robot-3 from 0.00 s; epoch 2: robot-1 from 50.00 s")
        );
        assert_eq!(leads_line(&[], 100.0), None);
    }

    #[test]
    fn a_long_list_of_leads_names_the_first_and_last_few_and_counts_the_rest() {
        let epochs: Vec<(u64, u32, u16)> = (1..=20).map(|n| (u64::from(n) * 100, n, 1)).collect();
        let line = leads_line(&epochs, 100.0).unwrap_or_default();
        assert!(
            line.starts_with("leads: epoch 1: robot-1 from 1.00 s; epoch 2:"),
            "{line}"
        );
        assert!(
            line.contains("epoch 4: robot-1 from 4.00 s; … 12 more …; epoch 17:"),
            "{line}"
        );
        assert!(line.ends_with("epoch 20: robot-1 from 20.00 s"), "{line}");
        assert!(!line.contains("epoch 5:"), "{line}");
    }

    #[test]
    fn a_launch_ends_with_the_code_of_the_worst_that_happened() {
        let code = |world_died, given_up, robots, rounds, interrupted| {
            RunEnd::of(world_died, given_up, robots, rounds, interrupted).exit_code()
        };
        assert_eq!(code(false, false, 3, 100, false), 0);
        assert_eq!(code(true, true, 3, 0, false), 3, "a dead world comes first");
        assert_eq!(code(false, true, 3, 0, false), 4);
        assert_eq!(code(false, false, 3, 0, false), 5, "three robots, no round");
        assert_eq!(
            code(false, false, 1, 0, false),
            0,
            "one robot has no rounds to decide"
        );
        assert_eq!(
            code(false, false, 3, 0, true),
            0,
            "stopped before its first round"
        );
    }

    #[test]
    fn median_of_odd_and_even_counts() {
        assert_eq!(median(&mut [3.0, 1.0, 2.0]), Some(2.0));
        assert_eq!(median(&mut [4.0, 1.0, 3.0, 2.0]), Some(2.5));
        assert_eq!(median(&mut []), None);
    }

    #[test]
    fn fresh_swarm_ids_are_valid_namespaces() {
        let id = fresh_swarm_id();
        assert!(ipc_types::Namespace::new(&id).is_ok(), "{id}");
    }

    #[test]
    fn overrides_are_validated() {
        let o = LaunchOptions {
            robots: Some(0),
            ..LaunchOptions::default()
        };
        let e = resolve_config(&o).unwrap_err();
        assert!(format!("{e:#}").contains("swarm.robots = 0"), "{e:#}");
        let o = LaunchOptions {
            robots: Some(5),
            seed: Some(9),
            duration: Some(3.0),
            realtime: true,
            ..LaunchOptions::default()
        };
        let c = resolve_config(&o).unwrap();
        assert_eq!(
            (c.swarm.robots, c.swarm.seed, c.swarm.duration),
            (5, 9, 3.0)
        );
        assert_eq!(c.swarm.clock, ClockMode::Realtime);
    }
}
