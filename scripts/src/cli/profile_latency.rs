//! `swarm profile-latency`: the latency of group decisions against the transport floor.

use std::path::PathBuf;
use std::process::ExitCode;

use benchmarks::profile::{ProfileOptions, parse_cpus, profile};
use clap::Args;

/// The arguments of `swarm profile-latency`.
#[derive(Args)]
pub struct ProfileLatencyArgs {
    /// Robots (members of the relay).
    #[arg(long, default_value_t = 3)]
    robots: u16,
    /// Rounds measured in each of the four, after a warm-up of 200.
    #[arg(long, default_value_t = 5000)]
    rounds: u64,
    /// Decision rounds per second.
    #[arg(long = "rate", value_name = "HZ", default_value_t = 1000.0)]
    rate_hz: f64,
    /// How members wait: sleep on an event, or poll and yield.
    #[arg(long, default_value = "event", value_parser = clap::value_parser!(swarm_config::WaitMode))]
    mode: swarm_config::WaitMode,
    /// Pin every member to these CPUs (e.g. 0, or 0-1).
    #[arg(long, value_name = "CPUS")]
    pin: Option<String>,
    /// The robots' Linux scheduling policy: batch (a woken robot waits for its sender to
    /// finish telling the others) or normal (it preempts the sender). Default: the
    /// configuration's `swarm.scheduling` (batch). The bare relays keep the profiler's own
    /// policy (normal, unless it was started under `chrt -b 0`).
    #[arg(long, value_name = "POLICY", value_parser = clap::value_parser!(swarm_config::RobotScheduling))]
    scheduling: Option<swarm_config::RobotScheduling>,
    /// Output directory.
    #[arg(long, default_value = "runs/profile")]
    out: PathBuf,
    /// Exit non-zero when the swarm's end-to-end p99 exceeds this (e.g. p99=2ms).
    #[arg(long, value_parser = benchmarks::profile::parse_budget)]
    budget: Option<std::time::Duration>,
    /// Kill the first follower after this many measured rounds, and report the gap until
    /// the roster re-formed and the latency after.
    #[arg(long, value_name = "ROUND")]
    kill_at: Option<u64>,
    /// Also run the bare relays with payloads from 128 B to 1 MiB.
    #[arg(long)]
    sweep: bool,
    /// Write a Chrome/Perfetto trace of the swarm's first 200 rounds (each robot's
    /// perception and decision, relay hop, and the broadcast) to FILE; open it in
    /// ui.perfetto.dev.
    #[arg(long, value_name = "FILE")]
    trace: Option<PathBuf>,
    /// The robots keep their flight records, as a launch's do: what recording costs a round.
    #[arg(long)]
    flight_record: bool,
    /// Configuration laid over the defaults (config/swarm.toml).
    #[arg(long)]
    config: Option<PathBuf>,
}

impl ProfileLatencyArgs {
    /// Profiles the four relays and prints the table.
    pub fn run(self) -> anyhow::Result<ExitCode> {
        let pin = self
            .pin
            .map(|p| parse_cpus(&p))
            .transpose()
            .map_err(|e| anyhow::anyhow!("--pin {e}"))?;
        let options = ProfileOptions {
            config: self.config,
            robots: self.robots,
            rounds: self.rounds,
            rate_hz: self.rate_hz,
            mode: self.mode,
            pin,
            scheduling: self.scheduling,
            out: self.out,
            budget_p99: self.budget,
            kill_at: self.kill_at,
            sweep: self.sweep,
            trace: self.trace,
            flight_record: self.flight_record,
            ..Default::default()
        };
        profile(&options)?;
        Ok(ExitCode::SUCCESS)
    }
}
