//! The world's process: the pure [`WorldRunner`] behind iceoryx2 ports, and its clock.
//!
//! One shape, like iceoryx2's examples: build a node and its ports, then loop on a signal-aware
//! wait. In lockstep, tick `t+1` starts only when every present robot has answered tick `t`, or
//! has died, or its answer deadline has passed (it is then held still until it heartbeats
//! again). In real time, ticks follow the wall clock and a late robot's last command is held.

use std::os::fd::OwnedFd;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU32, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use iceoryx2::node::Node;
use ipc_types::messages::{
    ActuationFrame, Heartbeat, PROTOCOL_VERSION, SensorFrame, Status, WorldStatus,
};
use ipc_types::process::{monotonic_ns, raise_file_limit};
use ipc_types::services::{
    self, PEER_GONE, Receiver, Sender, ServiceLimits, Wake, WakeNotifier, wait_on_listener,
};
use ipc_types::{
    IpcError, Namespace, NodeEntry, Transport, WORLD_PROCESS, live_robots, robot_process,
};
use rustix::event::{PollFd, PollFlags, Timespec, poll};
use rustix::process::{Pid, PidfdFlags, pidfd_open};
use swarm_config::{ClockMode, SwarmConfig, WaitMode};
use tracing::{info, warn};

use crate::pacing::TickPacer;
use crate::recording::{Record, Recorder, RecordingError};
use crate::runner::WorldRunner;
use crate::stats::RunSummary;

/// How long the liveness thread sleeps on the robots' process handles before it looks for
/// newly announced robots.
const WATCH_SLICE: Duration = Duration::from_millis(5);
/// How often the liveness thread lists the nodes when no death and no new robot asked for it:
/// the backstop for a process it holds no handle to (one that died before its first heartbeat).
/// Listing is dear (about half a millisecond of a core), so it is not the way deaths are found.
const LISTING_BACKSTOP: Duration = Duration::from_millis(250);
/// How long after a process ended the liveness thread keeps listing (every [`WATCH_SLICE`])
/// until the node shows as dead.
const CHASE: Duration = Duration::from_millis(200);
/// Longest single wait: a lost wake-up costs at most this much.
const WAIT_SLICE: Duration = Duration::from_millis(5);
/// How often the world, waiting for answers, looks for robots gone silent.
const SILENCE_CHECK: Duration = Duration::from_millis(10);
/// How often the world tells observers how far it is.
const STATUS_PERIOD: Duration = Duration::from_millis(100);

/// How to run the world.
#[derive(Debug, Clone)]
pub struct WorldOptions {
    /// The swarm's configuration.
    pub config: SwarmConfig,
    /// The swarm id (its namespace).
    pub swarm: String,
    /// Where to write the recording, if anywhere.
    pub record: Option<PathBuf>,
    /// How long to wait for every robot before tick 0; the run starts with those present.
    pub startup_timeout: Duration,
}

/// How a run went.
#[derive(Debug, Clone)]
pub struct WorldRun {
    /// What the robots did.
    pub summary: RunSummary,
    /// Wall time from tick 0 to the end.
    pub wall: Duration,
    /// Whether SIGINT or SIGTERM ended it (rather than the configured duration).
    pub stopped_by_signal: bool,
    /// Real-time ticks that started more than half a period late and moved the schedule on
    /// (always 0 in lockstep): how often this machine held the world back.
    pub late_ticks: u64,
}

impl WorldRun {
    /// Simulated seconds per wall second.
    pub fn real_time_factor(&self) -> f64 {
        self.summary.sim_time / self.wall.as_secs_f64().max(1e-9)
    }

    /// The closing report as JSON.
    pub fn report_json(&self) -> String {
        let report = serde_json::json!({
            "ticks": self.summary.ticks,
            "sim_time_s": self.summary.sim_time,
            "wall_s": self.wall.as_secs_f64(),
            "real_time_factor": self.real_time_factor(),
            "stopped_by_signal": self.stopped_by_signal,
            "late_ticks": self.late_ticks,
            "robots": self.summary.robots,
        });
        serde_json::to_string_pretty(&report).unwrap_or_default()
    }
}

