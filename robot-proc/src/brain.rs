//! A robot in a swarm, as a state machine without I/O: sensor frames, relays, broadcasts and
//! timeouts go in; relays, broadcasts and answers to the world come out.
//!
//! The process shell moves these messages over iceoryx2; the in-process simulator moves them
//! by hand. Both run the same code, so a lockstep run of processes and a simulation give the
//! same recording.
//!
//! A decision round runs every `round_ticks` ticks (MODEL section 6): the first member adds
//! its contribution and sends the fold to the next; each hop adds its own and forwards; the
//! pivot adds its own, closes the round (eq. 13, 14, the lead election) and broadcasts. Every
//! member answers the world for the round's tick only once it has the broadcast, so in
//! lockstep every member applies a round at the tick it started.

use formation::{
    CallVerdict, Contribution, Epoch, FoldError, GroupGains, LeadElection, LeadState, MemberSet,
    Pose2, RelayFold, RobotId, Roster, RoundInputs, RoundOutcome, close_round, slot_error,
    slot_offset,
};
use rand::rngs::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use swarm_config::SwarmConfig;

use crate::decision::draw_mood;
use crate::memory::{Learned, Phyletic, PlaceGains};
use crate::mind::{
    Actuation, CallOrder, Directive, GroupRole, RobotState, Sensation, StepReport, act, perceive,
};

/// A member's role in a round.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum MemberRole {
    /// Alone: no relay, it decides by itself.
    Solo,
    /// A follower.
    Follower,
    /// The pivot.
    Pivot,
}

/// The fold of a round on its way from one hop to the next.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RelayMsg {
    /// The epoch the round runs in.
    pub epoch: Epoch,
    /// The round number.
    pub round: u64,
    /// The round's control tick.
    pub tick: u64,
    /// The sender.
    pub from: RobotId,
    /// The receiver.
    pub to: RobotId,
    /// The contributions so far.
    pub fold: RelayFold,
}

impl RelayMsg {
    /// Whether this relay starts its round: the first member's, carrying its contribution alone.
    pub fn starts_a_round(&self) -> bool {
        self.fold.len() == 1
    }
}

/// What a broadcast announces.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum BroadcastKind {
    /// The result of a decision round (and the roster from now on).
    Round,
    /// A change of roster between rounds: a member gone or joining, or a new pivot taking over.
    Roster,
}

/// The pivot's result of a round, or its change of roster.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BroadcastMsg {
    /// A round's result or a roster change.
    pub kind: BroadcastKind,
    /// The epoch the round ran in (for a roster change: the epoch it ends).
    pub epoch: Epoch,
    /// The round number.
    pub round: u64,
    /// The round's control tick.
    pub tick: u64,
    /// The pivot that sends it.
    pub pivot: RobotId,
    /// What it decided.
    pub outcome: RoundOutcome,
    /// Every contribution, with its hop's stamp.
    pub fold: RelayFold,
    /// The pivot's own pose.
    pub lead_pose: Pose2,
    /// The pivot's commanded speed.
    pub lead_speed: f64,
    /// The pivot's turn rate.
    pub lead_omega: f64,
    /// When it was sent, CLOCK_MONOTONIC nanoseconds.
    pub sent_ns: u64,
}

/// A robot's answer to one tick, with what it decided.
#[derive(Debug, Clone, PartialEq)]
pub struct Answer {
    /// The tick answered.
    pub tick: u64,
    /// The command.
    pub actuation: Actuation,
    /// What was decided.
    pub report: StepReport,
    /// What was learned this tick.
    pub learned: Vec<Learned>,
    /// Its role.
    pub role: MemberRole,
    /// Its epoch.
    pub epoch: Epoch,
    /// The last round it applied.
    pub round: u64,
    /// Its own gains at its place (the controller may be using the group's).
    pub own_gains: PlaceGains,
    /// Visits to its place so far.
    pub place_visits: u32,
    /// `P_exp_light`.
    pub p_exp_light: f64,
    /// `P_exp_call`.
    pub p_exp_call: f64,
    /// The group's latest call verdict, as this member applied it.
    pub verdict: Option<CallVerdict>,
}

/// What the brain asks its transport to do.
#[derive(Debug, Clone, PartialEq)]
pub enum Output {
    /// Send the fold to the next hop.
    Relay(RelayMsg),
    /// Broadcast a round's result to every member.
    Broadcast(BroadcastMsg),
    /// A broadcast was applied (for round reports): `(msg, received_ns)`.
    Applied(Box<BroadcastMsg>, u64),
    /// Answer the world.
    Answer(Answer),
    /// Carry out what came before, then call [`Brain::settle_own_round`]: the pivot applies
    /// the round it closed to itself (its answer to the world, its report) only once its
    /// broadcast is out, so that the members' decision does not wait on the pivot's own step.
    SettleOwnRound,
}

