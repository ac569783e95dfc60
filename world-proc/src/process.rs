//! The world's process: the pure [`World`] behind iceoryx2 ports, and its clock.
//!
//! One shape, like iceoryx2's examples: build a node and its ports, then loop on a signal-aware
//! wait. In lockstep, tick `t+1` starts only when every present robot has answered tick `t`, or
//! has died, or its answer deadline has passed (it is then held still until it heartbeats
//! again). In real time, ticks follow the wall clock and a late robot's last command is held.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use iceoryx2::prelude::*;
use ipc_types::messages::{
    ActuationFrame, Heartbeat, MAX_NEIGHBOURS, NeighbourEntry, PROTOCOL_VERSION, SensorFrame,
    WorldStatus,
};
use ipc_types::process::{monotonic_ns, raise_file_limit};
use ipc_types::services::{
    self, Receiver, Sender, ServiceLimits, Wake, WakeNotifier, wait_for_wake,
};
use ipc_types::{IpcError, Namespace, Transport, WORLD_PROCESS, robot_of_process, robot_process};
use rand::SeedableRng;
use rand::rngs::ChaCha8Rng;
use swarm_config::{ClockMode, SwarmConfig, derive_seed};
use tracing::{info, warn};

use crate::recording::{
    ActuationRecord, FrameRecord, Record, Recorder, RecordingError, TickRecord,
};
use crate::stats::{RunStats, RunSummary};
use crate::world::{Command, Reading, World};

/// Seed stream of the world's generator (robots use their ids, 1..=64).
const WORLD_STREAM: u64 = 0;
/// How often the world looks for dead robots while it runs.
const LIVENESS_PERIOD: Duration = Duration::from_millis(20);
/// Longest single wait: a lost wake-up costs at most this much.
const WAIT_SLICE: Duration = Duration::from_millis(5);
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
    heard: bool,
}

/// The wire frame of `reading` for robot `id`.
pub fn sensor_frame(id: u16, reading: &Reading) -> SensorFrame {
    let mut neighbours = [NeighbourEntry::default(); MAX_NEIGHBOURS];
    for (slot, n) in neighbours.iter_mut().zip(&reading.neighbours) {
        *slot = NeighbourEntry {
            robot_id: n.index as u16 + 1,
            dx: n.dx,
            dy: n.dy,
            theta: n.theta,
        };
    }
    let (outcome_call, outcome_fed) = reading.outcome.unwrap_or((0, false));
    SensorFrame {
        protocol: PROTOCOL_VERSION,
        robot_id: id,
        neighbour_count: reading.neighbours.len().min(MAX_NEIGHBOURS) as u16,
        bump: reading.bump,
        fed_by_light: reading.fed_by_light,
        call: reading.call.unwrap_or(0),
        outcome_call,
        outcome_fed,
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
        bump: f.bump,
        fed_by_light: f.fed_by_light,
        call: f.call,
        outcome: (f.outcome_call != 0).then_some((f.outcome_call, f.outcome_fed)),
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
        hungry: a.hungry,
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
        p_sl: a.has_p_sl.then_some(a.p_sl),
        p_rsp: a.has_p_rsp.then_some(a.p_rsp),
    }
}

/// The command an actuation asks for, if its numbers are ones a body can take.
fn command_of(a: &ActuationFrame) -> Option<Command> {
    (a.torque.is_finite() && a.speed.is_finite()).then_some(Command {
        torque: a.torque,
        speed: a.speed,
        answering_call: (a.answering_call != 0).then_some(a.answering_call),
    })
}

