//! A whole run replayed: every robot process's flight record in its run directory, and the
//! world from its recording.

use std::path::{Path, PathBuf};

use world_engine::recording::{RecordingError, read_recording_until_damage};
use world_engine::replay::{WorldReplayError, WorldVerdict, replay_world};

use crate::log::{FlightError, Header, read_flight, started_of_name};
use crate::replay::{ReplayError, Verdict, replay};

/// Where a run's robots write their flight records, below its directory.
pub const FLIGHT_DIR: &str = "flight";
/// The world's recording, in a run's directory.
pub const RECORDING: &str = "recording.bin";
/// The configuration every process of a run loads, in its directory.
pub const CONFIG: &str = "config.toml";

/// One robot process's record, replayed.
#[derive(Debug)]
pub struct RobotReplay {
    /// The file.
    pub path: PathBuf,
    /// What it started from, when it could be read.
    pub header: Option<Header>,
    /// What the replay found, or why it could not be made.
    pub result: Result<Verdict, RobotReplayError>,
}

/// Why a robot's record could not be replayed.
#[derive(Debug, thiserror::Error)]
pub enum RobotReplayError {
    /// The file could not be read.
    #[error(transparent)]
    Read(#[from] FlightError),
    /// The member could not be built or driven again.
    #[error(transparent)]
    Replay(#[from] ReplayError),
}

/// Why a world could not be replayed.
#[derive(Debug, thiserror::Error)]
pub enum WorldRunReplayError {
    /// The recording could not be read.
    #[error(transparent)]
    Read(#[from] RecordingError),
    /// It could not be replayed.
    #[error(transparent)]
    Replay(#[from] WorldReplayError),
}

/// The flight records of a run, oldest process first: those of `RUN/flight/`, and of each
/// host's part (`RUN/host-*/flight/`) when the run spans hosts.
pub fn flight_files(run: &Path) -> std::io::Result<Vec<PathBuf>> {
    let mut dirs = vec![run.join(FLIGHT_DIR)];
    if let Ok(entries) = std::fs::read_dir(run) {
        for e in entries.flatten() {
            if e.file_name().to_string_lossy().starts_with("host-") {
                dirs.push(e.path().join(FLIGHT_DIR));
            }
        }
    }
    let mut files = Vec::new();
    for dir in dirs {
        let Ok(entries) = std::fs::read_dir(&dir) else {
            continue;
        };
        for e in entries {
            let path = e?.path();
            if path.extension().is_some_and(|x| x == "flight") {
                files.push(path);
            }
        }
    }
    files.sort_by_key(|p| started_of(p));
    Ok(files)
}

/// The start its name gives a flight file, for ordering; unknown names last.
fn started_of(path: &Path) -> (u64, PathBuf) {
    let started = path
        .file_name()
        .and_then(|s| s.to_str())
        .and_then(started_of_name)
        .unwrap_or(u64::MAX);
    (started, path.to_path_buf())
}

/// Replays the record at `path`.
pub fn replay_file(path: &Path) -> RobotReplay {
    let log = match read_flight(path) {
        Ok(l) => l,
        Err(e) => {
            return RobotReplay {
                path: path.to_path_buf(),
                header: None,
                result: Err(e.into()),
            };
        }
    };
    RobotReplay {
        path: path.to_path_buf(),
        result: replay(&log).map_err(Into::into),
        header: Some(log.header),
    }
}

/// Replays the world of the run at `run` from its recording (up to a torn end, if its world
/// was killed).
pub fn replay_run_world(run: &Path) -> Result<WorldVerdict, WorldRunReplayError> {
    let (records, _torn) = read_recording_until_damage(&run.join(RECORDING))?;
    Ok(replay_world(&records)?)
}