/// Why a group message was dropped.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Rejected {
    /// It belongs to an epoch this robot has left behind.
    #[error("old epoch {got} (this robot is in {have})")]
    OldEpoch {
        /// The message's epoch.
        got: Epoch,
        /// This robot's.
        have: Epoch,
    },
    /// It belongs to an epoch this robot has not heard of.
    #[error("unknown epoch {got} (this robot is in {have})")]
    NewerEpoch {
        /// The message's epoch.
        got: Epoch,
        /// This robot's.
        have: Epoch,
    },
    /// It names a robot that is not in the roster.
    #[error("robot {0} is not in the roster")]
    UnknownRobot(u16),
    /// It comes from a robot that is not this one's predecessor, or is not for this robot.
    #[error("relay from {from} to {to} does not fit the roster")]
    WrongHop {
        /// The sender it names.
        from: u16,
        /// The receiver it names.
        to: u16,
    },
    /// A value it carries is not one a robot can have.
    #[error(transparent)]
    Malformed(#[from] FoldError),
    /// Its round is over.
    #[error("round {0} is over")]
    Stale(u64),
    /// It is not from this epoch's pivot.
    #[error("broadcast from {0}, who is not the pivot")]
    NotThePivot(u16),
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Phase {
    AwaitRelay,
    AwaitBroadcast,
}

#[derive(Debug, Clone)]
struct PendingTick {
    tick: u64,
    round: u64,
    sensation: Sensation,
    learned: Vec<Learned>,
    contribution: Contribution,
    phase: Phase,
}

/// What a member knows of its group.
#[derive(Debug, Clone, PartialEq)]
pub struct GroupView {
    /// The roster of its epoch.
    pub roster: Roster,
    /// The last group gains applied.
    pub gains: Option<GroupGains>,
    /// The last call the group decided on.
    pub decided_call: u32,
    /// The latest call verdict.
    pub verdict: Option<CallVerdict>,
    /// The lead's pose as it last reported it.
    pub lead_pose: Pose2,
    /// The lead's speed as it last reported it.
    pub lead_speed: f64,
    /// The lead's turn rate as it last reported it.
    pub lead_omega: f64,
    /// The worst slot error of the last round.
    pub worst_slot_error: f64,
    /// The last round applied.
    pub applied_round: Option<u64>,
    /// Who takes over if the pivot fails, in order (the last broadcast's).
    pub succession: Vec<RobotId>,
}

/// Counts of what happened to group messages.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct BrainCounters {
    /// Rounds that completed (broadcast applied in time).
    pub rounds: u64,
    /// Rounds this member went on without (a relay or broadcast timed out).
    pub timeouts: u64,
    /// Rounds cut short because the roster changed while they ran.
    pub cut_short: u64,
    /// Roster changes this robot announced as pivot.
    pub roster_changes: u64,
    /// Times this robot took over from a pivot found gone.
    pub takeovers: u64,
}

/// How a robot comes into its swarm.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Start {
    /// With the swarm, at its launch: it takes its place in epoch 1.
    Fresh,
    /// Later (restarted, or started again on the memory of an earlier run): it waits to be
    /// taken into the roster of whatever epoch the swarm is in.
    Rejoin,
}

/// What a heartbeat says of the robot that sent it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PeerBeat {
    /// The sender.
    pub robot: RobotId,
    /// Whether it waits to be taken into a roster.
    pub joining: bool,
    /// When its process started: a new value means it was restarted.
    pub incarnation: u64,
    /// Its epoch, if it is in one.
    pub epoch: Option<Epoch>,
}

/// What a robot knows of another's liveness.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
struct Peer {
    /// When its last heartbeat arrived (CLOCK_MONOTONIC ns).
    heard_ns: Option<u64>,
    /// Whether it says it waits to join a roster.
    joining: bool,
    /// Whether its node is alive, as last listed; `None` before the first listing.
    alive: Option<bool>,
    /// It has been listed alive: only then does a listing without it mean that it died, and
    /// not that it has yet to make its node.
    listed: bool,
    /// Its process's start, from its heartbeats.
    incarnation: Option<u64>,
    /// It was restarted since this robot's epoch began: its place in the roster is lost.
    restarted: bool,
}

/// One robot's mind and its place in the swarm.
#[derive(Debug)]
pub struct Brain {
    id: RobotId,
    phy: Phyletic,
    round_ticks: u64,
    state: RobotState,
    rng: ChaCha8Rng,
    group: GroupView,
    election: LeadElection,
    pending: Option<PendingTick>,
    early: Vec<RelayMsg>,
    counters: BrainCounters,
    /// Not in any roster yet: restarted with memory, or left out of one.
    joining: bool,
    peers: Vec<Peer>,
    deadline_ns: u64,
    /// Members' lights in the last closed round, for a roster change's succession.
    last_lights: Vec<(RobotId, f64)>,
    /// The last sensation, for a roster change's lead report.
    last_pose: Pose2,
    /// The highest epoch number heard of, so that an epoch formed anew comes after it.
    highest_epoch: u32,
    /// Since when it has waited to join (CLOCK_MONOTONIC ns).
    joining_since: Option<u64>,
    /// The round it closed as pivot and broadcast, not yet applied to itself, with when.
    own_round: Option<(BroadcastMsg, u64)>,
    /// Its first poll (CLOCK_MONOTONIC ns): a peer never seen counts as dead only a liveness
    /// deadline after it.
    first_poll_ns: Option<u64>,
}

/// Relays that arrive before their tick's frame are kept, up to this many.
const EARLY_RELAYS: usize = 8;

