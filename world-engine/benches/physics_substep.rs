//! One RK4 substep of the plant (eq. 5 and 7), the world's innermost loop.

use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;
use swarm_config::SwarmConfig;
use world_engine::plant::{BodyState, rk4_substep};

fn substep(c: &mut Criterion) {
    let config = SwarmConfig::default();
    let body = BodyState {
        x: 1.0,
        y: 2.0,
        theta: 0.3,
        omega: 0.1,
    };
    c.bench_function("physics RK4 substep (1 ms)", |b| {
        b.iter(|| {
            rk4_substep(
                black_box(&config.plant),
                black_box(body),
                black_box(0.2),
                black_box(0.1),
                black_box(0.001),
            )
        })
    });
}

criterion_group!(benches, substep);
criterion_main!(benches);
