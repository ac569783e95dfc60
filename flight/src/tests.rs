//! A robot recorded while a world engine drives it, replayed, and its record tampered with.

use std::path::PathBuf;

use formation::{MemberSet, RobotId};
use ipc_types::Origin;
use ipc_types::messages::{PROTOCOL_VERSION, SensorFrame, WireBytes};
use robot_mind::member::Transmit;
use robot_mind::persist::MemStore;
use swarm_config::SwarmConfig;
use world_engine::runner::WorldRunner;

use crate::log::{Call, Ending, FORMAT_VERSION, FlightError, FlightWriter, Header, read_flight};
use crate::{RecordedMember, Verdict, replay};

struct TempFile(PathBuf);

impl TempFile {
    fn new(name: &str) -> Self {
        let nanos = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.subsec_nanos());
        let path = std::env::temp_dir().join(format!(
            "cirba-flight-{name}-{}-{nanos}.flight",
            std::process::id()
        ));
        Self(path)
    }
}

impl Drop for TempFile {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

fn solo_config() -> SwarmConfig {
    let mut config = SwarmConfig::default();
    config.swarm.robots = 1;
    config
}

fn header(config: &SwarmConfig) -> Header {
    Header {
        format: FORMAT_VERSION,
        protocol: PROTOCOL_VERSION,
        robot: 1,
        rejoin: false,
        pid: 4242,
        started_ns: 1_000,
        started_unix_ns: 0,
        mood_seed: 99,
        config_toml: config.to_toml(),
        state: Some(Vec::new()),
    }
}

/// Robot 1 of a one-robot swarm, recorded for `ticks` ticks of a world, at 10 ms a tick.
fn record_a_run(path: &std::path::Path, ticks: u64, close: bool) {
    let head = header(&solo_config());
    let flight = FlightWriter::create(path, &head).expect("creates");
    drive(Some(flight), ticks, close);
}

/// Robot 1 of a one-robot swarm, driven by a world for `ticks` ticks, recorded into `flight`
/// if given, and left (its record closed) if `close`.
fn drive(flight: Option<FlightWriter>, ticks: u64, close: bool) {
    let config = solo_config();
    let member = crate::replay::rebuild(&header(&config)).expect("builds");
    let mut robot: RecordedMember<MemStore> = RecordedMember::new(member, flight);
    let mut world = WorldRunner::new(&config);
    let me = RobotId::new(1).expect("robot 1");
    world.set_present(me, true);
    for tick in 0..ticks {
        let now = 2_000 + tick * 10_000_000;
        for frame in world.frames() {
            robot
                .handle_frame(&frame, Origin::World, now)
                .expect("takes");
            while let Some(t) = robot.poll_transmit(now).expect("polls") {
                if let Transmit::Actuation(a) = t {
                    let _ = world.answer(&a, true);
                }
            }
        }
        if tick % 10 == 0 {
            robot
                .handle_listing(MemberSet::from_iter([me]), now)
                .expect("lists");
        }
        robot.handle_timeout(now + 5_000_000).expect("housekeeps");
        while robot
            .poll_transmit(now + 5_000_000)
            .expect("polls")
            .is_some()
        {}
        world.advance();
    }
    if close {
        robot.leave(ticks * 10_000_000).expect("leaves");
        while robot
            .poll_transmit(ticks * 10_000_000)
            .expect("polls")
            .is_some()
        {}
        robot.close();
    }
    assert!(robot.take_error().is_none());
}

#[test]
fn a_recorded_robot_replays_identically() {
    let file = TempFile::new("whole");
    record_a_run(&file.0, 300, true);
    let log = read_flight(&file.0).expect("reads");
    assert_eq!(log.ending, Ending::Closed);
    assert!(log.entries.len() > 600, "{} calls", log.entries.len());
    match replay(&log).expect("replays") {
        Verdict::Identical { calls, frames, .. } => {
            assert_eq!(calls, log.entries.len());
            assert_eq!(frames, 300);
        }
        Verdict::Differs(d) => panic!("differs: {d}"),
    }
}

#[test]
fn one_byte_changed_in_a_sensor_frame_is_found_where_it_first_matters() {
    let file = TempFile::new("changed");
    record_a_run(&file.0, 200, true);
    let mut log = read_flight(&file.0).expect("reads");
    let (index, input) = log
        .entries
        .iter_mut()
        .enumerate()
        .filter_map(|(i, e)| match &mut e.call {
            Call::Frame(input) => Some((i, input)),
            _ => None,
        })
        .nth(120)
        .expect("a 121st frame");
    let mut frame = SensorFrame::from_wire_prefix(&input.bytes).expect("a frame");
    let tick = frame.tick;
    let mut bits = frame.light_left.to_le_bytes();
    bits[7] ^= 0x01;
    frame.light_left = f64::from_le_bytes(bits);
    let before = input.bytes.clone();
    input.bytes = frame.as_wire_bytes().to_vec();
    let changed = before
        .iter()
        .zip(&input.bytes)
        .filter(|(a, b)| a != b)
        .count();
    assert_eq!(changed, 1, "one byte of the input changed");
    match replay(&log).expect("replays") {
        Verdict::Differs(d) => {
            assert!(
                d.index > index,
                "differs at call {} before the change",
                d.index
            );
            assert_eq!(d.tick, tick, "{d}");
            // the first answer that carries the light: this tick's heartbeat or actuation
            assert!(
                d.field.ends_with("light") || d.field.contains("torque"),
                "{d}"
            );
        }
        Verdict::Identical { .. } => panic!("the changed light went unnoticed"),
    }
}

#[test]
fn a_frame_left_unpublished_at_the_end_of_a_closed_record_is_a_difference() {
    let file = TempFile::new("unpublished");
    record_a_run(&file.0, 50, true);
    let mut log = read_flight(&file.0).expect("reads");
    // the leaving heartbeat, the last frame the robot published
    let last = log.entries.pop().expect("a last call");
    assert!(matches!(last.call, Call::Poll { .. }), "{:?}", last.call);
    match replay(&log).expect("replays") {
        Verdict::Differs(d) => {
            assert_eq!(
                (d.call, d.field.as_str()),
                ("end of record", "outbox"),
                "{d}"
            );
            assert_eq!(d.index, log.entries.len());
        }
        Verdict::Identical { .. } => panic!("a frame never published went unnoticed"),
    }
}

#[test]
fn a_record_cut_by_a_kill_replays_up_to_the_cut_and_damage_is_refused() {
    let file = TempFile::new("cut");
    record_a_run(&file.0, 100, true);
    let bytes = std::fs::read(&file.0).expect("reads");
    std::fs::write(&file.0, &bytes[..bytes.len() - 40]).expect("cuts");
    let log = read_flight(&file.0).expect("reads what is whole");
    assert!(matches!(log.ending, Ending::Cut { torn_bytes } if torn_bytes > 0));
    assert!(matches!(replay(&log), Ok(Verdict::Identical { .. })));
    // every record carries its CRC: damage is found wherever it falls
    for at in (0..40).map(|k| 40 + k * (bytes.len() - 80) / 40) {
        let mut damaged = bytes.clone();
        damaged[at] ^= 0x10;
        std::fs::write(&file.0, &damaged).expect("damages");
        assert!(
            matches!(read_flight(&file.0), Err(FlightError::Damaged { .. })),
            "a flipped bit at byte {at} of {} went unnoticed",
            bytes.len()
        );
    }
    std::fs::write(&file.0, b"not a flight at all").expect("writes");
    assert!(matches!(
        read_flight(&file.0),
        Err(FlightError::NotAFlight { .. })
    ));
}

#[test]
#[ignore = "a timing, run by hand: cargo test --release -p flight -- --ignored --nocapture"]
fn time_recording_a_run() {
    let file = TempFile::new("timing");
    let started = std::time::Instant::now();
    record_a_run(&file.0, 20_000, true);
    let recorded = started.elapsed();
    let log = read_flight(&file.0).expect("reads");
    let started = std::time::Instant::now();
    drive(None, 20_000, true);
    let unrecorded = started.elapsed();
    eprintln!(
        "{} calls: recorded {recorded:?}, unrecorded {unrecorded:?}, {:.2} µs per call",
        log.entries.len(),
        (recorded.as_secs_f64() - unrecorded.as_secs_f64()) * 1e6 / log.entries.len() as f64
    );
}
