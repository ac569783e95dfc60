//! One group round of three robots, in one process, through the members the robot processes
//! run and the wire layouts they exchange: what each member costs between taking a message and
//! having the next one ready to publish. The pivot's part (relay in, broadcast out) lies on
//! every round's critical path.

use std::hint::black_box;
use std::time::{Duration, Instant};

use criterion::{Criterion, criterion_group, criterion_main};
use formation::RobotId;
use ipc_types::Origin;
use ipc_types::messages::{GroupBroadcast, PROTOCOL_VERSION, RelayFrame, SensorFrame};
use robot_mind::brain::{Start, brain_for};
use robot_mind::member::{Incarnation, Member, Transmit};
use robot_mind::mind::RobotState;
use robot_mind::persist::MemStore;
use swarm_config::SwarmConfig;

const ROBOTS: u16 = 3;

fn frame(robot: u16, tick: u64) -> SensorFrame {
    SensorFrame {
        protocol: PROTOCOL_VERSION,
        robot_id: robot,
        tick,
        sim_time: tick as f64 * 0.01,
        x: 2.0 + f64::from(robot) * 0.3,
        y: 2.0,
        theta: 0.1,
        energy: 0.6,
        light_left: 0.2 + f64::from(robot) * 0.05,
        light_right: 0.2,
        ..SensorFrame::default()
    }
}

/// The next frame `member` publishes that `pick` wants.
fn next<T>(member: &mut Member<MemStore>, now: u64, pick: impl Fn(Transmit) -> Option<T>) -> T {
    while let Ok(Some(t)) = member.poll_transmit(now) {
        if let Some(found) = pick(t) {
            return found;
        }
    }
    panic!("the member published nothing of the kind")
}

fn relay(t: Transmit) -> Option<Box<RelayFrame>> {
    match t {
        Transmit::Relay { frame, .. } => Some(frame),
        _ => None,
    }
}

fn broadcast(t: Transmit) -> Option<Box<GroupBroadcast>> {
    match t {
        Transmit::Broadcast { frame, .. } => Some(frame),
        _ => None,
    }
}

/// The three members of a fresh swarm (Robot1 -> Robot2 -> Robot3, the pivot), and the ticks
/// from one round to the next.
fn swarm() -> (Vec<Member<MemStore>>, u64) {
    let mut config = SwarmConfig::default();
    config.swarm.robots = ROBOTS;
    let members = RobotId::all(ROBOTS)
        .map(|id| {
            let brain = brain_for(&config, id, RobotState::newborn(), Start::Fresh);
            let me = Incarnation {
                pid: u32::from(id.get()),
                started_ns: 1,
            };
            Member::new(brain, None, ROBOTS, me, u64::MAX)
        })
        .collect();
    (members, u64::from(config.formation.round_ticks))
}

/// Runs round `tick` and returns how long the pivot took from its relay to its broadcast, and
/// how long a follower took from the broadcast to its answer.
fn round(members: &mut [Member<MemStore>], tick: u64) -> (Duration, Duration) {
    let now = tick * 1_000_000;
    for (i, m) in members.iter_mut().enumerate().skip(1) {
        let _ = m.handle_frame(&frame(i as u16 + 1, tick), Origin::World, now);
        while let Ok(Some(_)) = m.poll_transmit(now) {}
    }
    let _ = members[0].handle_frame(&frame(1, tick), Origin::World, now);
    let to_2 = next(&mut members[0], now, relay);
    let _ = members[1].handle_relay(&to_2, Origin::Robot(1), now);
    let to_3 = next(&mut members[1], now, relay);
    let start = Instant::now();
    let _ = members[2].handle_relay(black_box(&to_3), Origin::Robot(2), now);
    let sent = next(&mut members[2], now, broadcast);
    let pivot = start.elapsed();
    // the pivot's own step, once its broadcast is out: off the members' path
    while let Ok(Some(t)) = members[2].poll_transmit(now) {
        black_box(t);
    }
    let start = Instant::now();
    let _ = members[0].handle_broadcast(black_box(&sent), Origin::Robot(3), now);
    let answer = next(&mut members[0], now, |t| match t {
        Transmit::Actuation(a) => Some(a),
        _ => None,
    });
    let follower = start.elapsed();
    black_box(answer);
    while let Ok(Some(_)) = members[0].poll_transmit(now) {}
    let _ = members[1].handle_broadcast(&sent, Origin::Robot(3), now);
    while let Ok(Some(_)) = members[1].poll_transmit(now) {}
    (pivot, follower)
}

/// Picks one member's part out of a round's `(pivot, follower)` times.
type PartOf = fn((Duration, Duration)) -> Duration;

fn group_round(c: &mut Criterion) {
    let (mut members, round_ticks) = swarm();
    let mut tick = 0;
    let parts: [(&str, PartOf); 2] = [
        (
            "pivot: relay in, group gains and election, broadcast out",
            |(pivot, _)| pivot,
        ),
        ("follower: broadcast in, answer out", |(_, follower)| {
            follower
        }),
    ];
    for (name, part) in parts {
        c.bench_function(name, |b| {
            b.iter_custom(|iters| {
                (0..iters)
                    .map(|_| {
                        // the swarm's first tick is 0: a robot that first hears of a later
                        // one takes it that the swarm began without it
                        let this = tick;
                        tick += round_ticks;
                        part(round(&mut members, this))
                    })
                    .sum()
            })
        });
    }
}

criterion_group!(benches, group_round);
criterion_main!(benches);
