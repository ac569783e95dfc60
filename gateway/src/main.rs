//! `swarm-gateway --host NAME --hosts FILE`: the gateway of one host of a swarm that spans
//! hosts.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;
use ipc_types::process::{LogFormat, exit_with_parent_if_asked, init_logging_with};
use swarm_config::{HostLayout, SwarmConfig};
use swarm_credentials::HostCredentials;
use swarm_gateway::bridge::{GatewayOptions, run};
use swarm_gateway::refusals::Refusals;
use swarm_gateway::trust::LinkSecurity;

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
    /// The swarm's credentials (`ca.pem`, `<host>.pem`, `<host>.key`, made by
    /// `swarm credentials`); default: beside the layout, `hosts.toml` → `hosts.credentials`.
    #[arg(long, value_name = "DIR", conflicts_with = "insecure")]
    credentials: Option<PathBuf>,
    /// Plain TCP links, no credentials: any process that reaches the port may join.
    #[arg(long)]
    insecure: bool,
    /// Log format on stderr: human or json (filter with RUST_LOG).
    #[arg(long, default_value = "human")]
    log_format: LogFormat,
}

fn options(cli: &Cli, refusals: Refusals) -> anyhow::Result<GatewayOptions> {
    let config = SwarmConfig::load_or_default(cli.config.as_deref())?;
    let layout = HostLayout::load(&cli.hosts, config.swarm.robots)?;
    let security = if cli.insecure {
        LinkSecurity::Insecure
    } else {
        let dir = cli
            .credentials
            .clone()
            .unwrap_or_else(|| swarm_credentials::default_dir(&cli.hosts));
        LinkSecurity::Tls(HostCredentials::in_dir(&dir, &cli.host)?)
    };
    Ok(GatewayOptions {
        config,
        layout,
        swarm: cli.swarm.clone(),
        host: cli.host.clone(),
        security,
        refusals,
    })
}

fn main() -> ExitCode {
    exit_with_parent_if_asked();
    let cli = Cli::parse();
    let refusals = Refusals::default();
    let quiet = Refusals::quiet();
    let _span = init_logging_with(
        &format!("gateway-{}", cli.host),
        cli.log_format,
        Some(refusals.layer()),
        &quiet.iter().map(String::as_str).collect::<Vec<_>>(),
    );
    let options = match options(&cli, refusals) {
        Ok(options) => options,
        Err(e) => {
            eprintln!("error: {e:#}");
            return ExitCode::FAILURE;
        }
    };
    match run(&options) {
        Ok(_) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {:#}", anyhow::Error::from(e));
            ExitCode::FAILURE
        }
    }
}
