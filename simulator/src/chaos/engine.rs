//! The simulated swarm: the real world runner and its attendance rules, the real robot members
//! with their journals in memory, and the supervisor's restart rule, their messages handed over
//! by an event queue on a simulated clock, under the faults of a schedule. Nothing here reads
//! a clock or the OS: one seed decides every draw, so a run replays exactly.

use std::cmp::Reverse;
use std::collections::{BinaryHeap, VecDeque};

use formation::{Bounds, MemberSet, RobotId};
use ipc_types::Origin;
use ipc_types::messages::{GroupBroadcast, Heartbeat, SensorFrame};
use rand::rngs::ChaCha8Rng;
use rand::{RngExt, SeedableRng};
use robot_mind::brain::{MemberRole, Start, brain_for};
use robot_mind::member::{Incarnation, Member, Transmit};
use robot_mind::mind::RobotState;
use robot_mind::persist::{JOURNAL, Journal, KILLED_MID_WRITE, MemStore, PersistError};
use swarm_config::{ClockMode, SwarmConfig};
use world_engine::attendance::Attendance;
use world_engine::runner::WorldRunner;

use super::check::Checker;
use super::forge::{Genuine, Msg};
use super::schedule::{MS, Schedule};
use supervisor::supervise::{DeathLedger, RespawnPolicy};

/// How long a lockstep tick takes once its answers are in: the world's physics and its
/// robots' work (a real run does ~110 µs on these machines; slower here keeps the simulated
/// wall time of a run short and the heartbeats' share of events realistic).
const LOCKSTEP_TICK_NS: u64 = MS;
/// How often the lockstep world looks for the dead and the silent while it waits.
const SILENCE_CHECK_NS: u64 = 10 * MS;
/// A robot's periodic listing of the swarm's nodes.
const LISTING_PERIOD_NS: u64 = 500 * MS;
/// The bound: within this after the last fault, every live robot decides again. In lockstep
/// the world may first spend its answer deadline waiting for an answer lost in the fault:
/// there the bound runs from that deadline ([`Sim::bound_ns`]).
pub const BOUND_NS: u64 = 1_000 * MS;
/// How long after the bound the run goes on, to see that the deciding lasts.
const OBSERVE_NS: u64 = 500 * MS;
/// A run that has not quieted down by then is a failure in itself.
const LONGEST_RUN_NS: u64 = 60_000 * MS;
/// Samples a subscriber keeps of one publisher while its process does not take them (the
/// services' buffer; the oldest goes first).
const SUBSCRIBER_BUFFER: usize = 4;

/// Where a message goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Dest {
    World,
    Robot(RobotId),
}

impl std::fmt::Display for Dest {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Dest::World => f.write_str("the world"),
            Dest::Robot(id) => write!(f, "{id}"),
        }
    }
}

#[derive(Debug)]
enum Event {
    Start {
        robot: RobotId,
    },
    WorldTick {
        tick_gen: u64,
    },
    Deliver {
        to: Dest,
        msg: Msg,
        from: Origin,
        /// The life of the robot process that sent it (for a robot's messages).
        life: u32,
    },
    Timer {
        robot: RobotId,
        life: u32,
    },
    Listing {
        robot: RobotId,
        life: u32,
        periodic: bool,
    },
    WorldSees,
    Fault(usize),
    Resume {
        robot: RobotId,
        life: u32,
    },
    KillIfArmed {
        robot: RobotId,
        life: u32,
    },
    ImpostorSends {
        robot: RobotId,
        life: u32,
    },
    ImpostorEnds {
        robot: RobotId,
        life: u32,
    },
}

struct Timed {
    at: u64,
    seq: u64,
    event: Event,
}

impl PartialEq for Timed {
    fn eq(&self, other: &Self) -> bool {
        (self.at, self.seq) == (other.at, other.seq)
    }
}
impl Eq for Timed {}
impl PartialOrd for Timed {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Timed {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        (self.at, self.seq).cmp(&(other.at, other.seq))
    }
}

/// A robot's process, as the simulator keeps it.
enum Life {
    /// Not started yet, or dead and awaiting its restart.
    Down,
    Running {
        member: Box<Member<MemStore>>,
        stopped: bool,
        /// What arrived while it was stopped, in order.
        held: VecDeque<(Msg, Origin, u32)>,
    },
    /// Another process holds its identity.
    Impostor,
    /// The supervisor gave up on it.
    GivenUp,
}

struct SimRobot {
    id: RobotId,
    life: Life,
    /// Its files while it is not running (while it runs, its journal holds them).
    store: Option<MemStore>,
    ledger: DeathLedger,
    /// Counts its lives: events of an earlier life are ignored.
    life_no: u32,
    started_before: bool,
    /// When its pending timer event is due.
    timer_at: Option<u64>,
    /// Its latest broadcast and heartbeat, while its publishers live (iceoryx2's history).
    last_broadcast: Option<Box<GroupBroadcast>>,
    last_heartbeat: Option<Box<Heartbeat>>,
    /// The epoch last traced, and whether it was waiting to join.
    traced_epoch: Option<(formation::Epoch, bool)>,
}

