//! `swarm`: the command-line front of the CIRBA swarm tools.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Args, Parser, Subcommand};
use swarm_tools::launch::{
    LaunchOptions, bench_launch, launch, print_launch_summary, resolve_config,
};
use swarm_tools::paper::figures_command;
use swarm_tools::sim::simulate_command;

#[derive(Parser)]
#[command(
    version,
    about = "Tools for a swarm of CIRBA robots (Mishra, Kumar, Deb)"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

/// What a swarm is made of, for the commands that run one.
#[derive(Args, Clone)]
struct SwarmArgs {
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
}

impl SwarmArgs {
    fn options(self) -> LaunchOptions {
        LaunchOptions {
            config: self.config,
            robots: self.robots,
            seed: self.seed,
            duration: self.duration,
            ..LaunchOptions::default()
        }
    }
}

#[derive(Subcommand)]
enum Command {
    /// Launch a swarm: the world and N robots as processes in a fresh namespace. Shows progress,
    /// ends everything cleanly at the end or on Ctrl-C, removes the shared-memory files, and
    /// writes summary.json, recording.bin, trajectory.png, config.toml and logs/ into the run
    /// directory. Exit codes: 0 the run went to its end (or Ctrl-C); 1 it could not start or
    /// an argument is wrong; 3 the world process died; 4 the supervisor gave up on a robot; 5 a
    /// swarm of two or more robots decided no round.
    Launch {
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
    },
    /// Carry out a fault plan against a swarm already running (see launch --faults); what it
    /// does is written into the swarm's recording.
    Inject {
        /// The swarm id.
        #[arg(long)]
        swarm: String,
        /// Robots in the swarm.
        #[arg(long, default_value_t = 3)]
        robots: u16,
        /// The fault plan.
        #[arg(long, value_name = "FILE")]
        plan: PathBuf,
        /// Seed of the plan's random targets.
        #[arg(long, default_value_t = 1)]
        fault_seed: u64,
    },
    /// Kill random robots of a respawning real-time swarm (the pivot among them) N times, and
    /// stop some past the liveness deadline; print, as percentiles, how long the swarm took to
    /// find each, elect a new pivot and take the robot back, the rounds lost, and whether any
    /// learned record, stale file or error was left. Writes fault-bench.json and .csv.
    FaultBench {
        /// Robots killed with SIGKILL (the supervisor restarts them).
        #[arg(long, default_value_t = 200)]
        kills: usize,
        /// Robots stopped with SIGSTOP for twice the liveness deadline, then resumed.
        #[arg(long, default_value_t = 20)]
        stops: usize,
        /// Robots in the swarm.
        #[arg(long, default_value_t = 3)]
        robots: u16,
        /// Seed of the swarm and of the choice of targets.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Configuration laid over the defaults (config/swarm.toml).
        #[arg(long)]
        config: Option<PathBuf>,
        /// Run directory.
        #[arg(long, default_value = "runs/fault-bench")]
        out: PathBuf,
        /// Exit non-zero when a target is missed.
        #[arg(long)]
        strict: bool,
    },
    /// Profile the latency of group decisions, hop by hop, in one run: the real swarm's rounds
    /// in real time, a bare iceoryx2 relay of the same topology and message sizes (the
    /// transport floor), the same relay over iceoryx2 with the semaphore (futex) event, and
    /// over Unix domain sockets. Prints one table of p50/p90/p99/p99.9/max per leg, writes
    /// latency.csv, latency.json and latency.png.
    ProfileLatency {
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
        #[arg(long, value_parser = swarm_tools::profile::parse_budget)]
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
        /// Configuration laid over the defaults (config/swarm.toml).
        #[arg(long)]
        config: Option<PathBuf>,
    },
    /// One member of a bare relay (run by profile-latency).
    #[command(hide = true)]
    RelayNode {
        #[arg(long, value_enum)]
        transport: swarm_tools::floor::FloorTransport,
        #[arg(long, value_parser = clap::value_parser!(swarm_config::WaitMode))]
        mode: swarm_config::WaitMode,
        #[arg(long)]
        index: usize,
        #[arg(long)]
        members: usize,
        #[arg(long)]
        relay_bytes: usize,
        #[arg(long)]
        broadcast_bytes: usize,
        #[arg(long)]
        rounds: u64,
        #[arg(long)]
        rate: f64,
        #[arg(long)]
        dir: PathBuf,
        #[arg(long)]
        swarm: String,
    },
    /// Simulate a swarm in this one process, in lockstep: the same world and robots as a
    /// launch, with the messages handed over directly. Writes recording.bin, trajectory.png and
    /// summary.json into DIR and prints what the robots did and how well the formation held.
    Simulate {
        #[command(flatten)]
        swarm: SwarmArgs,
        /// Output directory.
        #[arg(long, default_value = "runs/simulated")]
        out: PathBuf,
        /// Seconds after which the formation counts as settled, for the slot statistics.
        #[arg(long, default_value_t = 20.0)]
        settle: f64,
    },
    /// Run the deterministic swarm simulator with faults: the real robot members, world runner
    /// and journals in this process on a simulated clock, under seeded fault schedules (kills
    /// at any instant, stops, torn and flipped journals, lost, doubled and reordered messages,
    /// forged messages, impostors). Checks safety after every step and that every live robot
    /// decides again within 1 s of the last fault; a failing seed replays exactly.
    Chaos {
        /// Schedules to run (default: 1000, or as many as fit in --seconds).
        #[arg(long)]
        schedules: Option<u64>,
        /// Wall seconds to run for, at most.
        #[arg(long, value_name = "SECONDS")]
        seconds: Option<f64>,
        /// The first seed; the schedules run are seeds from it on.
        #[arg(long, default_value_t = 0)]
        from: u64,
        /// Threads, each running whole schedules (default: one per CPU).
        #[arg(long)]
        threads: Option<usize>,
        /// Replay one seed: its schedule, what happened and its verdict.
        #[arg(long, value_name = "SEED")]
        replay: Option<u64>,
        /// With --replay: print every event of the run.
        #[arg(long)]
        trace: bool,
        /// Write chaos.json, what the schedules showed, into DIR.
        #[arg(long, value_name = "DIR")]
        out: Option<PathBuf>,
        /// No progress line.
        #[arg(long)]
        quiet: bool,
    },
    /// Launch a swarm several times and report the median real-time factor and each process's
    /// peak memory.
    BenchLaunch {
        #[command(flatten)]
        swarm: SwarmArgs,
        /// Launches to make.
        #[arg(long, default_value_t = 5)]
        runs: u32,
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
        Ok(code) => code,
        Err(e) => {
            // one line, whatever RUST_BACKTRACE says
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn run(cli: Cli) -> anyhow::Result<ExitCode> {
    match cli.command {
        Command::Launch {
            swarm,
            realtime,
            out,
            id,
            quiet,
            respawn,
            faults,
            fault_seed,
            state_dir,
        } => {
            let options = LaunchOptions {
                realtime,
                out,
                swarm: id,
                quiet,
                respawn,
                faults,
                fault_seed,
                state: state_dir,
                ..swarm.options()
            };
            let (out, summary) = launch(&options)?;
            print_launch_summary(&out, &summary);
            Ok(ExitCode::from(summary.end.exit_code()))
        }
        command => run_tool(command).map(|()| ExitCode::SUCCESS),
    }
}

fn run_tool(command: Command) -> anyhow::Result<()> {
    match command {
        Command::Launch { .. } => Ok(()),
        Command::Inject {
            swarm,
            robots,
            plan,
            fault_seed,
        } => swarm_tools::faults::inject_command(&swarm, robots, &plan, fault_seed),
        Command::FaultBench {
            kills,
            stops,
            robots,
            seed,
            config,
            out,
            strict,
        } => {
            let options = swarm_tools::fault_bench::FaultBenchOptions {
                config,
                robots,
                kills,
                stops,
                seed,
                out,
                ..Default::default()
            };
            let report = swarm_tools::fault_bench::fault_bench(&options)?;
            let missed: Vec<String> = report
                .targets()
                .into_iter()
                .filter(|t| !t.met)
                .map(|t| t.what)
                .collect();
            if strict && !missed.is_empty() {
                anyhow::bail!("targets missed: {}", missed.join(", "));
            }
            Ok(())
        }
        Command::ProfileLatency {
            robots,
            rounds,
            rate_hz,
            mode,
            pin,
            scheduling,
            out,
            budget,
            kill_at,
            sweep,
            trace,
            config,
        } => {
            let pin = pin
                .map(|p| swarm_tools::profile::parse_cpus(&p))
                .transpose()
                .map_err(|e| anyhow::anyhow!("--pin {e}"))?;
            let options = swarm_tools::profile::ProfileOptions {
                config,
                robots,
                rounds,
                rate_hz,
                mode,
                pin,
                scheduling,
                out,
                budget_p99: budget,
                kill_at,
                sweep,
                trace,
                ..Default::default()
            };
            swarm_tools::profile::profile(&options).map(|_| ())
        }
        Command::RelayNode {
            transport,
            mode,
            index,
            members,
            relay_bytes,
            broadcast_bytes,
            rounds,
            rate,
            dir,
            swarm,
        } => swarm_tools::floor::run_member(&swarm_tools::floor::FloorMember {
            index,
            members,
            transport,
            mode,
            relay_bytes,
            broadcast_bytes,
            rounds,
            rate_hz: rate,
            dir,
            swarm,
        }),
        Command::Simulate { swarm, out, settle } => {
            let config = resolve_config(&swarm.options())?;
            simulate_command(&config, &out, settle)
        }
        Command::BenchLaunch { swarm, runs, out } => bench_launch(&swarm.options(), runs, &out),
        Command::Chaos {
            schedules,
            seconds,
            from,
            threads,
            replay,
            trace,
            out,
            quiet,
        } => {
            let options = swarm_tools::chaos::ChaosOptions {
                from,
                schedules: schedules.or(seconds.is_none().then_some(1000)),
                seconds,
                threads: threads
                    .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, usize::from)),
                replay,
                trace,
                quiet,
            };
            swarm_tools::chaos::chaos_command(&options, out.as_deref())
        }
        Command::Figures {
            seed,
            out,
            config,
            from_run,
        } => figures_command(seed, out, config, from_run),
    }
}
