//! `swarm launch`: a swarm of processes in a fresh namespace, and what it did.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;
use supervisor::launch::{LaunchOptions, launch, print_launch_summary};

use super::SwarmArgs;

/// The arguments of `swarm launch`.
#[derive(Args)]
pub struct LaunchArgs {
    #[command(flatten)]
    swarm: SwarmArgs,
    /// Pace ticks to the wall clock instead of lockstep.
    #[arg(long)]
    realtime: bool,
    /// Run directory (default: runs/UNIXTIME-SWARMID).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Swarm id, the namespace (default: a fresh one).
    #[arg(long = "swarm")]
    id: Option<String>,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
    /// Restart a robot that dies, with its memory (backoff from 50 ms, doubling; given up
    /// after more than 3 deaths within 5 s).
    #[arg(long)]
    respawn: bool,
    /// Carry out the fault plan in FILE: lines such as `kill robot-2 at 12.5 s`,
    /// `stop pivot at 20 s for 3 s`, `kill random at 30 s` (at: simulated time; for: wall
    /// time). What it does goes into the recording.
    #[arg(long, value_name = "FILE")]
    faults: Option<PathBuf>,
    /// Seed of the plan's random targets.
    #[arg(long, default_value_t = 1)]
    fault_seed: u64,
    /// Where robots keep what they learn (default: RUN/state); reuse one to start robots
    /// with what an earlier run taught them.
    #[arg(long, value_name = "DIR")]
    state_dir: Option<PathBuf>,
    /// Run one host's part of a swarm that spans hosts: FILE lays out the hosts (`[[host]]`
    /// with name, address, robots, world). Needs --host and --swarm, the same id on every
    /// host; each host runs `swarm launch` with its own --host.
    #[arg(long, value_name = "FILE", requires_all = ["host", "id"])]
    hosts: Option<PathBuf>,
    /// This host's name in the --hosts layout.
    #[arg(long, requires = "hosts")]
    host: Option<String>,
    /// Run this host's processes in network namespace NS (`ip netns exec`; hosts that share
    /// one machine, as root).
    #[arg(long, value_name = "NS", requires = "hosts")]
    netns: Option<String>,
    /// The swarm's credentials, made once by `swarm credentials --hosts FILE` and copied to
    /// every host: `ca.pem`, and this host's `<host>.pem` and `<host>.key` (default: beside
    /// the layout, `hosts.toml` → `hosts.credentials`). Gateways admit only a peer that shows
    /// a certificate of the swarm's; a refused peer is logged.
    #[arg(
        long,
        value_name = "DIR",
        requires = "hosts",
        conflicts_with = "insecure"
    )]
    credentials: Option<PathBuf>,
    /// Plain TCP between the hosts' gateways, no credentials: any process that reaches a
    /// gateway's port may join (a trusted network only).
    #[arg(long, requires = "hosts")]
    insecure: bool,
}

impl LaunchArgs {
    /// Launches the swarm and exits with the code of how its run ended.
    pub fn run(self) -> anyhow::Result<ExitCode> {
        let options = LaunchOptions {
            realtime: self.realtime,
            out: self.out,
            swarm: self.id,
            quiet: self.quiet,
            respawn: self.respawn,
            faults: self.faults,
            fault_seed: self.fault_seed,
            state: self.state_dir,
            hosts: self.hosts,
            host: self.host,
            netns: self.netns,
            credentials: self.credentials,
            insecure: self.insecure,
            ..self.swarm.options()
        };
        let (out, summary) = launch(&options)?;
        print_launch_summary(&out, &summary);
        Ok(ExitCode::from(summary.end.exit_code()))
    }
}
