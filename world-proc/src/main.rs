//! `world-proc`: the world of a CIRBA swarm, as its own process.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use anyhow::Context;
use clap::Parser;
use ipc_types::process::{LogFormat, exit_with_parent_if_asked, init_logging};
use swarm_config::SwarmConfig;
use world_engine::stats::WorldReport;
use world_proc::process::{WorldOptions, run};

/// The world of a CIRBA swarm: bodies, physics, light, home calls and feeding, and the clock.
/// Sends every robot its sensor frames and applies their actuations over iceoryx2 shared memory.
/// Runs for swarm.duration simulated seconds (0: until SIGINT or SIGTERM), then prints a summary.
#[derive(Parser)]
#[command(version)]
struct Cli {
    /// Configuration laid over the defaults; every process of a swarm must use the same.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Swarm id: the iceoryx2 namespace shared by its world and robots (a-z, 0-9, -).
    #[arg(long, default_value = "local")]
    swarm: String,
    /// Write a recording of every sensor frame and actuation to this file.
    #[arg(long)]
    record: Option<PathBuf>,
    /// Write the closing report (ticks, wall time, real-time factor, per robot) to this file.
    #[arg(long)]
    report: Option<PathBuf>,
    /// Seconds to wait for every robot before tick 0; the run starts with those present.
    #[arg(long, default_value_t = 30.0)]
    startup_timeout: f64,
    /// Log format on stderr: human or json (filter with RUST_LOG).
    #[arg(long, default_value = "human")]
    log_format: LogFormat,
}

fn main() -> ExitCode {
    exit_with_parent_if_asked();
    let cli = Cli::parse();
    let _span = init_logging("world", cli.log_format);
    let result = SwarmConfig::load_or_default(cli.config.as_deref())
        .map_err(anyhow::Error::from)
        .and_then(|config| {
            let report = cli.report.clone();
            let run = run(WorldOptions {
                config,
                swarm: cli.swarm,
                record: cli.record,
                startup_timeout: Duration::from_secs_f64(cli.startup_timeout.max(0.0)),
            })?;
            if let Some(path) = report {
                std::fs::write(&path, run.to_json())
                    .with_context(|| format!("writing the report {}", path.display()))?;
            }
            Ok(run)
        });
    match result {
        Ok(run) => {
            print_summary(&run);
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn print_summary(run: &WorldReport) {
    println!(
        "{} ticks, {:.2} simulated s in {:.2} wall s: real-time factor {:.1}{}",
        run.ticks,
        run.sim_time_s,
        run.wall_s,
        run.real_time_factor,
        if run.stopped_by_signal {
            " (stopped by signal)"
        } else {
            ""
        }
    );
    if run.late_ticks > 0 {
        println!(
            "{} ticks started more than half a period late; the schedule moved on after each",
            run.late_ticks
        );
    }
    println!("robot  fed  calls  P_exp_light  P_exp_call  final pose");
    for r in &run.robots {
        println!(
            "{:5}  {:3}  {:5}  {:11.1}  {:10.1}  ({:.2}, {:.2}, {:.2})",
            r.robot,
            r.times_fed,
            r.calls_answered,
            r.p_exp_light,
            r.p_exp_call,
            r.final_pose.0,
            r.final_pose.1,
            r.final_pose.2
        );
    }
}
