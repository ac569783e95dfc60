//! A robot's process: its [`Member`] behind iceoryx2 ports.
//!
//! One shape, like iceoryx2's examples: claim the robot's name, restore what it learned, build
//! a node and its ports, then sleep on the robot's one wake event (on its listener alone: a
//! robot has nothing else to wait for, so it needs no WaitSet) until the member's next
//! timeout. After every wake it hands each sample, with the identity that published it, to
//! the member and publishes what the member asks: relays, broadcasts, answers, heartbeats.
//! The protocol's state is all in the member; this loop holds none.

use std::collections::HashMap;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use formation::RobotId;
use iceoryx2::node::Node;
use ipc_types::messages::{
    ActuationFrame, GroupBroadcast, Heartbeat, RelayFrame, RoundReport, SensorFrame,
};
use ipc_types::process::{SchedPolicy, monotonic_ns, set_sched_policy};
use ipc_types::services::{
    self, Receiver, Sender, ServiceLimits, Wake, WakeListener, WakeNotifier, wait_on_listener,
};
use ipc_types::{Holders, IpcError, Namespace, Transport, WORLD_PROCESS, robot_process};
use swarm_config::{ClockMode, LivenessParams, RobotScheduling, SwarmConfig, WaitMode};
use tracing::{info, warn};

use crate::liveness::{BackgroundListing, alive_robots};
use flight::{FlightError, FlightWriter, Header, RecordedMember, StateFiles, state_files};
use robot_mind::brain::{Rejected, Start, mood_seed};
use robot_mind::member::{Incarnation, Member, Transmit};
use robot_mind::memory::ConceptualMemory;
use robot_mind::mind::RobotState;
use robot_mind::persist::{DirStore, Journal, PersistError, robot_dir};
use robot_mind::wire::stamp_own_hop;

/// Longest single wait: a lost wake-up costs at most this much.
const WAIT_SLICE: Duration = Duration::from_millis(10);
/// How often a robot lists the swarm's nodes when nothing told it a peer died, in a swarm of up
/// to [`LivenessParams::ROBOTS_AS_WRITTEN`] robots. Listing is dear (iceoryx2 reads every
/// node's details), so deaths come as events: the world removes a dead node's resources, and
/// iceoryx2 wakes everyone the dead process had a notifier to; the periodic listing runs in a
/// thread of its own ([`BackgroundListing`]).
/// The listing is also what shows a restarted robot alive again. It is not made rarer for small
/// swarms: with restarted robots taken back within ~20 ms, robots killed while they open their
/// ports to the roster left shared memory that no cleaner removed (faults test, 100 kill
/// cycles).
const LIVENESS_PERIOD: Duration = Duration::from_millis(500);

/// How often a robot of a swarm of `robots` lists its nodes: every robot lists every node, so
/// a larger swarm lists as much less often as its heartbeats come ([`LivenessParams::stretch`]),
/// and the swarm's listing work grows only as its size.
fn liveness_period(robots: u16) -> Duration {
    LIVENESS_PERIOD * LivenessParams::stretch(robots)
}

