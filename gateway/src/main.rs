//! `swarm-gateway --host NAME --hosts FILE`: the gateway of one host of a swarm that spans
//! hosts.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;
use ipc_types::process::{LogFormat, exit_with_parent_if_asked, init_logging};
use swarm_config::{HostLayout, SwarmConfig};
use swarm_gateway::bridge::{GatewayOptions, run};

/// The gateway of one host of a swarm that spans hosts: it carries over Zenoh what a robot or
/// the world on another host needs, and publishes in this host's shared memory what comes in,
/// standing in for the identities that run elsewhere. Stops cleanly on SIGINT or SIGTERM.
///
/// Exit codes: 0 stopped cleanly; 1 could not run (layout, configuration, namespace, Zenoh).
#[derive(Parser)]
#[command(version)]
struct Cli {
    /// This host's name in the layout.
    #[arg(long)]
    host: String,
    /// The layout of the swarm's hosts (TOML: `[[host]]` with name, address, robots, world).
    #[arg(long)]
    hosts: PathBuf,
    /// Configuration laid over the defaults; every process of a swarm must use the same.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Swarm id, the same on every host; this host's processes share the namespace
    /// `<swarm>-<host>`.
    #[arg(long, default_value = "local")]
    swarm: String,
    /// Log format on stderr: human or json (filter with RUST_LOG).
    #[arg(long, default_value = "human")]
    log_format: LogFormat,
}

fn main() -> ExitCode {
    exit_with_parent_if_asked();
    let cli = Cli::parse();
    let _span = init_logging(&format!("gateway-{}", cli.host), cli.log_format);
    let loaded = SwarmConfig::load_or_default(cli.config.as_deref()).and_then(|config| {
        let layout = HostLayout::load(&cli.hosts, config.swarm.robots)?;
        Ok((config, layout))
    });
    let (config, layout) = match loaded {
        Ok(both) => both,
        Err(e) => {
            eprintln!("error: {}", anyhow::Error::from(e));
            return ExitCode::FAILURE;
        }
    };
    let options = GatewayOptions {
        config,
        layout,
        swarm: cli.swarm,
        host: cli.host,
    };
    match run(&options) {
        Ok(_) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {:#}", anyhow::Error::from(e));
            ExitCode::FAILURE
        }
    }
}