impl Brain {
    /// Robot `id` of a swarm configured by `config`, drawing every random number from `rng`.
    ///
    /// A robot that starts [`Start::Fresh`] with void memory starts in epoch 1 with every
    /// configured robot in the roster and the highest id as pivot: for three robots, the
    /// paper's Robot1 -> Robot2 -> Robot3. A robot that rejoins, or has learned something
    /// before, joins whatever epoch the swarm is in: it acts alone until a pivot takes it
    /// into its roster (or, when every robot alive is waiting, the lowest id forms one).
    pub fn new(
        id: RobotId,
        config: &SwarmConfig,
        state: RobotState,
        start: Start,
        rng: ChaCha8Rng,
    ) -> Self {
        let robots = config.swarm.robots.max(1);
        let joining = (start == Start::Rejoin || !state.conceptual.is_void()) && robots > 1;
        let alone = || {
            Roster::new(
                Epoch {
                    number: 0,
                    pivot: id,
                },
                [id].into_iter().collect(),
            )
            .expect("a roster of one robot is always valid")
        };
        let pivot = RobotId::new(robots).unwrap_or(id);
        let roster = if joining {
            alone()
        } else {
            Roster::new(Epoch { number: 1, pivot }, RobotId::all(robots).collect())
                .unwrap_or_else(|_| alone())
        };
        let pivot = roster.pivot();
        Self {
            id,
            phy: Phyletic::from_config(config),
            round_ticks: u64::from(config.formation.round_ticks.max(1)),
            state,
            rng,
            group: GroupView {
                roster,
                gains: None,
                decided_call: 0,
                verdict: None,
                lead_pose: Pose2::default(),
                lead_speed: 0.0,
                lead_omega: 0.0,
                worst_slot_error: 0.0,
                applied_round: None,
                succession: Vec::new(),
            },
            election: LeadElection::new(pivot),
            pending: None,
            early: Vec::new(),
            counters: BrainCounters::default(),
            joining,
            peers: vec![Peer::default(); usize::from(robots)],
            deadline_ns: config.liveness.deadline_ms.saturating_mul(1_000_000),
            last_lights: Vec::new(),
            last_pose: Pose2::default(),
            highest_epoch: 1,
            joining_since: None,
            own_round: None,
            first_poll_ns: None,
        }
    }

    /// Whether it waits to be taken into a roster.
    pub fn joining(&self) -> bool {
        self.joining
    }

    fn peer(&mut self, robot: RobotId) -> Option<&mut Peer> {
        self.peers.get_mut(robot.index())
    }

    /// A heartbeat arrived at `now_ns`.
    pub fn on_heartbeat(&mut self, beat: PeerBeat, now_ns: u64) {
        if let Some(e) = beat.epoch {
            self.highest_epoch = self.highest_epoch.max(e.number);
        }
        if let Some(p) = self.peer(beat.robot) {
            p.heard_ns = Some(now_ns);
            // heartbeats are taken before each listing, so one taken after a listing without
            // a robot never listed was sent after that listing: the listing came before its
            // node (robots start one by one), and the next one is the word on it. A robot
            // listed before and restarted waits for the next listing, as it must (see
            // `Brain::joiners`)
            if p.alive == Some(false) && !p.listed {
                p.alive = None;
            }
            p.joining = beat.joining;
            if p.incarnation.is_some_and(|i| i != beat.incarnation) {
                p.restarted = true;
            }
            p.incarnation = Some(beat.incarnation);
        }
    }

    /// The robots whose nodes are alive, as iceoryx2 lists them.
    pub fn on_liveness(&mut self, alive: MemberSet) {
        for (i, p) in self.peers.iter_mut().enumerate() {
            let listed = RobotId::new(i as u16 + 1).is_ok_and(|id| alive.contains(id));
            p.alive = Some(listed);
            p.listed |= listed;
        }
    }

    /// Whether `robot` is gone: its process died, or it has been silent past the deadline.
    fn gone(&self, robot: RobotId, now_ns: u64) -> bool {
        let Some(p) = self.peers.get(robot.index()) else {
            return true;
        };
        // robots start one by one: a peer missing from the first listings may still be making
        // its node (under load, one of sixteen robots took its living pivot for dead this way)
        let patient = !p.listed
            && self
                .first_poll_ns
                .is_none_or(|t| now_ns.saturating_sub(t) <= self.deadline_ns);
        let dead = p.alive == Some(false) && !patient;
        let silent = p
            .heard_ns
            .is_some_and(|t| now_ns.saturating_sub(t) > self.deadline_ns);
        dead || silent
    }

    /// Whether `robot` has lost its place in the roster: gone, or restarted since.
    fn lost(&self, robot: RobotId, now_ns: u64) -> bool {
        self.gone(robot, now_ns) || self.peers.get(robot.index()).is_some_and(|p| p.restarted)
    }

    /// Robots alive and waiting to be taken in (a member restarted is waiting again).
    fn joiners(&self, now_ns: u64) -> MemberSet {
        let roster = &self.group.roster;
        RobotId::all(self.peers.len() as u16)
            .filter(|&id| id != self.id)
            .filter(|&id| {
                let p = self.peers[id.index()];
                p.joining && !self.gone(id, now_ns) && (!roster.contains(id) || p.restarted)
            })
            .collect()
    }