impl SimRobot {
    fn running(&self) -> bool {
        matches!(self.life, Life::Running { .. })
    }

    /// Alive as the node listings show it: running, or an impostor in its name.
    fn listed_alive(&self) -> bool {
        matches!(self.life, Life::Running { .. } | Life::Impostor)
    }
}

struct SimWorld {
    runner: WorldRunner,
    attendance: Attendance,
    /// Robots alive by the world's latest listing.
    alive: MemberSet,
    listed: bool,
    started: bool,
    in_tick: bool,
    pending: Vec<RobotId>,
    asked_at: u64,
    tick_gen: u64,
    last_frames: Vec<Option<Box<SensorFrame>>>,
    /// When each tick began (ns): when each round was due.
    tick_started: Vec<u64>,
    digest: u64,
}

/// How a run went.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Outcome {
    /// The schedule's seed.
    pub seed: u64,
    /// What the run must never have done.
    pub violations: Vec<super::check::Violation>,
    /// Faults carried out.
    pub faults: usize,
    /// Forged or mutated messages delivered.
    pub forged: u64,
    /// Messages the members dropped.
    pub dropped: u64,
    /// Ticks the world ran.
    pub ticks: u64,
    /// Restarts.
    pub restarts: u64,
    /// When the last fault's effects ended, and when every live robot decided again (ns).
    pub quiet_ns: u64,
    /// When every live robot was deciding again, if it was.
    pub converged_ns: Option<u64>,
    /// Ticks the world ran from the last fault to then.
    pub converged_ticks: Option<u64>,
    /// Whether the world ran in lockstep.
    pub lockstep: bool,
    /// A digest of every tick the world recorded: one seed, one digest.
    pub digest: u64,
    /// What happened, when a trace was asked for.
    pub trace: Vec<String>,
}

/// A simulated run of one schedule.
pub struct Sim {
    config: SwarmConfig,
    schedule: Schedule,
    rng: ChaCha8Rng,
    now: u64,
    queue: BinaryHeap<Reverse<Timed>>,
    seq: u64,
    world: SimWorld,
    robots: Vec<SimRobot>,
    check: Checker,
    genuine: Genuine,
    policy: RespawnPolicy,
    /// Latest delivery time on each link (sender, receiver): a link keeps its order.
    links: Vec<u64>,
    next_pid: u32,
    last_disturbance: u64,
    outcome: Outcome,
    tracing: bool,
}

