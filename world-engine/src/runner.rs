//! The world's work for one tick, without I/O: the frames to send, the answers to take, the
//! step of physics and the record of it all. The world process and the in-process simulator
//! both drive a [`WorldRunner`], so they produce the same recording.

use formation::RobotId;
use ipc_types::messages::{
    ActuationFrame, MAX_NEIGHBOURS, NeighbourEntry, PROTOCOL_VERSION, Role, SensorFrame, flag,
    is_set,
};
use rand::SeedableRng;
use rand::rngs::ChaCha8Rng;
use swarm_config::{SwarmConfig, derive_seed};

use crate::recording::{ActuationRecord, FORMAT_VERSION, FrameRecord, Record, TickRecord};
use crate::stats::RunStats;
use crate::world::{Command, Reading, World};

/// Seed stream of the world's generator (robots use their ids, 1 and up).
const WORLD_STREAM: u64 = 0;

/// The wire frame of `reading` for robot `id`.
pub fn sensor_frame(id: RobotId, reading: &Reading) -> SensorFrame {
    let mut neighbours = [NeighbourEntry::default(); MAX_NEIGHBOURS];
    for (slot, n) in neighbours.iter_mut().zip(&reading.neighbours) {
        *slot = NeighbourEntry {
            robot_id: n.index as u16 + 1,
            dx: n.dx,
            dy: n.dy,
            theta: n.theta,
            _reserved: [0; 6],
        };
    }
    let (outcome_call, outcome_fed) = reading.outcome.unwrap_or((0, false));
    SensorFrame {
        protocol: PROTOCOL_VERSION,
        robot_id: id.get(),
        neighbour_count: reading.neighbours.len().min(MAX_NEIGHBOURS) as u16,
        bump: flag(reading.bump),
        fed_by_light: flag(reading.fed_by_light),
        call: reading.call.unwrap_or(0),
        outcome_call,
        outcome_fed: flag(outcome_fed),
        _reserved: [0; 7],
        tick: reading.tick,
        sim_time: reading.time,
        x: reading.state.x,
        y: reading.state.y,
        theta: reading.state.theta,
        omega: reading.state.omega,
        light_left: reading.light_left,
        light_right: reading.light_right,
        energy: reading.energy,
        sent_ns: 0,
        neighbours,
    }
}

/// The recorded content of a frame (everything but its stamp).
pub fn frame_record(f: &SensorFrame) -> FrameRecord {
    FrameRecord {
        robot: f.robot_id,
        x: f.x,
        y: f.y,
        theta: f.theta,
        omega: f.omega,
        light_left: f.light_left,
        light_right: f.light_right,
        energy: f.energy,
        bump: is_set(f.bump),
        fed_by_light: is_set(f.fed_by_light),
        call: f.call,
        outcome: (f.outcome_call != 0).then_some((f.outcome_call, is_set(f.outcome_fed))),
        neighbours: f.neighbours[..usize::from(f.neighbour_count).min(MAX_NEIGHBOURS)]
            .iter()
            .map(|n| (n.robot_id, n.dx, n.dy, n.theta))
            .collect(),
    }
}

/// The recorded content of an actuation (everything but its stamp).
pub fn actuation_record(a: &ActuationFrame) -> ActuationRecord {
    ActuationRecord {
        robot: a.robot_id,
        torque: a.torque,
        speed: a.speed,
        answering_call: a.answering_call,
        activity: a.activity,
        role: a.role,
        hungry: is_set(a.hungry),
        place: (a.place_ix, a.place_iy),
        place_visits: a.place_visits,
        learned: a.learned,
        epoch: a.epoch,
        round: a.round,
        kp: a.kp,
        kd: a.kd,
        own_kp: a.own_kp,
        own_kd: a.own_kd,
        p_exp_light: a.p_exp_light,
        p_exp_call: a.p_exp_call,
        p_sl: is_set(a.has_p_sl).then_some(a.p_sl),
        p_rsp: is_set(a.has_p_rsp).then_some(a.p_rsp),
        group_verdict: (a.group_call != 0).then_some((
            a.group_call,
            is_set(a.group_respond),
            a.group_p_rsp,
        )),
    }
}

/// Why the world refused a robot's answer.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AnswerRefused {
    /// It is of another version of the protocol.
    #[error("it is of protocol {0}")]
    Protocol(u16),
    /// A command no body can take.
    #[error("its {field} is {value}, not a finite number")]
    NotFinite {
        /// `torque` or `speed`.
        field: &'static str,
        /// The value.
        value: f64,
    },
}

