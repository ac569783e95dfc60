//! The fault bench across hosts: a real-time swarm over two hosts (network namespaces, as
//! root), robots 1 and 2 and the world on host a, robot 3 on host b, struck again and again:
//! robot 3 killed, host b's gateway killed, host b cut off for 1 s and for 15 s. For each
//! fault it times how long the robots left took to decide again without robot 3, and how long
//! after the heal the swarm was one again; over the whole run, as both hosts saw it, whether
//! any epoch had two pivots and whether any robot's learned records went back.
//!
//! `fault-bench-hosts [--cycles N] [--long-cuts N] [--out FILE.json] [--logs]` (run by
//! `scripts/fault-bench-hosts.sh`, which builds it).

use std::collections::{BTreeMap, BTreeSet};
use std::time::{Duration, Instant};

use anyhow::Context;
use ipc_types::messages::GroupBroadcast;
use swarm_tests::Observer;
use swarm_tests::hosts::HostSwarm;

/// Real time at the default 100 Hz, a round every few ticks, as a launch runs it.
const CONFIG: &str = "[swarm]\nclock = \"realtime\"\nduration = 0.0\n";

/// The faults the bench strikes.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Fault {
    KillRobot,
    KillGateway,
    Cut(Duration),
}

impl Fault {
    fn name(self) -> String {
        match self {
            Fault::KillRobot => "robot 3 killed".to_string(),
            Fault::KillGateway => "host b's gateway killed".to_string(),
            Fault::Cut(d) => format!("host b cut for {} s", d.as_secs()),
        }
    }
}

/// What both hosts' observers have seen over the run.
struct Watch {
    on: [Observer; 2],
    /// Every pivot seen to broadcast a decision in each epoch, from either side.
    pivots: BTreeMap<u64, BTreeSet<u16>>,
    /// Each robot's newest learned sequence, as its own host saw its heartbeats.
    learned: BTreeMap<u16, u64>,
    /// Learned records that went back: a heartbeat below one before it.
    learned_lost: u64,
}

impl Watch {
    /// Takes what arrived on both hosts; host a's broadcasts.
    fn pump(&mut self) -> Vec<GroupBroadcast> {
        let mut seen_on_a = Vec::new();
        for (side, observer) in self.on.iter_mut().enumerate() {
            for b in observer.broadcasts() {
                if b.kind == 0 {
                    self.pivots.entry(b.epoch).or_default().insert(b.pivot);
                }
                if side == 0 {
                    seen_on_a.push(b);
                }
            }
            // each robot as its own host sees it: robots 1 and 2 on a, robot 3 on b
            for h in observer.heartbeats() {
                if (h.robot_id == 3) != (side == 1) {
                    continue;
                }
                let last = self.learned.entry(h.robot_id).or_insert(h.learned_seq);
                self.learned_lost += last.saturating_sub(h.learned_seq);
                *last = (*last).max(h.learned_seq);
            }
        }
        seen_on_a
    }

