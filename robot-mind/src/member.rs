//! A robot as its process runs it, without the process: in quinn-proto's manner, wire frames
//! (each with the identity its shell found for its publisher) and the clock go in, and the
//! frames to publish come out of one outbox, which the robot process, the simulators and the
//! benches all drain the same way.
//!
//! The member checks every message against the identity that published it, drops and counts
//! what does not check out, writes what its robot learns into its journal before the answer
//! that acts on it leaves, heartbeats, and keeps the relay deadline. Its shell only moves
//! frames and waits until [`Member::poll_timeout`].

use std::collections::VecDeque;

use formation::{Epoch, MemberSet, RobotId};
use ipc_types::Origin;
use ipc_types::messages::{
    ActuationFrame, GroupBroadcast, Heartbeat, PROTOCOL_VERSION, RelayFrame, RoundReport,
    SensorFrame, Status,
};
use swarm_config::SwarmConfig;

use crate::brain::{Brain, MemberRole, Output, PeerBeat, Rejected, Start, brain_with_seed};
use crate::mind::RobotState;
use crate::persist::{Journal, PersistError, Store, memory_digest};
use crate::wire::{
    actuation_frame, broadcast_frame, broadcast_msg, relay_frame, relay_msg, round_report,
    sensation_of,
};

/// How often a member looks at its peers' liveness when nothing else wakes it: deadlines
/// are hundreds of milliseconds, and a death told is looked at at once.
const POLL_PERIOD_NS: u64 = 10_000_000;

/// A frame to publish.
#[derive(Debug, Clone, PartialEq)]
pub enum Transmit {
    /// A relay to robot `to`.
    Relay {
        /// The next hop.
        to: RobotId,
        /// Whether it starts its round (the first member's).
        starts_round: bool,
        /// The frame.
        frame: Box<RelayFrame>,
    },
    /// A broadcast to the group.
    Broadcast {
        /// The frame.
        frame: Box<GroupBroadcast>,
        /// Whom to wake: the roster from now on and every contributor.
        tell: MemberSet,
    },
    /// The robot's answer to the world.
    Actuation(Box<ActuationFrame>),
    /// Its heartbeat.
    Heartbeat(Box<Heartbeat>),
    /// Its report of a round it applied, for observers.
    Report(Box<RoundReport>),
}

/// What identifies a robot's process to its peers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Incarnation {
    /// Its process id.
    pub pid: u32,
    /// When it started (CLOCK_MONOTONIC ns): tells restarts apart.
    pub started_ns: u64,
}

/// Messages dropped, by reason.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Drops {
    /// Every message dropped.
    pub total: u64,
    /// By [`Rejected::kind`], in the order first seen.
    pub by_kind: Vec<(&'static str, u64)>,
}

impl Drops {
    fn count(&mut self, why: &Rejected) {
        self.total += 1;
        let kind = why.kind();
        match self.by_kind.iter_mut().find(|(k, _)| *k == kind) {
            Some((_, n)) => *n += 1,
            None => self.by_kind.push((kind, 1)),
        }
    }

    /// Dropped for `kind`.
    pub fn of(&self, kind: &str) -> u64 {
        self.by_kind
            .iter()
            .find(|(k, _)| *k == kind)
            .map_or(0, |(_, n)| *n)
    }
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

/// One robot of a swarm, without I/O.
#[derive(Debug)]
pub struct Member<S: Store> {
    brain: Brain,
    journal: Option<Journal<S>>,
    robots: u16,
    me: Incarnation,
    outbox: VecDeque<Transmit>,
    /// The pivot's own round is settled once the outbox before it has gone out.
    settle_when_sent: bool,
    drops: Drops,
    heartbeat_ns: u64,
    next_heartbeat_ns: u64,
    heartbeat_seq: u64,
    next_poll_ns: u64,
    leaving: bool,
    last_light: f64,
    last_tick: u64,
    frames: u64,
    frame_times: FrameTimes,
}

impl<S: Store> Member<S> {
    /// The member around `brain`, journaling into `journal`, in a swarm of `robots`,
    /// heartbeating every `heartbeat_ns`; its first heartbeat is due at once.
    pub fn new(
        brain: Brain,
        journal: Option<Journal<S>>,
        robots: u16,
        me: Incarnation,
        heartbeat_ns: u64,
    ) -> Self {
        Self {
            brain,
            journal,
            robots,
            me,
            outbox: VecDeque::new(),
            settle_when_sent: false,
            drops: Drops::default(),
            heartbeat_ns,
            next_heartbeat_ns: 0,
            heartbeat_seq: 0,
            next_poll_ns: 0,
            leaving: false,
            last_light: 0.0,
            last_tick: 0,
            frames: 0,
            frame_times: FrameTimes::default(),
        }
    }

