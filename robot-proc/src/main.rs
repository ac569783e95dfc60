//! `robot-proc --id N`: one CIRBA robot of a swarm, as its own process.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;
use ipc_types::process::{LogFormat, exit_with_parent_if_asked, init_logging};
use robot_mind::brain::Start;
use robot_proc::process::{RobotOptions, run};
use swarm_config::SwarmConfig;

/// Exit code of a robot whose kept memory was refused (another robot's, another version's,
/// not a journal at all): starting it again will not help, so a supervisor gives up at once.
const REFUSED_STATE: u8 = 3;

/// One CIRBA robot: its memory layers and cognition, answering the world's sensor frames over
/// iceoryx2 shared memory. Stops cleanly on SIGINT or SIGTERM.
///
/// Exit codes: 0 stopped cleanly; 1 could not run (bad id, configuration, namespace); 3 its
/// state directory holds memory it refuses (the reason names the file, which is left as it is).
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
    /// Keep what the robot learns under this directory (robot-<id>/journal.bin and the
    /// snapshots) and restore it on start; without it the robot starts void every time.
    #[arg(long)]
    state_dir: Option<PathBuf>,
    /// Join a swarm already under way (a restart) instead of taking a place in its first
    /// epoch: the robot waits to be taken into the roster.
    #[arg(long)]
    rejoin: bool,
    /// Write the robot's flight record under this directory: every message and clock reading
    /// it acted on and what it answered, which `swarm replay` checks against the same code.
    #[arg(long)]
    flight_dir: Option<PathBuf>,
    /// Log format on stderr: human or json (filter with RUST_LOG).
    #[arg(long, default_value = "human")]
    log_format: LogFormat,
}

fn main() -> ExitCode {
    exit_with_parent_if_asked();
    let cli = Cli::parse();
    let _span = init_logging(&format!("robot-{}", cli.id), cli.log_format);
    let config = match SwarmConfig::load_or_default(cli.config.as_deref()) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("error: {}", anyhow::Error::from(e));
            return ExitCode::FAILURE;
        }
    };
    let result = run(RobotOptions {
        config,
        swarm: cli.swarm,
        id: cli.id,
        state_dir: cli.state_dir,
        flight_dir: cli.flight_dir,
        start: if cli.rejoin {
            Start::Rejoin
        } else {
            Start::Fresh
        },
    });
    match result {
        Ok(_) => ExitCode::SUCCESS,
        Err(e) => {
            let refused = e.is_refused_state();
            eprintln!("error: {:#}", anyhow::Error::from(e));
            if refused {
                ExitCode::from(REFUSED_STATE)
            } else {
                ExitCode::FAILURE
            }
        }
    }
}
