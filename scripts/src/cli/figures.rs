//! `swarm figures`: the paper's figures from the model, and from a run.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;
use paper_figures::paper::figures_command;

/// The arguments of `swarm figures`.
#[derive(Args)]
pub struct FiguresArgs {
    /// Seed of every random draw (default: swarm.seed of the configuration).
    #[arg(long)]
    seed: Option<u64>,
    /// Directory to write into; created if missing (default: ./figures, or DIR/figures
    /// with --from-run).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Configuration laid over the defaults (config/swarm.toml).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Also draw Figs. 3 and 4 from the recording of the run in DIR (a launch's run
    /// directory), beside the model's, with that run's configuration and seed.
    #[arg(long, value_name = "DIR")]
    from_run: Option<PathBuf>,
}

impl FiguresArgs {
    /// Draws the figures.
    pub fn run(self) -> anyhow::Result<ExitCode> {
        figures_command(self.seed, self.out, self.config, self.from_run)?;
        Ok(ExitCode::SUCCESS)
    }
}
