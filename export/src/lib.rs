//! A run as one MCAP file, `run.mcap`, that Foxglove and any MCAP reader open.
//!
//! Made after the run from what its processes wrote: each robot's messages (the frames it
//! took, and the answers, relays, broadcasts, heartbeats and round reports it published)
//! from its flight records, the world's notes, events and the swarm's poses from its
//! recording. Every message is JSON with a JSON Schema; one channel per service and robot.
//! Log time is the simulated time in lockstep and the host's clock in real time.

pub mod json;
pub mod scene;
mod write;

use std::path::{Path, PathBuf};

use flight::run::{CONFIG, RECORDING, flight_files};
use flight::{Call, FlightLog, Outcome, read_flight};
use ipc_types::messages::{
    ActuationFrame, GroupBroadcast, Heartbeat, RelayFrame, RoundReport, SensorFrame, WireBytes,
};
use ipc_types::names;
use serde_json::{Value, json};
use swarm_config::{ClockMode, SwarmConfig};
use world_engine::recording::{Record, read_recording_until_damage};

use crate::json::{Json, object_schema};
use crate::write::Batch;
pub use crate::write::{ChannelCount, ExportSummary};

/// The file a run's MCAP is written to, in its directory.
pub const MCAP_FILE: &str = "run.mcap";
/// Simulated seconds between two scene updates: enough to watch, a tenth of the frames.
const SCENE_PERIOD_S: f64 = 0.1;

/// Why a run could not be exported.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    /// Neither a recording nor a configuration says what the run was.
    #[error("{0} holds neither recording.bin nor config.toml: not a run directory")]
    NotARun(PathBuf),
    /// Its configuration does not load.
    #[error("the run's configuration does not load")]
    Config(#[from] swarm_config::ConfigError),
    /// The file could not be written.
    #[error("cannot write {path}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        #[source]
        source: std::io::Error,
    },
    /// The MCAP writer refused.
    #[error("cannot write {path}: {detail}")]
    Mcap {
        /// The file.
        path: PathBuf,
        /// What the writer said.
        detail: String,
    },
}

/// How a moment of the run becomes a log time (ns).
#[derive(Debug, Clone, Copy)]
enum Clock {
    /// Lockstep: the simulated time of the tick.
    Simulated { hz: f64 },
    /// Real time: the host's clock; tick 0 was at `tick0_unix_ns`.
    Host { hz: f64, tick0_unix_ns: u64 },
}

impl Clock {
    fn of(config: &SwarmConfig, logs: &[FlightLog]) -> Self {
        let hz = config.swarm.control_hz;
        if config.swarm.clock == ClockMode::Lockstep {
            return Clock::Simulated { hz };
        }
        let tick0 = logs.iter().filter_map(|log| first_frame_at(log, hz)).min();
        Clock::Host {
            hz,
            tick0_unix_ns: tick0.unwrap_or(0),
        }
    }

    /// The log time of tick `tick`.
    fn of_tick(self, tick: u64) -> u64 {
        let at = |hz: f64| (tick as f64 / hz * 1e9) as u64;
        match self {
            Clock::Simulated { hz } => at(hz),
            Clock::Host { hz, tick0_unix_ns } => tick0_unix_ns.saturating_add(at(hz)),
        }
    }

    /// The log time of a call robot process `log` made at `now_ns` during tick `tick`.
    fn of_call(self, log: &FlightLog, now_ns: u64, tick: u64) -> u64 {
        match self {
            Clock::Simulated { .. } => self.of_tick(tick),
            Clock::Host { .. } => unix_of(log, now_ns),
        }
    }
}

/// CLOCK_MONOTONIC `ns` of robot process `log` on the host's wall clock.
fn unix_of(log: &FlightLog, ns: u64) -> u64 {
    let h = &log.header;
    let unix = i128::from(h.started_unix_ns) + i128::from(ns) - i128::from(h.started_ns);
    u64::try_from(unix.max(0)).unwrap_or(u64::MAX)
}

/// When, on the wall clock, tick 0 was by the first frame robot process `log` took.
fn first_frame_at(log: &FlightLog, hz: f64) -> Option<u64> {
    log.entries.iter().find_map(|e| match &e.call {
        Call::Frame(i) => {
            let f = SensorFrame::from_wire_prefix(&i.bytes)?;
            let since_tick0 = (f.tick as f64 / hz * 1e9) as u64;
            Some(unix_of(log, i.now_ns).saturating_sub(since_tick0))
        }
        _ => None,
    })
}

/// Exports the run at `run` into `run/run.mcap`, replacing an older export.
pub fn export_run(run: &Path) -> Result<ExportSummary, ExportError> {
    let (records, config) = read_run(run)?;
    let mut skipped = Vec::new();
    let mut logs = Vec::new();
    for path in flight_files(run).unwrap_or_default() {
        match read_flight(&path) {
            Ok(l) => logs.push(l),
            Err(e) => skipped.push(format!("{e}")),
        }
    }
    let clock = Clock::of(&config, &logs);
    let mut batch = Batch::default();
    for log in &logs {
        robot_messages(&mut batch, log, clock);
    }
    world_messages(&mut batch, &records, &config, clock);
    let mut summary = batch.write(&run.join(MCAP_FILE))?;
    summary.skipped = skipped;
    Ok(summary)
}

