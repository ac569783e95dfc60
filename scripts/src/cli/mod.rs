//! The `swarm` command's verbs, one file each: the arguments of each and what it runs.

mod bench_launch;
mod chaos;
mod credentials;
mod echo;
mod export;
mod fault_bench;
mod figures;
mod hz;
mod inject;
mod launch;
mod profile_latency;
mod relay_node;
mod replay;
mod simulate;
mod top;

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Args, Parser, Subcommand};
use supervisor::launch::LaunchOptions;

use bench_launch::BenchLaunchArgs;
use chaos::ChaosArgs;
use credentials::CredentialsArgs;
use echo::EchoArgs;
use export::ExportArgs;
use fault_bench::FaultBenchArgs;
use figures::FiguresArgs;
use hz::HzArgs;
use inject::InjectArgs;
use launch::LaunchArgs;
use profile_latency::ProfileLatencyArgs;
use relay_node::RelayNodeArgs;
use replay::ReplayArgs;
use simulate::SimulateArgs;
use top::TopArgs;

/// The command line.
#[derive(Parser)]
#[command(
    version,
    about = "Tools for a swarm of CIRBA robots (Mishra, Kumar, Deb)"
)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

impl Cli {
    /// Runs the verb asked for.
    pub fn run(self) -> anyhow::Result<ExitCode> {
        match self.command {
            Command::Launch(args) => args.run(),
            Command::Inject(args) => args.run(),
            Command::FaultBench(args) => args.run(),
            Command::ProfileLatency(args) => args.run(),
            Command::RelayNode(args) => args.run(),
            Command::Simulate(args) => args.run(),
            Command::Chaos(args) => args.run(),
            Command::BenchLaunch(args) => args.run(),
            Command::Figures(args) => args.run(),
            Command::Credentials(args) => args.run(),
            Command::Replay(args) => args.run(),
            Command::Export(args) => args.run(),
            Command::Echo(args) => args.run(),
            Command::Hz(args) => args.run(),
            Command::Top(args) => args.run(),
        }
    }
}

/// What a swarm is made of, for the commands that run one.
#[derive(Args, Clone)]
pub struct SwarmArgs {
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
    /// Keep no flight records and write no run.mcap (recording.bin is still written): for a
    /// run whose speed or disk matters more than replaying it.
    #[arg(long)]
    no_flight_record: bool,
}

impl SwarmArgs {
    fn options(self) -> LaunchOptions {
        LaunchOptions {
            config: self.config,
            robots: self.robots,
            seed: self.seed,
            duration: self.duration,
            no_flight_record: self.no_flight_record,
            ..LaunchOptions::default()
        }
    }
}

