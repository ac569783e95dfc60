//! How a swarm runs: its clock, where moods come from, how robots wait and are scheduled.

use serde::{Deserialize, Serialize};

/// Writes each variant as the configuration spells it.
macro_rules! display_as_configured {
    ($ty:ty { $($variant:ident => $name:literal),+ $(,)? }) => {
        impl std::fmt::Display for $ty {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str(match self {
                    $(Self::$variant => $name,)+
                })
            }
        }
    };
}

display_as_configured!(ClockMode { Lockstep => "lockstep", Realtime => "realtime" });
display_as_configured!(MoodSource { Seeded => "seeded", Entropy => "entropy" });
display_as_configured!(WaitMode { Event => "event", Spin => "spin" });
display_as_configured!(RobotScheduling { Batch => "batch", Normal => "normal" });

/// How the world advances time.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ClockMode {
    /// Tick `t+1` starts only when every robot answered tick `t` (or its deadline passed).
    Lockstep,
    /// Ticks follow the wall clock; a late robot's last actuation is held.
    Realtime,
}

/// Where a robot's mood comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum MoodSource {
    /// The robot's seeded generator: runs are reproducible.
    Seeded,
    /// The operating system's entropy: the paper's "hardware noise".
    Entropy,
}

/// How a robot waits for its next message.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum WaitMode {
    /// Sleep on the process's wake event until a sender notifies it.
    Event,
    /// Look in a loop that yields the CPU after every empty look: lower latency, a busy core.
    Spin,
}

impl std::str::FromStr for WaitMode {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "event" => Ok(WaitMode::Event),
            "spin" => Ok(WaitMode::Spin),
            other => Err(format!("`{other}` is neither `event` nor `spin`")),
        }
    }
}

/// The Linux scheduling policy robot processes ask for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RobotScheduling {
    /// `SCHED_BATCH`: a robot woken by a message does not preempt the process running on its
    /// CPU, so a pivot tells every member before any of them runs; a member that has taken a
    /// broadcast hands the CPU on to those still to take it.
    Batch,
    /// `SCHED_OTHER`: a woken robot may preempt its sender at once (for CPUs shared with work
    /// the robots must cut in on).
    Normal,
}

impl std::str::FromStr for RobotScheduling {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "batch" => Ok(RobotScheduling::Batch),
            "normal" => Ok(RobotScheduling::Normal),
            other => Err(format!("`{other}` is neither `batch` nor `normal`")),
        }
    }
}