    /// Robot `id` of the swarm `config` describes, as its process builds it: its brain from
    /// `state`, with moods drawn from `mood_seed`, heartbeating every `liveness.heartbeat_ms`.
    /// The robot process and the replay of its flight record both build it here, so that the
    /// replay is of the same member.
    pub fn of_robot(
        config: &SwarmConfig,
        id: RobotId,
        (state, journal): (RobotState, Option<Journal<S>>),
        start: Start,
        mood_seed: u64,
        me: Incarnation,
    ) -> Self {
        let brain = brain_with_seed(config, id, state, start, mood_seed);
        let heartbeat_ns = config.liveness().heartbeat_ms.saturating_mul(1_000_000);
        Self::new(brain, journal, config.swarm.robots, me, heartbeat_ns)
    }

    /// Its brain.
    pub fn brain(&self) -> &Brain {
        &self.brain
    }

    /// Its journal, if it keeps one.
    pub fn journal(&self) -> Option<&Journal<S>> {
        self.journal.as_ref()
    }

    /// Its journal, for the simulator to arm a fault in.
    pub fn journal_mut(&mut self) -> Option<&mut Journal<S>> {
        self.journal.as_mut()
    }

    /// Its journal, once its process has died: what is left on its disk.
    pub fn into_journal(self) -> Option<Journal<S>> {
        self.journal
    }

    /// What it dropped.
    pub fn drops(&self) -> &Drops {
        &self.drops
    }

    /// Sensor frames it answered.
    pub fn frames(&self) -> u64 {
        self.frames
    }

    fn me(&self) -> u16 {
        self.brain.id().get()
    }

    fn drop_it(&mut self, why: Rejected) -> Option<Rejected> {
        self.drops.count(&why);
        Some(why)
    }

    /// Whether `from` holds `claimed`'s identity; else why the message is dropped.
    fn verify(from: Origin, claimed: Origin) -> Result<(), Rejected> {
        if from == claimed {
            Ok(())
        } else {
            Err(Rejected::NotFromSender {
                claimed: claimed.to_string(),
                publisher: from.to_string(),
            })
        }
    }

    /// A sensor frame published by `from` arrived at `now_ns`. Returns why it was dropped, if
    /// it was.
    pub fn handle_frame(
        &mut self,
        frame: &SensorFrame,
        from: Origin,
        now_ns: u64,
    ) -> Result<Option<Rejected>, PersistError> {
        if let Err(why) = Self::verify(from, Origin::World) {
            return Ok(self.drop_it(why));
        }
        if frame.protocol != PROTOCOL_VERSION {
            return Ok(self.drop_it(Rejected::Protocol(frame.protocol)));
        }
        if frame.robot_id != self.me() {
            return Ok(self.drop_it(Rejected::UnknownRobot(frame.robot_id)));
        }
        let sensation = sensation_of(frame);
        let light = sensation.light();
        let outputs = match self.brain.on_frame(frame.tick, sensation, now_ns) {
            Ok(o) => o,
            Err(why) => return Ok(self.drop_it(why)),
        };
        self.last_light = light;
        self.last_tick = frame.tick;
        self.frames += 1;
        self.frame_times.record(frame.tick, now_ns);
        self.take(outputs, now_ns)?;
        Ok(None)
    }

    /// A relay published by `from` arrived at `now_ns`.
    pub fn handle_relay(
        &mut self,
        frame: &RelayFrame,
        from: Origin,
        now_ns: u64,
    ) -> Result<Option<Rejected>, PersistError> {
        let outputs = Self::verify(from, Origin::Robot(frame.from))
            .and_then(|()| relay_msg(frame, self.robots))
            .and_then(|m| self.brain.on_relay(m, now_ns));
        match outputs {
            Ok(o) => self.take(o, now_ns).map(|()| None),
            Err(why) => Ok(self.drop_it(why)),
        }
    }

