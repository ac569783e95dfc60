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

use formation::{MemberSet, RobotId};
use iceoryx2::node::Node;
use ipc_types::messages::{
    ActuationFrame, Heartbeat, Note, PROTOCOL_VERSION, SensorFrame, Status, WorldStatus, flag,
};
use ipc_types::process::{monotonic_ns, raise_file_limit};
use ipc_types::services::{
    self, PEER_GONE, Receiver, Sender, ServiceLimits, Wake, WakeListener, WakeNotifier,
    wait_on_listener,
};
use ipc_types::{
    Holders, IpcError, Namespace, NodeEntry, Origin, Transport, WORLD_PROCESS, live_robots,
    publisher_pid, robot_process,
};
use rustix::event::{PollFd, PollFlags, Timespec, poll};
use rustix::process::{Pid, PidfdFlags, pidfd_open};
use swarm_config::{ClockMode, SwarmConfig, WaitMode};
use tracing::{info, warn};

use world_engine::attendance::{Attendance, Held};
use world_engine::latency::{SenseToAct, SenseToActFigures};
use world_engine::pacing::TickClock;
use world_engine::recording::{Record, Recorder, RecordingError};
use world_engine::runner::WorldRunner;
use world_engine::stats::WorldReport;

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
    id: RobotId,
    frames: Sender<SensorFrame>,
    actuations: Receiver<ActuationFrame>,
    wake: WakeNotifier,
}

/// Notes written into the recording at most per tick: a flood of notes from outside does not
/// grow the recording without bound.
const NOTES_PER_TICK: usize = 16;

/// The world's ports.
struct WorldPorts {
    links: Vec<RobotLink>,
    listener: WakeListener,
    inbox: Inbox,
    status: Sender<WorldStatus>,
    notes: Receiver<Note>,
}

impl WorldPorts {
    fn open(node: &Node<Transport>, ns: &Namespace, robots: u16) -> Result<Self, IpcError> {
        let limits = ServiceLimits::for_swarm(robots);
        let mut links = Vec::with_capacity(usize::from(robots));
        for id in RobotId::all(robots) {
            let n = id.get();
            links.push(RobotLink {
                id,
                frames: services::sender(&services::sensors(node, &limits, n)?)?,
                actuations: services::receiver(&services::actuation(node, &limits, n)?)?,
                wake: services::notifier(&services::wake(node, &limits, &robot_process(n))?)?,
            });
        }
        Ok(Self {
            links,
            listener: services::listener(&services::wake(node, &limits, WORLD_PROCESS)?)?,
            inbox: Inbox {
                heartbeats: services::receiver(&services::heartbeat(node, &limits)?)?,
                holders: Holders::new(ns, robots),
                unverified: 0,
                listings_seen: 0,
            },
            status: services::sender(&services::world_status(node, &limits)?)?,
            notes: services::receiver(&services::notes(node, &limits)?)?,
        })
    }

    fn publish_status(
        &self,
        runner: &WorldRunner,
        duration: f64,
        running: bool,
        (late_ticks, sense_to_act): (u64, SenseToActFigures),
    ) {
        let world = runner.world();
        let _ = self.status.send_copy(WorldStatus {
            protocol: PROTOCOL_VERSION,
            robots_present: world.bodies().iter().filter(|b| b.present).count() as u16,
            running: flag(running),
            _reserved: [0; 3],
            tick: world.tick(),
            sim_time: world.time(),
            duration,
            sent_ns: monotonic_ns(),
            late_ticks,
            answered_ticks: sense_to_act.answered_ticks,
            sense_to_act_p50_ns: sense_to_act.p50_ns,
            sense_to_act_p99_ns: sense_to_act.p99_ns,
        });
    }

