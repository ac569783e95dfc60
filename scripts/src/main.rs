//! `swarm`: the command-line front of the CIRBA swarm tools.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use clap::{Parser, Subcommand};
use swarm_config::SwarmConfig;
use swarm_tools::figures::FigureData;
use swarm_tools::launch::{
    LaunchOptions, bench_launch, launch, print_launch_summary, resolve_config,
};
use swarm_tools::paper::{FigureSummary, print_figure_summary, write_figures};
use swarm_tools::say;

#[derive(Parser)]
#[command(
    version,
    about = "Tools for a swarm of CIRBA robots (Mishra, Kumar, Deb)"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Launch a swarm: the world and N robots as processes in a fresh namespace. Shows progress,
    /// ends everything cleanly at the end or on Ctrl-C, removes the shared-memory files, and
    /// writes summary.json, recording.bin, trajectory.png, config.toml and logs/ into the run
    /// directory.
    Launch {
        /// Number of robots (default: swarm.robots of the configuration, 3).
        #[arg(long)]
        robots: Option<u16>,
        /// Seed of the world and, derived per robot, of every robot.
        #[arg(long)]
        seed: Option<u64>,
        /// Simulated seconds to run; 0 runs until Ctrl-C.
        #[arg(long, value_name = "SIM_SECONDS")]
        duration: Option<f64>,
        /// Configuration laid over the defaults (config/swarm.toml).
        #[arg(long)]
        config: Option<PathBuf>,
        /// Pace ticks to the wall clock instead of lockstep.
        #[arg(long)]
        realtime: bool,
        /// Run directory (default: runs/UNIXTIME-SWARMID).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Swarm id, the namespace (default: a fresh one).
        #[arg(long)]
        swarm: Option<String>,
        /// No progress bar.
        #[arg(long)]
        quiet: bool,
    },
    /// Simulate a swarm in this one process, in lockstep: the same world and robots as a
    /// launch, with the messages handed over directly. Writes recording.bin, trajectory.png and
    /// summary.json into DIR and prints what the robots did and how well the formation held.
    Simulate {
        /// Number of robots.
        #[arg(long)]
        robots: Option<u16>,
        /// Seed.
        #[arg(long)]
        seed: Option<u64>,
        /// Simulated seconds.
        #[arg(long, value_name = "SIM_SECONDS")]
        duration: Option<f64>,
        /// Configuration laid over the defaults.
        #[arg(long)]
        config: Option<PathBuf>,
        /// Output directory.
        #[arg(long, default_value = "runs/simulated")]
        out: PathBuf,
        /// Seconds after which the formation counts as settled, for the slot statistics.
        #[arg(long, default_value_t = 20.0)]
        settle: f64,
    },
    /// Launch the default swarm several times and report the median real-time factor and each
    /// process's peak memory.
    BenchLaunch {
        /// Launches to make.
        #[arg(long, default_value_t = 5)]
        runs: u32,
        /// Number of robots.
        #[arg(long)]
        robots: Option<u16>,
        /// Simulated seconds of each run.
        #[arg(long)]
        duration: Option<f64>,
        /// Configuration laid over the defaults.
        #[arg(long)]
        config: Option<PathBuf>,
        /// Directory of the runs.
        #[arg(long, default_value = "runs/bench-launch")]
        out: PathBuf,
    },
    /// Draw the paper's Figures 2, 3 and 4 from the model: PNG, SVG and CSV of each.
    Figures {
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
    },
}

fn main() -> ExitCode {
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            // one line, whatever RUST_BACKTRACE says
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Launch {
            robots,
            seed,
            duration,
            config,
            realtime,
            out,
            swarm,
            quiet,
        } => {
            let options = LaunchOptions {
                config,
                robots,
                seed,
                duration,
                realtime,
                out,
                swarm,
                programs: None,
                quiet,
            };
            let (out, summary) = launch(&options)?;
            print_launch_summary(&out, &summary);
            Ok(())
        }
        Command::Simulate {
            robots,
            seed,
            duration,
            config,
            out,
            settle,
        } => {
            let options = LaunchOptions {
                config,
                robots,
                seed,
                duration,
                ..LaunchOptions::default()
            };
            let config = resolve_config(&options)?;
            swarm_tools::sim::simulate_command(&config, &out, settle)
        }
        Command::BenchLaunch {
            runs,
            robots,
            duration,
            config,
            out,
        } => {
            let options = LaunchOptions {
                config,
                robots,
                duration,
                ..LaunchOptions::default()
            };
            bench_launch(&options, runs, &out)
        }
        Command::Figures {
            seed,
            out,
            config,
            from_run,
        } => {
            let run = match &from_run {
                Some(dir) => Some(swarm_tools::paper::read_run(dir)?),
                None => None,
            };
            let config = match (&run, config) {
                (Some((run_config, _)), None) => run_config.clone(),
                (_, path) => SwarmConfig::load_or_default(path.as_deref())?,
            };
            let out = out.unwrap_or_else(|| match &from_run {
                Some(dir) => dir.join("figures"),
                None => PathBuf::from("figures"),
            });
            let seed = seed.unwrap_or(config.swarm.seed);
            let data =
                FigureData::from_model(&config, seed).context("drawing the figures' data")?;
            let mut files = write_figures(&data, &out, "", "from the model")?;
            print_figure_summary(&FigureSummary::of(&data));
            if let (Some((_, records)), Some(dir)) = (&run, &from_run) {
                let (run_data, place) = FigureData::from_run(&config, records)
                    .with_context(|| format!("drawing the figures of {}", dir.display()))?;
                let source = format!("run {} (place {place:?})", dir.display());
                files.extend(write_figures(&run_data, &out, "run_", &source)?);
                say!("\nFrom the run, at the place every robot visited most, {place:?}:");
                print_figure_summary(&FigureSummary::of(&run_data));
            }
            say!("\nwritten:");
            for f in files {
                say!("  {}", f.display());
            }
            Ok(())
        }
    }
}