/// Runs the world until the configured duration has passed or SIGINT/SIGTERM arrives.
pub fn run(options: WorldOptions) -> Result<WorldRun, WorldError> {
    let config = &options.config;
    let robots = config.swarm.robots;
    let ns = Namespace::new(&options.swarm)?;
    let _lock = ns.lock_process(WORLD_PROCESS)?;
    raise_file_limit();
    let node = ns.create_node(WORLD_PROCESS)?;
    let limits = ServiceLimits::for_swarm(robots);

    let mut links = Vec::with_capacity(usize::from(robots));
    for id in 1..=robots {
        links.push(RobotLink {
            id,
            frames: services::sender(&services::sensors(&node, &limits, id)?)?,
            actuations: services::receiver(&services::actuation(&node, &limits, id)?)?,
            wake: services::notifier(&services::wake(&node, &limits, &robot_process(id))?)?,
            heard: false,
        });
    }
    let listener = services::listener(&services::wake(&node, &limits, WORLD_PROCESS)?)?;
    let heartbeats = services::receiver(&services::heartbeat(&node, &limits)?)?;
    let status = services::sender(&services::world_status(&node, &limits)?)?;
    let waitset = WaitSetBuilder::new()
        .create::<Transport>()
        .map_err(|e| IpcError::port("create waitset of", WORLD_PROCESS, e))?;
    let _attached = waitset
        .attach_notification(&listener)
        .map_err(|e| IpcError::port("attach listener of", WORLD_PROCESS, e))?;

    let mut world = World::new(config);
    let mut rng = ChaCha8Rng::seed_from_u64(derive_seed(config.swarm.seed, WORLD_STREAM));
    let mut recorder = match &options.record {
        Some(path) => {
            let mut r = Recorder::create(path)?;
            r.write(&Record::Header {
                format: crate::recording::FORMAT_VERSION,
                protocol: PROTOCOL_VERSION,
                seed: config.swarm.seed,
                robots,
                control_hz: config.swarm.control_hz,
                config_toml: config.to_toml(),
            })?;
            Some(r)
        }
        None => None,
    };
    let mut stats = RunStats::new(robots);
    let publish_status = |world: &World, running: bool| {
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
        drain_heartbeats(&heartbeats, &mut links);
        publish_status(&world, true);
        if links.iter().all(|l| l.heard) {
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
        if wait_for_wake(&waitset, &listener, Duration::from_millis(20))? == Wake::Stop {
            stopped_by_signal = true;
            break;
        }
    }

    let deadline = Duration::from_millis(config.swarm.answer_deadline_ms);
    let tick_period = Duration::from_secs_f64(config.control_dt());
    let start = Instant::now();
    let mut last_liveness = Instant::now();
    let mut last_status = Instant::now();
    while !stopped_by_signal
        && (config.swarm.duration <= 0.0 || world.time() < config.swarm.duration - 1e-9)
    {
        let tick = world.tick();
        // joins: a robot that heartbeats takes part from this tick on
        drain_heartbeats(&heartbeats, &mut links);
        for (i, l) in links.iter().enumerate() {
            if l.heard && !world.bodies()[i].present {
                info!(robot = l.id, tick, "robot joins");
                world.set_present(i, true);
            }
        }
        if last_liveness.elapsed() >= LIVENESS_PERIOD {
            last_liveness = Instant::now();
            remove_dead(&ns, &mut links, &mut world, tick)?;
        }

        let mut frames = Vec::new();
        let mut pending = Vec::new();
        for (i, l) in links.iter().enumerate() {
            if !world.bodies()[i].present {
                continue;
            }
            let Some(reading) = world.sense(i, &mut rng) else {
                continue;
            };
            let mut frame = sensor_frame(l.id, &reading);
            frames.push(frame_record(&frame));
            frame.sent_ns = monotonic_ns();
            if l.frames.send_copy(frame).is_ok() {
                let _ = l.wake.notify();
                pending.push(i);
            }
        }

        let mut actuations = Vec::new();
        match config.swarm.clock {
            ClockMode::Lockstep => {
                let asked = Instant::now();
                while !pending.is_empty() {
                    take_answers(
                        &links,
                        &mut pending,
                        tick,
                        &mut world,
                        &mut actuations,
                        true,
                    );
                    if pending.is_empty() {
                        break;
                    }
                    if asked.elapsed() >= deadline {
                        for &i in &pending {
                            warn!(
                                robot = links[i].id,
                                tick, "no answer within the deadline: holding it still"
                            );
                            world.set_present(i, false);
                            links[i].heard = false;
                        }
                        break;
                    }
                    if last_liveness.elapsed() >= LIVENESS_PERIOD {
                        last_liveness = Instant::now();
                        remove_dead(&ns, &mut links, &mut world, tick)?;
                        pending.retain(|&i| world.bodies()[i].present);
                    }
                    let left = deadline.saturating_sub(asked.elapsed()).min(WAIT_SLICE);
                    if wait_for_wake(&waitset, &listener, left)? == Wake::Stop {
                        stopped_by_signal = true;
                        break;
                    }
                }
            }
            ClockMode::Realtime => {
                let due = start + tick_period.mul_f64((tick + 1) as f64);
                loop {
                    take_answers(
                        &links,
                        &mut pending,
                        tick,
                        &mut world,
                        &mut actuations,
                        false,
                    );
                    let now = Instant::now();
                    if now >= due {
                        break;
                    }
                    if wait_for_wake(&waitset, &listener, (due - now).min(WAIT_SLICE))?
                        == Wake::Stop
                    {
                        stopped_by_signal = true;
                        break;
                    }
                }
            }
        }
        actuations.sort_by_key(|a: &ActuationRecord| a.robot);

        let events = world.advance(&mut rng);
        let record = TickRecord {
            tick,
            time: tick as f64 / config.swarm.control_hz,
            frames,
            actuations,
            events,
        };
        stats.observe(&record);
        if let Some(r) = recorder.as_mut() {
            r.write(&Record::Tick(record))?;
        }
        if last_status.elapsed() >= STATUS_PERIOD {
            last_status = Instant::now();
            publish_status(&world, true);
        }
    }
    let wall = start.elapsed();
    publish_status(&world, false);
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
        "world stopped"
    );
    Ok(WorldRun {
        summary: stats.summary(),
        wall,
        stopped_by_signal,
    })
}

