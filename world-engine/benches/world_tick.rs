//! What a tick of the world costs as the swarm grows: the physics (RK4 substeps with
//! contacts) and every present robot's reading; and the contact pass alone, on a grid and over
//! every pair, on the same positions in the same run.

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use nalgebra::Vector2;
use rand::SeedableRng;
use rand::rngs::ChaCha8Rng;
use std::hint::black_box;
use swarm_config::SwarmConfig;
use world_engine::arena::{Contacts, separate_bodies};
use world_engine::world::{Command, World};

const SIZES: [u16; 5] = [3, 16, 64, 128, 256];

/// A world of `n` robots, all present and driving.
fn driving_world(n: u16) -> World {
    let mut config = SwarmConfig::default();
    config.swarm.robots = n;
    let mut world = World::new(&config);
    for i in 0..usize::from(n) {
        world.set_present(i, true);
        let command = Command {
            torque: 0.05 * (i % 5) as f64 - 0.1,
            speed: 0.1,
            answering_call: None,
        };
        world.command(i, command);
    }
    world
}

fn tick(c: &mut Criterion) {
    let mut group = c.benchmark_group("world tick: advance and every reading");
    for n in SIZES {
        let mut world = driving_world(n);
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        group.bench_with_input(BenchmarkId::from_parameter(n), &n, |b, &n| {
            b.iter(|| {
                black_box(world.advance(&mut rng));
                for i in 0..usize::from(n) {
                    black_box(world.sense(i, &mut rng));
                }
            })
        });
    }
    group.finish();
}

fn contacts(c: &mut Criterion) {
    let mut group = c.benchmark_group("contact pass");
    for n in SIZES {
        let world = driving_world(n);
        let start: Vec<Vector2<f64>> = world
            .bodies()
            .iter()
            .map(|b| Vector2::new(b.state.x, b.state.y))
            .collect();
        let movable = vec![true; start.len()];
        let mut positions = start.clone();
        let mut grid = Contacts::default();
        group.bench_with_input(BenchmarkId::new("grid", n), &n, |b, _| {
            b.iter(|| {
                positions.copy_from_slice(&start);
                black_box(grid.separate(&mut positions, &movable, 0.1));
            })
        });
        group.bench_with_input(BenchmarkId::new("every pair", n), &n, |b, _| {
            b.iter(|| {
                positions.copy_from_slice(&start);
                black_box(separate_bodies(&mut positions, &movable, 0.1));
            })
        });
    }
    group.finish();
}

criterion_group!(benches, tick, contacts);
criterion_main!(benches);
