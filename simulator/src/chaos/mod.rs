//! `swarm chaos`: a deterministic simulator of a whole swarm under faults, in the manner of
//! FoundationDB's simulation testing and TigerBeetle's VOPR.
//!
//! Each schedule is decided by one seed: how many robots, which clock, and every fault: kills
//! at any instant (while robots start, mid-round, in the middle of a journal write), stops,
//! restarts from the journal, messages lost, doubled, held back and so reordered, forged
//! messages from strangers (garbage, and the attacks found against the swarm: newer epochs,
//! huge rounds, absurd gains, forged heartbeats), impostors that hold a dead robot's identity,
//! and torn, flipped and emptied journals and snapshots. The real robot members, the real
//! world runner and the real journal run in this process on a simulated clock; after every
//! step the run is checked for safety, and at its end for liveness ([`check`]). A failing
//! seed replays exactly: `swarm chaos --replay SEED --trace`.

pub mod check;
mod engine;
pub mod forge;
pub mod schedule;

use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};
use supervisor::say;

use serde::Serialize;

pub use engine::{BOUND_NS, Outcome, Sim, config_of};
pub use schedule::Schedule;

use schedule::MS;
use supervisor::rounds::Percentiles;

/// Runs the schedule of `seed`; `trace` keeps a line per event.
pub fn run_schedule(seed: u64, trace: bool) -> Outcome {
    Sim::new(&Schedule::of_seed(seed), trace).run()
}

/// What to run.
#[derive(Debug, Clone)]
pub struct ChaosOptions {
    /// The first seed.
    pub from: u64,
    /// How many schedules, at most.
    pub schedules: Option<u64>,
    /// How long to run, at most.
    pub seconds: Option<f64>,
    /// Threads (each runs whole schedules).
    pub threads: usize,
    /// Replay this one seed and tell what happened.
    pub replay: Option<u64>,
    /// With `replay`: print every event.
    pub trace: bool,
    /// Quiet: no progress line.
    pub quiet: bool,
}

/// A schedule that failed.
#[derive(Debug, Clone, Serialize)]
pub struct Failure {
    /// Its seed.
    pub seed: u64,
    /// What it did or failed to do, first first.
    pub violations: Vec<String>,
}

/// What a batch of schedules showed.
#[derive(Debug, Clone, Serialize, Default)]
pub struct ChaosReport {
    /// The first seed.
    pub from: u64,
    /// Schedules run.
    pub schedules: u64,
    /// Wall seconds.
    pub wall_s: f64,
    /// Faults carried out.
    pub faults: u64,
    /// Forged messages delivered.
    pub forged: u64,
    /// Messages the robots dropped.
    pub dropped: u64,
    /// Robot restarts.
    pub restarts: u64,
    /// Ticks the worlds ran.
    pub ticks: u64,
    /// Real time: from the last fault to every live robot deciding again, ms.
    pub converged_ms: Option<Percentiles>,
    /// Lockstep: from the last fault to every live robot deciding again, ms.
    pub lockstep_converged_ms: Option<Percentiles>,
    /// Lockstep: the ticks the world ran meanwhile.
    pub lockstep_converged_ticks: Option<Percentiles>,
    /// Schedules that failed.
    pub failures: Vec<Failure>,
}

/// How long schedules took to converge: real time (ms), lockstep (ms and ticks).
#[derive(Debug, Default)]
struct Convergence {
    realtime_ms: Vec<f64>,
    lockstep_ms: Vec<f64>,
    lockstep_ticks: Vec<f64>,
}

