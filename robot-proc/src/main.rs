//! `robot-proc --id N`: one CIRBA robot of a swarm, as its own process.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;
use ipc_types::process::{LogFormat, exit_with_parent_if_asked, init_logging};
use robot_proc::process::{RobotOptions, run};
use swarm_config::SwarmConfig;

/// One CIRBA robot: its memory layers and cognition, answering the world's sensor frames over
/// iceoryx2 shared memory. Stops cleanly on SIGINT or SIGTERM.
#[derive(Parser)]
#[command(version)]
struct Cli {
    /// This robot's id, 1..=swarm.robots.
    #[arg(long)]
    id: u16,
    /// Configuration laid over the defaults; every process of a swarm must use the same.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Swarm id: the iceoryx2 namespace shared by its world and robots (a-z, 0-9, -).
    #[arg(long, default_value = "local")]
    swarm: String,
    /// Keep what the robot learns under this directory (robot-<id>/journal.bin and
    /// snapshot.bin) and restore it on start; without it the robot starts void every time.
    #[arg(long)]
    state_dir: Option<PathBuf>,
    /// Log format on stderr: human or json (filter with RUST_LOG).
    #[arg(long, default_value = "human")]
    log_format: LogFormat,
}

fn main() -> ExitCode {
    exit_with_parent_if_asked();
    let cli = Cli::parse();
    let _span = init_logging(&format!("robot-{}", cli.id), cli.log_format);
    let result = SwarmConfig::load_or_default(cli.config.as_deref())
        .map_err(anyhow::Error::from)
        .and_then(|config| {
            run(RobotOptions {
                config,
                swarm: cli.swarm,
                id: cli.id,
                state_dir: cli.state_dir,
            })
            .map_err(anyhow::Error::from)
        });
    match result {
        Ok(_) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