/// Longest a stream of wake-ups defers the housekeeping (heartbeats in, listings, deadlines).
const HOUSEKEEPING_PERIOD: Duration = Duration::from_millis(1);
/// Most samples taken from one service in one pass: a flood on one service does not starve
/// the others, nor the housekeeping; one heartbeat of every robot fits in one pass.
const SAMPLES_PER_PASS: usize = ipc_types::ROBOT_SLOTS;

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
    /// With the swarm at its launch, or into a swarm already under way.
    pub start: Start,
    /// Where it writes its flight record (`robot-<id>-<started ns>.flight`); `None` writes none.
    pub flight_dir: Option<PathBuf>,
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
    #[error("could not start the liveness listing thread")]
    Liveness(#[source] std::io::Error),
    /// Its state directory could not be read for its flight record.
    #[error(transparent)]
    Flight(#[from] FlightError),
}

impl RobotError {
    /// Whether the robot's kept memory was refused: starting it again will not help.
    pub fn is_refused_state(&self) -> bool {
        matches!(
            self,
            RobotError::Persist(
                PersistError::NotOurs { .. }
                    | PersistError::WrongRobot { .. }
                    | PersistError::WrongVersion { .. }
                    | PersistError::Dir { .. }
            )
        )
    }
}

/// How long a robot waits for the world to free a dead predecessor's ports before it frees
/// them itself (with no world running, nobody else will).
const PREDECESSOR_PATIENCE: Duration = Duration::from_secs(2);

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
    me: RobotId,
    limits: ServiceLimits,
    sensors: Receiver<SensorFrame>,
    actuation: Sender<ActuationFrame>,
    world: WakeNotifier,
    heartbeat: Sender<Heartbeat>,
    heartbeat_in: Receiver<Heartbeat>,
    relay_in: Receiver<RelayFrame>,
    broadcast_in: Receiver<GroupBroadcast>,
    stats: Sender<RoundReport>,
    relay_out: HashMap<RobotId, Sender<RelayFrame>>,
    broadcast_out: Option<Sender<GroupBroadcast>>,
    wake_robot: HashMap<RobotId, WakeNotifier>,
    listener: WakeListener,
    /// Who holds each identity of the swarm: whose samples are whose.
    holders: Holders,
    /// How the robots of this swarm wait.
    wait: WaitMode,
    /// Whether the world waits for the answers (lockstep), and so wants to be woken by them.
    world_waits: bool,
    /// Whether the robots queue behind their senders (`SCHED_BATCH`) rather than preempt them.
    batch: bool,
    /// How often the peers' heartbeats are taken ([`heartbeat_take_period`]).
    heartbeat_take: Duration,
}

/// How often a robot takes its peers' heartbeats: a tenth of their period, so that none waits
/// in the buffer long enough to matter against the liveness deadline. Taking them costs a look
/// at every peer's queue, a cost that grows with the swarm, so it is not done on every
/// housekeeping pass.
fn heartbeat_take_period(heartbeat_ms: u64) -> Duration {
    Duration::from_millis(heartbeat_ms / 10).max(HOUSEKEEPING_PERIOD)
}

impl<'n> Ports<'n> {
    fn open(
        node: &'n Node<Transport>,
        ns: &Namespace,
        config: &SwarmConfig,
        me: RobotId,
    ) -> Result<Self, IpcError> {
        let robots = config.swarm.robots;
        let id = me.get();
        let limits = ServiceLimits::for_swarm(robots);
        let mut ports = Ports {
            node,
            me,
            limits,
            sensors: services::receiver(&services::sensors(node, &limits, id)?)?,
            actuation: services::sender(&services::actuation(node, &limits, id)?)?,
            world: services::notifier(&services::wake(node, &limits, WORLD_PROCESS)?)?,
            heartbeat: services::sender(&services::heartbeat(node, &limits)?)?,
            heartbeat_in: services::receiver(&services::heartbeat(node, &limits)?)?,
            relay_in: services::receiver(&services::relay(node, &limits, id)?)?,
            broadcast_in: services::receiver(&services::broadcast(node, &limits)?)?,
            stats: services::sender(&services::stats(node, &limits)?)?,
            relay_out: HashMap::new(),
            broadcast_out: None,
            wake_robot: HashMap::new(),
            listener: services::listener(&services::wake(node, &limits, &robot_process(id))?)?,
            holders: Holders::new(ns, robots),
            wait: config.swarm.wait,
            world_waits: config.swarm.clock == ClockMode::Lockstep,
            batch: config.swarm.scheduling == RobotScheduling::Batch,
            heartbeat_take: heartbeat_take_period(config.liveness().heartbeat_ms),
        };
        // a notifier to every other robot's wake: if this robot dies, everyone is told
        for other in RobotId::all(robots).filter(|&r| r != me) {
            ports.hold_wake_notifier(other)?;
        }
        Ok(ports)
    }