    /// A robot waiting to join with every other robot alive also waiting: nobody will take
    /// them in, so the lowest id forms an epoch of them all, after the highest it heard of.
    fn form_among_joiners(&mut self, now_ns: u64) -> Vec<Output> {
        let since = *self.joining_since.get_or_insert(now_ns);
        if now_ns.saturating_sub(since) < self.deadline_ns {
            // time to hear a pivot, if there is one
            return Vec::new();
        }
        let mut members: MemberSet = [self.id].into_iter().collect();
        for id in RobotId::all(self.peers.len() as u16).filter(|&id| id != self.id) {
            let p = self.peers[id.index()];
            if p.alive.is_none() {
                // not listed yet: we cannot know who is alive
                return Vec::new();
            }
            if self.gone(id, now_ns) || p.alive != Some(true) {
                continue;
            }
            if p.heard_ns.is_none() || !p.joining {
                // not heard yet, or in an epoch: it may yet take us in
                return Vec::new();
            }
            members.insert(id);
        }
        if members.len() < 2 || members.iter().next() != Some(self.id) {
            return Vec::new();
        }
        let Ok(base) = Roster::new(
            Epoch {
                number: self.highest_epoch,
                pivot: self.id,
            },
            [self.id].into_iter().collect(),
        ) else {
            return Vec::new();
        };
        self.group.roster = base;
        self.joining = false;
        self.joining_since = None;
        self.change_roster(members, now_ns)
    }

    /// Looks for members gone and robots waiting to join: a pivot changes its roster in a new
    /// epoch; a follower whose pivot is gone takes over if it is first in the succession.
    pub fn on_poll(&mut self, now_ns: u64) -> Vec<Output> {
        self.first_poll_ns.get_or_insert(now_ns);
        if self.joining {
            return self.form_among_joiners(now_ns);
        }
        let roster = self.group.roster.clone();
        let gone: Vec<RobotId> = roster
            .order()
            .iter()
            .copied()
            .filter(|&r| r != self.id && self.lost(r, now_ns))
            .collect();
        match self.role() {
            // a robot left alone in its roster takes in whoever comes back
            MemberRole::Pivot | MemberRole::Solo => {
                let joiners = self.joiners(now_ns);
                if gone.is_empty() && joiners.is_empty() {
                    return Vec::new();
                }
                let mut members = roster.members();
                for g in &gone {
                    members.remove(*g);
                }
                for j in joiners.iter() {
                    members.insert(j);
                }
                self.change_roster(members, now_ns)
            }
            MemberRole::Follower => {
                let pivot = roster.pivot();
                if !gone.contains(&pivot) {
                    return Vec::new();
                }
                // the first living robot of the succession (then of the roster) takes over
                let heir = self
                    .group
                    .succession
                    .iter()
                    .chain(roster.followers())
                    .copied()
                    .find(|&r| r != pivot && !gone.contains(&r));
                if heir != Some(self.id) {
                    return Vec::new();
                }
                let mut members = roster.members();
                for g in &gone {
                    members.remove(*g);
                }
                self.counters.takeovers += 1;
                self.change_roster(members, now_ns)
            }
        }
    }

    /// Announces the roster `members` with this robot as pivot, in a new epoch.
    fn change_roster(&mut self, mut members: MemberSet, now_ns: u64) -> Vec<Output> {
        members.insert(self.id);
        let current = self.group.roster.epoch();
        let Ok(next) = Roster::new(current.next(self.id), members) else {
            return Vec::new();
        };
        let mut succession: Vec<(RobotId, f64)> = self
            .last_lights
            .iter()
            .copied()
            .filter(|(r, _)| *r != self.id && members.contains(*r))
            .collect();
        succession.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
        let mut succession: Vec<RobotId> = succession.into_iter().map(|(r, _)| r).collect();
        for r in next.followers() {
            if !succession.contains(r) {
                succession.push(*r);
            }
        }
        let gains = self.group.gains.unwrap_or_else(|| {
            let place = self.phy.place_of(self.last_pose.x, self.last_pose.y);
            let g = self.state.conceptual.gains_at(&self.phy, place);
            GroupGains { kp: g.kp, kd: g.kd }
        });
        self.counters.roster_changes += 1;
        let msg = BroadcastMsg {
            kind: BroadcastKind::Roster,
            epoch: current,
            round: self.group.applied_round.unwrap_or(0),
            tick: self.pending.as_ref().map_or(0, |p| p.tick),
            pivot: self.id,
            outcome: RoundOutcome {
                gains,
                verdict: None,
                decided_call: self.group.decided_call,
                next,
                succession,
                worst_slot_error: self.group.worst_slot_error,
            },
            fold: RelayFold::new(),
            lead_pose: self.last_pose,
            lead_speed: self.state.working.last_speed,
            lead_omega: 0.0,
            sent_ns: now_ns,
        };
        let mut out = vec![Output::Broadcast(msg.clone())];
        out.extend(self.apply(msg, now_ns));
        out
    }

    /// This robot's id.
    pub fn id(&self) -> RobotId {
        self.id
    }

    /// Its state (memory layers).
    pub fn state(&self) -> &RobotState {
        &self.state
    }

