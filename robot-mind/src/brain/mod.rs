//! A robot in a swarm, as a state machine without I/O: sensor frames, relays, broadcasts,
//! heartbeats, node listings and the clock go in; relays, broadcasts and answers to the world
//! come out.
//!
//! The process shell moves these messages over iceoryx2; the simulators move them by hand.
//! All run the same code, so a lockstep run of processes and a simulation give the same
//! recording.
//!
//! A decision round runs every `round_ticks` ticks: the first member adds its contribution and
//! sends the fold to the next; each hop adds its own and forwards; the pivot adds its own,
//! closes the round (eq. 13, 14, the lead election) and broadcasts. Every member answers the
//! world for the round's tick only once it has the broadcast, so in lockstep every member
//! applies a round at the tick it started.
//!
//! Every message handed in must already be known to come from the robot it names (its caller
//! checks who published it); the brain then checks that it is within bounds: rounds near its
//! own, gains within their saturation and equal to what the contributions give, epochs only
//! from the robot that leads them. The group protocol and why it converges are written up in
//! the project's `docs/PROTOCOL.md`.

mod peers;
#[cfg(test)]
mod tests;

use formation::{
    Bounds, CallVerdict, Contribution, Epoch, FoldError, GroupGains, LeadElection, LeadState,
    MemberSet, Pose2, RelayFold, RobotId, Roster, RoundInputs, RoundOutcome, close_round,
    slot_error, slot_offset,
};
use rand::rngs::ChaCha8Rng;
use rand::{Rng as _, SeedableRng};
use serde::{Deserialize, Serialize};
use swarm_config::{MoodSource, SwarmConfig, derive_seed};

use crate::decision::draw_mood;
use crate::memory::{Learned, Phyletic, PlaceGains};
use crate::mind::{
    Actuation, CallOrder, Directive, GroupRole, RobotState, Sensation, StepReport, act, perceive,
};
pub use peers::PeerBeat;
use peers::Peers;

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

/// A round a member took part in and applied, for its round report.
#[derive(Debug, Clone, PartialEq)]
pub struct Applied {
    /// The round's broadcast.
    pub msg: BroadcastMsg,
    /// When the member had it (CLOCK_MONOTONIC ns).
    pub received_ns: u64,
    /// Members of the roster the round ran over: each applies it once.
    pub members: u16,
}

/// What the brain asks its transport to do.
#[derive(Debug, Clone, PartialEq)]
pub enum Output {
    /// Send the fold to the next hop.
    Relay(RelayMsg),
    /// Broadcast a round's result to every member.
    Broadcast(BroadcastMsg),
    /// A round this member took part in was applied (for round reports).
    Applied(Box<Applied>),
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
    /// Its publisher is not the process that holds the identity it claims.
    #[error("it claims to come from {claimed}, but its publisher is {publisher}")]
    NotFromSender {
        /// The identity it claims.
        claimed: String,
        /// Who published it.
        publisher: String,
    },
    /// It is of another version of the protocol.
    #[error("it is of protocol {0}")]
    Protocol(u16),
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
    /// An epoch no swarm has: a pivot that is no robot's id, or a number beyond any run.
    #[error("epoch {0:#x} names no epoch a swarm can have")]
    BadEpoch(u64),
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
    /// A code that means nothing.
    #[error("its {field} is {value}, which means nothing")]
    BadCode {
        /// The field.
        field: &'static str,
        /// Its value.
        value: u8,
    },
    /// What a broadcast says it decided does not follow from the contributions it carries.
    #[error("its {0} does not follow from the contributions it carries")]
    Inconsistent(&'static str),
    /// Its round is over.
    #[error("round {0} is over")]
    Stale(u64),
    /// A sensor frame of a tick already taken.
    #[error("tick {0} was already taken")]
    StaleFrame(u64),
    /// Its round is far from this robot's own: rounds follow the world's ticks.
    #[error("round {round} is not near this robot's round {current}")]
    FarRound {
        /// The message's round.
        round: u64,
        /// This robot's, from its latest sensor frame.
        current: u64,
    },
    /// It is not from this epoch's pivot.
    #[error("broadcast from {0}, who is not the pivot")]
    NotThePivot(u16),
}

impl Rejected {
    /// A short name of the reason, for counts.
    pub fn kind(&self) -> &'static str {
        match self {
            Rejected::NotFromSender { .. } => "unverified sender",
            Rejected::Protocol(_) => "other protocol",
            Rejected::OldEpoch { .. } => "old epoch",
            Rejected::NewerEpoch { .. } => "unknown epoch",
            Rejected::BadEpoch(_) => "bad epoch",
            Rejected::UnknownRobot(_) | Rejected::WrongHop { .. } => "outside the roster",
            Rejected::Malformed(_) | Rejected::BadCode { .. } => "values out of bounds",
            Rejected::Inconsistent(_) => "inconsistent",
            Rejected::Stale(_) | Rejected::FarRound { .. } => "round out of window",
            Rejected::StaleFrame(_) => "tick already taken",
            Rejected::NotThePivot(_) => "not the pivot",
        }
    }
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
    /// When the tick began waiting for its round (CLOCK_MONOTONIC ns).
    since_ns: u64,
    /// The pivot's: the folds of its chains gathered so far for this round.
    gathered: RelayFold,
    /// The pivot's: the chains' last members whose folds came for this round.
    heard: MemberSet,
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
    /// Times this robot left an epoch its pivot did not hold, or whose pivot was gone with
    /// nobody taking over, to be taken in again.
    pub resyncs: u64,
}

