//! `swarm inject`: a fault plan carried out against a running swarm.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;

/// The arguments of `swarm inject`.
#[derive(Args)]
pub struct InjectArgs {
    /// The swarm id.
    #[arg(long)]
    swarm: String,
    /// Robots in the swarm.
    #[arg(long, default_value_t = 3)]
    robots: u16,
    /// The fault plan.
    #[arg(long, value_name = "FILE")]
    plan: PathBuf,
    /// Seed of the plan's random targets.
    #[arg(long, default_value_t = 1)]
    fault_seed: u64,
}

impl InjectArgs {
    /// Carries out the plan against the running swarm.
    pub fn run(self) -> anyhow::Result<ExitCode> {
        supervisor::faults::inject_command(&self.swarm, self.robots, &self.plan, self.fault_seed)?;
        Ok(ExitCode::SUCCESS)
    }
}
