//! A robot's process: its [`Brain`] behind iceoryx2 ports.
//!
//! One shape, like iceoryx2's examples: claim the robot's name, build a node and its ports,
//! then sleep on the robot's one wake event (on its listener alone: a robot has nothing else
//! to wait for, so it needs no WaitSet). After every wake it drains every subscriber
//! (broadcasts, relays, sensor frames) into the brain and carries out what the brain asks:
//! relay to the next hop, broadcast, answer the world. Group messages that do not
//! check out are dropped and counted; the count travels in the robot's heartbeat.

use std::collections::{HashMap, VecDeque};
use std::path::PathBuf;
use std::time::{Duration, Instant};

use formation::{Epoch, RobotId};
use iceoryx2::node::Node;
use ipc_types::messages::{
    ActuationFrame, GroupBroadcast, Heartbeat, PROTOCOL_VERSION, RelayFrame, RoundReport,
    SensorFrame, Status,
};
use ipc_types::process::{SchedPolicy, monotonic_ns, set_sched_policy};
use ipc_types::services::{
    self, Receiver, Sender, ServiceLimits, Wake, WakeListener, WakeNotifier, wait_on_listener,
};
use ipc_types::{IpcError, Namespace, Transport, WORLD_PROCESS, robot_process};
use rand::SeedableRng;
use rand::rngs::ChaCha8Rng;
use swarm_config::{ClockMode, MoodSource, RobotScheduling, SwarmConfig, WaitMode, derive_seed};
use tracing::{debug, info, warn};

use crate::brain::{Brain, MemberRole, Output, PeerBeat, Rejected, Start};
use crate::liveness::{BackgroundListing, alive_robots};
use crate::memory::ConceptualMemory;
use crate::mind::RobotState;
use crate::persist::{Journal, PersistError, memory_digest};
use crate::wire::{
    actuation_frame, broadcast_frame, broadcast_msg, relay_frame, relay_msg, round_report,
    sensation_of, stamp_own_hop,
};

/// Longest single wait: a lost wake-up costs at most this much.
const WAIT_SLICE: Duration = Duration::from_millis(10);
/// How often the robot lists the swarm's nodes when nothing told it a peer died. Listing is
/// dear (iceoryx2 reads every node's details), so deaths come as events: the world removes a
/// dead node's resources, and iceoryx2 wakes everyone the dead process had a notifier to;
/// the periodic listing runs in a thread of its own ([`BackgroundListing`]).
/// The listing is also what shows a restarted robot alive again. It is not made rarer: with
/// restarted robots taken back within ~20 ms, robots killed while they open their ports to
/// the roster left shared memory that no cleaner removed (faults test, 100 kill cycles).
const LIVENESS_PERIOD: Duration = Duration::from_millis(500);
/// Longest a stream of wake-ups defers the housekeeping (heartbeats in and out, deadlines).
const HOUSEKEEPING_PERIOD: Duration = Duration::from_millis(1);

/// How to run a robot.
#[derive(Debug, Clone)]
pub struct RobotOptions {
    /// The swarm's configuration.
    pub config: SwarmConfig,
    /// The swarm id (its namespace).
    pub swarm: String,
    /// This robot's id.
    pub id: u16,
    /// Where it keeps what it learns (`robot-<id>/` below it); `None` keeps nothing.
    pub state_dir: Option<PathBuf>,
}

/// How a robot's life went.
#[derive(Debug, Clone)]
pub struct RobotRun {
    /// Sensor frames answered.
    pub frames: u64,
    /// Messages dropped because they did not check out.
    pub dropped: u64,
    /// What it learned.
    pub memory: ConceptualMemory,
}