    /// Steps aside for the robots woken with this one (batch scheduling only). A woken batch
    /// robot waits until the running one sleeps, so without this the members queued on the
    /// same CPU would wait for work the round does not need from this one. Called after taking
    /// another robot's broadcast, before starting a round (the others take their sensor frames
    /// first, so the relay does not wait on their perception) and after the pivot has told
    /// every member (they take the decision before it answers the world).
    fn let_the_others_take_it(&self) {
        if self.batch {
            std::thread::yield_now();
        }
    }

    fn hold_wake_notifier(&mut self, robot: RobotId) -> Result<(), IpcError> {
        if !self.wake_robot.contains_key(&robot) {
            let service = services::wake(self.node, &self.limits, &robot_process(robot.get()))?;
            self.wake_robot.insert(robot, services::notifier(&service)?);
        }
        Ok(())
    }

    fn notify_robot(&mut self, robot: RobotId) -> Result<(), IpcError> {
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

    fn relay_to(&mut self, robot: RobotId, frame: &RelayFrame) -> Result<(), IpcError> {
        if !self.relay_out.contains_key(&robot) {
            let service = services::relay(self.node, &self.limits, robot.get())?;
            self.relay_out.insert(robot, services::sender(&service)?);
        }
        if let Some(s) = self.relay_out.get(&robot) {
            let _ = s.send_copy(*frame);
        }
        self.notify_robot(robot)
    }

    fn broadcast(&mut self, frame: &GroupBroadcast) -> Result<(), IpcError> {
        if self.broadcast_out.is_none() {
            let service = services::broadcast(self.node, &self.limits)?;
            self.broadcast_out = Some(services::sender(&service)?);
        }
        if let Some(s) = &self.broadcast_out {
            let _ = s.send_copy(*frame);
        }
        Ok(())
    }

    /// Lets go of the connections of publishers toward robots that have gone. A publisher
    /// drops them when it next sends, but one this robot no longer sends on (the relay to
    /// its old successor, once it leads) would keep a dead robot's shared memory forever.
    fn forget_the_departed(&mut self, alive: formation::MemberSet, listed_ns: u64) {
        use iceoryx2::port::update_connections::UpdateConnections as _;
        // a dead robot's samples still on their way, or its pid taken by another process,
        // speak for nobody: its holder is looked up afresh, not taken from before its death
        self.holders.forget_the_dead(
            |r| RobotId::new(r).is_ok_and(|id| alive.contains(id)),
            listed_ns,
        );
        for s in self.relay_out.values() {
            let _ = s.update_connections();
        }
        if let Some(s) = &self.broadcast_out {
            let _ = s.update_connections();
        }
    }

    /// Publishes one frame the member asked for. Failing to reach a peer (its services gone
    /// while it dies or shuts down) is logged, never fatal: the swarm goes on without it.
    fn publish(&mut self, transmit: Transmit) {
        let reached = match transmit {
            Transmit::Relay {
                to,
                starts_round,
                mut frame,
            } => {
                if starts_round {
                    self.let_the_others_take_it();
                }
                stamp_own_hop(&mut frame, self.me, monotonic_ns());
                self.relay_to(to, &frame)
            }
            Transmit::Broadcast { mut frame, tell } => {
                frame.sent_ns = monotonic_ns();
                let sent = self.broadcast(&frame);
                sent.and_then(|()| {
                    for r in tell.iter() {
                        self.notify_robot(r)?;
                    }
                    self.let_the_others_take_it();
                    Ok(())
                })
            }
            Transmit::Actuation(mut frame) => {
                frame.sent_ns = monotonic_ns();
                // a real-time world takes the answers at its next tick: waking it would only
                // take a core from the members still receiving the broadcast
                if self.actuation.send_copy(*frame).is_ok() && self.world_waits {
                    let _ = self.world.notify();
                }
                Ok(())
            }
            Transmit::Heartbeat(hb) => {
                let _ = self.heartbeat.send_copy(*hb);
                Ok(())
            }
            Transmit::Report(r) => {
                let _ = self.stats.send_copy(*r);
                Ok(())
            }
        };
        if let Err(e) = reached {
            warn!(%e, "could not reach a peer; going on without it");
        }
    }

    /// Publishes everything the member has for the ports, in its order.
    fn publish_all(&mut self, member: &mut RecordedMember<DirStore>) -> Result<(), PersistError> {
        while let Some(t) = member.poll_transmit(monotonic_ns())? {
            self.publish(t);
        }
        Ok(())
    }

    /// Hands the round's traffic to the member, each message's outcome published at once:
    /// broadcasts, relays, then sensor frames.
    fn take_round_traffic(
        &mut self,
        member: &mut RecordedMember<DirStore>,
    ) -> Result<(), PersistError> {
        for _ in 0..SAMPLES_PER_PASS {
            let Ok(Some(sample)) = self.broadcast_in.receive() else {
                break;
            };
            // received when taken from the service, as the bare relays stamp theirs: decoding
            // and checking it is this member's own work, after the receipt
            let received_ns = monotonic_ns();
            let from = self.holders.sender_of(sample.origin(), &*sample);
            // the pivot's own broadcast comes back to it through the service: nobody waits
            if sample.pivot != self.me.get() {
                self.let_the_others_take_it();
            }
            let dropped = member.handle_broadcast(&sample, from, received_ns)?;
            drop(sample);
            report_drop(member, dropped, "broadcast");
        }
        self.publish_all(member)?;
        for _ in 0..SAMPLES_PER_PASS {
            let Ok(Some(sample)) = self.relay_in.receive() else {
                break;
            };
            let from = self.holders.sender_of(sample.origin(), &*sample);
            let dropped = member.handle_relay(&sample, from, monotonic_ns())?;
            drop(sample);
            report_drop(member, dropped, "relay");
        }
        self.publish_all(member)?;
        for _ in 0..SAMPLES_PER_PASS {
            let Ok(Some(sample)) = self.sensors.receive() else {
                break;
            };
            let from = self.holders.sender_of(sample.origin(), &*sample);
            let frame = *sample;
            drop(sample);
            let dropped = member.handle_frame(&frame, from, monotonic_ns())?;
            report_drop(member, dropped, "sensor frame");
            self.publish_all(member)?;
        }
        Ok(())
    }

    /// Hands the peers' heartbeats to the member.
    fn take_heartbeats(&mut self, member: &mut RecordedMember<DirStore>) {
        for _ in 0..SAMPLES_PER_PASS {
            let Ok(Some(sample)) = self.heartbeat_in.receive() else {
                break;
            };
            let from = self.holders.sender_of(sample.origin(), &*sample);
            let dropped = member.handle_heartbeat(&sample, from, monotonic_ns());
            drop(sample);
            report_drop(member, dropped, "heartbeat");
        }
    }
}

/// Logs a message the member dropped: the first ten, then at every power of two.
fn report_drop(member: &RecordedMember<DirStore>, dropped: Option<Rejected>, what: &str) {
    if let Some(why) = dropped {
        let n = member.member().drops().total;
        if n <= 10 || n.is_power_of_two() {
            warn!(%why, dropped = n, "dropped a {what}");
        }
    }
}

/// The robot's id, if it is one of the swarm's.
fn checked_id(options: &RobotOptions) -> Result<RobotId, RobotError> {
    let robots = options.config.swarm.robots;
    (options.id <= robots)
        .then(|| RobotId::new(options.id).ok())
        .flatten()
        .ok_or(RobotError::IdOutOfRange {
            id: options.id,
            robots,
        })
}

/// Opens the robot's journal and restores what it learned, saying what was damaged.
fn restore(
    options: &RobotOptions,
    id: RobotId,
) -> Result<(Option<Journal<DirStore>>, RobotState), RobotError> {
    let Some(dir) = &options.state_dir else {
        return Ok((None, RobotState::newborn()));
    };
    let every = options.config.memory.compact_every as usize;
    let (journal, restored) = Journal::open(dir, id, every)?;
    for d in &restored.damage {
        warn!("{d}");
    }
    if !restored.memory.is_void() {
        info!(
            seq = restored.seq,
            snapshot_seq = restored.snapshot_seq,
            replayed = restored.replayed,
            next_seq = restored.next_seq,
            "restored what it had learned"
        );
    }
    Ok((Some(journal), RobotState::with_memory(restored.memory)))
}

/// Runs robot `options.id` until SIGINT or SIGTERM.
pub fn run(options: RobotOptions) -> Result<RobotRun, RobotError> {
    let config = &options.config;
    let id = checked_id(&options)?;
    // first, so that every thread iceoryx2 or the log starts later inherits it
    schedule_as(config.swarm.scheduling);
    let name = robot_process(id.get());
    let ns = Namespace::new(&options.swarm)?;
    // the lock first: a second robot-N must not touch the live one's journal
    let _lock = ns.lock_process(&name)?;
    // memory before IPC: a robot that cannot restore what it learned leaves no node behind
    let kept = kept_files(&options, id)?;
    let (journal, state) = restore(&options, id)?;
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
    let mut ports = Ports::open(&node, &ns, config, id)?;
    let seed = mood_seed(config, id);
    let me = Incarnation {
        pid: std::process::id(),
        started_ns: monotonic_ns(),
    };
    // a robot that cannot keep its record still runs: its record matters less than its work
    let flight = start_flight(&options, kept, me, seed).unwrap_or_else(|e| {
        let e = anyhow::Error::from(e);
        warn!("runs without a flight record: {e:#}");
        None
    });
    let member = Member::of_robot(config, id, (state, journal), options.start, seed, me);
    let mut member = RecordedMember::new(member, flight);
    let listing = BackgroundListing::spawn(ns.clone(), liveness_period(config.swarm.robots))
        .map_err(RobotError::Liveness)?;
    info!(id = id.get(), swarm = %options.swarm, start = ?options.start, "robot up");
    serve(&mut member, &mut ports, &listing, &ns)?;
    member.leave(monotonic_ns())?;
    ports.publish_all(&mut member)?;
    member.close();
    warn_if_unrecorded(&mut member);
    let m = member.member();
    let c = m.brain().counters();
    info!(
        id = id.get(),
        frames = m.frames(),
        rounds = c.rounds,
        round_timeouts = c.timeouts,
        resyncs = c.resyncs,
        dropped = m.drops().total,
        p_exp_light = m.brain().state().conceptual.p_exp_light(),
        cpu_s = ipc_types::process::cpu_seconds(),
        "robot stopped"
    );
    Ok(RobotRun {
        frames: m.frames(),
        dropped: m.drops().total,
        memory: m.brain().state().conceptual.clone(),
    })
}

/// The files of the robot's state directory before it restores from them, when its flight
/// is recorded: the replay restores from the same bytes.
fn kept_files(options: &RobotOptions, id: RobotId) -> Result<Option<StateFiles>, RobotError> {
    match (&options.flight_dir, &options.state_dir) {
        (Some(_), Some(state)) => Ok(Some(state_files(&robot_dir(state, id))?)),
        _ => Ok(None),
    }
}

/// Opens the robot's flight record, if it keeps one.
fn start_flight(
    options: &RobotOptions,
    kept: Option<StateFiles>,
    me: Incarnation,
    mood_seed: u64,
) -> Result<Option<FlightWriter>, RobotError> {
    let Some(dir) = &options.flight_dir else {
        return Ok(None);
    };
    let unix_ns = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX));
    let header = Header {
        format: flight::log::FORMAT_VERSION,
        protocol: ipc_types::messages::PROTOCOL_VERSION,
        robot: options.id,
        rejoin: options.start == Start::Rejoin,
        pid: me.pid,
        started_ns: me.started_ns,
        started_unix_ns: unix_ns,
        mood_seed,
        config_toml: options.config.to_toml(),
        state: options.state_dir.as_ref().map(|_| kept.unwrap_or_default()),
    };
    Ok(Some(FlightWriter::create_in(dir, &header)?))
}

