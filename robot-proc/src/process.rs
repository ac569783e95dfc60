//! A robot's process: the pure cognition behind iceoryx2 ports.
//!
//! One shape, like iceoryx2's examples: claim the robot's name, build a node and its ports,
//! then sleep in a WaitSet on the robot's one wake event. Each sensor frame runs one
//! perception-action cycle and is answered with an actuation; a heartbeat says the robot lives.

use std::time::{Duration, Instant};

use formation::{Pose2, RobotId};
use iceoryx2::prelude::*;
use ipc_types::messages::{
    ActuationFrame, Heartbeat, MAX_NEIGHBOURS, PROTOCOL_VERSION, Role, SensorFrame, Status,
};
use ipc_types::process::monotonic_ns;
use ipc_types::services::{
    self, Receiver, Sender, ServiceLimits, Wake, WakeListener, WakeNotifier, wait_for_wake,
};
use ipc_types::{IpcError, Namespace, Transport, WORLD_PROCESS, robot_process};
use rand::SeedableRng;
use rand::rngs::ChaCha8Rng;
use swarm_config::{MoodSource, SwarmConfig, derive_seed};
use tracing::{debug, info};

use crate::memory::{ConceptualMemory, Phyletic};
use crate::mind::{HomeOutcome, Neighbour, RobotState, Sensation, Step, step};

/// Longest single wait: a lost wake-up costs at most this much.
const WAIT_SLICE: Duration = Duration::from_millis(10);

/// How to run a robot.
#[derive(Debug, Clone)]
pub struct RobotOptions {
    /// The swarm's configuration.
    pub config: SwarmConfig,
    /// The swarm id (its namespace).
    pub swarm: String,
    /// This robot's id.
    pub id: u16,
}

/// How a robot's life went.
#[derive(Debug, Clone)]
pub struct RobotRun {
    /// Sensor frames answered.
    pub frames: u64,
    /// Frames dropped as malformed or of another protocol.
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
}

/// What the robot perceives of a sensor frame.
pub fn sensation_of(frame: &SensorFrame) -> Sensation {
    let count = usize::from(frame.neighbour_count).min(MAX_NEIGHBOURS);
    Sensation {
        time: frame.sim_time,
        pose: Pose2 {
            x: frame.x,
            y: frame.y,
            theta: frame.theta,
        },
        omega: frame.omega,
        light_left: frame.light_left,
        light_right: frame.light_right,
        energy: frame.energy,
        bump: frame.bump,
        call: (frame.call != 0).then_some(frame.call),
        outcome: (frame.outcome_call != 0).then_some(HomeOutcome {
            call: frame.outcome_call,
            fed: frame.outcome_fed,
        }),
        neighbours: frame.neighbours[..count]
            .iter()
            .filter_map(|n| {
                Some(Neighbour {
                    robot: RobotId::new(n.robot_id).ok()?,
                    dx: n.dx,
                    dy: n.dy,
                    theta: n.theta,
                })
            })
            .collect(),
    }
}

/// The actuation frame answering `tick`, with what the robot decided for the recording.
pub fn actuation_frame(
    id: u16,
    tick: u64,
    phy: &Phyletic,
    state: &RobotState,
    step: &Step,
    role: Role,
) -> ActuationFrame {
    let r = &step.report;
    let own = state.conceptual.gains_at(phy, r.place);
    ActuationFrame {
        protocol: PROTOCOL_VERSION,
        robot_id: id,
        activity: r.activity as u8,
        role: role as u8,
        hungry: r.hungry,
        has_p_sl: r.p_sl.is_some(),
        has_p_rsp: r.p_rsp.is_some(),
        answering_call: step.actuation.answering_call.unwrap_or(0),
        place_ix: r.place.ix,
        place_iy: r.place.iy,
        place_visits: state.conceptual.visits(r.place),
        learned: step.learned.len() as u32,
        tick,
        epoch: 0,
        round: 0,
        torque: step.actuation.torque,
        speed: step.actuation.speed,
        kp: r.gains.kp,
        kd: r.gains.kd,
        own_kp: own.kp,
        own_kd: own.kd,
        p_exp_light: state.conceptual.p_exp_light(),
        p_exp_call: state.conceptual.p_exp_call(),
        p_sl: r.p_sl.unwrap_or(0.0),
        p_rsp: r.p_rsp.unwrap_or(0.0),
        sent_ns: 0,
    }
}