/// Why a robot left its epoch to be taken in again.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Resync {
    /// Its pivot's heartbeats named another epoch for the resync time.
    PivotElsewhere,
    /// Its pivot was gone, and nobody took over for the resync time.
    Orphaned,
    /// Another robot, in an epoch and not waiting to join, heartbeat a newer epoch than this
    /// one's for the resync time: the announcement of that epoch was lost on the way here.
    Ahead,
}

/// How a robot comes into its swarm.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Start {
    /// With the swarm, at its launch: it takes its place in epoch 1, whatever it learned
    /// before, so that a launch from kept memory runs like one from a void start.
    Fresh,
    /// Into a swarm already under way (restarted): it waits to be taken into the roster of
    /// whatever epoch the swarm is in.
    Rejoin,
}

/// Rounds before its own a member still takes a relay or broadcast for.
const ROUND_WINDOW: u64 = 16;
/// Rounds after its own a member takes a relay or broadcast for: in real time the pivot's
/// frame, and so its round, may come a tick before a follower's.
const ROUNDS_AHEAD: u64 = 1;
/// Relays that arrive before their tick's frame are kept, up to this many.
const EARLY_RELAYS: usize = 16;

/// One robot's mind and its place in the swarm.
#[derive(Debug)]
pub struct Brain {
    id: RobotId,
    phy: Phyletic,
    bounds: Bounds,
    round_ticks: u64,
    state: RobotState,
    rng: ChaCha8Rng,
    group: GroupView,
    election: LeadElection,
    pending: Option<PendingTick>,
    early: Vec<RelayMsg>,
    counters: BrainCounters,
    /// Not in any roster: restarted, left out of one, or resynchronising.
    joining: bool,
    peers: Peers,
    /// Members' lights in the last closed round, for a roster change's succession.
    last_lights: Vec<(RobotId, f64)>,
    /// The last sensation, for a roster change's lead report.
    last_pose: Pose2,
    /// The tick of the last sensor frame: rounds are taken only near it.
    last_tick: Option<u64>,
    /// The highest epoch heard of, so that an epoch formed anew comes after it.
    highest: Epoch,
    /// When this robot entered its epoch (CLOCK_MONOTONIC ns).
    epoch_since_ns: Option<u64>,
    /// Since when it has waited to join (CLOCK_MONOTONIC ns).
    joining_since: Option<u64>,
    /// Since when its pivot has been gone with nobody taking over (CLOCK_MONOTONIC ns).
    orphaned_since: Option<u64>,
    /// The round it closed as pivot and broadcast, not yet applied to itself, with when.
    own_round: Option<(BroadcastMsg, u64)>,
    /// Why it last left an epoch to be taken in again.
    last_resync: Option<Resync>,
    relay_timeout_ns: u64,
    resync_ns: u64,
}