impl ChaosReport {
    fn add(&mut self, o: &Outcome, converged: &mut Convergence) {
        self.schedules += 1;
        self.faults += o.faults as u64;
        self.forged += o.forged;
        self.dropped += o.dropped;
        self.restarts += o.restarts;
        self.ticks += o.ticks;
        if let Some(at) = o.converged_ns {
            let ms = at.saturating_sub(o.quiet_ns) as f64 / MS as f64;
            if o.lockstep {
                converged.lockstep_ms.push(ms);
                converged
                    .lockstep_ticks
                    .push(o.converged_ticks.unwrap_or(0) as f64);
            } else {
                converged.realtime_ms.push(ms);
            }
        }
        if !o.violations.is_empty() && self.failures.len() < 50 {
            self.failures.push(Failure {
                seed: o.seed,
                violations: o
                    .violations
                    .iter()
                    .map(|v| format!("at {:.3} ms: {}", v.at_ns as f64 / MS as f64, v.what))
                    .collect(),
            });
        }
    }
}

/// Runs schedules from `options.from` on, in `options.threads` threads, until the count or the
/// time is reached; a progress line every second unless quiet.
pub fn run_many(options: &ChaosOptions) -> ChaosReport {
    let next = AtomicU64::new(options.from);
    let end = options
        .schedules
        .map_or(u64::MAX, |n| options.from.saturating_add(n));
    let budget = options.seconds.map(Duration::from_secs_f64);
    let started = Instant::now();
    let shared = Mutex::new((ChaosReport::default(), Convergence::default()));
    let progress =
        supervisor::launch::count_bar(options.schedules.unwrap_or(0)).filter(|_| !options.quiet);
    std::thread::scope(|scope| {
        for _ in 0..options.threads.max(1) {
            scope.spawn(|| {
                loop {
                    if budget.is_some_and(|b| started.elapsed() >= b) {
                        break;
                    }
                    let seed = next.fetch_add(1, Ordering::Relaxed);
                    if seed >= end {
                        break;
                    }
                    let outcome = run_schedule(seed, false);
                    if let Some(v) = outcome.violations.first().filter(|_| !options.quiet) {
                        // said at once: a long batch cut short still names what it found
                        eprintln!(
                            "chaos: schedule {seed} failed: {}; replay: swarm chaos --replay {seed} --trace",
                            v.what
                        );
                    }
                    let mut guard = shared
                        .lock()
                        .unwrap_or_else(std::sync::PoisonError::into_inner);
                    let (report, converged) = &mut *guard;
                    report.add(&outcome, converged);
                    if let Some(bar) = &progress {
                        bar.set_position(report.schedules);
                        bar.set_message(format!("{} failed", report.failures.len()));
                    }
                }
            });
        }
        if progress.is_none() && !options.quiet {
            let mut last = 0;
            while !next_done(&next, end, budget, started) {
                std::thread::sleep(Duration::from_millis(200));
                if started.elapsed().as_secs() >= last + 10 {
                    last = started.elapsed().as_secs();
                    let guard = shared
                        .lock()
                        .unwrap_or_else(std::sync::PoisonError::into_inner);
                    eprintln!(
                        "chaos: {} schedules, {} failed",
                        guard.0.schedules,
                        guard.0.failures.len()
                    );
                }
            }
        }
    });
    if let Some(bar) = progress {
        bar.finish_and_clear();
    }
    let (mut report, mut converged) = shared
        .into_inner()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    report.from = options.from;
    report.wall_s = started.elapsed().as_secs_f64();
    report.failures.sort_by_key(|f| f.seed);
    let of = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        Percentiles::of(v)
    };
    report.converged_ms = of(&mut converged.realtime_ms);
    report.lockstep_converged_ms = of(&mut converged.lockstep_ms);
    report.lockstep_converged_ticks = of(&mut converged.lockstep_ticks);
    report
}

fn next_done(next: &AtomicU64, end: u64, budget: Option<Duration>, started: Instant) -> bool {
    next.load(Ordering::Relaxed) >= end || budget.is_some_and(|b| started.elapsed() >= b)
}