/// The robot's ports.
struct Ports {
    sensors: Receiver<SensorFrame>,
    actuation: Sender<ActuationFrame>,
    world: WakeNotifier,
    heartbeat: Sender<Heartbeat>,
    listener: WakeListener,
}

/// Runs robot `options.id` until SIGINT or SIGTERM.
pub fn run(options: RobotOptions) -> Result<RobotRun, RobotError> {
    let config = &options.config;
    let id = options.id;
    if id == 0 || id > config.swarm.robots {
        return Err(RobotError::IdOutOfRange {
            id,
            robots: config.swarm.robots,
        });
    }
    let name = robot_process(id);
    let ns = Namespace::new(&options.swarm)?;
    let _lock = ns.lock_process(&name)?;
    let node = ns.create_node(&name)?;
    let limits = ServiceLimits::for_swarm(config.swarm.robots);
    let ports = Ports {
        sensors: services::receiver(&services::sensors(&node, &limits, id)?)?,
        actuation: services::sender(&services::actuation(&node, &limits, id)?)?,
        world: services::notifier(&services::wake(&node, &limits, WORLD_PROCESS)?)?,
        heartbeat: services::sender(&services::heartbeat(&node, &limits)?)?,
        listener: services::listener(&services::wake(&node, &limits, &name)?)?,
    };
    let waitset = WaitSetBuilder::new()
        .create::<Transport>()
        .map_err(|e| IpcError::port("create waitset of", &name, e))?;
    let _attached = waitset
        .attach_notification(&ports.listener)
        .map_err(|e| IpcError::port("attach listener of", &name, e))?;

    let phy = Phyletic::from_config(config);
    let mut state = RobotState::newborn();
    let mut rng = match config.swarm.mood_source {
        MoodSource::Seeded => {
            ChaCha8Rng::seed_from_u64(derive_seed(config.swarm.seed, u64::from(id)))
        }
        MoodSource::Entropy => rand::make_rng::<ChaCha8Rng>(),
    };
    let heartbeat_period = Duration::from_millis(config.liveness.heartbeat_ms);
    let incarnation = monotonic_ns();
    let mut beat = Beat {
        id,
        incarnation,
        seq: 0,
        last: None,
    };
    let mut last_light = 0.0;
    let mut last_tick = 0;
    let mut frames = 0u64;
    let mut dropped = 0u64;
    info!(id, swarm = %options.swarm, "robot up");
    beat.send(&ports.heartbeat, Status::Joining, last_light, last_tick);

    loop {
        if wait_for_wake(&waitset, &ports.listener, WAIT_SLICE)? == Wake::Stop {
            break;
        }
        while let Ok(Some(sample)) = ports.sensors.receive() {
            let frame = *sample;
            drop(sample);
            if frame.protocol != PROTOCOL_VERSION || frame.robot_id != id {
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
            let (next, outcome) = step(&phy, std::mem::take(&mut state), &sensation, &mut rng);
            state = next;
            let mut answer = actuation_frame(id, frame.tick, &phy, &state, &outcome, Role::Solo);
            answer.sent_ns = monotonic_ns();
            if ports.actuation.send_copy(answer).is_ok() {
                let _ = ports.world.notify();
            }
            last_tick = frame.tick;
            frames += 1;
        }
        if beat.due(heartbeat_period) {
            beat.send(&ports.heartbeat, Status::Joining, last_light, last_tick);
        }
    }
    beat.send(&ports.heartbeat, Status::Leaving, last_light, last_tick);
    info!(
        id,
        frames,
        p_exp_light = state.conceptual.p_exp_light(),
        "robot stopped"
    );
    Ok(RobotRun {
        frames,
        dropped,
        memory: state.conceptual,
    })
}

/// The robot's heartbeat.
struct Beat {
    id: u16,
    incarnation: u64,
    seq: u64,
    last: Option<Instant>,
}

impl Beat {
    fn due(&self, period: Duration) -> bool {
        self.last.is_none_or(|t| t.elapsed() >= period)
    }

    fn send(&mut self, to: &Sender<Heartbeat>, status: Status, light: f64, tick: u64) {
        self.seq += 1;
        self.last = Some(Instant::now());
        let _ = to.send_copy(Heartbeat {
            protocol: PROTOCOL_VERSION,
            robot_id: self.id,
            status: status as u8,
            pid: std::process::id(),
            seq: self.seq,
            incarnation: self.incarnation,
            epoch: 0,
            tick,
            light,
            sent_ns: monotonic_ns(),
        });
    }
}