/// Why a robot could not run.
#[derive(Debug, thiserror::Error)]
pub enum RobotError {
    /// The id is not one of this swarm's robots.
    #[error("robot id {id} is outside this swarm's 1..={robots} (swarm.robots = {robots})")]
    IdOutOfRange {
        /// The id asked for.
        id: u16,
        /// Robots configured.
        robots: u16,
    },
    /// The process boundary failed.
    #[error(transparent)]
    Ipc(#[from] IpcError),
    /// Its memory could not be restored or kept.
    #[error(transparent)]
    Persist(#[from] PersistError),
    /// The thread that lists the swarm's nodes could not be started.
    #[error("could not start the liveness listing thread: {0}")]
    Liveness(std::io::Error),
}

/// How long a robot waits for the world to free a dead predecessor's ports before it frees
/// them itself (with no world running, nobody else will).
const PREDECESSOR_PATIENCE: Duration = Duration::from_secs(2);

/// The brain of robot `id` with a seeded (or, when asked, OS-entropy) generator.
pub fn brain_for(config: &SwarmConfig, id: RobotId, state: RobotState, start: Start) -> Brain {
    let rng = match config.swarm.mood_source {
        MoodSource::Seeded => {
            ChaCha8Rng::seed_from_u64(derive_seed(config.swarm.seed, u64::from(id.get())))
        }
        MoodSource::Entropy => rand::make_rng::<ChaCha8Rng>(),
    };
    Brain::new(id, config, state, start, rng)
}

/// When the last few sensor frames arrived, by tick, for the round reports' perception stamp.
#[derive(Debug, Default)]
struct FrameTimes {
    recent: [(u64, u64); 8],
}

impl FrameTimes {
    fn record(&mut self, tick: u64, at_ns: u64) {
        self.recent[(tick % 8) as usize] = (tick, at_ns);
    }

    /// When the frame of `tick` came; 0 if it is no longer (or never was) known.
    fn of(&self, tick: u64) -> u64 {
        let (t, at) = self.recent[(tick % 8) as usize];
        if t == tick { at } else { 0 }
    }
}

/// Spin mode's wait: one look per pass, yielding the CPU in between (three spinning processes
/// on two cores stall for milliseconds otherwise). The signals and the wake event, which
/// cost a system call each, are looked at only every so many passes.
#[derive(Debug, Default)]
struct Spinner {
    passes: u32,
}

impl Spinner {
    /// Passes between looks at the signals and the wake event.
    const EVERY: u32 = 256;

    fn look(&mut self, listener: &WakeListener) -> Result<Wake, IpcError> {
        std::thread::yield_now();
        self.passes = self.passes.wrapping_add(1);
        if !self.passes.is_multiple_of(Self::EVERY) {
            return Ok(Wake::Woken);
        }
        // a wait that does not sleep: the signals, and a drain so that senders'
        // notifications do not pile up
        Ok(match wait_on_listener(listener, Duration::ZERO)? {
            Wake::TimedOut => Wake::Woken,
            wake => wake,
        })
    }
}

/// The robot's ports; those toward other robots open when first needed.
struct Ports<'n> {
    node: &'n Node<Transport>,
    limits: ServiceLimits,
    sensors: Receiver<SensorFrame>,
    actuation: Sender<ActuationFrame>,
    world: WakeNotifier,
    heartbeat: Sender<Heartbeat>,
    heartbeat_in: Receiver<Heartbeat>,
    relay_in: Receiver<RelayFrame>,
    broadcast_in: Receiver<GroupBroadcast>,
    stats: Sender<RoundReport>,
    relay_out: HashMap<u16, Sender<RelayFrame>>,
    broadcast_out: Option<Sender<GroupBroadcast>>,
    wake_robot: HashMap<u16, WakeNotifier>,
    /// How the robots of this swarm wait.
    wait: WaitMode,
    /// Whether the world waits for the answers (lockstep), and so wants to be woken by them.
    world_waits: bool,
    /// Whether the robots queue behind their senders (`SCHED_BATCH`) rather than preempt them.
    batch: bool,
    /// When the latest sensor frames came, for the round reports.
    frame_times: FrameTimes,
}

impl Ports<'_> {
    /// Steps aside for the robots woken with this one (batch scheduling only). A woken batch
    /// robot waits until the running one sleeps, so without this the members queued on the
    /// same CPU would wait for work the round does not need from this one. Called after taking
    /// another robot's broadcast, before starting a round (the others take their sensor frames
    /// first, so the relay does not wait on their perception) and after the pivot has told
    /// every member (they take the decision before it answers the world). Measured on 2
    /// vCPUs, 3 robots at 1 kHz, p50 end to end: pinned to one CPU 37 → 28 µs, unpinned 67 →
    /// 46 µs, spinning 13.7 → 11.8 µs, against the broadcast receipt's yield alone.
    fn let_the_others_take_it(&self) {
        if self.batch {
            std::thread::yield_now();
        }
    }

    fn hold_wake_notifier(&mut self, robot: u16) -> Result<(), IpcError> {
        if !self.wake_robot.contains_key(&robot) {
            let service = services::wake(self.node, &self.limits, &robot_process(robot))?;
            self.wake_robot.insert(robot, services::notifier(&service)?);
        }
        Ok(())
    }

