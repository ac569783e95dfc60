//! `swarm replay`: a run's robots and world run again from what they recorded, and compared.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::Args;
use flight::run::{RobotReplay, flight_files, replay_file, replay_run_world};
use flight::{Ending, Verdict};
use world_engine::replay::WorldVerdict;

/// Arguments of `swarm replay`.
#[derive(Args)]
pub struct ReplayArgs {
    /// The run directory (`runs/<stamp>-<swarm>`).
    run: PathBuf,
    /// Only robot N's processes (each incarnation, restarts included).
    #[arg(long, value_name = "N")]
    robot: Option<u16>,
    /// Only the world, from its recorded answers.
    #[arg(long, conflicts_with = "robot")]
    world: bool,
}

impl ReplayArgs {
    /// Replays what was asked; exit 0 when everything is identical, 1 otherwise.
    pub fn run(self) -> anyhow::Result<ExitCode> {
        if !self.run.is_dir() {
            anyhow::bail!("{} is not a run directory", self.run.display());
        }
        let mut identical = true;
        if !self.world {
            identical &= self.replay_robots()?;
        }
        if self.robot.is_none() {
            identical &= replay_the_world(&self.run);
        }
        println!(
            "{}",
            if identical {
                "replay: identical"
            } else {
                "replay: DIFFERS (see above)"
            }
        );
        Ok(if identical {
            ExitCode::SUCCESS
        } else {
            ExitCode::FAILURE
        })
    }

    fn replay_robots(&self) -> anyhow::Result<bool> {
        let files = flight_files(&self.run)?;
        let mut identical = true;
        let mut replayed = 0;
        for path in &files {
            let r = replay_file(path);
            if self
                .robot
                .is_some_and(|n| r.header.as_ref().is_some_and(|h| h.robot != n))
            {
                continue;
            }
            replayed += 1;
            identical &= say(&r);
        }
        if replayed == 0 {
            let whose = self
                .robot
                .map_or("any robot".to_string(), |n| format!("robot {n}"));
            println!(
                "no flight record of {whose} in {}/flight (a run records them unless it was started without)",
                self.run.display()
            );
            return Ok(false);
        }
        Ok(identical)
    }
}

/// Prints what the replay of one robot process found; whether it was identical.
fn say(r: &RobotReplay) -> bool {
    let name = r
        .path
        .file_name()
        .map_or_else(String::new, |n| n.to_string_lossy().into_owned());
    let who = r.header.as_ref().map_or(name.clone(), |h| {
        let how = if h.rejoin { ", rejoined" } else { "" };
        format!("robot {} (pid {}{how}, {name})", h.robot, h.pid)
    });
    match &r.result {
        Ok(Verdict::Identical {
            calls,
            frames,
            last_tick,
            ending,
        }) => {
            let end = match ending {
                Ending::Closed => format!("stopped cleanly after tick {last_tick}"),
                Ending::Cut { torn_bytes } => format!(
                    "killed: recorded up to tick {last_tick} ({torn_bytes} bytes of a last record torn)"
                ),
            };
            println!("{who}: identical, {calls} calls, {frames} sensor frames; {end}");
            true
        }
        Ok(Verdict::Differs(d)) => {
            println!("{who}: DIFFERS at {d}");
            false
        }
        Err(e) => {
            println!("{who}: cannot replay: {}", chain(e));
            false
        }
    }
}

/// An error and its causes, on one line.
fn chain(e: &dyn std::error::Error) -> String {
    let mut text = e.to_string();
    let mut cause = e.source();
    while let Some(c) = cause {
        text.push_str(": ");
        text.push_str(&c.to_string());
        cause = c.source();
    }
    text
}

/// Prints what the replay of the world found; whether it was identical.
fn replay_the_world(run: &Path) -> bool {
    match replay_run_world(run) {
        Ok(WorldVerdict::Identical { ticks }) => {
            println!("world: identical, {ticks} ticks");
            true
        }
        Ok(WorldVerdict::Differs {
            tick,
            what,
            recorded,
            replayed,
        }) => {
            println!(
                "world: DIFFERS at tick {tick}, {what}:\n  recorded {recorded}\n  replayed {replayed}"
            );
            false
        }
        Err(e) => {
            println!("world: cannot replay: {}", chain(&e));
            false
        }
    }
}