/// The command an actuation asks for, if its numbers are ones a body can take.
fn command_of(a: &ActuationFrame) -> Result<Command, AnswerRefused> {
    for (field, value) in [("torque", a.torque), ("speed", a.speed)] {
        if !value.is_finite() {
            return Err(AnswerRefused::NotFinite { field, value });
        }
    }
    Ok(Command {
        torque: a.torque,
        speed: a.speed,
        answering_call: (a.answering_call != 0).then_some(a.answering_call),
    })
}

/// The world and what it is doing in the current tick.
#[derive(Debug)]
pub struct WorldRunner {
    world: World,
    rng: ChaCha8Rng,
    stats: RunStats,
    control_hz: f64,
    frames: Vec<FrameRecord>,
    actuations: Vec<ActuationRecord>,
    asked: Vec<bool>,
    /// The robot whose latest answer said it leads, if any.
    pivot: Option<RobotId>,
}

impl WorldRunner {
    /// The world of `config` at tick 0, with its generator seeded from `swarm.seed`.
    pub fn new(config: &SwarmConfig) -> Self {
        let robots = usize::from(config.swarm.robots);
        Self {
            world: World::new(config),
            rng: ChaCha8Rng::seed_from_u64(derive_seed(config.swarm.seed, WORLD_STREAM)),
            stats: RunStats::new(config.swarm.robots),
            control_hz: config.swarm.control_hz,
            frames: Vec::new(),
            actuations: Vec::new(),
            asked: vec![false; robots],
            pivot: None,
        }
    }

    /// The first record of a recording of this run.
    pub fn header(config: &SwarmConfig) -> Record {
        Record::Header {
            format: FORMAT_VERSION,
            protocol: PROTOCOL_VERSION,
            seed: config.swarm.seed,
            robots: config.swarm.robots,
            control_hz: config.swarm.control_hz,
            config_toml: config.to_toml(),
        }
    }

    /// The world.
    pub fn world(&self) -> &World {
        &self.world
    }

    /// Marks robot `id` present or gone (a gone robot holds still and gets no frame).
    pub fn set_present(&mut self, id: RobotId, present: bool) {
        self.world.set_present(id.index(), present);
    }

    /// Whether robot `id` takes part.
    pub fn present(&self, id: RobotId) -> bool {
        self.world
            .bodies()
            .get(id.index())
            .is_some_and(|b| b.present)
    }

    /// Starts the current tick: the frame of every present robot, by id (each is recorded).
    pub fn frames(&mut self) -> Vec<SensorFrame> {
        self.frames.clear();
        self.actuations.clear();
        let mut out = Vec::new();
        let robots = u16::try_from(self.world.bodies().len()).unwrap_or(u16::MAX);
        for id in RobotId::all(robots) {
            let i = id.index();
            self.asked[i] = false;
            if !self.world.bodies()[i].present {
                continue;
            }
            let Some(reading) = self.world.sense(i, &mut self.rng) else {
                continue;
            };
            let frame = sensor_frame(id, &reading);
            self.frames.push(frame_record(&frame));
            self.asked[i] = true;
            out.push(frame);
        }
        out
    }

    /// Takes a robot's answer. In lockstep only an answer to the current tick counts; in real
    /// time the newest command holds whatever tick it answered. Returns whether it was taken,
    /// or why it was refused when it asks for what no body can do.
    pub fn answer(&mut self, a: &ActuationFrame, lockstep: bool) -> Result<bool, AnswerRefused> {
        let tick = self.world.tick();
        if a.protocol != PROTOCOL_VERSION {
            return Err(AnswerRefused::Protocol(a.protocol));
        }
        let fits = if lockstep {
            a.tick == tick
        } else {
            a.tick <= tick
        };
        let id = RobotId::new(a.robot_id).ok().filter(|&id| self.present(id));
        let (true, Some(id)) = (fits, id) else {
            return Ok(false);
        };
        let cmd = command_of(a)?;
        self.world.command(id.index(), cmd);
        if a.role == Role::Pivot as u8 {
            self.pivot = Some(id);
        } else if self.pivot == Some(id) {
            self.pivot = None;
        }
        self.actuations.retain(|r| r.robot != a.robot_id);
        self.actuations.push(actuation_record(a));
        Ok(true)
    }