/// Says once that the flight record stopped, and why; the robot goes on without it.
fn warn_if_unrecorded(member: &mut RecordedMember<DirStore>) {
    if let Some(e) = member.take_error() {
        let e = anyhow::Error::from(e);
        warn!("its flight record stopped, the robot goes on unrecorded: {e:#}");
    }
}

/// The robot's loop, until SIGINT or SIGTERM.
fn serve(
    member: &mut RecordedMember<DirStore>,
    ports: &mut Ports<'_>,
    listing: &BackgroundListing,
    ns: &Namespace,
) -> Result<(), RobotError> {
    let mut spin = Spinner::default();
    let mut last_housekeeping: Option<Instant> = None;
    let mut last_heartbeats: Option<Instant> = None;
    loop {
        let wake = match ports.wait {
            WaitMode::Event => {
                let left = member.poll_timeout().saturating_sub(monotonic_ns());
                wait_on_listener(&ports.listener, Duration::from_nanos(left).min(WAIT_SLICE))?
            }
            WaitMode::Spin => spin.look(&ports.listener)?,
        };
        if wake == Wake::Stop {
            return Ok(());
        }
        // the round's traffic first: the next hop waits on this one, the housekeeping below
        // waits on nobody
        ports.take_round_traffic(member)?;
        // housekeeping matters on a scale of tens of milliseconds, so a stream of wake-ups (a
        // round per tick) does not pay for it each time; a death, a timeout or a quiet
        // millisecond does
        let quiet = last_housekeeping.is_none_or(|t| t.elapsed() >= HOUSEKEEPING_PERIOD);
        let due = monotonic_ns() >= member.poll_timeout();
        if wake == Wake::Woken && !quiet && !due {
            continue;
        }
        last_housekeeping = Some(Instant::now());
        if wake == Wake::PeerGone
            || last_heartbeats.is_none_or(|t| t.elapsed() >= ports.heartbeat_take)
        {
            last_heartbeats = last_housekeeping;
            ports.take_heartbeats(member);
        }
        // a death told is listed at once; the periodic listing comes from its thread
        let listed = if wake == Wake::PeerGone || !listing.robot_listed() {
            let began = monotonic_ns();
            listing.listed_at(began);
            Some((began, alive_robots(ns)?))
        } else {
            listing.take_new()
        };
        if let Some((began, alive)) = listed {
            member.handle_listing(alive, monotonic_ns())?;
            ports.forget_the_departed(alive, began);
        }
        member.handle_timeout(monotonic_ns())?;
        ports.publish_all(member)?;
        warn_if_unrecorded(member);
    }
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_larger_swarm_lists_its_nodes_less_often_in_proportion() {
        assert_eq!(liveness_period(3), LIVENESS_PERIOD);
        assert_eq!(liveness_period(16), LIVENESS_PERIOD);
        assert_eq!(liveness_period(17), LIVENESS_PERIOD * 2);
        assert_eq!(liveness_period(256), LIVENESS_PERIOD * 16);
    }

    #[test]
    fn heartbeats_are_taken_ten_times_a_period_and_never_more_often_than_housekeeping() {
        assert_eq!(heartbeat_take_period(50), Duration::from_millis(5));
        assert_eq!(heartbeat_take_period(5), HOUSEKEEPING_PERIOD);
    }
}