    /// A broadcast published by `from` arrived at `now_ns`.
    pub fn handle_broadcast(
        &mut self,
        frame: &GroupBroadcast,
        from: Origin,
        now_ns: u64,
    ) -> Result<Option<Rejected>, PersistError> {
        if from == Origin::Robot(self.me()) && frame.pivot == self.me() {
            // our own, back through the service
            return Ok(None);
        }
        let outputs = Self::verify(from, Origin::Robot(frame.pivot))
            .and_then(|()| broadcast_msg(frame, self.robots))
            .and_then(|m| self.brain.on_broadcast(m, now_ns));
        match outputs {
            Ok(o) => self.take(o, now_ns).map(|()| None),
            Err(why) => Ok(self.drop_it(why)),
        }
    }

    /// A heartbeat published by `from` arrived at `now_ns`.
    pub fn handle_heartbeat(
        &mut self,
        hb: &Heartbeat,
        from: Origin,
        now_ns: u64,
    ) -> Option<Rejected> {
        if hb.robot_id == self.me() && from == Origin::Robot(self.me()) {
            return None;
        }
        if let Err(why) = Self::verify(from, Origin::Robot(hb.robot_id)) {
            return self.drop_it(why);
        }
        if hb.protocol != PROTOCOL_VERSION {
            return self.drop_it(Rejected::Protocol(hb.protocol));
        }
        let Some(robot) = RobotId::new(hb.robot_id)
            .ok()
            .filter(|r| r.get() <= self.robots)
        else {
            return self.drop_it(Rejected::UnknownRobot(hb.robot_id));
        };
        let epoch = match hb.epoch {
            0 => None,
            wire => match Epoch::from_wire(wire) {
                Some(e) if e.pivot.get() <= self.robots => Some(e),
                _ => return self.drop_it(Rejected::BadEpoch(wire)),
            },
        };
        let beat = PeerBeat {
            robot,
            joining: hb.status == Status::Joining as u8,
            incarnation: hb.incarnation,
            seq: hb.seq,
            epoch,
        };
        // the deadline runs from when the peer sent it (CLOCK_MONOTONIC is one clock for the
        // host), so that this robot's own polling does not lengthen it
        self.brain.on_heartbeat(beat, hb.sent_ns.min(now_ns));
        None
    }

    /// A listing of the swarm's nodes came in at `now_ns`: the robots alive. The member looks
    /// at its peers at once.
    pub fn handle_listing(&mut self, alive: MemberSet, now_ns: u64) -> Result<(), PersistError> {
        self.brain.on_liveness(alive, now_ns);
        self.poll(now_ns)
    }

    fn poll(&mut self, now_ns: u64) -> Result<(), PersistError> {
        self.next_poll_ns = now_ns.saturating_add(POLL_PERIOD_NS);
        let outputs = self.brain.on_poll(now_ns);
        self.take(outputs, now_ns)
    }

    /// When [`Member::handle_timeout`] is next due (CLOCK_MONOTONIC ns).
    pub fn poll_timeout(&self) -> u64 {
        let relay = self.brain.relay_deadline().unwrap_or(u64::MAX);
        self.next_heartbeat_ns.min(self.next_poll_ns).min(relay)
    }

    /// Does what is due at `now_ns`: the relay deadline, a look at the peers, compaction of
    /// the journal, the heartbeat.
    pub fn handle_timeout(&mut self, now_ns: u64) -> Result<(), PersistError> {
        if self.brain.relay_deadline().is_some_and(|due| now_ns >= due) {
            let outputs = self.brain.on_timeout(now_ns);
            self.take(outputs, now_ns)?;
        }
        if now_ns >= self.next_poll_ns {
            self.poll(now_ns)?;
        }
        // not while a tick waits for its round: what it learned is not journaled yet, and a
        // snapshot holds only what the journal before it holds
        if let Some(j) = self.journal.as_mut()
            && j.wants_compaction()
            && !self.brain.waiting()
        {
            j.compact(&self.brain.state().conceptual)?;
        }
        if now_ns >= self.next_heartbeat_ns {
            self.next_heartbeat_ns = now_ns.saturating_add(self.heartbeat_ns);
            self.heartbeat(now_ns);
        }
        Ok(())
    }