fn fnv(mut h: u64, bytes: &[u8]) -> u64 {
    for &b in bytes {
        h = (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

/// The configuration a schedule runs: the defaults, with its swarm's size, clock and journal.
pub fn config_of(schedule: &Schedule) -> SwarmConfig {
    let mut config = SwarmConfig::default();
    config.swarm.robots = schedule.robots;
    config.swarm.seed = schedule.seed;
    config.swarm.duration = 0.0;
    config.swarm.clock = if schedule.lockstep {
        ClockMode::Lockstep
    } else {
        ClockMode::Realtime
    };
    config.memory.compact_every = schedule.compact_every;
    config
}

impl Sim {
    /// The run of `schedule`; `tracing` keeps a line per event.
    pub fn new(schedule: &Schedule, tracing: bool) -> Self {
        let config = config_of(schedule);
        let robots = schedule.robots;
        let ms = |v: u64| v.saturating_mul(MS);
        let world = SimWorld {
            runner: WorldRunner::new(&config),
            attendance: Attendance::new(robots, ms(config.liveness().deadline_ms)),
            alive: MemberSet::EMPTY,
            listed: false,
            started: false,
            in_tick: false,
            pending: Vec::new(),
            asked_at: 0,
            tick_gen: 0,
            last_frames: vec![None; usize::from(robots)],
            tick_started: Vec::new(),
            digest: 0xcbf2_9ce4_8422_2325,
        };
        let robot = |id| SimRobot {
            id,
            life: Life::Down,
            store: Some(MemStore::new()),
            ledger: DeathLedger::default(),
            life_no: 0,
            started_before: false,
            timer_at: None,
            last_broadcast: None,
            last_heartbeat: None,
            traced_epoch: None,
        };
        let slots = usize::from(robots) + 1;
        Self {
            check: Checker::new(robots, Bounds::of(&config.gains)),
            rng: ChaCha8Rng::seed_from_u64(swarm_config::derive_seed(schedule.seed, 0x5EED)),
            config,
            schedule: schedule.clone(),
            now: 0,
            queue: BinaryHeap::new(),
            seq: 0,
            world,
            robots: RobotId::all(robots).map(robot).collect(),
            genuine: Genuine::default(),
            policy: RespawnPolicy::default(),
            links: vec![0; slots * slots],
            next_pid: 1000,
            last_disturbance: 0,
            outcome: Outcome {
                seed: schedule.seed,
                violations: Vec::new(),
                faults: schedule.faults.len(),
                forged: 0,
                dropped: 0,
                ticks: 0,
                restarts: 0,
                quiet_ns: 0,
                converged_ns: None,
                converged_ticks: None,
                lockstep: schedule.lockstep,
                digest: 0,
                trace: Vec::new(),
            },
            tracing,
        }
    }

    fn at(&mut self, at: u64, event: Event) {
        self.seq += 1;
        self.queue.push(Reverse(Timed {
            at: at.max(self.now),
            seq: self.seq,
            event,
        }));
    }

    fn trace(&mut self, line: impl FnOnce() -> String) {
        if self.tracing {
            let text = line();
            self.outcome
                .trace
                .push(format!("{:10.3} ms  {text}", self.now as f64 / MS as f64));
        }
    }

    fn robot(&mut self, id: RobotId) -> &mut SimRobot {
        &mut self.robots[id.index()]
    }

    /// The life of the process that holds the identity `from` names now (0 for the world and
    /// strangers).
    fn life_of(&self, from: Origin) -> u32 {
        match from {
            Origin::Robot(r) => self
                .robots
                .get(usize::from(r).wrapping_sub(1))
                .map_or(0, |slot| slot.life_no),
            Origin::World | Origin::Unknown => 0,
        }
    }

    /// Who sent a message, as its receiver verifies it on arrival: a robot's message whose
    /// process no longer holds the identity (it died, and maybe another took it since) comes
    /// from nobody the swarm knows, as the lock's holder no longer is its publisher.
    fn verified_on_arrival(&self, from: Origin, life: u32) -> Origin {
        let Origin::Robot(r) = from else {
            return from;
        };
        let holds = self
            .robots
            .get(usize::from(r).wrapping_sub(1))
            .is_some_and(|slot| {
                slot.life_no == life && matches!(slot.life, Life::Running { .. } | Life::Impostor)
            });
        if holds { from } else { Origin::Unknown }
    }

    /// Runs the schedule to its end and checks what it must.
    pub fn run(mut self) -> Outcome {
        for id in RobotId::all(self.schedule.robots) {
            let at = self.rng.random_range(0..40) * MS;
            self.at(at, Event::Start { robot: id });
        }
        for i in 0..self.schedule.faults.len() {
            let at = self.schedule.faults[i].0;
            self.at(at, Event::Fault(i));
        }
        self.last_disturbance = self.schedule.window_ns;
        self.at(0, Event::WorldTick { tick_gen: 0 });
        while let Some(Reverse(t)) = self.queue.pop() {
            self.now = t.at;
            if self.over() {
                break;
            }
            self.handle(t.event);
        }
        self.finish()
    }

    /// Whether the run has quieted down and been watched long enough since.
    fn over(&self) -> bool {
        let restart_pending = self.robots.iter().any(|r| r.ledger.restart_at().is_some());
        let quiet =
            !restart_pending && !self.robots.iter().any(|r| matches!(r.life, Life::Impostor));
        (quiet && self.now >= self.last_disturbance + self.bound_ns() + OBSERVE_NS)
            || self.now >= LONGEST_RUN_NS
    }

    /// How long after the last fault every live robot must decide again: [`BOUND_NS`], after
    /// the answer deadline in lockstep.
    pub fn bound_ns(&self) -> u64 {
        let wait = if self.schedule.lockstep {
            self.config.swarm.answer_deadline_ms * MS
        } else {
            0
        };
        BOUND_NS + wait
    }

    fn disturbed(&mut self) {
        self.last_disturbance = self.last_disturbance.max(self.now);
    }

    fn handle(&mut self, event: Event) {
        match event {
            Event::Start { robot } => self.start(robot),
            Event::WorldTick { tick_gen } => self.world_tick(tick_gen),
            Event::Deliver {
                to,
                msg,
                from,
                life,
            } => self.deliver(to, msg, from, life),
            Event::Timer { robot, life } => self.timer(robot, life),
            Event::Listing {
                robot,
                life,
                periodic,
            } => self.listing(robot, life, periodic),
            Event::WorldSees => self.world_sees(),
            Event::Fault(i) => self.fault(i),
            Event::Resume { robot, life } => self.resume(robot, life),
            Event::KillIfArmed { robot, life } => self.kill_if_armed(robot, life),
            Event::ImpostorSends { robot, life } => self.impostor_sends(robot, life),
            Event::ImpostorEnds { robot, life } => self.impostor_ends(robot, life),
        }
    }
}

mod faults;
mod net;
mod robots;
mod verdict;
mod world;
