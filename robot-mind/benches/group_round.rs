//! One group round of three robots, in one process, through the wire layouts the processes
//! exchange: what each member's brain costs between taking a message and handing on the next.
//! The pivot's part (relay in, broadcast out) lies on every round's critical path.

use std::hint::black_box;
use std::time::{Duration, Instant};

use criterion::{Criterion, criterion_group, criterion_main};
use formation::{Pose2, RobotId};
use robot_mind::brain::{Brain, Output, Start, brain_for};
use robot_mind::mind::{RobotState, Sensation};
use robot_mind::wire::{broadcast_frame, broadcast_msg, relay_frame, relay_msg};
use swarm_config::SwarmConfig;

const ROBOTS: u16 = 3;

fn sensation(robot: u16, tick: u64) -> Sensation {
    Sensation {
        time: tick as f64 * 0.01,
        pose: Pose2 {
            x: 2.0 + f64::from(robot) * 0.3,
            y: 2.0,
            theta: 0.1,
        },
        energy: 0.6,
        light_left: 0.2 + f64::from(robot) * 0.05,
        light_right: 0.2,
        ..Sensation::default()
    }
}

fn relay_out(outputs: Vec<Output>) -> ipc_types::messages::RelayFrame {
    outputs
        .into_iter()
        .find_map(|o| match o {
            Output::Relay(m) => Some(relay_frame(&m)),
            _ => None,
        })
        .expect("the member relays the fold on")
}

/// The three brains of a fresh swarm (Robot1 -> Robot2 -> Robot3, the pivot), and the ticks
/// from one round to the next.
fn swarm() -> (Vec<Brain>, u64) {
    let mut config = SwarmConfig::default();
    config.swarm.robots = ROBOTS;
    let brains = RobotId::all(ROBOTS)
        .map(|id| brain_for(&config, id, RobotState::newborn(), Start::Fresh))
        .collect();
    (brains, u64::from(config.formation.round_ticks))
}

/// Runs round `tick` and returns how long the pivot took from its relay to its broadcast's
/// layout, and how long a follower took from the broadcast to its answer.
fn round(brains: &mut [Brain], tick: u64) -> (Duration, Duration) {
    let now = tick * 1_000_000;
    for (i, b) in brains.iter_mut().enumerate().skip(1) {
        let _ = b.on_frame(tick, sensation(i as u16 + 1, tick), now);
    }
    let to_2 = relay_out(
        brains[0]
            .on_frame(tick, sensation(1, tick), now)
            .expect("a new tick"),
    );
    let to_3 = relay_out(
        brains[1]
            .on_relay(relay_msg(&to_2, ROBOTS).expect("a valid relay"), now)
            .expect("robot 2 takes robot 1's relay"),
    );
    let start = Instant::now();
    let relay = relay_msg(black_box(&to_3), ROBOTS).expect("a valid relay");
    let outputs = brains[2].on_relay(relay, now).expect("the pivot closes");
    let broadcast = outputs
        .iter()
        .find_map(|o| match o {
            Output::Broadcast(m) => Some(broadcast_frame(m)),
            _ => None,
        })
        .expect("the pivot broadcasts");
    let pivot = start.elapsed();
    black_box(outputs);
    // the pivot's own step, once its broadcast is out: off the members' path
    black_box(brains[2].settle_own_round());
    let start = Instant::now();
    let msg = broadcast_msg(black_box(&broadcast), ROBOTS).expect("a valid broadcast");
    let applied = brains[0].on_broadcast(msg, now).expect("robot 1 applies");
    let follower = start.elapsed();
    black_box(applied);
    let msg = broadcast_msg(&broadcast, ROBOTS).expect("a valid broadcast");
    let _ = brains[1].on_broadcast(msg, now);
    (pivot, follower)
}

/// Picks one member's part out of a round's `(pivot, follower)` times.
type PartOf = fn((Duration, Duration)) -> Duration;

fn group_round(c: &mut Criterion) {
    let (mut brains, round_ticks) = swarm();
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
                        tick += round_ticks;
                        part(round(&mut brains, tick))
                    })
                    .sum()
            })
        });
    }
}

criterion_group!(benches, group_round);
criterion_main!(benches);
