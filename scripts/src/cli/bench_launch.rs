//! `swarm bench-launch`: repeated launches, their median real-time factor and memory.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;
use supervisor::launch::bench_launch;

use super::SwarmArgs;

/// The arguments of `swarm bench-launch`.
#[derive(Args)]
pub struct BenchLaunchArgs {
    #[command(flatten)]
    swarm: SwarmArgs,
    /// Launches to make.
    #[arg(long, default_value_t = 5)]
    runs: u32,
    /// Directory of the runs.
    #[arg(long, default_value = "runs/bench-launch")]
    out: PathBuf,
}

impl BenchLaunchArgs {
    /// Launches the swarm `runs` times and prints the medians.
    pub fn run(self) -> anyhow::Result<ExitCode> {
        bench_launch(&self.swarm.options(), self.runs, &self.out)?;
        Ok(ExitCode::SUCCESS)
    }
}