    /// What it knows of its group.
    pub fn group(&self) -> &GroupView {
        &self.group
    }

    /// Its counters.
    pub fn counters(&self) -> BrainCounters {
        self.counters
    }

    /// Whether it is waiting for a relay or a broadcast to finish a tick.
    pub fn waiting(&self) -> bool {
        self.pending.is_some()
    }

    /// Its role now.
    pub fn role(&self) -> MemberRole {
        let r = &self.group.roster;
        if self.joining || r.len() <= 1 || !r.contains(self.id) {
            MemberRole::Solo
        } else if r.pivot() == self.id {
            MemberRole::Pivot
        } else {
            MemberRole::Follower
        }
    }

    /// A sensor frame for `tick` arrived at `now_ns`.
    pub fn on_frame(&mut self, tick: u64, sensation: Sensation, now_ns: u64) -> Vec<Output> {
        // a caller that let a round of its own go unsettled loses nothing but time
        let mut out = self.settle_own_round();
        // a tick still waiting (real time can outrun a round) is answered with what is known
        if let Some(p) = self.pending.take() {
            out.push(self.answer(p.tick, &p.sensation, p.learned));
        }
        let learned = perceive(&self.phy, &mut self.state, &sensation, &mut self.rng);
        self.last_pose = sensation.pose;
        let round_due = tick.is_multiple_of(self.round_ticks);
        if self.role() == MemberRole::Solo || !round_due {
            out.push(self.answer(tick, &sensation, learned));
            return out;
        }
        let contribution = self.contribution(&sensation, now_ns);
        self.pending = Some(PendingTick {
            tick,
            round: tick / self.round_ticks,
            sensation,
            learned,
            contribution,
            phase: Phase::AwaitRelay,
        });
        if self.group.roster.first() == self.id {
            let mut fold = RelayFold::new();
            // our own contribution was checked when it was made
            let _ = fold.add(contribution);
            out.extend(self.forward(fold, now_ns));
        } else if let Some(at) = self.early.iter().position(|m| {
            m.epoch == self.group.roster.epoch() && m.round == tick / self.round_ticks
        }) {
            let msg = self.early.remove(at);
            out.extend(self.take_relay(msg, now_ns));
        }
        out
    }

    /// Refuses a message of an epoch other than this robot's.
    fn check_epoch(&self, got: Epoch) -> Result<(), Rejected> {
        let have = self.group.roster.epoch();
        match got.cmp(&have) {
            std::cmp::Ordering::Less => Err(Rejected::OldEpoch { got, have }),
            std::cmp::Ordering::Greater => Err(Rejected::NewerEpoch { got, have }),
            std::cmp::Ordering::Equal => Ok(()),
        }
    }

    /// A relay arrived at `now_ns`.
    pub fn on_relay(&mut self, msg: RelayMsg, now_ns: u64) -> Result<Vec<Output>, Rejected> {
        self.check_epoch(msg.epoch)?;
        let roster = &self.group.roster;
        if msg.to != self.id || roster.previous_hop(self.id) != Some(msg.from) {
            return Err(Rejected::WrongHop {
                from: msg.from.get(),
                to: msg.to.get(),
            });
        }
        if let Some(c) = msg
            .fold
            .contributions()
            .iter()
            .find(|c| !roster.contains(c.robot))
        {
            return Err(Rejected::UnknownRobot(c.robot.get()));
        }
        match &self.pending {
            Some(p) if p.round == msg.round && p.phase == Phase::AwaitRelay => {
                Ok(self.take_relay(msg, now_ns))
            }
            Some(p) if msg.round <= p.round => Err(Rejected::Stale(msg.round)),
            None if self.group.applied_round.is_some_and(|r| msg.round <= r) => {
                Err(Rejected::Stale(msg.round))
            }
            _ => {
                if self.early.len() >= EARLY_RELAYS {
                    self.early.remove(0);
                }
                self.early.push(msg);
                Ok(Vec::new())
            }
        }
    }

    /// A broadcast arrived at `now_ns`.
    pub fn on_broadcast(
        &mut self,
        msg: BroadcastMsg,
        now_ns: u64,
    ) -> Result<Vec<Output>, Rejected> {
        if msg.pivot == self.id {
            // our own, back through the service: already applied
            return Ok(Vec::new());
        }
        let have = self.group.roster.epoch();
        let next = msg.outcome.next.epoch();
        // a round is the word of its epoch's pivot; a roster change may also come from the
        // robot taking over, in the epoch it announces
        let from_its_pivot = msg.pivot == msg.epoch.pivot;
        let takes_over =
            msg.kind == BroadcastKind::Roster && msg.pivot == next.pivot && next > msg.epoch;
        if !from_its_pivot && !takes_over {
            return Err(Rejected::NotThePivot(msg.pivot.get()));
        }
        if next > have && msg.epoch != have {
            // behind (stopped, restarted, or a roster change missed), or two robots took over
            // at once and this one's epoch is the lower: catch up
            return Ok(self.apply(msg, now_ns));
        }
        self.check_epoch(msg.epoch)?;
        if msg.kind == BroadcastKind::Round
            && self.group.applied_round.is_some_and(|r| msg.round <= r)
        {
            return Err(Rejected::Stale(msg.round));
        }
        Ok(self.apply(msg, now_ns))
    }