    /// Puts a tick's frames in the order to hand them out: the reverse of the relay (which runs
    /// through the followers by id and ends at the pivot), so the pivot's frame goes first and
    /// the first member's last. Each member then has its own frame in hand when the relay
    /// reaches it, instead of the relay waiting on it. Only the sending order changes; the
    /// recording keeps the frames by id.
    pub fn handout_order(&self, frames: &mut [SensorFrame]) {
        frames.sort_by_key(|f| {
            (
                Some(f.robot_id) != self.pivot.map(RobotId::get),
                std::cmp::Reverse(f.robot_id),
            )
        });
    }

    /// Whether robot `id` was sent a frame this tick.
    pub fn asked(&self, id: RobotId) -> bool {
        self.asked.get(id.index()).copied().unwrap_or(false)
    }

    /// The robots present now, by id.
    fn present_ids(&self) -> Vec<u16> {
        let robots = u16::try_from(self.world.bodies().len()).unwrap_or(u16::MAX);
        RobotId::all(robots)
            .filter(|&id| self.present(id))
            .map(RobotId::get)
            .collect()
    }

    /// Ends the tick: physics, feeding, calls; returns its record (also counted in the stats).
    pub fn advance(&mut self) -> TickRecord {
        let tick = self.world.tick();
        let present = self.present_ids();
        let events = self.world.advance(&mut self.rng);
        let mut actuations = std::mem::take(&mut self.actuations);
        actuations.sort_by_key(|a| a.robot);
        let record = TickRecord {
            tick,
            time: tick as f64 / self.control_hz,
            frames: std::mem::take(&mut self.frames),
            actuations,
            events,
            present,
        };
        self.stats.observe(&record);
        record
    }

    /// What the robots have done so far.
    pub fn stats(&self) -> &RunStats {
        &self.stats
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn answer_of(robot_id: u16, role: Role) -> ActuationFrame {
        ActuationFrame {
            protocol: PROTOCOL_VERSION,
            robot_id,
            role: role as u8,
            torque: 0.0,
            speed: 0.0,
            ..ActuationFrame::default()
        }
    }

    fn ids(frames: &[SensorFrame]) -> Vec<u16> {
        frames.iter().map(|f| f.robot_id).collect()
    }

    #[test]
    fn frames_go_out_against_the_relay_pivot_first() {
        let mut config = SwarmConfig::default();
        config.swarm.robots = 4;
        let mut runner = WorldRunner::new(&config);
        for id in RobotId::all(4) {
            runner.set_present(id, true);
        }
        let mut frames = runner.frames();
        assert_eq!(ids(&frames), [1, 2, 3, 4], "recorded and made by id");
        // no pivot known yet: the followers' relay order (by id) reversed
        runner.handout_order(&mut frames);
        assert_eq!(ids(&frames), [4, 3, 2, 1]);
        for (id, role) in [(1, Role::Follower), (2, Role::Pivot), (3, Role::Follower)] {
            assert_eq!(runner.answer(&answer_of(id, role), false), Ok(true));
        }
        runner.handout_order(&mut frames);
        assert_eq!(
            ids(&frames),
            [2, 4, 3, 1],
            "the relay 1 → 3 → 4 → 2, reversed"
        );
        // the lead moves on: robot 2 answers as a follower, robot 4 as the pivot
        assert_eq!(
            runner.answer(&answer_of(2, Role::Follower), false),
            Ok(true)
        );
        assert_eq!(runner.answer(&answer_of(4, Role::Pivot), false), Ok(true));
        runner.handout_order(&mut frames);
        assert_eq!(ids(&frames), [4, 3, 2, 1]);
    }

    #[test]
    fn an_answer_no_body_can_take_is_refused_and_moves_nothing() {
        let config = SwarmConfig::default();
        let mut runner = WorldRunner::new(&config);
        runner.set_present(RobotId::new(1).unwrap(), true);
        let mut absurd = answer_of(1, Role::Follower);
        absurd.torque = f64::NAN;
        let refused = runner.answer(&absurd, true);
        assert!(
            matches!(refused, Err(AnswerRefused::NotFinite { field: "torque", value }) if value.is_nan()),
            "{refused:?}"
        );
        assert!(runner.actuations.is_empty(), "nothing was taken");
        let mut other = answer_of(1, Role::Follower);
        other.protocol = PROTOCOL_VERSION + 1;
        assert_eq!(
            runner.answer(&other, true),
            Err(AnswerRefused::Protocol(PROTOCOL_VERSION + 1))
        );
        assert_eq!(runner.answer(&answer_of(1, Role::Follower), true), Ok(true));
    }
}