/// Marks every robot that has sent a heartbeat since the last call.
fn drain_heartbeats(heartbeats: &Receiver<Heartbeat>, links: &mut [RobotLink]) {
    while let Ok(Some(hb)) = heartbeats.receive() {
        if hb.protocol != PROTOCOL_VERSION {
            continue;
        }
        if let Some(l) = links.iter_mut().find(|l| l.id == hb.robot_id) {
            l.heard = true;
        }
    }
}

/// Takes the answers that have arrived. In lockstep only an answer to `tick` counts; in real
/// time the newest command is applied whatever tick it answered.
fn take_answers(
    links: &[RobotLink],
    pending: &mut Vec<usize>,
    tick: u64,
    world: &mut World,
    actuations: &mut Vec<ActuationRecord>,
    lockstep: bool,
) {
    for (i, l) in links.iter().enumerate() {
        let mut newest = None;
        while let Ok(Some(sample)) = l.actuations.receive() {
            let a = *sample;
            if a.protocol != PROTOCOL_VERSION || a.robot_id != l.id {
                continue;
            }
            if (lockstep && a.tick == tick) || (!lockstep && a.tick <= tick) {
                newest = Some(a);
            }
        }
        let Some(a) = newest else {
            continue;
        };
        if !world.bodies()[i].present {
            continue;
        }
        if let Some(cmd) = command_of(&a) {
            world.command(i, cmd);
        }
        actuations.retain(|r: &ActuationRecord| r.robot != l.id);
        actuations.push(actuation_record(&a));
        pending.retain(|&p| p != i);
    }
}

/// Finds robots whose process has died, cleans their stale ports, and holds them still.
fn remove_dead(
    ns: &Namespace,
    links: &mut [RobotLink],
    world: &mut World,
    tick: u64,
) -> Result<(), WorldError> {
    let nodes = ns.nodes()?;
    if nodes.iter().any(|n| !n.alive) {
        for name in ns.remove_dead_nodes()? {
            info!(node = %name, "cleaned the stale resources of a dead process");
        }
    }
    for (i, l) in links.iter_mut().enumerate() {
        if !world.bodies()[i].present {
            continue;
        }
        let alive = nodes
            .iter()
            .any(|n| n.alive && n.name.as_deref().and_then(robot_of_process) == Some(l.id));
        if !alive {
            warn!(robot = l.id, tick, "robot is gone: holding its body still");
            world.set_present(i, false);
            l.heard = false;
        }
    }
    Ok(())
}
