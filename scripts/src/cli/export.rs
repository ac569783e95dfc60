//! `swarm export`: a run's records as one MCAP file.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;

/// Arguments of `swarm export`.
#[derive(Args)]
pub struct ExportArgs {
    /// The run directory (`runs/<stamp>-<swarm>`).
    run: PathBuf,
}

impl ExportArgs {
    /// Writes `RUN/run.mcap` and says what it holds.
    pub fn run(self) -> anyhow::Result<ExitCode> {
        let started = std::time::Instant::now();
        let s = swarm_export::export_run(&self.run)?;
        println!(
            "{}: {:.1} MiB, {} messages on {} channels, in {:.2} s",
            s.path.display(),
            s.bytes as f64 / (1024.0 * 1024.0),
            s.messages,
            s.channels.len(),
            started.elapsed().as_secs_f64()
        );
        for c in &s.channels {
            println!("  {:<24} {:<22} {:>8}", c.topic, c.schema, c.messages);
        }
        for why in &s.skipped {
            println!("  left out: {why}");
        }
        Ok(ExitCode::SUCCESS)
    }
}