    /// The relay or broadcast this robot waits for has not come in time: go on without it.
    pub fn on_timeout(&mut self, now_ns: u64) -> Vec<Output> {
        let Some(p) = self.pending.take() else {
            return Vec::new();
        };
        self.counters.timeouts += 1;
        match p.phase {
            Phase::AwaitRelay => {
                // start the fold afresh: those after us still get a round
                let mut fold = RelayFold::new();
                let _ = fold.add(Contribution {
                    stamp_ns: now_ns,
                    ..p.contribution
                });
                self.pending = Some(p);
                self.forward(fold, now_ns)
            }
            Phase::AwaitBroadcast => vec![self.answer(p.tick, &p.sensation, p.learned)],
        }
    }

    fn take_relay(&mut self, msg: RelayMsg, now_ns: u64) -> Vec<Output> {
        let Some(p) = self.pending.as_ref() else {
            return Vec::new();
        };
        // a hop's stamp is when it adds its contribution and passes the fold on
        let ours = Contribution {
            stamp_ns: now_ns,
            ..p.contribution
        };
        let mut fold = msg.fold;
        if fold.add(ours).is_err() {
            // someone contributed in our name: start over with ours alone
            fold = RelayFold::new();
            let _ = fold.add(ours);
        }
        self.forward(fold, now_ns)
    }

    /// Sends the fold on, or closes the round when this robot is the pivot.
    fn forward(&mut self, fold: RelayFold, now_ns: u64) -> Vec<Output> {
        let Some(p) = self.pending.as_mut() else {
            return Vec::new();
        };
        p.phase = Phase::AwaitBroadcast;
        let roster = &self.group.roster;
        if let Some(next) = roster.next_hop(self.id) {
            return vec![Output::Relay(RelayMsg {
                epoch: roster.epoch(),
                round: p.round,
                tick: p.tick,
                from: self.id,
                to: next,
                fold,
            })];
        }
        let (round, tick) = (p.round, p.tick);
        let inputs = RoundInputs {
            roster,
            fold: &fold,
            members: roster.members(),
            now: p.sensation.time,
            open_call: p.sensation.call,
            decided_call: self.group.decided_call,
        };
        let Some(outcome) = close_round(
            self.phy.formation(),
            self.phy.decision(),
            &mut self.election,
            &inputs,
        ) else {
            return Vec::new();
        };
        let msg = BroadcastMsg {
            kind: BroadcastKind::Round,
            epoch: roster.epoch(),
            round,
            tick,
            pivot: self.id,
            outcome,
            fold,
            lead_pose: p.sensation.pose,
            lead_speed: self.state.working.last_speed,
            lead_omega: p.sensation.omega,
            sent_ns: now_ns,
        };
        // in a spinning robot, applying it took 1.3 of the 3.5 µs from relay in to broadcast out
        self.own_round = Some((msg.clone(), now_ns));
        vec![Output::Broadcast(msg), Output::SettleOwnRound]
    }

    /// Applies the round this robot closed as pivot to itself, once its broadcast is out (see
    /// [`Output::SettleOwnRound`]): its round report, and its answer for the round's tick.
    pub fn settle_own_round(&mut self) -> Vec<Output> {
        match self.own_round.take() {
            Some((msg, at_ns)) => self.apply(msg, at_ns),
            None => Vec::new(),
        }
    }

    /// Takes a round's result (the group's gains and call decision) and the roster from now on.
    fn apply(&mut self, msg: BroadcastMsg, now_ns: u64) -> Vec<Output> {
        let round = msg.kind == BroadcastKind::Round;
        let epoch_changes = msg.outcome.next.epoch() != self.group.roster.epoch();
        let g = &mut self.group;
        if round {
            g.gains = Some(msg.outcome.gains);
            g.applied_round = Some(msg.round);
            self.last_lights = msg
                .fold
                .contributions()
                .iter()
                .map(|c| (c.robot, c.light))
                .collect();
        } else if g.gains.is_none() {
            g.gains = Some(msg.outcome.gains);
        }
        g.decided_call = g.decided_call.max(msg.outcome.decided_call);
        if msg.outcome.verdict.is_some() {
            g.verdict = msg.outcome.verdict;
        }
        g.lead_pose = msg.lead_pose;
        g.lead_speed = msg.lead_speed;
        g.lead_omega = msg.lead_omega;
        g.worst_slot_error = msg.outcome.worst_slot_error;
        g.succession = msg.outcome.succession.clone();
        let became_pivot = msg.outcome.next.pivot() == self.id && g.roster.pivot() != self.id;
        g.roster = msg.outcome.next.clone();
        self.joining = !g.roster.contains(self.id);
        self.highest_epoch = self.highest_epoch.max(g.roster.epoch().number);
        if epoch_changes {
            // a new epoch places every robot afresh: a restart before it is accounted for
            for p in &mut self.peers {
                p.restarted = false;
            }
        }
        if became_pivot {
            self.election = LeadElection::new(self.id);
        }
        self.early
            .retain(|m| m.epoch == g.roster.epoch() && m.round > msg.round);
        let mut out = Vec::new();
        if round {
            out.push(Output::Applied(Box::new(msg.clone()), now_ns));
        }
        if let Some(p) = self.pending.take_if(|p| round && p.round == msg.round) {
            self.counters.rounds += 1;
            out.push(self.answer(p.tick, &p.sensation, p.learned));
        } else if epoch_changes && let Some(p) = self.pending.take() {
            // the round this tick waited for ran in a roster that is gone: go on without it
            self.counters.cut_short += 1;
            out.push(self.answer(p.tick, &p.sensation, p.learned));
        }
        out
    }

