//! `swarm credentials`: makes who may join a swarm that spans hosts.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use clap::Args;
use swarm_config::{HostLayout, SwarmConfig};
use swarm_credentials::SwarmCredentials;

/// Arguments of `swarm credentials`.
#[derive(Args)]
pub struct CredentialsArgs {
    /// The layout of the swarm's hosts (as for `launch --hosts`).
    #[arg(long, value_name = "FILE")]
    hosts: PathBuf,
    /// Configuration laid over the defaults (its swarm.robots checks the layout).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Where to write them (default: beside the layout, `hosts.toml` → `hosts.credentials`);
    /// files there already are never overwritten.
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
}

impl CredentialsArgs {
    /// Makes the authority and every host's pair, writes them, and says what goes where.
    pub fn run(self) -> anyhow::Result<ExitCode> {
        let config = SwarmConfig::load_or_default(self.config.as_deref())?;
        let layout = HostLayout::load(&self.hosts, config.swarm.robots)?;
        let dir = self
            .out
            .unwrap_or_else(|| swarm_credentials::default_dir(&self.hosts));
        let name = self
            .hosts
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        let made = SwarmCredentials::make(&name, &layout)?;
        made.write(&dir)
            .with_context(|| format!("writing the credentials into {}", dir.display()))?;
        println!(
            "credentials of {} hosts in {}:",
            layout.host.len(),
            dir.display()
        );
        for h in &layout.host {
            println!(
                "  host {}: copy ca.pem, {0}.pem and {0}.key to it (its key is its alone)",
                h.name
            );
        }
        println!(
            "each host then runs: swarm launch --hosts {} --host NAME --swarm ID --credentials DIR",
            self.hosts.display()
        );
        Ok(ExitCode::SUCCESS)
    }
}
