//! What one relay hop costs iceoryx2 itself, hot and in one process: a publisher sends the
//! swarm's 4 KiB relay frame and a subscriber takes it, through the same services the robots
//! build. Set against a hop between processes (`scripts/profile-latency.sh --mode spin`), the
//! difference is what crossing processes and CPUs costs, not the library's own work.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use ipc_types::messages::RelayFrame;
use ipc_types::services::{self, ServiceLimits};
use ipc_types::{Namespace, RemovedOnDrop};

fn transport(c: &mut Criterion) {
    let ns = Namespace::new(&format!("bench{}", std::process::id())).expect("namespace");
    let _files = RemovedOnDrop(ns.clone());
    let node = ns.create_node("bench-transport").expect("node");
    let limits = ServiceLimits::for_swarm(3);
    let service = services::relay(&node, &limits, 2).expect("relay service");
    let sender = services::sender(&service).expect("sender");
    let receiver = services::receiver(&service).expect("receiver");
    let frame = RelayFrame::default();

    let mut group = c.benchmark_group("transport");
    group.bench_function("relay frame: send and take", |b| {
        b.iter(|| {
            sender.send_copy(black_box(frame)).expect("send");
            let sample = receiver.receive().expect("receive").expect("a sample");
            black_box(sample.round);
        })
    });
    group.bench_function("relay frame: look, nothing there", |b| {
        b.iter(|| black_box(receiver.receive().expect("receive").is_none()))
    });
    group.finish();
}

criterion_group!(benches, transport);
criterion_main!(benches);
