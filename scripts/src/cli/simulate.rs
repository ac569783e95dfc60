//! `swarm simulate`: a swarm in this one process, in lockstep.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;
use simulator::sim::simulate_command;
use supervisor::launch::resolve_config;

use super::SwarmArgs;

/// The arguments of `swarm simulate`.
#[derive(Args)]
pub struct SimulateArgs {
    #[command(flatten)]
    swarm: SwarmArgs,
    /// Output directory.
    #[arg(long, default_value = "runs/simulated")]
    out: PathBuf,
    /// Seconds after which the formation counts as settled, for the slot statistics.
    #[arg(long, default_value_t = 20.0)]
    settle: f64,
}

impl SimulateArgs {
    /// Simulates the swarm and prints what it did.
    pub fn run(self) -> anyhow::Result<ExitCode> {
        let config = resolve_config(&self.swarm.options())?;
        simulate_command(&config, &self.out, self.settle)?;
        Ok(ExitCode::SUCCESS)
    }
}