/// The brain of robot `id` with a seeded (or, when asked, OS-entropy) generator.
pub fn brain_for(config: &SwarmConfig, id: RobotId, state: RobotState, start: Start) -> Brain {
    brain_with_seed(config, id, state, start, mood_seed(config, id))
}

/// The brain of robot `id` whose moods are drawn from `seed` ([`mood_seed`]).
pub fn brain_with_seed(
    config: &SwarmConfig,
    id: RobotId,
    state: RobotState,
    start: Start,
    seed: u64,
) -> Brain {
    Brain::new(id, config, state, start, ChaCha8Rng::seed_from_u64(seed))
}

/// The seed of robot `id`'s moods: derived from `swarm.seed`, or drawn from the OS when
/// `swarm.mood_source` asks for entropy. A process that records it can be replayed either way.
pub fn mood_seed(config: &SwarmConfig, id: RobotId) -> u64 {
    match config.swarm.mood_source {
        MoodSource::Seeded => derive_seed(config.swarm.seed, u64::from(id.get())),
        MoodSource::Entropy => rand::make_rng::<ChaCha8Rng>().next_u64(),
    }
}

/// Adds a chain's `fold` to the pivot `me`'s gathering of its round, whole or not at all: a
/// fold that speaks for `me`, or for a robot another chain already spoke for, is forged or
/// stale, and is left out.
fn gather(gathered: &mut RelayFold, fold: &RelayFold, me: RobotId) {
    let mut merged = gathered.clone();
    let clean = fold
        .contributions()
        .iter()
        .all(|c| c.robot != me && merged.add(*c).is_ok());
    if clean {
        *gathered = merged;
    }
}

/// The roster of `id` alone, in no epoch.
fn alone(id: RobotId) -> Roster {
    Roster::new(
        Epoch {
            number: 0,
            pivot: id,
        },
        MemberSet::from_iter([id]),
    )
    .expect("a roster of one robot holds its pivot")
}

fn view_of(roster: Roster) -> GroupView {
    GroupView {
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
    }
}