/// Why the world could not run.
#[derive(Debug, thiserror::Error)]
pub enum WorldError {
    /// The process boundary failed.
    #[error(transparent)]
    Ipc(#[from] IpcError),
    /// The recording failed.
    #[error(transparent)]
    Recording(#[from] RecordingError),
}

/// The world's link to one robot.
struct RobotLink {
    id: u16,
    frames: Sender<SensorFrame>,
    actuations: Receiver<ActuationFrame>,
    wake: WakeNotifier,
    /// Heard since it last left: it takes part from the next tick.
    heard: bool,
    /// When its last heartbeat arrived.
    heard_at: Option<Instant>,
}

/// Runs the world until the configured duration has passed or SIGINT/SIGTERM arrives.
pub fn run(options: WorldOptions) -> Result<WorldRun, WorldError> {
    let config = &options.config;
    let robots = config.swarm.robots;
    let ns = Namespace::new(&options.swarm)?;
    let _lock = ns.lock_process(WORLD_PROCESS)?;
    ns.adopt_as_global()?;
    raise_file_limit();
    // shared with the liveness thread, which makes its own notifiers (ports stay in a thread)
    let node = Arc::new(ns.create_node(WORLD_PROCESS)?);
    let limits = ServiceLimits::for_swarm(robots);

    let mut links = Vec::with_capacity(usize::from(robots));
    for id in 1..=robots {
        links.push(RobotLink {
            id,
            frames: services::sender(&services::sensors(&node, &limits, id)?)?,
            actuations: services::receiver(&services::actuation(&node, &limits, id)?)?,
            wake: services::notifier(&services::wake(&node, &limits, &robot_process(id))?)?,
            heard: false,
            heard_at: None,
        });
    }
    let listener = services::listener(&services::wake(&node, &limits, WORLD_PROCESS)?)?;
    let heartbeats = services::receiver(&services::heartbeat(&node, &limits)?)?;
    let status = services::sender(&services::world_status(&node, &limits)?)?;
    let notes = services::receiver(&services::notes(&node, &limits)?)?;

    let liveness = Liveness::spawn(ns.clone(), node.clone(), limits, robots);
    let mut runner = WorldRunner::new(config);
    let mut recorder = match &options.record {
        Some(path) => {
            let mut r = Recorder::create(path)?;
            r.write(&WorldRunner::header(config))?;
            Some(r)
        }
        None => None,
    };
    let publish_status = |runner: &WorldRunner, running: bool| {
        let world = runner.world();
        let _ = status.send_copy(WorldStatus {
            protocol: PROTOCOL_VERSION,
            robots_present: world.bodies().iter().filter(|b| b.present).count() as u16,
            running,
            tick: world.tick(),
            sim_time: world.time(),
            duration: config.swarm.duration,
            sent_ns: monotonic_ns(),
        });
    };

    // Start: wait for every robot's first heartbeat, or for the startup timeout.
    info!(robots, swarm = %options.swarm, clock = ?config.swarm.clock, "world up, waiting for robots");
    let started_waiting = Instant::now();
    let mut stopped_by_signal = false;
    loop {
        drain_heartbeats(&heartbeats, &mut links, &liveness);
        publish_status(&runner, true);
        // heard, and seen alive by a listing: else a listing taken just before a robot's node
        // was made would keep it out of tick 0
        if links.iter().all(|l| l.heard && liveness.seen_alive(l.id)) {
            break;
        }
        if started_waiting.elapsed() >= options.startup_timeout {
            let missing: Vec<u16> = links.iter().filter(|l| !l.heard).map(|l| l.id).collect();
            warn!(
                ?missing,
                "starting without robots that did not come up in time"
            );
            break;
        }
        if wait_on_listener(&listener, Duration::from_millis(20))? == Wake::Stop {
            stopped_by_signal = true;
            break;
        }
    }

    let lockstep = config.swarm.clock == ClockMode::Lockstep;
    let deadline = Duration::from_millis(config.swarm.answer_deadline_ms);
    let silence = Duration::from_millis(config.liveness.deadline_ms);
    let tick_period = Duration::from_secs_f64(config.control_dt());
    let start = Instant::now();
    let mut pacer = TickPacer::new(tick_period);
    let mut last_silence_check = Instant::now();
    let mut last_status = Instant::now();
    let mut waited = false;
    while !stopped_by_signal
        && (config.swarm.duration <= 0.0 || runner.world().time() < config.swarm.duration - 1e-9)
    {
        let tick = runner.world().tick();
        // joins: a robot that heartbeats takes part from this tick on
        drain_heartbeats(&heartbeats, &mut links, &liveness);
        for l in &links {
            if l.heard && !runner.present(l.id) && liveness.alive(l.id) {
                info!(robot = l.id, tick, "robot joins");
                runner.set_present(l.id, true);
            }
        }
        hold_the_dead(&liveness, &mut links, &mut runner, tick);
        if lockstep && links.iter().all(|l| !runner.present(l.id)) {
            // nobody to step with: time stands still until a robot comes (back)
            if wait_on_listener(&listener, Duration::from_millis(20))? == Wake::Stop {
                stopped_by_signal = true;
            }
            if last_status.elapsed() >= STATUS_PERIOD {
                last_status = Instant::now();
                publish_status(&runner, true);
            }
            continue;
        }
        // SIGINT and SIGTERM are read in the waits: a tick whose answers were all in before
        // the world looked must still ask
        if !waited && wait_on_listener(&listener, Duration::ZERO)? == Wake::Stop {
            stopped_by_signal = true;
            break;
        }
        waited = false;

        // lockstep ticks follow the answers; only real-time ones keep a schedule
        let due = if lockstep {
            Instant::now()
        } else {
            start + pacer.next_due(start.elapsed())
        };
        let mut pending = Vec::new();
        let mut frames = runner.frames();
        runner.handout_order(&mut frames);
        for mut frame in frames {
            let l = &links[usize::from(frame.robot_id) - 1];
            frame.sent_ns = monotonic_ns();
            if l.frames.send_copy(frame).is_ok() {
                // spinning robots look for their frames themselves
                if config.swarm.wait == WaitMode::Event {
                    let _ = l.wake.notify();
                }
                pending.push(l.id);
            }
        }

        let asked = Instant::now();
        loop {
            take_answers(&links, &mut pending, &mut runner, lockstep);
            let now = Instant::now();
            if lockstep {
                if pending.is_empty() {
                    break;
                }
                if asked.elapsed() >= deadline {
                    for &id in &pending {
                        warn!(
                            robot = id,
                            tick, "no answer within the deadline: holding it still"
                        );
                        runner.set_present(id, false);
                        links[usize::from(id) - 1].heard = false;
                    }
                    break;
                }
                hold_the_dead(&liveness, &mut links, &mut runner, tick);
                if last_silence_check.elapsed() >= SILENCE_CHECK {
                    last_silence_check = Instant::now();
                    drain_heartbeats(&heartbeats, &mut links, &liveness);
                    // stopped or hung: alive, but silent past the heartbeat deadline
                    for l in links.iter_mut() {
                        let silent = l.heard_at.is_some_and(|t| t.elapsed() > silence);
                        if silent && pending.contains(&l.id) {
                            warn!(
                                robot = l.id,
                                tick, "robot has gone silent: holding it still"
                            );
                            runner.set_present(l.id, false);
                            l.heard = false;
                        }
                    }
                    pending.retain(|&id| runner.present(id));
                }
            } else if now >= due {
                break;
            }
            let left = if lockstep {
                deadline.saturating_sub(asked.elapsed())
            } else {
                due.saturating_duration_since(now)
            };
            let slice = left.min(WAIT_SLICE);
            let stop = if lockstep {
                // the answers wake it; the tick's start need not look at the signals again
                waited = true;
                wait_on_listener(&listener, slice)? == Wake::Stop
            } else {
                // a timer: in real time no robot wakes the world, it takes the answers at its
                // tick (a WaitSet's epoll, the wait of old, rounded its timeout up to the next
                // millisecond and paced 1 kHz ticks unevenly)
                !ipc_types::process::pause(&node, slice)
            };
            if stop {
                stopped_by_signal = true;
                break;
            }
        }

        let record = runner.advance();
        if let Some(r) = recorder.as_mut() {
            r.write(&Record::Tick(record))?;
            while let Ok(Some(note)) = notes.receive() {
                let text = note.text();
                info!(tick, note = %text, "noted");
                r.write(&Record::Note { tick, text })?;
            }
        }
        // every tick: observers (a fault injector) act on the simulated time
        publish_status(&runner, true);
    }
    let wall = start.elapsed();
    publish_status(&runner, false);
    let world = runner.world();
    if let Some(r) = recorder.as_mut() {
        r.write(&Record::End {
            ticks: world.tick(),
            time: world.time(),
        })?;
        r.flush()?;
    }
    info!(
        ticks = world.tick(),
        sim_time = world.time(),
        wall_s = wall.as_secs_f64(),
        late_ticks = pacer.slips(),
        "world stopped"
    );
    Ok(WorldRun {
        summary: runner.stats().summary(),
        wall,
        stopped_by_signal,
        late_ticks: pacer.slips(),
    })
}

/// Marks every robot that has sent a heartbeat since the last call, and has the liveness
/// thread watch the process each one says it runs in.
fn drain_heartbeats(
    heartbeats: &Receiver<Heartbeat>,
    links: &mut [RobotLink],
    liveness: &Liveness,
) {
    while let Ok(Some(hb)) = heartbeats.receive() {
        if hb.protocol != PROTOCOL_VERSION {
            continue;
        }
        if let Some(l) = links.iter_mut().find(|l| l.id == hb.robot_id) {
            // a robot that said it is leaving is not coming back on this heartbeat
            l.heard = hb.status != Status::Leaving as u8;
            l.heard_at = Some(Instant::now());
            if l.heard {
                liveness.watch(l.id, hb.pid);
            }
        }
    }
}

/// Takes the answers that have arrived; a robot whose answer was taken is no longer pending.
fn take_answers(
    links: &[RobotLink],
    pending: &mut Vec<u16>,
    runner: &mut WorldRunner,
    lockstep: bool,
) {
    for l in links {
        while let Ok(Some(sample)) = l.actuations.receive() {
            let a = *sample;
            drop(sample);
            if a.robot_id == l.id && runner.answer(&a, lockstep) {
                pending.retain(|&p| p != l.id);
            }
        }
    }
}

/// Watches the swarm's robots from a thread of its own. It holds a handle (a pidfd) on every
/// robot's process, as announced in its heartbeats, and sleeps on them: a death wakes it at
/// once. Then, and when a robot (re)appears, it lists the nodes (dear: iceoryx2 reads every
/// node's details, so this stays off the tick loop and off the rounds' cores), tells every
/// robot that a peer has gone (removing a dead node's resources takes iceoryx2 longer than
/// finding it, and robots list the nodes themselves on that word), removes the stale
/// resources, and publishes which robots are alive.
struct Liveness {
    /// Bit `id - 1` set: robot `id`'s node is alive.
    alive: Arc<AtomicU64>,
    /// Increases with every listing; 0 before the first.
    listings: Arc<AtomicU64>,
    /// The process id robot `id` last announced, at `id - 1`; 0 before its first heartbeat.
    pids: Arc<Vec<AtomicU32>>,
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

/// A robot's process, as the liveness thread watches it.
struct WatchedProcess {
    pid: u32,
    /// `None` once it has ended (or could not be opened: it had ended already).
    handle: Option<OwnedFd>,
}

impl WatchedProcess {
    fn open(pid: u32) -> Self {
        let handle = i32::try_from(pid)
            .ok()
            .and_then(Pid::from_raw)
            .and_then(|p| pidfd_open(p, PidfdFlags::empty()).ok());
        Self { pid, handle }
    }
}

/// Sleeps up to `timeout` on the processes' handles; returns whether any of them ended (the
/// ended ones let go of their handle).
fn await_an_end(watched: &mut [Option<WatchedProcess>], timeout: Duration) -> bool {
    let timeout = Timespec {
        tv_sec: timeout.as_secs() as _,
        tv_nsec: timeout.subsec_nanos() as _,
    };
    let ended: Vec<usize> = {
        let (open, mut fds): (Vec<usize>, Vec<PollFd<'_>>) = watched
            .iter()
            .enumerate()
            .filter_map(|(i, w)| {
                Some((i, PollFd::new(w.as_ref()?.handle.as_ref()?, PollFlags::IN)))
            })
            .unzip();
        if poll(&mut fds, Some(&timeout)).unwrap_or(0) == 0 {
            return false;
        }
        fds.iter()
            .zip(open)
            .filter(|(fd, _)| !fd.revents().is_empty())
            .map(|(_, i)| i)
            .collect()
    };
    for i in &ended {
        if let Some(w) = watched[*i].as_mut() {
            w.handle = None;
        }
    }
    !ended.is_empty()
}

impl Liveness {
    fn spawn(
        ns: Namespace,
        node: Arc<Node<Transport>>,
        limits: ServiceLimits,
        robots: u16,
    ) -> Self {
        let alive = Arc::new(AtomicU64::new(0));
        let listings = Arc::new(AtomicU64::new(0));
        let pids: Arc<Vec<AtomicU32>> = Arc::new((0..robots).map(|_| AtomicU32::new(0)).collect());
        let stop = Arc::new(AtomicBool::new(false));
        let (a, l, p, st) = (alive.clone(), listings.clone(), pids.clone(), stop.clone());
        let thread = std::thread::Builder::new()
            .name("liveness".to_string())
            .spawn(move || {
                let tell: Vec<WakeNotifier> = (1..=robots)
                    .filter_map(|id| {
                        let service = services::wake(&node, &limits, &robot_process(id)).ok()?;
                        services::notifier(&service).ok()
                    })
                    .collect();
                let mut watched: Vec<Option<WatchedProcess>> = (0..robots).map(|_| None).collect();
                let mut told: Vec<NodeEntry> = Vec::new();
                let mut last_listing: Option<Instant> = None;
                // after a process ended: list on every pass until its node shows as dead
                let mut chase_until: Option<Instant> = None;
                while !st.load(Ordering::Relaxed) {
                    let chasing = chase_until.is_some_and(|t| Instant::now() < t);
                    let mut list_now =
                        chasing || last_listing.is_none_or(|t| t.elapsed() >= LISTING_BACKSTOP);
                    for (w, pid) in watched.iter_mut().zip(p.iter()) {
                        let pid = pid.load(Ordering::Acquire);
                        if pid != 0 && w.as_ref().is_none_or(|w| w.pid != pid) {
                            // a robot (re)started: watch it, and list now so that it can join
                            *w = Some(WatchedProcess::open(pid));
                            list_now = true;
                        }
                    }
                    // sleep on the handles unless a listing is due at once; a chase is paced
                    // like a watch
                    if (!list_now || chasing) && await_an_end(&mut watched, WATCH_SLICE) {
                        chase_until = Some(Instant::now() + CHASE);
                        list_now = true;
                    }
                    if !list_now {
                        continue;
                    }
                    last_listing = Some(Instant::now());
                    let Ok(nodes) = ns.nodes() else { continue };
                    let dead: Vec<NodeEntry> = nodes.iter().filter(|n| !n.alive).cloned().collect();
                    if dead.iter().any(|d| !told.contains(d)) {
                        for n in &tell {
                            let _ = n.notify_with_custom_event_id(PEER_GONE);
                        }
                    }
                    if !dead.is_empty() {
                        chase_until = None;
                    }
                    told = dead;
                    let mask = live_robots(&nodes)
                        .filter(|&r| (1..=64).contains(&r))
                        .fold(0u64, |m, r| m | (1 << (r - 1)));
                    a.store(mask, Ordering::Release);
                    l.fetch_add(1, Ordering::Release);
                    if nodes.iter().any(|n| !n.alive) {
                        for name in ns.remove_dead_nodes().unwrap_or_default() {
                            info!(node = %name, "removed the stale resources of a dead process");
                        }
                    }
                }
            })
            .ok();
        Self {
            alive,
            listings,
            pids,
            stop,
            thread,
        }
    }

    /// Watches `pid` as robot `id`'s process from now on.
    fn watch(&self, id: u16, pid: u32) {
        if let Some(slot) = usize::from(id)
            .checked_sub(1)
            .and_then(|i| self.pids.get(i))
        {
            slot.store(pid, Ordering::Release);
        }
    }

    /// Whether a listing has shown robot `id`'s node alive.
    fn seen_alive(&self, id: u16) -> bool {
        self.listings.load(Ordering::Acquire) > 0 && self.alive(id)
    }

    /// Whether robot `id`'s node is alive; `true` until the first listing is in.
    fn alive(&self, id: u16) -> bool {
        if self.listings.load(Ordering::Acquire) == 0 {
            return true;
        }
        id.checked_sub(1)
            .is_some_and(|i| i < 64 && self.alive.load(Ordering::Acquire) & (1 << i) != 0)
    }
}

impl Drop for Liveness {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// Holds still every present robot whose process has died.
fn hold_the_dead(
    liveness: &Liveness,
    links: &mut [RobotLink],
    runner: &mut WorldRunner,
    tick: u64,
) {
    for l in links.iter_mut() {
        if runner.present(l.id) && !liveness.alive(l.id) {
            warn!(robot = l.id, tick, "robot is gone: holding its body still");
            runner.set_present(l.id, false);
            l.heard = false;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_watched_process_that_ends_wakes_the_watch_and_lets_go_of_its_handle() -> anyhow::Result<()>
    {
        let mut child = std::process::Command::new("sleep").arg("30").spawn()?;
        let mut watched = vec![None, Some(WatchedProcess::open(child.id()))];
        let live = await_an_end(&mut watched, Duration::from_millis(20));
        child.kill()?;
        let ended = await_an_end(&mut watched, Duration::from_secs(5));
        child.wait()?;
        assert!(!live, "a live process is no end");
        assert!(ended, "the kill is seen");
        assert!(watched[1].as_ref().is_some_and(|w| w.handle.is_none()));
        // with nothing left to watch it only sleeps
        assert!(!await_an_end(&mut watched, Duration::from_millis(1)));
        Ok(())
    }

    #[test]
    fn a_process_gone_before_it_is_watched_has_no_handle() -> anyhow::Result<()> {
        let mut child = std::process::Command::new("true").spawn()?;
        let pid = child.id();
        child.wait()?;
        assert!(WatchedProcess::open(pid).handle.is_none());
        Ok(())
    }
}
