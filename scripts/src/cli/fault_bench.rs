//! `swarm fault-bench`: how fast a swarm finds, re-forms around and takes back faulted robots.

use std::path::PathBuf;
use std::process::ExitCode;

use benchmarks::fault_bench::{FaultBenchOptions, fault_bench};
use clap::Args;

/// The arguments of `swarm fault-bench`.
#[derive(Args)]
pub struct FaultBenchArgs {
    /// Robots killed with SIGKILL (the supervisor restarts them).
    #[arg(long, default_value_t = 200)]
    kills: usize,
    /// Robots stopped with SIGSTOP for twice the liveness deadline, then resumed.
    #[arg(long, default_value_t = 20)]
    stops: usize,
    /// Robots in the swarm.
    #[arg(long, default_value_t = 3)]
    robots: u16,
    /// Seed of the swarm and of the choice of targets.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Configuration laid over the defaults (config/swarm.toml).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Run directory.
    #[arg(long, default_value = "runs/fault-bench")]
    out: PathBuf,
    /// Exit non-zero when a target is missed.
    #[arg(long)]
    strict: bool,
}

impl FaultBenchArgs {
    /// Runs the benchmark; with `--strict`, fails when a target is missed.
    pub fn run(self) -> anyhow::Result<ExitCode> {
        let options = FaultBenchOptions {
            config: self.config,
            robots: self.robots,
            kills: self.kills,
            stops: self.stops,
            seed: self.seed,
            out: self.out,
            ..Default::default()
        };
        let report = fault_bench(&options)?;
        let missed: Vec<String> = report
            .targets()
            .into_iter()
            .filter(|t| !t.met)
            .map(|t| t.what)
            .collect();
        if self.strict && !missed.is_empty() {
            anyhow::bail!("targets missed: {}", missed.join(", "));
        }
        Ok(ExitCode::SUCCESS)
    }
}
