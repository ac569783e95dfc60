//! One perception-action cycle of a robot (docs/MODEL.md §1–3): a sensor reading in, an actuation out.

use criterion::{Criterion, criterion_group, criterion_main};
use formation::Pose2;
use rand::SeedableRng;
use rand::rngs::ChaCha8Rng;
use robot_mind::memory::Phyletic;
use robot_mind::mind::{RobotState, Sensation, step};
use std::hint::black_box;
use swarm_config::SwarmConfig;

fn cognition(c: &mut Criterion) {
    let phy = Phyletic::from_config(&SwarmConfig::default());
    let sensation = Sensation {
        time: 1.0,
        pose: Pose2 {
            x: 2.1,
            y: 2.1,
            theta: 0.3,
        },
        energy: 0.4,
        light_left: 0.3,
        light_right: 0.2,
        ..Sensation::default()
    };
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let state = RobotState::newborn();
    c.bench_function("cognition step (perceive, decide, act)", |b| {
        b.iter(|| {
            step(
                &phy,
                black_box(state.clone()),
                black_box(&sensation),
                &mut rng,
            )
        })
    });
}

criterion_group!(benches, cognition);
criterion_main!(benches);