    /// Waits up to `timeout` for a decision over exactly `roster`, as host a sees it.
    fn until_roster(&mut self, roster: &[u16], timeout: Duration) -> anyhow::Result<Duration> {
        let start = Instant::now();
        while start.elapsed() < timeout {
            if self
                .pump()
                .iter()
                .any(|b| swarm_tests::decides_over(b, roster))
            {
                return Ok(start.elapsed());
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        anyhow::bail!("no decision over {roster:?} within {timeout:?}")
    }

    /// Epochs in which more than one pivot decided.
    fn two_pivot_epochs(&self) -> usize {
        self.pivots.values().filter(|p| p.len() > 1).count()
    }
}

/// One fault and its two times.
struct Cycle {
    fault: Fault,
    rest_decide_ms: f64,
    one_again_ms: f64,
}

fn strike(two: &mut HostSwarm, fault: Fault) -> anyhow::Result<()> {
    match fault {
        Fault::KillRobot => {
            two.host(1).kill_robot(swarm_tests::robot_id(3))?;
        }
        Fault::KillGateway => {
            two.host(1).kill_gateway();
        }
        Fault::Cut(_) => two.net().set_link(1, false)?,
    }
    Ok(())
}

fn heal(two: &mut HostSwarm, fault: Fault, struck: Instant) -> anyhow::Result<()> {
    match fault {
        Fault::KillRobot => two.host(1).start_robot(swarm_tests::robot_id(3))?,
        Fault::KillGateway => {
            two.host(1).restart_gateway_if_dead()?;
        }
        Fault::Cut(d) => {
            std::thread::sleep(d.saturating_sub(struck.elapsed()));
            two.net().set_link(1, true)?;
        }
    }
    Ok(())
}

fn cycle(two: &mut HostSwarm, watch: &mut Watch, fault: Fault) -> anyhow::Result<Cycle> {
    let all = [1, 2, 3];
    watch.until_roster(&all, Duration::from_secs(30))?;
    let struck = Instant::now();
    strike(two, fault)?;
    let rest = watch.until_roster(&[1, 2], Duration::from_secs(10))?;
    heal(two, fault, struck)?;
    let again = watch.until_roster(&all, Duration::from_secs(30))?;
    Ok(Cycle {
        fault,
        rest_decide_ms: rest.as_secs_f64() * 1e3,
        one_again_ms: again.as_secs_f64() * 1e3,
    })
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    let i = ((sorted.len() as f64 - 1.0) * p).round() as usize;
    sorted.get(i).copied().unwrap_or(f64::NAN)
}

fn row(name: &str, values: &mut [f64]) -> String {
    values.sort_by(f64::total_cmp);
    format!(
        "{name:<26} {:>5} {:>9.1} {:>9.1} {:>9.1}",
        values.len(),
        percentile(values, 0.5),
        percentile(values, 0.99),
        values.last().copied().unwrap_or(f64::NAN)
    )
}

fn arg(args: &[String], name: &str, default: usize) -> anyhow::Result<usize> {
    match args.iter().position(|a| a == name) {
        Some(i) => args
            .get(i + 1)
            .and_then(|v| v.parse().ok())
            .with_context(|| format!("{name} needs a number")),
        None => Ok(default),
    }
}

fn plan(cycles: usize, long_cuts: usize) -> Vec<Fault> {
    let mut faults = Vec::new();
    for _ in 0..cycles {
        faults.extend([
            Fault::KillRobot,
            Fault::KillGateway,
            Fault::Cut(Duration::from_secs(1)),
        ]);
    }
    faults.extend(std::iter::repeat_n(
        Fault::Cut(Duration::from_secs(15)),
        long_cuts,
    ));
    faults
}

fn report(cycles: &[Cycle], watch: &Watch, deadline_ms: u64) -> serde_json::Value {
    println!(
        "{:<26} {:>5} {:>9} {:>9} {:>9}",
        "", "n", "p50 ms", "p99 ms", "max ms"
    );
    let mut kinds: Vec<Fault> = Vec::new();
    for c in cycles {
        if !kinds.contains(&c.fault) {
            kinds.push(c.fault);
        }
    }
    let mut rows = Vec::new();
    for kind in kinds {
        let of = |f: fn(&Cycle) -> f64| -> Vec<f64> {
            cycles.iter().filter(|c| c.fault == kind).map(f).collect()
        };
        let (mut rest, mut again) = (of(|c| c.rest_decide_ms), of(|c| c.one_again_ms));
        println!("{}", kind.name());
        println!("{}", row("  the rest decide again", &mut rest));
        println!("{}", row("  one swarm after the heal", &mut again));
        rows.push(serde_json::json!({
            "fault": kind.name(), "rest_decide_ms": rest, "one_again_ms": again,
        }));
    }
    println!(
        "epochs: {} seen, {} with two pivots; learned records lost: {}; liveness deadline {deadline_ms} ms",
        watch.pivots.len(),
        watch.two_pivot_epochs(),
        watch.learned_lost
    );
    serde_json::json!({
        "faults": rows,
        "epochs": watch.pivots.len(),
        "two_pivot_epochs": watch.two_pivot_epochs(),
        "learned_lost": watch.learned_lost,
        "deadline_ms": deadline_ms,
    })
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.iter().any(|a| a == "--help" || a == "-h") {
        println!(
            "fault-bench-hosts [--cycles N (5)] [--long-cuts N (2)] [--out FILE.json] [--logs: print every process's log at the end]"
        );
        return Ok(());
    }
    let faults = plan(arg(&args, "--cycles", 5)?, arg(&args, "--long-cuts", 2)?);
    let mut two = HostSwarm::start("fbh", CONFIG, &[1, 2])?;
    let robots = two.config().swarm.robots;
    let deadline_ms = two.config().liveness().deadline_ms;
    let on = [
        Observer::attach(two.host(0).namespace(), robots)?,
        Observer::attach(two.host(1).namespace(), robots)?,
    ];
    let mut watch = Watch {
        on,
        pivots: BTreeMap::new(),
        learned: BTreeMap::new(),
        learned_lost: 0,
    };
    let mut cycles = Vec::new();
    for (i, &fault) in faults.iter().enumerate() {
        let c = cycle(&mut two, &mut watch, fault)
            .with_context(|| format!("fault {} ({})\n{}", i + 1, fault.name(), two.logs()))?;
        eprintln!(
            "[{}/{}] {}: the rest in {:.0} ms, one swarm {:.0} ms after the heal (at {:?})",
            i + 1,
            faults.len(),
            fault.name(),
            c.rest_decide_ms,
            c.one_again_ms,
            std::time::SystemTime::now()
        );
        cycles.push(c);
    }
    let json = report(&cycles, &watch, deadline_ms);
    if args.iter().any(|a| a == "--logs") {
        eprintln!("{}", two.logs());
    }
    if let Some(i) = args.iter().position(|a| a == "--out") {
        let path = args.get(i + 1).context("--out needs a file")?;
        std::fs::write(path, serde_json::to_string_pretty(&json)?)?;
    }
    anyhow::ensure!(watch.two_pivot_epochs() == 0, "an epoch had two pivots");
    anyhow::ensure!(watch.learned_lost == 0, "learned records were lost");
    Ok(())
}
