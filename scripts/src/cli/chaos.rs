//! `swarm chaos`: the deterministic simulator under seeded faults.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;
use simulator::chaos::{ChaosOptions, chaos_command};

/// The arguments of `swarm chaos`.
#[derive(Args)]
pub struct ChaosArgs {
    /// Schedules to run (default: 1000, or as many as fit in --seconds).
    #[arg(long)]
    schedules: Option<u64>,
    /// Wall seconds to run for, at most.
    #[arg(long, value_name = "SECONDS")]
    seconds: Option<f64>,
    /// The first seed; the schedules run are seeds from it on.
    #[arg(long, default_value_t = 0)]
    from: u64,
    /// Threads, each running whole schedules (default: one per CPU).
    #[arg(long)]
    threads: Option<usize>,
    /// Replay one seed: its schedule, what happened and its verdict.
    #[arg(long, value_name = "SEED")]
    replay: Option<u64>,
    /// With --replay: print every event of the run.
    #[arg(long)]
    trace: bool,
    /// Write chaos.json, what the schedules showed, into DIR.
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// No progress line.
    #[arg(long)]
    quiet: bool,
}

impl ChaosArgs {
    /// Runs the schedules, or replays one; fails when any violated safety or liveness.
    pub fn run(self) -> anyhow::Result<ExitCode> {
        let options = ChaosOptions {
            from: self.from,
            schedules: self.schedules.or(self.seconds.is_none().then_some(1000)),
            seconds: self.seconds,
            threads: self
                .threads
                .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, usize::from)),
            replay: self.replay,
            trace: self.trace,
            quiet: self.quiet,
        };
        chaos_command(&options, self.out.as_deref())?;
        Ok(ExitCode::SUCCESS)
    }
}
