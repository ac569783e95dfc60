//! The world run again from its recording: the same configuration and seed, each robot
//! present when it was, and each recorded answer applied in its tick. Every frame the world
//! sends and everything it does must come out as recorded.

use formation::RobotId;
use ipc_types::messages::{ActuationFrame, PROTOCOL_VERSION, flag};
use swarm_config::{ClockMode, ConfigError, SwarmConfig};

use crate::recording::{ActuationRecord, Record, TickRecord};
use crate::runner::{WorldRunner, frame_record};

/// Why a recording could not be replayed at all.
#[derive(Debug, thiserror::Error)]
pub enum WorldReplayError {
    /// It has no header.
    #[error("the recording has no header")]
    NoHeader,
    /// Its configuration does not load.
    #[error("the recording's configuration does not load")]
    Config(#[from] ConfigError),
}

/// What replaying the world found.
#[derive(Debug, Clone, PartialEq)]
pub enum WorldVerdict {
    /// Every tick as recorded.
    Identical {
        /// Ticks replayed.
        ticks: u64,
    },
    /// The first tick that differs.
    Differs {
        /// The tick.
        tick: u64,
        /// What differs: `frame of robot 2`, `events`, `present`.
        what: String,
        /// As recorded.
        recorded: String,
        /// As replayed.
        replayed: String,
    },
}

/// The answer a recorded actuation was.
pub fn actuation_frame_of(r: &ActuationRecord, tick: u64) -> ActuationFrame {
    let (group_call, group_respond, group_p_rsp) = r.group_verdict.unwrap_or((0, false, 0.0));
    ActuationFrame {
        protocol: PROTOCOL_VERSION,
        robot_id: r.robot,
        activity: r.activity,
        role: r.role,
        hungry: flag(r.hungry),
        has_p_sl: flag(r.p_sl.is_some()),
        has_p_rsp: flag(r.p_rsp.is_some()),
        group_respond: flag(group_respond),
        _reserved: [0; 6],
        answering_call: r.answering_call,
        place_ix: r.place.0,
        place_iy: r.place.1,
        place_visits: r.place_visits,
        learned: r.learned,
        group_call,
        tick,
        epoch: r.epoch,
        round: r.round,
        torque: r.torque,
        speed: r.speed,
        kp: r.kp,
        kd: r.kd,
        own_kp: r.own_kp,
        own_kd: r.own_kd,
        p_exp_light: r.p_exp_light,
        p_exp_call: r.p_exp_call,
        p_sl: r.p_sl.unwrap_or(0.0),
        p_rsp: r.p_rsp.unwrap_or(0.0),
        group_p_rsp,
        sent_ns: 0,
    }
}

/// Replays the world of `records` (a recording read back).
pub fn replay_world(records: &[Record]) -> Result<WorldVerdict, WorldReplayError> {
    let Some(Record::Header { config_toml, .. }) = records.first() else {
        return Err(WorldReplayError::NoHeader);
    };
    let config = SwarmConfig::from_toml(config_toml, "the recording's configuration")?;
    let lockstep = config.swarm.clock == ClockMode::Lockstep;
    let mut runner = WorldRunner::new(&config);
    let mut ticks = 0;
    for record in records {
        let Record::Tick(recorded) = record else {
            continue;
        };
        if let Some(differs) = replay_tick(&mut runner, recorded, lockstep, config.swarm.robots) {
            return Ok(differs);
        }
        ticks += 1;
    }
    Ok(WorldVerdict::Identical { ticks })
}

fn replay_tick(
    runner: &mut WorldRunner,
    recorded: &TickRecord,
    lockstep: bool,
    robots: u16,
) -> Option<WorldVerdict> {
    let differs = |what: String, a: String, b: String| WorldVerdict::Differs {
        tick: recorded.tick,
        what,
        recorded: a,
        replayed: b,
    };
    if runner.world().tick() != recorded.tick {
        let (a, b) = (recorded.tick.to_string(), runner.world().tick().to_string());
        return Some(differs("tick".into(), a, b));
    }
    for id in RobotId::all(robots) {
        let sent = recorded.frames.iter().any(|f| f.robot == id.get());
        runner.set_present(id, sent);
    }
    let frames: Vec<_> = runner.frames().iter().map(frame_record).collect();
    for (a, b) in recorded.frames.iter().zip(&frames) {
        if a != b {
            let what = format!("frame of robot {}", a.robot);
            return Some(differs(what, format!("{a:?}"), format!("{b:?}")));
        }
    }
    for a in &recorded.actuations {
        let _ = runner.answer(&actuation_frame_of(a, recorded.tick), lockstep);
    }
    for id in RobotId::all(robots) {
        if !recorded.present.contains(&id.get()) {
            runner.set_present(id, false);
        }
    }
    let again = runner.advance();
    if again.events != recorded.events {
        let (a, b) = (
            format!("{:?}", recorded.events),
            format!("{:?}", again.events),
        );
        return Some(differs("events".into(), a, b));
    }
    if again.actuations != recorded.actuations {
        let (a, b) = (
            format!("{:?}", recorded.actuations),
            format!("{:?}", again.actuations),
        );
        return Some(differs("answers taken".into(), a, b));
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A world run by hand for `ticks` ticks with every robot steering by a fixed rule.
    fn a_run(ticks: u64) -> Vec<Record> {
        let config = SwarmConfig::default();
        let mut runner = WorldRunner::new(&config);
        let mut records = vec![WorldRunner::header(&config)];
        for id in RobotId::all(config.swarm.robots) {
            runner.set_present(id, true);
        }
        for t in 0..ticks {
            for f in runner.frames() {
                let a = ActuationFrame {
                    protocol: PROTOCOL_VERSION,
                    robot_id: f.robot_id,
                    tick: t,
                    torque: f.light_left - f.light_right,
                    speed: 0.1,
                    ..Default::default()
                };
                let _ = runner.answer(&a, true);
            }
            if t == ticks / 2 {
                runner.set_present(RobotId::new(2).expect("robot 2"), false);
            }
            records.push(Record::Tick(runner.advance()));
        }
        records
    }

    #[test]
    fn a_recorded_world_replays_identically_and_a_changed_answer_is_found() {
        let mut records = a_run(400);
        assert_eq!(
            replay_world(&records).expect("replays"),
            WorldVerdict::Identical { ticks: 400 }
        );
        let Some(Record::Tick(t)) = records.get_mut(101) else {
            panic!("tick 100 is recorded");
        };
        t.actuations[0].speed += 1e-3;
        match replay_world(&records).expect("replays") {
            WorldVerdict::Differs { tick, what, .. } => {
                assert_eq!(tick, 101, "the next tick's frames show it");
                assert!(what.starts_with("frame of robot"), "{what}");
            }
            v => panic!("the changed answer went unnoticed: {v:?}"),
        }
    }
}