/// The run's world recording (empty on a host without the world) and its configuration.
fn read_run(run: &Path) -> Result<(Vec<Record>, SwarmConfig), ExportError> {
    let records = read_recording_until_damage(&run.join(RECORDING))
        .map(|(r, _)| r)
        .unwrap_or_default();
    if let Some(Record::Header { config_toml, .. }) = records.first() {
        let config = SwarmConfig::from_toml(config_toml, "the recording's header")?;
        return Ok((records, config));
    }
    let path = run.join(CONFIG);
    let text = std::fs::read_to_string(&path).map_err(|_| ExportError::NotARun(run.into()))?;
    let config = SwarmConfig::from_toml(&text, &path.display().to_string())?;
    Ok((records, config))
}

fn message_json<T: WireBytes + Json>(bytes: &[u8]) -> Option<(String, T)> {
    let m = T::from_wire_prefix(bytes)?;
    Some((m.to_json(), m))
}

/// Every message robot process `log` took from the world or published, and every one it
/// dropped.
fn robot_messages(batch: &mut Batch, log: &FlightLog, clock: Clock) {
    let robot = log.header.robot;
    let mut tick = 0;
    for e in &log.entries {
        let now = e.call.now_ns();
        let frame = match &e.call {
            Call::Frame(i) => message_json::<SensorFrame>(&i.bytes),
            _ => None,
        };
        if let Some((_, f)) = &frame {
            tick = f.tick;
        }
        let at = clock.of_call(log, now, tick);
        if let Some((v, _)) = frame {
            batch.push(&names::sensors_service(robot), SensorFrame::schema, at, v);
        }
        if let (
            Outcome::Dropped(reason),
            Call::Frame(i) | Call::Relay(i) | Call::Broadcast(i) | Call::Heartbeat(i),
        ) = (&e.outcome, &e.call)
        {
            let v = json!({ "call": e.call.name(), "from": i.from.to_string(), "reason": reason, "bytes": i.bytes.len() });
            let topic = format!("robot/{robot}/dropped");
            batch.push(&topic, dropped_schema, at, v.to_string());
        }
        push_published(batch, robot, &e.outcome, at);
    }
}

fn dropped_schema() -> Value {
    object_schema(
        "cirba.Dropped",
        &[
            ("call", "string"),
            ("from", "string"),
            ("reason", "string"),
            ("bytes", "integer"),
        ],
    )
}

/// A frame the robot published, on its service's channel.
fn push_published(batch: &mut Batch, robot: u16, outcome: &Outcome<Vec<u8>>, at: u64) {
    match outcome {
        Outcome::Actuation(b) => {
            if let Some((v, _)) = message_json::<ActuationFrame>(b) {
                batch.push(
                    &names::actuation_service(robot),
                    ActuationFrame::schema,
                    at,
                    v,
                );
            }
        }
        Outcome::Relay { to, bytes, .. } => {
            if let Some((v, _)) = message_json::<RelayFrame>(bytes) {
                batch.push(&names::relay_service(*to), RelayFrame::schema, at, v);
            }
        }
        Outcome::Broadcast { bytes, .. } => {
            if let Some((v, _)) = message_json::<GroupBroadcast>(bytes) {
                batch.push(names::BROADCAST_SERVICE, GroupBroadcast::schema, at, v);
            }
        }
        Outcome::Heartbeat(b) => {
            if let Some((v, _)) = message_json::<Heartbeat>(b) {
                let topic = format!("{}/{robot}", names::HEARTBEAT_SERVICE);
                batch.push(&topic, Heartbeat::schema, at, v);
            }
        }
        Outcome::Report(b) => {
            if let Some((v, _)) = message_json::<RoundReport>(b) {
                let topic = format!("{}/{robot}", names::STATS_SERVICE);
                batch.push(&topic, RoundReport::schema, at, v);
            }
        }
        Outcome::Taken | Outcome::Dropped(_) | Outcome::Nothing => {}
    }
}

fn note_schema() -> Value {
    // not `cirba.Note`, the wire message (`swarm echo world/notes`): the recording keeps its tick
    object_schema(
        "cirba.RecordedNote",
        &[("tick", "integer"), ("text", "string")],
    )
}

fn event_schema() -> Value {
    object_schema(
        "cirba.WorldEvent",
        &[("tick", "integer"), ("event", "object")],
    )
}

/// The world's notes (faults among them) and events, and the scene every tenth of a second.
fn world_messages(batch: &mut Batch, records: &[Record], config: &SwarmConfig, clock: Clock) {
    let every = ((SCENE_PERIOD_S * config.swarm.control_hz).round() as u64).max(1);
    for r in records {
        match r {
            Record::Tick(t) => {
                let at = clock.of_tick(t.tick);
                for e in &t.events {
                    let v = json!({ "tick": t.tick, "event": serde_json::to_value(e).unwrap_or(Value::Null) });
                    batch.push("world/events", event_schema, at, v.to_string());
                }
                if t.tick.is_multiple_of(every) {
                    let v = scene::scene_update(config, t, at);
                    batch.push_named(
                        "scene",
                        scene::SCENE_SCHEMA,
                        scene::scene_schema,
                        at,
                        v.to_string(),
                    );
                }
            }
            Record::Note { tick, text } => {
                let v = json!({ "tick": tick, "text": text });
                batch.push(
                    names::NOTES_SERVICE,
                    note_schema,
                    clock.of_tick(*tick),
                    v.to_string(),
                );
            }
            Record::Header { .. } | Record::End { .. } => {}
        }
    }
}