    /// Sends the current tick's frames, in the order to hand them out; returns who was asked.
    fn send_frames(&self, runner: &mut WorldRunner, wake: bool) -> Vec<RobotId> {
        let mut pending = Vec::new();
        let mut frames = runner.frames();
        runner.handout_order(&mut frames);
        for mut frame in frames {
            let l = &self.links[usize::from(frame.robot_id) - 1];
            frame.sent_ns = monotonic_ns();
            if l.frames.send_copy(frame).is_ok() {
                // spinning robots look for their frames themselves
                if wake {
                    let _ = l.wake.notify();
                }
                pending.push(l.id);
            }
        }
        pending
    }
}

/// The world's state over a run, and the clock it keeps.
struct World<'a> {
    config: &'a SwarmConfig,
    node: &'a Node<Transport>,
    ports: WorldPorts,
    liveness: Liveness,
    runner: WorldRunner,
    attendance: Attendance,
    recorder: Option<Recorder>,
    clock: TickClock,
    stopped_by_signal: bool,
    /// The tick's answers were waited for on the listener, which saw any signal.
    waited: bool,
    last_status: Instant,
    sense_to_act: SenseToAct,
}

/// Runs the world until the configured duration has passed or SIGINT/SIGTERM arrives.
pub fn run(options: WorldOptions) -> Result<WorldReport, WorldError> {
    let config = &options.config;
    let robots = config.swarm.robots;
    let ns = Namespace::new(&options.swarm)?;
    let _lock = ns.lock_process(WORLD_PROCESS)?;
    ns.adopt_as_global()?;
    raise_file_limit();
    // the world is the swarm's cleaner: what a killed run of this swarm left behind (its
    // ports on every service) goes before this run opens them
    for name in ns.remove_dead_nodes()? {
        info!(node = %name, "removed what a dead process of an earlier run left");
    }
    // shared with the liveness thread, which makes its own notifiers (ports stay in a thread)
    let node = Arc::new(ns.create_node(WORLD_PROCESS)?);
    let ports = WorldPorts::open(&node, &ns, robots)?;
    let liveness = Liveness::spawn(
        ns.clone(),
        node.clone(),
        ServiceLimits::for_swarm(robots),
        robots,
    );
    let recorder = match &options.record {
        Some(path) => {
            let mut r = Recorder::create(path)?;
            r.write(&WorldRunner::header(config))?;
            Some(r)
        }
        None => None,
    };
    let ms = |v: u64| v.saturating_mul(1_000_000);
    let mut world = World {
        config,
        node: &node,
        ports,
        liveness,
        runner: WorldRunner::new(config),
        attendance: Attendance::new(robots, ms(config.liveness().deadline_ms)),
        recorder,
        clock: TickClock::new(
            config.swarm.clock == ClockMode::Lockstep,
            Duration::from_secs_f64(config.control_dt()),
        ),
        stopped_by_signal: false,
        waited: false,
        last_status: Instant::now(),
        sense_to_act: SenseToAct::default(),
    };
    info!(robots, swarm = %options.swarm, clock = ?config.swarm.clock, "world up, waiting for robots");
    world.await_robots(options.startup_timeout)?;
    let start = Instant::now();
    while !world.stopped_by_signal && !world.done() {
        world.tick(start)?;
    }
    world.finish(start.elapsed())
}

