//! `swarm`: the command-line front of the CIRBA swarm tools.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use clap::{Parser, Subcommand};
use swarm_config::SwarmConfig;
use swarm_tools::figures::FigureData;
use swarm_tools::paper::{FigureSummary, write_figures};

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
    /// Draw the paper's Figures 2, 3 and 4 from the model: PNG, SVG and CSV of each.
    Figures {
        /// Seed of every random draw (default: swarm.seed of the configuration).
        #[arg(long)]
        seed: Option<u64>,
        /// Directory to write into; created if missing.
        #[arg(long, default_value = "figures")]
        out: PathBuf,
        /// Configuration laid over the defaults (config/swarm.toml).
        #[arg(long)]
        config: Option<PathBuf>,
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
        Command::Figures { seed, out, config } => {
            let config = SwarmConfig::load_or_default(config.as_deref())?;
            let seed = seed.unwrap_or(config.swarm.seed);
            let data =
                FigureData::from_model(&config, seed).context("drawing the figures' data")?;
            let files = write_figures(&data, &out, "", "from the model")?;
            print_summary(&FigureSummary::of(&data));
            println!("\nwritten:");
            for f in files {
                println!("  {}", f.display());
            }
            Ok(())
        }
    }
}

fn print_summary(s: &FigureSummary) {
    let opt = |v: Option<u32>| v.map_or("never".to_string(), |v| v.to_string());
    println!("Figures from the model, seed {}", s.seed);
    println!(
        "Fig. 2  first 10 trials: mean P_sl {:.3}, mean P_rsp {:.3}; P_sl first 1 at trial {}, P_rsp at trial {}; {} dips of P_rsp after",
        s.p_sl_first10,
        s.p_rsp_first10,
        opt(s.p_sl_first_one),
        opt(s.p_rsp_first_one),
        s.p_rsp_dips
    );
    println!("Fig. 3  after 40 visits (kp, kd) and step std (kp, kd):");
    for ((name, kp, kd), (_, fkp, fkd)) in s.gains_after_40.iter().zip(&s.fluctuation) {
        println!("          {name:<7} {kp:5.2} {kd:5.2}   {fkp:.4} {fkd:.4}");
    }
    println!("Fig. 4  visit  kp     kd     2% settling  overshoot");
    for (visit, kp, kd, ts, os) in &s.responses {
        let ts = ts.map_or("not settled".to_string(), |t| format!("{t:.2} s"));
        println!(
            "        {visit:5}  {kp:5.2}  {kd:5.2}  {ts:>11}  {:8.1}%",
            os * 100.0
        );
    }
}