    /// The robot is leaving at `now_ns`: it compacts its journal and says so.
    pub fn leave(&mut self, now_ns: u64) -> Result<(), PersistError> {
        if let Some(j) = self.journal.as_mut() {
            j.compact(&self.brain.state().conceptual)?;
        }
        self.leaving = true;
        self.heartbeat(now_ns);
        Ok(())
    }

    fn heartbeat(&mut self, now_ns: u64) {
        self.heartbeat_seq += 1;
        let status = if self.leaving {
            Status::Leaving
        } else if self.brain.joining() {
            Status::Joining
        } else {
            Status::Member
        };
        let hb = Heartbeat {
            protocol: PROTOCOL_VERSION,
            robot_id: self.me(),
            status: status as u8,
            _reserved: [0; 3],
            pid: self.me.pid,
            dropped: u32::try_from(self.drops.total).unwrap_or(u32::MAX),
            seq: self.heartbeat_seq,
            incarnation: self.me.started_ns,
            epoch: self.brain.heartbeat_epoch().map_or(0, Epoch::to_wire),
            tick: self.last_tick,
            light: self.last_light,
            learned_seq: self.journal.as_ref().map_or(0, Journal::seq),
            memory_digest: memory_digest(&self.brain.state().conceptual),
            sent_ns: now_ns,
        };
        self.outbox.push_back(Transmit::Heartbeat(Box::new(hb)));
    }

    /// Whether [`Member::poll_transmit`] has anything to do: a frame queued, or the pivot's
    /// own step waiting for its broadcast to go out. When not, a poll changes nothing.
    pub fn transmit_pending(&self) -> bool {
        !self.outbox.is_empty() || self.settle_when_sent
    }

    /// The next frame to publish, in order. The pivot's own step for a round it closed comes
    /// only once everything before it (its broadcast) has been taken.
    pub fn poll_transmit(&mut self, now_ns: u64) -> Result<Option<Transmit>, PersistError> {
        if self.outbox.is_empty() && self.settle_when_sent {
            self.settle_when_sent = false;
            let outputs = self.brain.settle_own_round();
            self.take(outputs, now_ns)?;
        }
        Ok(self.outbox.pop_front())
    }

    /// Turns the brain's outputs into frames to publish. What an answer learned is journaled
    /// before the answer is queued: a robot never acts on a change it has not written down.
    fn take(&mut self, outputs: Vec<Output>, now_ns: u64) -> Result<(), PersistError> {
        let me = self.brain.id();
        for output in outputs {
            let transmit = match output {
                Output::SettleOwnRound => {
                    self.settle_when_sent = true;
                    continue;
                }
                Output::Relay(m) => Transmit::Relay {
                    to: m.to,
                    starts_round: m.starts_a_round(),
                    frame: Box::new(relay_frame(&m)),
                },
                Output::Broadcast(m) => {
                    let mut tell: MemberSet = m.outcome.next.members();
                    for c in m.fold.contributions() {
                        tell.insert(c.robot);
                    }
                    tell.remove(self.brain.id());
                    Transmit::Broadcast {
                        frame: Box::new(broadcast_frame(&m)),
                        tell,
                    }
                }
                Output::Applied(a) => {
                    let role = if a.msg.pivot == self.brain.id() {
                        MemberRole::Pivot
                    } else {
                        MemberRole::Follower
                    };
                    let mut report = round_report(me, role, &a.msg, a.received_ns, a.members);
                    report.frame_ns = self.frame_times.of(a.msg.tick);
                    Transmit::Report(Box::new(report))
                }
                Output::Answer(a) => {
                    if let Some(j) = self.journal.as_mut() {
                        j.append(&a.learned)?;
                    }
                    let mut frame = actuation_frame(me, &a);
                    frame.sent_ns = now_ns;
                    Transmit::Actuation(Box::new(frame))
                }
            };
            self.outbox.push_back(transmit);
        }
        Ok(())
    }
}
