//! A swarm across hosts: network namespaces with addresses of their own, joined by a veth
//! pair, each host with its own shared memory, supervisor and gateway (as root).

use std::time::Duration;

use swarm_tests::TestSwarm;
use swarm_tests::hosts::HostSwarm;
use world_engine::recording::{Record, read_recording};

/// Lockstep, patient enough that a hop between hosts never misses an answer.
const LOCKSTEP: &str = "[swarm]\nduration = 10.0\nanswer_deadline_ms = 20000\nseed = 5\n";

/// Where two recordings part: the first record that differs, in both (compared as printed,
/// so that even the sign of a zero counts, as it does in the file's bytes).
fn first_difference(a: &[Record], b: &[Record]) -> Option<String> {
    let i = a
        .iter()
        .zip(b)
        .position(|(x, y)| format!("{x:?}") != format!("{y:?}"))?;
    let (x, y) = (format!("{:?}", a[i]), format!("{:?}", b[i]));
    let at = x
        .bytes()
        .zip(y.bytes())
        .position(|(p, q)| p != q)
        .unwrap_or(0);
    let from = x[..at]
        .rfind("Record {")
        .unwrap_or(0)
        .max(at.saturating_sub(160));
    let window = |t: &str| {
        t.get(from..(at + 60).min(t.len()))
            .unwrap_or_default()
            .to_string()
    };
    Some(format!(
        "record {i}:\n  one host: …{}\n  two:      …{}",
        window(&x),
        window(&y)
    ))
}

#[test]
fn a_lockstep_swarm_over_two_hosts_records_what_it_records_on_one() -> anyhow::Result<()> {
    let mut one = TestSwarm::start("onehost", LOCKSTEP)?;
    one.wait_world(Duration::from_secs(120))?;
    let alone = one.recording()?;
    let alone_bytes = one.recording_bytes()?;
    one.finish(Duration::from_secs(2))?;

    let mut two = HostSwarm::start("two", LOCKSTEP, &[1, 2])?;
    let ended = two.host(0).wait_world(Duration::from_secs(120));
    let logs = two.logs();
    assert!(
        ended.is_some_and(|s| s.success()),
        "the world on host a did not end well: {ended:?}\n{logs}"
    );
    let across = read_recording(&two.recording())?;
    if let Some(at) = first_difference(&alone, &across) {
        panic!("robot 3 on host b: the recordings part at {at}\n{logs}");
    }
    assert_eq!(alone.len(), across.len());
    assert_eq!(
        std::fs::read(two.recording())?,
        alone_bytes,
        "byte for byte"
    );
    Ok(())
}