impl Brain {
    /// Robot `id` of a swarm configured by `config`, drawing every random number from `rng`.
    ///
    /// A robot that starts [`Start::Fresh`] starts in epoch 1 with every configured robot in
    /// the roster and the highest id as pivot: for three robots, the paper's Robot1 -> Robot2
    /// -> Robot3. A robot that rejoins acts alone until a pivot takes it into its roster (or,
    /// when every robot alive is waiting, the lowest id forms one).
    pub fn new(
        id: RobotId,
        config: &SwarmConfig,
        state: RobotState,
        start: Start,
        rng: ChaCha8Rng,
    ) -> Self {
        let robots = config.swarm.robots.max(1);
        let joining = start == Start::Rejoin && robots > 1;
        let pivot = RobotId::new(robots).unwrap_or(id);
        let roster = if joining {
            alone(id)
        } else {
            Roster::new(Epoch { number: 1, pivot }, RobotId::all(robots).collect())
                .unwrap_or_else(|_| alone(id))
        };
        let ms = |v: u64| v.saturating_mul(1_000_000);
        Self {
            id,
            phy: Phyletic::from_config(config),
            bounds: Bounds::of(&config.gains),
            round_ticks: u64::from(config.formation.round_ticks.max(1)),
            state,
            rng,
            election: LeadElection::new(roster.pivot()),
            highest: roster.epoch(),
            group: view_of(roster),
            pending: None,
            early: Vec::new(),
            counters: BrainCounters::default(),
            joining,
            peers: Peers::new(id, robots, ms(config.liveness().deadline_ms)),
            last_lights: Vec::new(),
            last_pose: Pose2::default(),
            last_tick: None,
            epoch_since_ns: None,
            joining_since: None,
            orphaned_since: None,
            own_round: None,
            last_resync: None,
            relay_timeout_ns: ms(config.formation.relay_timeout_ms),
            resync_ns: ms(config.liveness().resync_ms),
        }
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

    /// Whether it waits to be taken into a roster.
    pub fn joining(&self) -> bool {
        self.joining
    }

    /// Why it last left an epoch to be taken in again, if it ever did.
    pub fn last_resync(&self) -> Option<Resync> {
        self.last_resync
    }

    /// The epoch its heartbeat names: its own, or while it waits to join the highest it has
    /// heard of.
    pub fn heartbeat_epoch(&self) -> Option<Epoch> {
        if self.joining {
            (self.highest.number > 0).then_some(self.highest)
        } else {
            Some(self.group.roster.epoch())
        }
    }

    /// Whether it is waiting for a relay or a broadcast to finish a tick.
    pub fn waiting(&self) -> bool {
        self.pending.is_some()
    }

    /// When the relay or broadcast it waits for is due at the latest (CLOCK_MONOTONIC ns):
    /// call [`Brain::on_timeout`] then.
    pub fn relay_deadline(&self) -> Option<u64> {
        self.pending
            .as_ref()
            .map(|p| p.since_ns.saturating_add(self.relay_timeout_ns))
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

    /// Takes note of an epoch a verified message named.
    fn heard_of(&mut self, epoch: Epoch) {
        self.highest = self.highest.max(epoch);
    }

    /// The number a new epoch must exceed: every epoch heard of, and the launch's epoch 1,
    /// which a robot that rejoins has not heard of but its swarm began in.
    fn epoch_floor(&self) -> u32 {
        self.highest.number.max(1)
    }

    /// A heartbeat its caller verified as `beat.robot`'s own arrived at `now_ns`.
    pub fn on_heartbeat(&mut self, beat: PeerBeat, now_ns: u64) {
        if beat.robot == self.id {
            return;
        }
        if let Some(e) = beat.epoch {
            self.heard_of(e);
        }
        self.peers.heard(beat, now_ns, self.group.roster.epoch());
    }

    /// The robots whose nodes are alive, as iceoryx2 lists them, in a listing taken in at
    /// `now_ns`.
    pub fn on_liveness(&mut self, alive: MemberSet, now_ns: u64) {
        self.peers.listed(alive, now_ns);
    }

    /// The round of `tick`.
    fn round_of(&self, tick: u64) -> u64 {
        tick / self.round_ticks
    }

    /// Whether `round` is near this robot's own round (from its latest sensor frame).
    fn near(&self, round: u64) -> Result<(), Rejected> {
        let Some(tick) = self.last_tick else {
            return Ok(());
        };
        let current = self.round_of(tick);
        if round > current.saturating_add(ROUNDS_AHEAD)
            || round.saturating_add(ROUND_WINDOW) < current
        {
            return Err(Rejected::FarRound { round, current });
        }
        Ok(())
    }

    /// A sensor frame for `tick` arrived at `now_ns`. A tick is taken once: a frame for a tick
    /// at or before the last one taken (one sent twice, or overtaken) is refused.
    pub fn on_frame(
        &mut self,
        tick: u64,
        sensation: Sensation,
        now_ns: u64,
    ) -> Result<Vec<Output>, Rejected> {
        if self.last_tick.is_some_and(|t| tick <= t) {
            return Err(Rejected::StaleFrame(tick));
        }
        Ok(self.take_frame(tick, sensation, now_ns))
    }

    fn take_frame(&mut self, tick: u64, sensation: Sensation, now_ns: u64) -> Vec<Output> {
        if self.last_tick.is_none() && tick >= self.round_ticks && !self.joining {
            // started with the swarm, but the swarm began without it: its place in epoch 1 is
            // long gone, so it waits to be taken in like a robot restarted
            self.joining = self.group.roster.len() > 1;
            if self.joining {
                self.group.roster = alone(self.id);
                self.joining_since = Some(now_ns);
            }
        }
        // a caller that let a round of its own go unsettled loses nothing but time
        let mut out = self.settle_own_round();
        // a tick still waiting (real time can outrun a round) is answered with what is known
        if let Some(p) = self.pending.take() {
            out.push(self.answer(p.tick, &p.sensation, p.learned));
        }
        self.last_tick = Some(tick);
        let learned = perceive(&self.phy, &mut self.state, &sensation, &mut self.rng);
        self.last_pose = sensation.pose;
        let round_due = tick.is_multiple_of(self.round_ticks);
        if self.role() == MemberRole::Solo || !round_due {
            out.push(self.answer(tick, &sensation, learned));
            return out;
        }
        let contribution = self.contribution(&sensation, now_ns);
        let round = self.round_of(tick);
        self.pending = Some(PendingTick {
            tick,
            round,
            sensation,
            learned,
            contribution,
            phase: Phase::AwaitRelay,
            since_ns: now_ns,
            gathered: RelayFold::new(),
            heard: MemberSet::default(),
        });
        if self.group.roster.starts_relay(self.id) {
            let mut fold = RelayFold::new();
            // our own contribution is within bounds by construction
            let _ = fold.add(contribution);
            out.extend(self.forward(fold, now_ns));
        } else {
            out.extend(self.take_early_relays(round, now_ns));
        }
        self.early
            .retain(|m| m.round > round && m.round <= round + ROUNDS_AHEAD + 1);
        out
    }

    /// Takes the relays of `round` that came before its frame: from the previous member of
    /// its chain, or, for the pivot, from each chain's last.
    fn take_early_relays(&mut self, round: u64, now_ns: u64) -> Vec<Output> {
        let epoch = self.group.roster.epoch();
        let (now, later) = std::mem::take(&mut self.early)
            .into_iter()
            .partition(|m| m.epoch == epoch && m.round == round);
        self.early = later;
        let mut out = Vec::new();
        for msg in now {
            let open = self.pending.as_ref().is_some_and(|p| {
                p.round == round && p.phase == Phase::AwaitRelay && !p.heard.contains(msg.from)
            });
            if open {
                out.extend(self.take_relay(msg, now_ns));
            }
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

    /// Refuses contributions that are not all within bounds and of the roster's members.
    fn check_fold(&self, fold: &RelayFold, roster: &Roster) -> Result<(), Rejected> {
        for c in fold.contributions() {
            if !roster.contains(c.robot) {
                return Err(Rejected::UnknownRobot(c.robot.get()));
            }
            self.bounds.check(c)?;
        }
        Ok(())
    }

    /// A relay its caller verified as `msg.from`'s own arrived at `now_ns`.
    pub fn on_relay(&mut self, msg: RelayMsg, now_ns: u64) -> Result<Vec<Output>, Rejected> {
        self.heard_of(msg.epoch);
        self.check_epoch(msg.epoch)?;
        let roster = &self.group.roster;
        if msg.to != self.id || roster.next_hop(msg.from) != Some(self.id) {
            return Err(Rejected::WrongHop {
                from: msg.from.get(),
                to: msg.to.get(),
            });
        }
        self.check_fold(&msg.fold, roster)?;
        self.near(msg.round)?;
        match &self.pending {
            Some(p)
                if p.round == msg.round
                    && p.phase == Phase::AwaitRelay
                    && !p.heard.contains(msg.from) =>
            {
                Ok(self.take_relay(msg, now_ns))
            }
            Some(p) if msg.round <= p.round => Err(Rejected::Stale(msg.round)),
            None if self.group.applied_round.is_some_and(|r| msg.round <= r) => {
                Err(Rejected::Stale(msg.round))
            }
            None if self
                .last_tick
                .is_some_and(|t| msg.round <= self.round_of(t)) =>
            {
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

    /// Refuses a round's result that does not follow from the contributions it carries: the
    /// group's gains are their mean (eq. 14), a verdict their eq. 13.
    fn check_result(&self, msg: &BroadcastMsg) -> Result<(), Rejected> {
        let gains = msg.outcome.gains;
        if msg.fold.group_gains() != Some(gains) {
            return Err(Rejected::Inconsistent("group gains"));
        }
        if let Some(v) = msg.outcome.verdict {
            let d = self.phy.decision();
            let decided = msg.fold.group_decision(d.mood_weight, d.act_threshold);
            if decided.is_none_or(|g| g.p_rsp != v.p_rsp || g.respond != v.respond) {
                return Err(Rejected::Inconsistent("call verdict"));
            }
        }
        Ok(())
    }

    /// A broadcast its caller verified as `msg.pivot`'s own arrived at `now_ns`.
    pub fn on_broadcast(
        &mut self,
        msg: BroadcastMsg,
        now_ns: u64,
    ) -> Result<Vec<Output>, Rejected> {
        if msg.pivot == self.id {
            // our own, back through the service: already applied
            return Ok(Vec::new());
        }
        let next = msg.outcome.next.epoch();
        // a round is the word of its epoch's pivot; a roster change may also come from the
        // robot taking over, in the epoch it announces
        let from_its_pivot = msg.pivot == msg.epoch.pivot;
        let takes_over =
            msg.kind == BroadcastKind::Roster && msg.pivot == next.pivot && next > msg.epoch;
        if !from_its_pivot && !takes_over {
            return Err(Rejected::NotThePivot(msg.pivot.get()));
        }
        self.bounds.check_gains(msg.pivot, msg.outcome.gains)?;
        if msg.kind == BroadcastKind::Round {
            self.check_fold_bounds(&msg.fold)?;
            self.check_result(&msg)?;
        }
        self.heard_of(msg.epoch);
        self.heard_of(next);
        let have = self.group.roster.epoch();
        if next > have && msg.epoch != have {
            // behind (stopped, restarted, or a roster change missed), or two robots took over
            // at once and this one's epoch is the lower: catch up, without the round itself
            return Ok(self.apply(msg, now_ns, false));
        }
        self.check_epoch(msg.epoch)?;
        if msg.kind == BroadcastKind::Round {
            if self.group.applied_round.is_some_and(|r| msg.round <= r) {
                return Err(Rejected::Stale(msg.round));
            }
            if self.last_tick.is_none() {
                // no frame yet, so no round to judge it by: its epoch and gains hold, the
                // round is not this robot's
                return Ok(self.apply(msg, now_ns, false));
            }
            if let Err(far) = self.near(msg.round) {
                // the epoch and roster it announces still hold; the round is not this one's
                if next != have {
                    return Ok(self.apply(msg, now_ns, false));
                }
                return Err(far);
            }
        }
        Ok(self.apply(msg, now_ns, true))
    }

    /// Contributions within bounds, whoever they are from (a round's fold may hold members
    /// that the roster from now on leaves out).
    fn check_fold_bounds(&self, fold: &RelayFold) -> Result<(), Rejected> {
        for c in fold.contributions() {
            self.bounds.check(c)?;
        }
        Ok(())
    }

    /// Goes on without the relay or broadcast this robot waits for, when it has not come by
    /// its deadline ([`Brain::relay_deadline`]).
    pub fn on_timeout(&mut self, now_ns: u64) -> Vec<Output> {
        if self.relay_deadline().is_none_or(|due| now_ns < due) {
            return Vec::new();
        }
        let Some(p) = self.pending.take() else {
            return Vec::new();
        };
        self.counters.timeouts += 1;
        match p.phase {
            Phase::AwaitRelay => {
                // go on with what came (a pivot: the chains' folds gathered; anyone else:
                // nothing), so that those after us still get a round
                let mut fold = p.gathered.clone();
                let _ = fold.add(Contribution {
                    stamp_ns: now_ns,
                    ..p.contribution
                });
                self.pending = Some(PendingTick {
                    since_ns: now_ns,
                    gathered: RelayFold::new(),
                    ..p
                });
                self.forward(fold, now_ns)
            }
            Phase::AwaitBroadcast => vec![self.answer(p.tick, &p.sensation, p.learned)],
        }
    }

    fn take_relay(&mut self, msg: RelayMsg, now_ns: u64) -> Vec<Output> {
        let (me, chains) = (self.id, self.group.roster.chain_count());
        let gathers = self.group.roster.pivot() == me;
        let Some(p) = self.pending.as_mut() else {
            return Vec::new();
        };
        // a hop's stamp is when it adds its contribution and passes the fold on
        let ours = Contribution {
            stamp_ns: now_ns,
            ..p.contribution
        };
        let mut fold = if gathers {
            p.heard.insert(msg.from);
            gather(&mut p.gathered, &msg.fold, me);
            if p.heard.len() < chains {
                return Vec::new();
            }
            std::mem::take(&mut p.gathered)
        } else {
            msg.fold
        };
        if fold.add(ours).is_err() {
            // someone contributed in our name: start over with ours alone
            fold = RelayFold::new();
            let _ = fold.add(ours);
        }
        self.forward(fold, now_ns)
    }

    /// Sends the fold on, or closes the round when this robot is the pivot.
    fn forward(&mut self, fold: RelayFold, now_ns: u64) -> Vec<Output> {
        let floor = self.epoch_floor();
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
            highest_epoch: floor,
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
        self.own_round = Some((msg.clone(), now_ns));
        vec![Output::Broadcast(msg), Output::SettleOwnRound]
    }

    /// Applies the round this robot closed as pivot to itself, once its broadcast is out (see
    /// [`Output::SettleOwnRound`]): its round report, and its answer for the round's tick.
    pub fn settle_own_round(&mut self) -> Vec<Output> {
        match self.own_round.take() {
            Some((msg, at_ns)) => self.apply(msg, at_ns, true),
            None => Vec::new(),
        }
    }

    /// Takes a broadcast's result (the group's gains and call decision) and the roster from
    /// now on. `took_part`: the round ran in this robot's epoch, and it applies it as its own.
    fn apply(&mut self, msg: BroadcastMsg, now_ns: u64, took_part: bool) -> Vec<Output> {
        let round = msg.kind == BroadcastKind::Round;
        let epoch_changes = msg.outcome.next.epoch() != self.group.roster.epoch();
        let members = self.group.roster.len() as u16;
        let g = &mut self.group;
        if round || g.gains.is_none() {
            g.gains = Some(msg.outcome.gains);
        }
        if round {
            if took_part {
                g.applied_round = Some(msg.round);
            }
            self.last_lights = msg
                .fold
                .contributions()
                .iter()
                .map(|c| (c.robot, c.light))
                .collect();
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
        if epoch_changes {
            self.entered_epoch(now_ns);
        }
        if became_pivot {
            self.election = LeadElection::new(self.id);
        }
        let epoch = self.group.roster.epoch();
        self.early
            .retain(|m| m.epoch == epoch && m.round > msg.round);
        let mut out = Vec::new();
        if round && took_part {
            out.push(Output::Applied(Box::new(Applied {
                msg: msg.clone(),
                received_ns: now_ns,
                members,
            })));
        }
        if let Some(p) = self
            .pending
            .take_if(|p| round && took_part && p.round == msg.round)
        {
            self.counters.rounds += 1;
            out.push(self.answer(p.tick, &p.sensation, p.learned));
        } else if epoch_changes && let Some(p) = self.pending.take() {
            // the round this tick waited for ran in a roster that is gone: go on without it
            self.counters.cut_short += 1;
            out.push(self.answer(p.tick, &p.sensation, p.learned));
        }
        out
    }

    /// This robot is in a new epoch from `now_ns`: every peer is placed afresh.
    fn entered_epoch(&mut self, now_ns: u64) {
        self.epoch_since_ns = Some(now_ns);
        self.orphaned_since = None;
        self.peers.new_epoch();
        if !self.joining {
            self.joining_since = None;
        }
        let epoch = self.group.roster.epoch();
        self.heard_of(epoch);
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
            .distance()
            .min(formation::MAX_SLOT_ERROR),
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

mod membership;
