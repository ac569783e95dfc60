//! `swarm inject`: a fault plan carried out against a running swarm.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use clap::Args;
use formation::RobotId;
use supervisor::faults::{InjectHost, ThisHost};
use swarm_config::HostLayout;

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
    /// The layout of a swarm that spans hosts: the plan is carried out on --host, which
    /// strikes only its own robots and its own links (`cut host-NAME`).
    #[arg(long, value_name = "FILE", requires = "host")]
    hosts: Option<PathBuf>,
    /// The host of the --hosts layout to strike from.
    #[arg(long, requires = "hosts")]
    host: Option<String>,
    /// The network namespace of --host, whose links a cut takes down.
    #[arg(long, value_name = "NS", requires = "hosts")]
    netns: Option<String>,
}

impl InjectArgs {
    /// Carries out the plan against the running swarm.
    pub fn run(self) -> anyhow::Result<ExitCode> {
        let host = self.host_part()?;
        supervisor::faults::inject_command(
            &self.swarm,
            self.robots,
            &self.plan,
            self.fault_seed,
            host,
        )?;
        Ok(ExitCode::SUCCESS)
    }

    fn host_part(&self) -> anyhow::Result<Option<InjectHost>> {
        let (Some(path), Some(name)) = (&self.hosts, &self.host) else {
            return Ok(None);
        };
        let layout = HostLayout::load(path, self.robots)?;
        let entry = layout
            .get(name)
            .with_context(|| format!("--host {name} is not in {}", path.display()))?;
        Ok(Some(InjectHost {
            here: ThisHost {
                name: name.clone(),
                netns: self.netns.clone(),
            },
            robots: entry
                .robots
                .iter()
                .map(|&r| RobotId::new(r))
                .collect::<Result<_, _>>()?,
            hosts: layout.host.iter().map(|h| h.name.clone()).collect(),
        }))
    }
}