    fn directive(&self, s: &Sensation) -> Option<Directive> {
        let roster = &self.group.roster;
        let role = match self.role() {
            MemberRole::Solo => return None,
            MemberRole::Pivot => GroupRole::Pivot {
                followers: roster.len() - 1,
            },
            MemberRole::Follower => GroupRole::Follower {
                slot: roster.slot_index(self.id)?,
            },
        };
        let place = self.phy.place_of(s.pose.x, s.pose.y);
        let gains = match self.group.gains {
            Some(g) => PlaceGains { kp: g.kp, kd: g.kd },
            None => self.state.conceptual.gains_at(&self.phy, place),
        };
        // the paper's followers monitor the lead by proximity; its own report is the fallback
        let pose = s
            .neighbours
            .iter()
            .find(|n| n.robot == roster.pivot())
            .map_or(self.group.lead_pose, |n| Pose2 {
                x: s.pose.x + n.dx,
                y: s.pose.y + n.dy,
                theta: n.theta,
            });
        Some(Directive {
            role,
            gains,
            lead: LeadState {
                pose,
                speed: self.group.lead_speed,
                omega: self.group.lead_omega,
            },
            call: self.group.verdict.map(|v| CallOrder {
                call: v.call,
                respond: v.respond,
            }),
            worst_slot_error: self.group.worst_slot_error,
        })
    }

    fn contribution(&mut self, s: &Sensation, now_ns: u64) -> Contribution {
        let place = self.phy.place_of(s.pose.x, s.pose.y);
        let own = self.state.conceptual.gains_at(&self.phy, place);
        let slot_error = match self.directive(s) {
            Some(Directive {
                role: GroupRole::Follower { slot },
                lead,
                ..
            }) => slot_error(
                &lead.pose,
                s.pose.position(),
                slot_offset(slot, self.phy.formation().spacing),
            )
            .distance(),
            _ => 0.0,
        };
        Contribution {
            robot: self.id,
            kp: own.kp,
            kd: own.kd,
            mood: draw_mood(&mut self.rng),
            p_exp_call_dl: self.state.conceptual.p_exp_call() * self.phy.decision().learning_rate,
            light: s.light(),
            hungry: self.state.working.hungry,
            slot_error,
            stamp_ns: now_ns,
        }
    }