    fn notify_robot(&mut self, robot: u16) -> Result<(), IpcError> {
        self.hold_wake_notifier(robot)?;
        // spinning robots look for themselves: a notification is a system call for nothing
        if self.wait == WaitMode::Spin {
            return Ok(());
        }
        if let Some(n) = self.wake_robot.get(&robot) {
            let _ = n.notify();
        }
        Ok(())
    }

    fn relay_to(&mut self, robot: u16, frame: RelayFrame) -> Result<(), IpcError> {
        if !self.relay_out.contains_key(&robot) {
            let service = services::relay(self.node, &self.limits, robot)?;
            self.relay_out.insert(robot, services::sender(&service)?);
        }
        if let Some(s) = self.relay_out.get(&robot) {
            let _ = s.send_copy(frame);
        }
        self.notify_robot(robot)
    }

    /// Lets go of the connections of publishers toward robots that have gone. A publisher
    /// drops them when it next sends, but one this robot no longer sends on (the relay to
    /// its old successor, once it leads) would keep a dead robot's shared memory forever.
    fn forget_the_departed(&self) {
        use iceoryx2::port::update_connections::UpdateConnections as _;
        for s in self.relay_out.values() {
            let _ = s.update_connections();
        }
        if let Some(s) = &self.broadcast_out {
            let _ = s.update_connections();
        }
    }

    fn broadcast(&mut self, frame: GroupBroadcast) -> Result<(), IpcError> {
        if self.broadcast_out.is_none() {
            let service = services::broadcast(self.node, &self.limits)?;
            self.broadcast_out = Some(services::sender(&service)?);
        }
        if let Some(s) = &self.broadcast_out {
            let _ = s.send_copy(frame);
        }
        Ok(())
    }
}

