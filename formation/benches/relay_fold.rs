//! The relay fold: what each hop adds to a round, and the pivot's group gains (eq. 14).

use criterion::{Criterion, criterion_group, criterion_main};
use formation::{Contribution, RelayFold, RobotId};
use std::hint::black_box;

fn contribution(n: u16) -> Contribution {
    Contribution {
        robot: RobotId::new(n).expect("a robot id"),
        kp: 1.0 + f64::from(n) * 0.1,
        kd: 0.5 + f64::from(n) * 0.05,
        mood: 0.4,
        p_exp_call_dl: 0.2,
        light: 0.3,
        hungry: n.is_multiple_of(2),
        slot_error: 0.01,
        stamp_ns: u64::from(n),
    }
}

fn fold(c: &mut Criterion) {
    for robots in [3u16, 16] {
        let hops: Vec<Contribution> = (1..=robots).map(contribution).collect();
        c.bench_function(
            &format!("relay fold and group gains, {robots} robots"),
            |b| {
                b.iter(|| {
                    let mut fold = RelayFold::new();
                    for h in &hops {
                        fold.add(*black_box(h)).expect("distinct contributors");
                    }
                    black_box(fold.group_gains())
                })
            },
        );
    }
}

criterion_group!(benches, fold);
criterion_main!(benches);