impl World<'_> {
    fn done(&self) -> bool {
        let duration = self.config.swarm.duration;
        duration > 0.0 && self.runner.world().time() >= duration - 1e-9
    }

    fn drain_heartbeats(&mut self) {
        let now = monotonic_ns();
        self.ports
            .inbox
            .drain_heartbeats(&mut self.attendance, &self.liveness, now);
    }

    /// Tells observers how far the world is, and whether it still runs.
    fn publish_status(&mut self, running: bool) {
        let late = self.clock.late_ticks();
        let duration = self.config.swarm.duration;
        let figures = self.sense_to_act.figures(monotonic_ns(), !running);
        self.ports
            .publish_status(&self.runner, duration, running, (late, figures));
    }

    /// Waits for every robot's first heartbeat, or for the startup timeout.
    fn await_robots(&mut self, timeout: Duration) -> Result<(), WorldError> {
        let started = Instant::now();
        loop {
            self.drain_heartbeats();
            self.publish_status(true);
            // heard, and seen alive by a listing: else a listing taken just before a robot's
            // node was made would keep it out of tick 0
            let liveness = &self.liveness;
            if liveness.listings() > 0
                && self
                    .attendance
                    .ready_to_start(|r| liveness.seen_alive(r), monotonic_ns())
            {
                let gone: Vec<u16> = RobotId::all(self.config.swarm.robots)
                    .filter(|&r| !liveness.seen_alive(r))
                    .map(RobotId::get)
                    .collect();
                if !gone.is_empty() {
                    warn!(
                        ?gone,
                        "starting without robots that died as the swarm came up"
                    );
                }
                return Ok(());
            }
            if started.elapsed() >= timeout {
                let missing: Vec<u16> = self
                    .attendance
                    .missing()
                    .into_iter()
                    .map(RobotId::get)
                    .collect();
                warn!(
                    ?missing,
                    "starting without robots that did not come up in time"
                );
                return Ok(());
            }
            if wait_on_listener(&self.ports.listener, Duration::from_millis(20))? == Wake::Stop {
                self.stopped_by_signal = true;
                return Ok(());
            }
        }
    }

    fn hold_the_dead(&mut self) {
        let tick = self.runner.world().tick();
        let liveness = &self.liveness;
        for r in self
            .attendance
            .hold_dead(&mut self.runner, |r| liveness.alive(r))
        {
            warn!(robot = r.get(), tick, "{}", Held::Dead);
        }
    }

    /// One tick: joins and holds, frames out, answers in, physics, record.
    fn tick(&mut self, start: Instant) -> Result<(), WorldError> {
        let tick = self.runner.world().tick();
        // joins: a robot that heartbeats takes part from this tick on
        self.drain_heartbeats();
        let liveness = &self.liveness;
        for r in self
            .attendance
            .joins(&mut self.runner, |r| liveness.alive(r))
        {
            info!(robot = r.get(), tick, "robot joins");
        }
        self.hold_the_dead();
        let robots = self.config.swarm.robots;
        if self.clock.waits_for_answers() && RobotId::all(robots).all(|r| !self.runner.present(r)) {
            return self.idle();
        }
        // SIGINT and SIGTERM are read in the waits: a tick whose answers were all in before
        // the world looked must still ask
        if !self.waited && wait_on_listener(&self.ports.listener, Duration::ZERO)? == Wake::Stop {
            self.stopped_by_signal = true;
            return Ok(());
        }
        self.waited = false;
        // lockstep ticks follow the answers; only real-time ones keep a schedule
        let due = self.clock.next_due(start.elapsed()).map(|d| start + d);
        let wake = self.config.swarm.wait == WaitMode::Event;
        let frames_from = monotonic_ns();
        let mut pending = self.ports.send_frames(&mut self.runner, wake);
        self.sense_to_act
            .frames_out(frames_from, !pending.is_empty());
        match due {
            Some(due) => self.await_due(&mut pending, due)?,
            None => self.await_answers(&mut pending)?,
        }
        self.sense_to_act.tick_over();
        self.end_tick(tick)
    }

    /// Lockstep with nobody to step with: time stands still until a robot comes (back).
    fn idle(&mut self) -> Result<(), WorldError> {
        if wait_on_listener(&self.ports.listener, Duration::from_millis(20))? == Wake::Stop {
            self.stopped_by_signal = true;
        }
        if self.last_status.elapsed() >= STATUS_PERIOD {
            self.last_status = Instant::now();
            self.publish_status(true);
        }
        Ok(())
    }

    /// Real time: takes the answers until the next tick is due, on a timer (in real time no
    /// robot wakes the world; a WaitSet's epoll, the wait of old, rounded its timeout up to
    /// the next millisecond and paced 1 kHz ticks unevenly).
    fn await_due(&mut self, pending: &mut Vec<RobotId>, due: Instant) -> Result<(), WorldError> {
        loop {
            let ports = &mut self.ports;
            let sent = ports
                .inbox
                .take_answers(&ports.links, pending, &mut self.runner, false);
            // a real-time world looks for answers only now and then: what counts is when the
            // last one was published
            self.sense_to_act
                .answers_in(pending.is_empty(), Some(sent), monotonic_ns());
            let now = Instant::now();
            if now >= due {
                return Ok(());
            }
            let slice = due.saturating_duration_since(now).min(WAIT_SLICE);
            if !ipc_types::process::pause(self.node, slice) {
                self.stopped_by_signal = true;
                return Ok(());
            }
        }
    }

    /// Lockstep: waits for every present robot's answer, holding still the dead, those silent
    /// past the liveness deadline and those that miss the answer deadline.
    fn await_answers(&mut self, pending: &mut Vec<RobotId>) -> Result<(), WorldError> {
        let tick = self.runner.world().tick();
        let deadline = Duration::from_millis(self.config.swarm.answer_deadline_ms);
        let asked = Instant::now();
        let mut last_silence_check = Instant::now();
        loop {
            let ports = &mut self.ports;
            ports
                .inbox
                .take_answers(&ports.links, pending, &mut self.runner, true);
            self.sense_to_act
                .answers_in(pending.is_empty(), None, monotonic_ns());
            if pending.is_empty() {
                return Ok(());
            }
            if asked.elapsed() >= deadline {
                for &r in pending.iter() {
                    warn!(robot = r.get(), tick, "{}", Held::Late);
                    self.attendance.hold(&mut self.runner, r);
                }
                return Ok(());
            }
            self.hold_the_dead();
            if last_silence_check.elapsed() >= SILENCE_CHECK {
                last_silence_check = Instant::now();
                self.drain_heartbeats();
                let now = monotonic_ns();
                for r in self.attendance.hold_silent(&mut self.runner, pending, now) {
                    warn!(robot = r.get(), tick, "{}", Held::Silent);
                }
            }
            pending.retain(|&r| self.runner.present(r));
            let slice = deadline.saturating_sub(asked.elapsed()).min(WAIT_SLICE);
            // the answers wake it; the tick's start need not look at the signals again
            self.waited = true;
            if wait_on_listener(&self.ports.listener, slice)? == Wake::Stop {
                self.stopped_by_signal = true;
                return Ok(());
            }
        }
    }

    /// Physics, the tick's record and the notes taken during it, and the status.
    fn end_tick(&mut self, tick: u64) -> Result<(), WorldError> {
        let record = self.runner.advance();
        if let Some(r) = self.recorder.as_mut() {
            r.write(&Record::Tick(record))?;
            for _ in 0..NOTES_PER_TICK {
                let Ok(Some(note)) = self.ports.notes.receive() else {
                    break;
                };
                let text = note.text();
                info!(tick, note = %text, "noted");
                r.write(&Record::Note { tick, text })?;
            }
        }
        // every tick: observers (a fault injector) act on the simulated time
        self.publish_status(true);
        Ok(())
    }

    fn finish(mut self, wall: Duration) -> Result<WorldReport, WorldError> {
        self.publish_status(false);
        let world = self.runner.world();
        if let Some(r) = self.recorder.as_mut() {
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
            late_ticks = self.clock.late_ticks(),
            unverified = self.ports.inbox.unverified,
            sense_to_act = ?self.sense_to_act.report(),
            cpu_s = ipc_types::process::cpu_seconds(),
            "world stopped"
        );
        let summary = self.runner.stats().summary();
        Ok(WorldReport {
            ticks: summary.ticks,
            sim_time_s: summary.sim_time,
            wall_s: wall.as_secs_f64(),
            real_time_factor: summary.sim_time / wall.as_secs_f64().max(1e-9),
            stopped_by_signal: self.stopped_by_signal,
            late_ticks: self.clock.late_ticks(),
            sense_to_act: self.sense_to_act.report(),
            robots: summary.robots,
        })
    }
}