/// Runs robot `options.id` until SIGINT or SIGTERM.
pub fn run(options: RobotOptions) -> Result<RobotRun, RobotError> {
    let config = &options.config;
    let robots = config.swarm.robots;
    let Some(id) = (options.id <= robots)
        .then(|| RobotId::new(options.id).ok())
        .flatten()
    else {
        return Err(RobotError::IdOutOfRange {
            id: options.id,
            robots,
        });
    };
    // first, so that every thread iceoryx2 or the log starts later inherits it
    schedule_as(config.swarm.scheduling);
    let name = robot_process(id.get());
    let ns = Namespace::new(&options.swarm)?;
    // the lock first: a second robot-N must not touch the live one's journal
    let _lock = ns.lock_process(&name)?;
    // memory before IPC: a robot that cannot restore what it learned leaves no node behind
    let (mut journal, state, start) = match &options.state_dir {
        Some(dir) => {
            let every = config.memory.compact_every as usize;
            let (journal, restored) = Journal::open(dir, id.get(), every)?;
            if let Some(d) = &restored.damage {
                warn!(
                    offset = d.offset,
                    dropped_bytes = d.dropped_bytes,
                    reason = %d.reason,
                    "the journal's end was damaged (killed mid-write?): cut off, the records before it are kept"
                );
            }
            if !restored.memory.is_void() {
                info!(
                    seq = restored.seq,
                    snapshot_seq = restored.snapshot_seq,
                    replayed = restored.replayed,
                    "restored what it had learned"
                );
            }
            // a robot that ran here before comes back into a swarm already under way
            let start = if restored.existed {
                Start::Rejoin
            } else {
                Start::Fresh
            };
            (
                Some(journal),
                RobotState::with_memory(restored.memory),
                start,
            )
        }
        None => (None, RobotState::newborn(), Start::Fresh),
    };
    ns.adopt_as_global()?;
    // a killed predecessor's ports are freed by the world; take them only once they are
    let waited = ns.await_dead_predecessor(&name, PREDECESSOR_PATIENCE)?;
    if waited >= Duration::from_millis(1) {
        info!(
            waited_ms = waited.as_millis() as u64,
            "waited for a dead predecessor's ports to be freed"
        );
    }
    let node = ns.create_node(&name)?;
    let limits = ServiceLimits::for_swarm(robots);
    let mut ports = Ports {
        node: &node,
        limits,
        sensors: services::receiver(&services::sensors(&node, &limits, id.get())?)?,
        actuation: services::sender(&services::actuation(&node, &limits, id.get())?)?,
        world: services::notifier(&services::wake(&node, &limits, WORLD_PROCESS)?)?,
        heartbeat: services::sender(&services::heartbeat(&node, &limits)?)?,
        heartbeat_in: services::receiver(&services::heartbeat(&node, &limits)?)?,
        relay_in: services::receiver(&services::relay(&node, &limits, id.get())?)?,
        broadcast_in: services::receiver(&services::broadcast(&node, &limits)?)?,
        stats: services::sender(&services::stats(&node, &limits)?)?,
        relay_out: HashMap::new(),
        broadcast_out: None,
        wake_robot: HashMap::new(),
        wait: config.swarm.wait,
        world_waits: config.swarm.clock == ClockMode::Lockstep,
        batch: config.swarm.scheduling == RobotScheduling::Batch,
        frame_times: FrameTimes::default(),
    };
    let listener: WakeListener = services::listener(&services::wake(&node, &limits, &name)?)?;

    let mut brain = brain_for(config, id, state, start);
    // a notifier to every other robot's wake: if this robot dies, everyone is told
    for other in 1..=robots {
        if other != id.get() {
            ports.hold_wake_notifier(other)?;
        }
    }
    let heartbeat_period = Duration::from_millis(config.liveness.heartbeat_ms);
    let relay_timeout = Duration::from_millis(config.formation.relay_timeout_ms);
    let mut beat = Beat {
        id: id.get(),
        incarnation: monotonic_ns(),
        seq: 0,
        last: None,
        status: Status::Joining,
        learned_seq: journal.as_ref().map_or(0, Journal::seq),
    };
    let mut last_light = 0.0;
    let mut last_tick = 0;
    let mut frames = 0u64;
    let mut dropped = 0u64;
    let mut waiting_since: Option<Instant> = None;
    let listing =
        BackgroundListing::spawn(ns.clone(), LIVENESS_PERIOD).map_err(RobotError::Liveness)?;
    let mut spin = Spinner::default();
    let mut last_housekeeping = Instant::now();
    info!(id = id.get(), swarm = %options.swarm, "robot up");
    beat.send(&ports.heartbeat, &brain, last_light, last_tick, dropped);

    loop {
        let wake = match config.swarm.wait {
            WaitMode::Event => {
                let slice = match waiting_since {
                    Some(t) => relay_timeout.saturating_sub(t.elapsed()).min(WAIT_SLICE),
                    None => WAIT_SLICE,
                };
                wait_on_listener(&listener, slice)?
            }
            WaitMode::Spin => spin.look(&listener)?,
        };
        if wake == Wake::Stop {
            break;
        }
        // the round's traffic first, each message's outcome carried out at once: the next
        // hop waits on this one, the housekeeping below waits on nobody
        let mut outputs = Vec::new();
        while let Ok(Some(sample)) = ports.broadcast_in.receive() {
            // received when taken from the service, as the bare relays stamp theirs: decoding
            // and checking it is this member's own work, after the receipt
            let received_ns = monotonic_ns();
            // the pivot's own broadcast comes back to it through the service: nobody waits on it
            if sample.pivot != id.get() {
                ports.let_the_others_take_it();
            }
            let result =
                broadcast_msg(&sample, robots).and_then(|m| brain.on_broadcast(m, received_ns));
            drop(sample);
            take(result, &mut outputs, &mut dropped, "broadcast");
        }
        carry_out(&mut ports, &mut journal, &mut brain, &mut outputs)?;
        while let Ok(Some(sample)) = ports.relay_in.receive() {
            let result = relay_msg(&sample, robots).and_then(|m| brain.on_relay(m, monotonic_ns()));
            drop(sample);
            take(result, &mut outputs, &mut dropped, "relay");
        }
        carry_out(&mut ports, &mut journal, &mut brain, &mut outputs)?;
        while let Ok(Some(sample)) = ports.sensors.receive() {
            let frame = *sample;
            drop(sample);
            if frame.protocol != PROTOCOL_VERSION || frame.robot_id != id.get() {
                dropped += 1;
                debug!(
                    protocol = frame.protocol,
                    to = frame.robot_id,
                    "dropped a foreign frame"
                );
                continue;
            }
            let sensation = sensation_of(&frame);
            last_light = sensation.light();
            last_tick = frame.tick;
            frames += 1;
            let now = monotonic_ns();
            ports.frame_times.record(frame.tick, now);
            outputs.extend(brain.on_frame(frame.tick, sensation, now));
            let starts_a_round = outputs
                .iter()
                .any(|o| matches!(o, Output::Relay(m) if m.starts_a_round()));
            if starts_a_round {
                ports.let_the_others_take_it();
            }
            carry_out(&mut ports, &mut journal, &mut brain, &mut outputs)?;
        }

        // housekeeping: heartbeats, liveness, deadlines. They matter on a scale of tens of
        // milliseconds, so a stream of wake-ups (a round per tick) does not pay for them each
        // time; a death, a timeout or a quiet millisecond does.
        let now = Instant::now();
        if !brain.waiting() {
            waiting_since = None;
        } else if waiting_since.is_none() {
            waiting_since = Some(now);
        }
        if wake == Wake::Woken && now.duration_since(last_housekeeping) < HOUSEKEEPING_PERIOD {
            continue;
        }
        last_housekeeping = now;
        take_heartbeats(&ports.heartbeat_in, &mut brain);
        // a death told is listed at once; the periodic listing comes from its thread
        let listed = if wake == Wake::PeerGone || !listing.robot_listed() {
            listing.listed_at(monotonic_ns());
            Some(alive_robots(&ns)?)
        } else {
            listing.take_new()
        };
        if let Some(alive) = listed {
            brain.on_liveness(alive);
            ports.forget_the_departed();
        }
        outputs.extend(brain.on_poll(monotonic_ns()));
        carry_out(&mut ports, &mut journal, &mut brain, &mut outputs)?;
        if brain.waiting() && waiting_since.is_some_and(|t| t.elapsed() >= relay_timeout) {
            debug!(
                tick = last_tick,
                "no relay or broadcast in time: going on without it"
            );
            outputs.extend(brain.on_timeout(monotonic_ns()));
            carry_out(&mut ports, &mut journal, &mut brain, &mut outputs)?;
            waiting_since = brain.waiting().then(Instant::now);
        }
        if let Some(j) = journal.as_mut()
            && j.wants_compaction()
        {
            j.compact(&brain.state().conceptual)?;
        }
        if beat.due(heartbeat_period) {
            beat.learned_seq = journal.as_ref().map_or(0, Journal::seq);
            beat.send(&ports.heartbeat, &brain, last_light, last_tick, dropped);
        }
    }
    if let Some(j) = journal.as_mut() {
        j.compact(&brain.state().conceptual)?;
    }
    beat.status = Status::Leaving;
    beat.send(&ports.heartbeat, &brain, last_light, last_tick, dropped);
    let c = brain.counters();
    info!(
        id = id.get(),
        frames,
        rounds = c.rounds,
        round_timeouts = c.timeouts,
        dropped,
        p_exp_light = brain.state().conceptual.p_exp_light(),
        "robot stopped"
    );
    Ok(RobotRun {
        frames,
        dropped,
        memory: brain.state().conceptual.clone(),
    })
}

