//! `swarm relay-node`: one member of a bare relay, run by `profile-latency`.

use std::path::PathBuf;
use std::process::ExitCode;

use benchmarks::floor::{FloorMember, WorldStart, run_member};
use clap::Args;

/// The arguments of `swarm relay-node`.
#[derive(Args)]
pub struct RelayNodeArgs {
    #[arg(long, value_enum)]
    transport: benchmarks::floor::FloorTransport,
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
    /// A world-like process (index `--members`) starts each round with a frame to every
    /// member and takes their answers.
    #[arg(long, requires_all = ["frame_bytes", "answer_bytes"])]
    world_start: bool,
    /// Bytes of the world's frame, with `--world-start`.
    #[arg(long)]
    frame_bytes: Option<usize>,
    /// Bytes of a member's answer, with `--world-start`.
    #[arg(long)]
    answer_bytes: Option<usize>,
}

impl RelayNodeArgs {
    /// Runs this member of the bare relay.
    pub fn run(self) -> anyhow::Result<ExitCode> {
        run_member(&FloorMember {
            index: self.index,
            members: self.members,
            transport: self.transport,
            mode: self.mode,
            relay_bytes: self.relay_bytes,
            broadcast_bytes: self.broadcast_bytes,
            rounds: self.rounds,
            rate_hz: self.rate,
            dir: self.dir,
            swarm: self.swarm,
            world: match (self.world_start, self.frame_bytes, self.answer_bytes) {
                (true, Some(frame_bytes), Some(answer_bytes)) => Some(WorldStart {
                    frame_bytes,
                    answer_bytes,
                }),
                _ => None,
            },
        })?;
        Ok(ExitCode::SUCCESS)
    }
}