/// Most samples taken from one service in one pass: a flood does not hold the world up.
const SAMPLES_PER_PASS: usize = 256;

/// What the world hears from the robots, each sample held against the process that holds the
/// identity it claims.
struct Inbox {
    heartbeats: Receiver<Heartbeat>,
    holders: Holders,
    /// Samples dropped because their publisher does not hold the identity they claim.
    unverified: u64,
    /// The liveness listings taken when `holders` last forgot the dead.
    listings_seen: u64,
}

impl Inbox {
    /// Whether `message`'s publisher holds the identity it claims ([`ipc_types::Claimed`]);
    /// a message that fails is counted, and the first few said.
    fn verified<M: ipc_types::Claimed>(
        &mut self,
        origin: iceoryx2::identifiers::UniquePublisherId,
        message: &M,
    ) -> bool {
        let verified = self.holders.sender_of(origin, message) != Origin::Unknown;
        if !verified {
            self.unverified += 1;
            if self.unverified <= 10 || self.unverified.is_power_of_two() {
                warn!(
                    claimed = %message.claimed().map_or("nobody".to_string(), |c| c.to_string()),
                    dropped = self.unverified,
                    "dropped a sample whose publisher does not hold the robot's identity"
                );
            }
        }
        verified
    }

    /// Takes every heartbeat that came since the last call, and has the liveness thread watch
    /// the process that holds each robot's identity.
    fn drain_heartbeats(&mut self, attendance: &mut Attendance, liveness: &Liveness, now_ns: u64) {
        // a listing follows every death and every new robot: a dead robot's samples still on
        // their way, or its pid taken by another process, then speak for nobody
        if liveness.listings() != self.listings_seen {
            self.listings_seen = liveness.listings();
            self.holders.forget_the_dead(
                |r| RobotId::new(r).is_ok_and(|id| liveness.alive(id)),
                liveness.listed_ns(),
            );
        }
        for _ in 0..SAMPLES_PER_PASS {
            let Ok(Some(sample)) = self.heartbeats.receive() else {
                break;
            };
            let (hb, origin) = (*sample, sample.origin());
            drop(sample);
            if hb.protocol != PROTOCOL_VERSION || !self.verified(origin, &hb) {
                continue;
            }
            let Ok(id) = RobotId::new(hb.robot_id) else {
                continue;
            };
            let leaving = hb.status == Status::Leaving as u8;
            if attendance.heartbeat(id, leaving, now_ns) {
                liveness.watch(id, publisher_pid(origin));
            }
        }
    }