/// Asks Linux for the robots' scheduling policy. A robot that does not get it still runs, with
/// the policy it has (its rounds are only slower), and says so.
fn schedule_as(scheduling: RobotScheduling) {
    let policy = match scheduling {
        RobotScheduling::Batch => SchedPolicy::Batch,
        RobotScheduling::Normal => SchedPolicy::Other,
    };
    if let Err(e) = set_sched_policy(policy) {
        warn!(%e, "running with the scheduling policy it was started with");
    }
}

/// Hands the peers' heartbeats to the brain.
fn take_heartbeats(heartbeats: &Receiver<Heartbeat>, brain: &mut Brain) {
    let me = brain.id();
    while let Ok(Some(hb)) = heartbeats.receive() {
        let from = RobotId::new(hb.robot_id)
            .ok()
            .filter(|r| *r != me && hb.protocol == PROTOCOL_VERSION);
        if let Some(from) = from {
            let beat = PeerBeat {
                robot: from,
                joining: hb.status == Status::Joining as u8,
                incarnation: hb.incarnation,
                epoch: Epoch::from_wire(hb.epoch),
            };
            // the deadline runs from when the peer sent it (CLOCK_MONOTONIC is one clock for
            // the host), so that this robot's own polling does not lengthen it
            brain.on_heartbeat(beat, hb.sent_ns.min(monotonic_ns()));
        }
    }
}