    fn answer(&mut self, tick: u64, s: &Sensation, learned: Vec<Learned>) -> Output {
        let directive = self.directive(s);
        let (actuation, report) = act(
            &self.phy,
            &mut self.state,
            s,
            directive.as_ref(),
            &mut self.rng,
        );
        let c = &self.state.conceptual;
        Output::Answer(Answer {
            tick,
            actuation,
            report,
            learned,
            role: self.role(),
            epoch: self.group.roster.epoch(),
            round: self.group.applied_round.unwrap_or(0),
            own_gains: c.gains_at(&self.phy, report.place),
            place_visits: c.visits(report.place),
            p_exp_light: c.p_exp_light(),
            p_exp_call: c.p_exp_call(),
            verdict: (self.role() != MemberRole::Solo)
                .then_some(self.group.verdict)
                .flatten(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::process::brain_for;

    fn relay_of(outputs: Vec<Output>) -> RelayMsg {
        outputs
            .into_iter()
            .find_map(|o| match o {
                Output::Relay(m) => Some(m),
                _ => None,
            })
            .expect("a relay")
    }

    /// Three fresh brains with round 0 relayed up to the pivot; returns them and the relay to it.
    fn up_to_the_pivot() -> (Vec<Brain>, RelayMsg) {
        let config = SwarmConfig::default();
        assert_eq!(config.swarm.robots, 3);
        let mut b: Vec<Brain> = RobotId::all(3)
            .map(|id| brain_for(&config, id, RobotState::newborn(), Start::Fresh))
            .collect();
        let s = Sensation::default();
        let _ = b[1].on_frame(0, s.clone(), 10);
        let _ = b[2].on_frame(0, s.clone(), 10);
        let to_2 = relay_of(b[0].on_frame(0, s, 10));
        let to_3 = relay_of(b[1].on_relay(to_2, 20).unwrap());
        (b, to_3)
    }

    fn answers(outputs: &[Output]) -> usize {
        outputs
            .iter()
            .filter(|o| matches!(o, Output::Answer(_)))
            .count()
    }

    #[test]
    fn the_pivot_broadcasts_before_it_applies_the_round_to_itself() {
        let (mut b, to_3) = up_to_the_pivot();
        let closed = b[2].on_relay(to_3, 30).unwrap();
        assert!(matches!(
            closed[..],
            [Output::Broadcast(_), Output::SettleOwnRound]
        ));
        assert!(b[2].waiting(), "its own tick is not answered yet");
        assert_eq!(b[2].group().applied_round, None);
        let own = b[2].settle_own_round();
        assert!(matches!(own[0], Output::Applied(_, 30)));
        assert_eq!(answers(&own), 1);
        assert!(!b[2].waiting());
        assert_eq!(b[2].group().applied_round, Some(0));
        assert!(b[2].settle_own_round().is_empty(), "settled once");
    }

    #[test]
    fn an_own_round_left_unsettled_is_settled_at_the_next_frame() {
        let (mut b, to_3) = up_to_the_pivot();
        let _ = b[2].on_relay(to_3, 30).unwrap();
        let next = b[2].on_frame(1, Sensation::default(), 40);
        assert!(matches!(next[0], Output::Applied(_, 30)));
        assert_eq!(answers(&next), 2, "round 0's answer, then tick 1's");
        assert_eq!(b[2].group().applied_round, Some(0));
    }

    /// Robot 3 of a fresh swarm of three: the first pivot.
    fn fresh_robot_3(config: &SwarmConfig) -> Brain {
        brain_for(
            config,
            RobotId::new(3).unwrap(),
            RobotState::newborn(),
            Start::Fresh,
        )
    }

    fn members(ids: &[u16]) -> MemberSet {
        ids.iter().map(|&i| RobotId::new(i).unwrap()).collect()
    }

    fn roster_without(outputs: &[Output]) -> Option<Vec<u16>> {
        outputs.iter().find_map(|o| match o {
            Output::Broadcast(m) if m.kind == BroadcastKind::Roster => {
                Some(m.outcome.next.order().iter().map(|r| r.get()).collect())
            }
            _ => None,
        })
    }

    #[test]
    fn a_peer_missing_from_the_first_listings_is_dead_only_after_the_deadline() {
        let config = SwarmConfig::default();
        let deadline_ns = config.liveness.deadline_ms * 1_000_000;
        let mut pivot = fresh_robot_3(&config);
        let not_1 = members(&[2, 3]);
        pivot.on_liveness(not_1);
        assert_eq!(
            roster_without(&pivot.on_poll(1_000)),
            None,
            "robot 1 may be starting"
        );
        pivot.on_liveness(not_1);
        let later = pivot.on_poll(1_000 + deadline_ns + 1);
        assert_eq!(roster_without(&later), Some(vec![2, 3]));
    }

    #[test]
    fn a_peer_heard_after_a_listing_without_it_is_not_taken_for_dead() {
        let config = SwarmConfig::default();
        let mut pivot = fresh_robot_3(&config);
        let not_1 = members(&[2, 3]);
        // the listing came before robot 1 made its node; its heartbeat came after
        pivot.on_liveness(not_1);
        assert_eq!(roster_without(&pivot.on_poll(1_000)), None);
        pivot.on_heartbeat(
            PeerBeat {
                robot: RobotId::new(1).unwrap(),
                joining: false,
                incarnation: 7,
                epoch: None,
            },
            2_000,
        );
        assert_eq!(
            roster_without(&pivot.on_poll(3_000)),
            None,
            "robot 1 is alive after that listing"
        );
        // a listing without it again: never listed, it is dead only after the deadline
        pivot.on_liveness(not_1);
        assert_eq!(roster_without(&pivot.on_poll(4_000)), None);
        let deadline_ns = config.liveness.deadline_ms * 1_000_000;
        let later = pivot.on_poll(1_000 + deadline_ns + 1);
        assert_eq!(roster_without(&later), Some(vec![2, 3]));
    }

    #[test]
    fn a_restarted_peer_is_taken_back_at_the_next_listing_not_at_its_heartbeat() {
        let config = SwarmConfig::default();
        let mut pivot = fresh_robot_3(&config);
        let all: MemberSet = RobotId::all(3).collect();
        let beat = |incarnation| PeerBeat {
            robot: RobotId::new(1).unwrap(),
            joining: incarnation > 1,
            incarnation,
            epoch: None,
        };
        pivot.on_heartbeat(beat(1), 500);
        pivot.on_liveness(all);
        assert_eq!(roster_without(&pivot.on_poll(1_000)), None);
        pivot.on_liveness(all.iter().filter(|r| r.get() != 1).collect());
        assert_eq!(roster_without(&pivot.on_poll(2_000)), Some(vec![2, 3]));
        // its next incarnation says it is back before any listing shows its new node, which
        // may not be whole yet
        pivot.on_heartbeat(beat(2), 3_000);
        assert_eq!(roster_without(&pivot.on_poll(4_000)), None, "not yet");
        pivot.on_liveness(all);
        assert_eq!(roster_without(&pivot.on_poll(5_000)), Some(vec![1, 2, 3]));
    }

    #[test]
    fn a_peer_once_listed_and_then_missing_is_dead_at_once() {
        let config = SwarmConfig::default();
        let mut pivot = fresh_robot_3(&config);
        let all: MemberSet = RobotId::all(3).collect();
        pivot.on_liveness(all);
        assert_eq!(roster_without(&pivot.on_poll(1_000)), None);
        pivot.on_liveness(members(&[2, 3]));
        assert_eq!(roster_without(&pivot.on_poll(2_000)), Some(vec![2, 3]));
    }
}