#[derive(Subcommand)]
enum Command {
    /// Launch a swarm: the world and N robots as processes in a fresh namespace. Shows progress,
    /// ends everything cleanly at the end or on Ctrl-C, removes the shared-memory files, and
    /// writes summary.json, recording.bin, trajectory.png, config.toml, config/iceoryx2.toml
    /// (for iceoryx2's own tools: `cd RUN && iox2 service list`) and logs/ into the run
    /// directory. Exit codes: 0 the run went to its end (or Ctrl-C); 1 it could not start or
    /// an argument is wrong; 3 the world process died; 4 the supervisor gave up on a robot; 5 a
    /// swarm of two or more robots decided no round.
    Launch(LaunchArgs),
    /// Carry out a fault plan against a swarm already running (see launch --faults); what it
    /// does is written into the swarm's recording.
    Inject(InjectArgs),
    /// Kill random robots of a respawning real-time swarm (the pivot among them) N times, and
    /// stop some past the liveness deadline; print, as percentiles, how long the swarm took to
    /// find each, elect a new pivot and take the robot back, the rounds lost, and whether any
    /// learned record, stale file or error was left. Writes fault-bench.json and .csv.
    FaultBench(FaultBenchArgs),
    /// Profile the latency of group decisions, hop by hop, in one run: the real swarm's rounds
    /// in real time, a bare iceoryx2 relay of the same topology and message sizes (the
    /// transport floor), the same relay over iceoryx2 with the semaphore (futex) event, and
    /// over Unix domain sockets. Prints one table of p50/p90/p99/p99.9/max per leg, writes
    /// latency.csv, latency.json and latency.png.
    ProfileLatency(ProfileLatencyArgs),
    /// One member of a bare relay (run by profile-latency).
    #[command(hide = true)]
    RelayNode(RelayNodeArgs),
    /// Simulate a swarm in this one process, in lockstep: the same world and robots as a
    /// launch, with the messages handed over directly. Writes recording.bin, trajectory.png and
    /// summary.json into DIR and prints what the robots did and how well the formation held.
    Simulate(SimulateArgs),
    /// Run the deterministic swarm simulator with faults: the real robot members, world runner
    /// and journals in this process on a simulated clock, under seeded fault schedules (kills
    /// at any instant, stops, torn and flipped journals, lost, doubled and reordered messages,
    /// forged messages, impostors). Checks safety after every step and that every live robot
    /// decides again within 1 s of the last fault; a failing seed replays exactly. Exits 1
    /// when any schedule violated safety or liveness.
    Chaos(ChaosArgs),
    /// Launch a swarm several times and report the median real-time factor and each process's
    /// peak memory.
    BenchLaunch(BenchLaunchArgs),
    /// Draw the paper's Figures 2, 3 and 4 from the model: PNG, SVG and CSV of each.
    Figures(FiguresArgs),
    /// Make the credentials of a swarm that spans hosts: a certificate authority of its own
    /// and, for every host of the layout, a certificate (named for the host) and a key. Each
    /// host's gateway then admits only peers that show one, and lets each publish only as the
    /// host its certificate names. Make them once and copy them to the hosts.
    Credentials(CredentialsArgs),
    /// Replay a run: build each robot process again from its flight record (configuration,
    /// seed, incarnation and the memory it restored), hand it every recorded message and clock
    /// reading, and compare every answer with the recorded one; and run the world again from
    /// its recorded answers. Prints "identical" or the first call, tick and field that differ.
    /// Works for lockstep and real-time runs, faulted and respawned ones included. Exit codes:
    /// 0 identical; 1 a difference, or nothing to replay.
    Replay(ReplayArgs),
    /// Write a run's records as one MCAP file, RUN/run.mcap (a launch writes it at its end):
    /// one channel per service and robot, JSON with a JSON Schema each, and the swarm as a
    /// Foxglove scene (topic `scene`). Open it in Foxglove, or read it with any MCAP library.
    Export(ExportArgs),
    /// Print every sample of one service of a running swarm as a JSON line: the service, the
    /// identity that published it ("a process that holds no identity of the swarm" for a
    /// stranger), when it was taken and the message. SERVICE is a swarm service name:
    /// world/sensors/N, robot/N/actuation, group/relay/N, group/broadcast, group/heartbeat,
    /// group/stats, world/notes or world/status. Only subscribes: the swarm runs as before.
    Echo(EchoArgs),
    /// Print the rate of one service of a running swarm, a line per window: samples per
    /// second, the gaps between them, and how many came from strangers.
    Hz(HzArgs),
    /// A live view of a running swarm in the terminal: the world's progress and late ticks,
    /// the epoch and its pivot, each robot's status, role, heartbeat age, incarnation, mood,
    /// gains at its place and P_exp, the round rate and rolling p50/p99 of each hop and of the
    /// round, and faults, restarts and changes of lead as they happen. Keys: q quit, s sort,
    /// p pause. Only subscribes; leaves nothing behind when it ends.
    Top(TopArgs),
}

/// Which service of which running swarm to tap.
#[derive(Args)]
pub struct TapArgs {
    /// The service: world/sensors/N, robot/N/actuation, group/relay/N, group/broadcast,
    /// group/heartbeat, group/stats, world/notes or world/status.
    service: String,
    /// The swarm id (printed by `swarm launch` as it starts).
    #[arg(long)]
    swarm: String,
    /// Robots in the swarm.
    #[arg(long, default_value_t = 3)]
    robots: u16,
}

impl TapArgs {
    /// The service asked for, subscribed to as node `name`.
    fn attach(
        &self,
        name: &str,
    ) -> anyhow::Result<(ipc_types::names::Service, supervisor::tap::Tap)> {
        use ipc_types::names::Service;
        let service = Service::parse(&self.service, self.robots).ok_or_else(|| {
            let known: Vec<String> = Service::all(self.robots).iter().map(|s| s.name()).collect();
            anyhow::anyhow!(
                "`{}` is not a service of a swarm of {} robots (--robots); they are: {}",
                self.service,
                self.robots,
                known.join(", ")
            )
        })?;
        let ns = ipc_types::Namespace::new(&self.swarm)?;
        let tap = supervisor::tap::Tap::attach(&ns, name, service, self.robots)?;
        Ok((service, tap))
    }
}
