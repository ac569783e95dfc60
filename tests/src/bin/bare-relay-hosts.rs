//! The floor of the swarm's relay across hosts: the relay of a swarm of three (1 → 2 → 3,
//! robot 3 the pivot broadcasting to 1 and 2) with robots 1 and 2 on host a and robot 3 on
//! host b, as the bench runs the swarm, but each robot a `bare-member` that only passes frames
//! on, over the swarm's own services and through the same gateways (network namespaces, as
//! root). Prints one JSON line: each leg's p50 and p99, µs.
//!
//! `bare-relay-hosts [--rounds N] [--rate HZ]` (run by `scripts/bench-hosts.sh`).

use std::process::{Child, Command, Stdio};
use std::time::Duration;

use anyhow::Context;
use swarm_tests::hosts::HostSwarm;

/// Real time, so that the gateways carry samples as they come; the swarm is never started.
const CONFIG: &str = "[swarm]\nclock = \"realtime\"\nduration = 0.0\n";

fn member(
    two: &HostSwarm,
    (host, robot, next, first): (usize, u16, u16, bool),
    (rounds, rate): (u64, f64),
) -> anyhow::Result<Child> {
    Command::new("ip")
        .args(["netns", "exec", two.net().netns(host)])
        .arg(swarm_tests::bin_dir()?.join("bare-member"))
        .args(["--swarm", two.swarm(), "--host", ["a", "b"][host]])
        .args(["--robot", &robot.to_string(), "--robots", "3"])
        .args([
            "--next",
            &next.to_string(),
            "--first",
            if first { "1" } else { "0" },
        ])
        .args(["--followers", "1,2", "--rounds", &rounds.to_string()])
        .args(["--rate", &rate.to_string()])
        .stdout(Stdio::piped())
        .spawn()
        .context("starting bare-member")
}

fn value(args: &[String], name: &str, default: f64) -> f64 {
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1))
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (rounds, rate) = (
        value(&args, "--rounds", 2000.0) as u64,
        value(&args, "--rate", 500.0),
    );
    let two = HostSwarm::join_over("bare", CONFIG, &[vec![1, 2], vec![3]])?;
    // the pivot and the middle first, so that the gateways know them before the first frame
    let mut started = vec![
        member(&two, (1, 3, 0, false), (rounds, rate))?,
        member(&two, (0, 2, 3, false), (rounds, rate))?,
    ];
    std::thread::sleep(Duration::from_secs(1));
    started.push(member(&two, (0, 1, 2, true), (rounds, rate))?);
    let mut lines = Vec::new();
    for child in started {
        let out = child.wait_with_output()?;
        anyhow::ensure!(
            out.status.success(),
            "a bare member failed: {out:?}\n{}",
            two.logs()
        );
        lines.push(String::from_utf8_lossy(&out.stdout).trim().to_string());
    }
    println!("[{}]", lines.join(","));
    Ok(())
}