/// Prints what a batch showed.
pub fn print_report(r: &ChaosReport) {
    say!(
        "{} fault schedules from seed {} in {:.1} s ({:.0} a second): {} faults, {} forged messages, {} messages dropped by the robots, {} restarts, {} ticks",
        r.schedules,
        r.from,
        r.wall_s,
        r.schedules as f64 / r.wall_s.max(1e-9),
        r.faults,
        r.forged,
        r.dropped,
        r.restarts,
        r.ticks
    );
    if let Some(c) = &r.converged_ms {
        say!(
            "real time, every live robot deciding again after the last fault: p50 {:.0} ms, p99 {:.0} ms, max {:.0} ms (bound {} ms)",
            c.p50,
            c.p99,
            c.max,
            BOUND_NS / MS
        );
    }
    if let (Some(c), Some(t)) = (&r.lockstep_converged_ms, &r.lockstep_converged_ticks) {
        say!(
            "lockstep, the same: p50 {:.0} ms, p99 {:.0} ms, max {:.0} ms (bound {} ms after the answer deadline); ticks meanwhile p50 {:.0}, p99 {:.0}, max {:.0}",
            c.p50,
            c.p99,
            c.max,
            BOUND_NS / MS,
            t.p50,
            t.p99,
            t.max
        );
    }
    if r.failures.is_empty() {
        say!("0 violations");
        return;
    }
    say!(
        "{} schedules violated safety or liveness:",
        r.failures.len()
    );
    for f in r.failures.iter().take(10) {
        say!(
            "  schedule {}: {}",
            f.seed,
            f.violations.first().map_or("", String::as_str)
        );
        say!("    replay: swarm chaos --replay {} --trace", f.seed);
    }
}

/// Replays one seed: its schedule, what happened (with `trace`, every event), and its verdict.
pub fn replay(seed: u64, trace: bool) -> Outcome {
    let schedule = Schedule::of_seed(seed);
    say!("{schedule}");
    let outcome = Sim::new(&schedule, trace).run();
    for line in &outcome.trace {
        say!("{line}");
    }
    say!(
        "{} ticks, {} restarts, {} forged messages, {} dropped; last fault's effects ended at {:.1} ms, every live robot deciding again at {}",
        outcome.ticks,
        outcome.restarts,
        outcome.forged,
        outcome.dropped,
        outcome.quiet_ns as f64 / MS as f64,
        outcome
            .converged_ns
            .map_or("never".to_string(), |c| format!(
                "{:.1} ms",
                c as f64 / MS as f64
            ))
    );
    if outcome.violations.is_empty() {
        say!("no violation (digest {:016x})", outcome.digest);
    }
    for v in &outcome.violations {
        say!(
            "violation at {:.3} ms: {}",
            v.at_ns as f64 / MS as f64,
            v.what
        );
    }
    outcome
}

/// `swarm chaos`: replays one seed, or runs a batch, prints what it showed, writes
/// `chaos.json` into `out`, and fails when any schedule violated safety or liveness.
pub fn chaos_command(options: &ChaosOptions, out: Option<&std::path::Path>) -> anyhow::Result<()> {
    if let Some(seed) = options.replay {
        let outcome = replay(seed, options.trace);
        anyhow::ensure!(
            outcome.violations.is_empty(),
            "schedule {seed} violated safety or liveness"
        );
        return Ok(());
    }
    let report = run_many(options);
    print_report(&report);
    if let Some(dir) = out {
        std::fs::create_dir_all(dir)?;
        let path = dir.join("chaos.json");
        std::fs::write(&path, serde_json::to_string_pretty(&report)?)?;
        say!("written: {}", path.display());
    }
    anyhow::ensure!(
        report.failures.is_empty(),
        "{} of {} schedules violated safety or liveness",
        report.failures.len(),
        report.schedules
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_seed_replays_exactly() {
        for seed in [1, 2, 3] {
            let a = run_schedule(seed, true);
            let b = run_schedule(seed, true);
            assert_eq!(a, b, "seed {seed}");
            assert!(a.ticks > 0, "seed {seed} ran no tick");
        }
    }
}