/// Takes a message's outputs, or counts it as dropped.
fn take(
    result: Result<Vec<Output>, Rejected>,
    outputs: &mut Vec<Output>,
    dropped: &mut u64,
    what: &str,
) {
    match result {
        Ok(o) => outputs.extend(o),
        Err(why) => {
            *dropped += 1;
            if *dropped <= 10 || dropped.is_power_of_two() {
                warn!(%why, dropped = *dropped, "dropped a {what}");
            }
        }
    }
}

/// Does what the brain asked, in its order, and empties `outputs`. Failing to reach a peer (its
/// services gone while it dies or shuts down) is logged, never fatal: the swarm goes on
/// without that message. What an answer learned is journaled before the answer is sent (a
/// robot never acts on a change it has not written down); failing that is fatal.
fn carry_out(
    ports: &mut Ports<'_>,
    journal: &mut Option<Journal>,
    brain: &mut Brain,
    outputs: &mut Vec<Output>,
) -> Result<(), PersistError> {
    let me = brain.id().get();
    // the deque takes the vector's buffer and gives it back: no allocation per call
    let mut queue = VecDeque::from(std::mem::take(outputs));
    while let Some(output) = queue.pop_front() {
        let reached = match output {
            Output::SettleOwnRound => {
                // what the pivot owes itself comes next, before anything queued after it
                for o in brain.settle_own_round().into_iter().rev() {
                    queue.push_front(o);
                }
                Ok(())
            }
            Output::Relay(m) => {
                let mut frame = relay_frame(&m);
                stamp_own_hop(&mut frame, me, monotonic_ns());
                ports.relay_to(m.to.get(), frame)
            }
            Output::Broadcast(m) => {
                let mut frame = broadcast_frame(&m);
                frame.sent_ns = monotonic_ns();
                let sent = ports.broadcast(frame);
                let mut told = formation::MemberSet::EMPTY;
                let members = m.outcome.next.order().iter();
                let contributors = m.fold.contributions().iter().map(|c| &c.robot);
                sent.and_then(|()| {
                    for r in members.chain(contributors) {
                        if r.get() != me && told.insert(*r) {
                            ports.notify_robot(r.get())?;
                        }
                    }
                    ports.let_the_others_take_it();
                    Ok(())
                })
            }
            Output::Applied(m, received_ns) => {
                let role = if m.pivot == brain.id() {
                    MemberRole::Pivot
                } else {
                    MemberRole::Follower
                };
                let mut report = round_report(me, role, &m, received_ns);
                report.frame_ns = ports.frame_times.of(m.tick);
                let _ = ports.stats.send_copy(report);
                Ok(())
            }
            Output::Answer(a) => {
                if let Some(j) = journal.as_mut() {
                    j.append(&a.learned)?;
                }
                let mut frame = actuation_frame(me, &a);
                frame.sent_ns = monotonic_ns();
                // a real-time world takes the answers at its next tick: waking it would only
                // take a core from the members still receiving the broadcast
                if ports.actuation.send_copy(frame).is_ok() && ports.world_waits {
                    let _ = ports.world.notify();
                }
                Ok(())
            }
        };
        if let Err(e) = reached {
            warn!(%e, "could not reach a peer; going on without it");
        }
    }
    *outputs = Vec::from(queue);
    Ok(())
}

/// The robot's heartbeat.
struct Beat {
    id: u16,
    incarnation: u64,
    seq: u64,
    last: Option<Instant>,
    status: Status,
    learned_seq: u64,
}

impl Beat {
    fn due(&self, period: Duration) -> bool {
        self.last.is_none_or(|t| t.elapsed() >= period)
    }

    fn send(&mut self, to: &Sender<Heartbeat>, brain: &Brain, light: f64, tick: u64, dropped: u64) {
        self.seq += 1;
        self.last = Some(Instant::now());
        let status = match self.status {
            Status::Leaving => Status::Leaving,
            _ if brain.joining() => Status::Joining,
            _ => Status::Member,
        };
        let _ = to.send_copy(Heartbeat {
            protocol: PROTOCOL_VERSION,
            robot_id: self.id,
            status: status as u8,
            pid: std::process::id(),
            seq: self.seq,
            incarnation: self.incarnation,
            epoch: brain.group().roster.epoch().to_wire(),
            tick,
            light,
            dropped: u32::try_from(dropped).unwrap_or(u32::MAX),
            learned_seq: self.learned_seq,
            memory_digest: memory_digest(&brain.state().conceptual),
            sent_ns: monotonic_ns(),
        });
    }
}