    /// Takes the answers that have arrived; a robot whose answer to this tick was taken is no
    /// longer pending. Returns the latest publication stamp among those answers (0: none).
    fn take_answers(
        &mut self,
        links: &[RobotLink],
        pending: &mut Vec<RobotId>,
        runner: &mut WorldRunner,
        lockstep: bool,
    ) -> u64 {
        let mut latest_sent_ns = 0;
        for l in links {
            for _ in 0..SAMPLES_PER_PASS {
                let Ok(Some(sample)) = l.actuations.receive() else {
                    break;
                };
                let (a, origin) = (*sample, sample.origin());
                drop(sample);
                if a.robot_id != l.id.get() || !self.verified(origin, &a) {
                    continue;
                }
                // an answer to an earlier tick still commands (in real time) but does not
                // answer this one
                let this_tick = a.tick == runner.world().tick();
                match runner.answer(&a, lockstep) {
                    Ok(true) if this_tick => {
                        pending.retain(|&p| p != l.id);
                        latest_sent_ns = latest_sent_ns.max(a.sent_ns);
                    }
                    Ok(_) => {}
                    Err(why) => warn!(robot = l.id.get(), tick = a.tick, %why, "refused an answer"),
                }
            }
        }
        latest_sent_ns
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
    /// What the latest listing showed.
    shown: Arc<Shown>,
    /// The process id robot `id` last announced, at `id - 1`; 0 before its first heartbeat.
    pids: Arc<Vec<AtomicU32>>,
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

/// What the latest listing of the liveness thread showed.
#[derive(Default)]
struct Shown {
    /// The words of the set of robots whose nodes are alive ([`MemberSet::words`]).
    alive: [AtomicU64; MemberSet::WORDS],
    /// Increases with every listing; 0 before the first.
    listings: AtomicU64,
    /// When the latest listing began (CLOCK_MONOTONIC ns).
    began_ns: AtomicU64,
}

/// One listing: tells the robots when a node has died since the last (`told`), shows the live
/// robots, and removes the stale resources of the dead. `None` when the listing failed.
fn list_once(
    ns: &Namespace,
    tell: &[WakeNotifier],
    told: &mut Vec<NodeEntry>,
    shown: &Shown,
) -> Option<bool> {
    let began = monotonic_ns();
    let nodes = ns.nodes().ok()?;
    let dead: Vec<NodeEntry> = nodes.iter().filter(|n| !n.alive).cloned().collect();
    if dead.iter().any(|d| !told.contains(d)) {
        for n in tell {
            let _ = n.notify_with_custom_event_id(PEER_GONE);
        }
    }
    let any_dead = !dead.is_empty();
    *told = dead;
    let alive = MemberSet::of_numbers(live_robots(&nodes));
    // the set before its time: a reader that takes the time first never pairs a set with a
    // later time than its own listing's, and a listing judged older judges fewer holdings
    for (word, bits) in shown.alive.iter().zip(alive.words()) {
        word.store(bits, Ordering::Release);
    }
    shown.began_ns.store(began, Ordering::Release);
    shown.listings.fetch_add(1, Ordering::Release);
    if any_dead {
        for name in ns.remove_dead_nodes().unwrap_or_default() {
            info!(node = %name, "removed the stale resources of a dead process");
        }
    }
    Some(any_dead)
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
        let shown = Arc::new(Shown::default());
        let pids: Arc<Vec<AtomicU32>> = Arc::new((0..robots).map(|_| AtomicU32::new(0)).collect());
        let stop = Arc::new(AtomicBool::new(false));
        let (sh, p, st) = (shown.clone(), pids.clone(), stop.clone());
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
                    if list_once(&ns, &tell, &mut told, &sh) == Some(true) {
                        chase_until = None;
                    }
                }
            })
            .ok();
        Self {
            shown,
            pids,
            stop,
            thread,
        }
    }

    /// Watches `pid` as robot `id`'s process from now on.
    fn watch(&self, id: RobotId, pid: u32) {
        if let Some(slot) = self.pids.get(id.index()) {
            slot.store(pid, Ordering::Release);
        }
    }

    /// Listings taken so far.
    fn listings(&self) -> u64 {
        self.shown.listings.load(Ordering::Acquire)
    }

    /// When the latest listing began (CLOCK_MONOTONIC ns).
    fn listed_ns(&self) -> u64 {
        self.shown.began_ns.load(Ordering::Acquire)
    }

    /// Whether a listing has shown robot `id`'s node alive.
    fn seen_alive(&self, id: RobotId) -> bool {
        self.listings() > 0 && self.alive(id)
    }

    /// Whether robot `id`'s node is alive; `true` until the first listing is in.
    fn alive(&self, id: RobotId) -> bool {
        if self.listings() == 0 {
            return true;
        }
        let words = self
            .shown
            .alive
            .each_ref()
            .map(|w| w.load(Ordering::Acquire));
        MemberSet::from_words(words).contains(id)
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
