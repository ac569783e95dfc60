//! The directory a run writes into, spelled once: what each file is called, and the swarm
//! that a run directory describes.

use std::path::{Path, PathBuf};

use anyhow::Context;
use swarm_config::SwarmConfig;
use world_engine::stats::WorldReport;

use crate::supervise::SwarmSpec;

/// A run's directory: `config.toml`, `recording.bin`, `run.mcap`, `world-report.json`,
/// `summary.json`, `trajectory.png`, `logs/`, `flight/` and `state/`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RunDir {
    root: PathBuf,
}

impl RunDir {
    /// The run directory at `root` (made by [`RunDir::prepare`]).
    pub fn at(root: impl Into<PathBuf>) -> Self {
        Self { root: root.into() }
    }

    /// The directory itself.
    pub fn path(&self) -> &Path {
        &self.root
    }

    /// The configuration every process of the run loads.
    pub fn config(&self) -> PathBuf {
        self.root.join(flight::run::CONFIG)
    }

    /// The world's recording.
    pub fn recording(&self) -> PathBuf {
        self.root.join(flight::run::RECORDING)
    }

    /// The robots' flight records, one file per robot process.
    pub fn flights(&self) -> PathBuf {
        self.root.join(flight::run::FLIGHT_DIR)
    }

    /// The world's closing report.
    pub fn world_report(&self) -> PathBuf {
        self.root.join("world-report.json")
    }

    /// The world's closing report, or `None` when it wrote none or it does not parse (a world
    /// that died writes none).
    pub fn read_world_report(&self) -> Option<WorldReport> {
        let text = std::fs::read_to_string(self.world_report()).ok()?;
        serde_json::from_str(&text).ok()
    }

    /// What the launch made of the run.
    pub fn summary(&self) -> PathBuf {
        self.root.join("summary.json")
    }

    /// The swarm's iceoryx2 configuration, where iceoryx2's own tools look for it when run in
    /// the run directory (`cd RUN && iox2 service list`).
    pub fn iceoryx2_config(&self) -> PathBuf {
        self.root.join("config").join("iceoryx2.toml")
    }

    /// The picture of the robots' paths.
    pub fn trajectory(&self) -> PathBuf {
        self.root.join("trajectory.png")
    }

    /// The directory of the processes' logs.
    pub fn logs(&self) -> PathBuf {
        self.root.join("logs")
    }

    /// One process's log (`world`, `robot-2`).
    pub fn log_of(&self, process: &str) -> PathBuf {
        self.logs().join(format!("{process}.log"))
    }

    /// Where the robots keep what they learn, unless the run is given another place.
    pub fn state(&self) -> PathBuf {
        self.root.join("state")
    }

    /// Makes the directory and its `logs/`, and writes `config` into it.
    pub fn prepare(&self, config: &SwarmConfig) -> anyhow::Result<()> {
        let logs = self.logs();
        std::fs::create_dir_all(&logs).with_context(|| format!("creating {}", logs.display()))?;
        let path = self.config();
        std::fs::write(&path, config.to_toml())
            .with_context(|| format!("writing {}", path.display()))
    }

    /// The swarm `swarm` of `robots` robots running into this directory: its configuration,
    /// recording, report and logs here, its robots' memory in `state`.
    pub fn spec(&self, swarm: &str, robots: u16, state: Option<PathBuf>) -> SwarmSpec {
        SwarmSpec {
            swarm: swarm.to_string(),
            config: self.config(),
            robots,
            record: Some(self.recording()),
            flights: Some(self.flights()),
            report: Some(self.world_report()),
            logs: Some(self.logs()),
            startup_timeout: 30.0,
            env: Vec::new(),
            state,
            host: None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_run_directory_holds_what_the_swarm_writes() {
        let dir = std::env::temp_dir().join(format!("cirba-run-dir-{}", std::process::id()));
        let run = RunDir::at(&dir);
        run.prepare(&SwarmConfig::default()).expect("prepared");
        let spec = run.spec("s1", 3, Some(run.state()));
        assert_eq!(spec.config, dir.join("config.toml"));
        assert!(spec.config.is_file() && run.logs().is_dir());
        assert_eq!(spec.record, Some(dir.join("recording.bin")));
        assert_eq!(spec.report, Some(dir.join("world-report.json")));
        assert_eq!(spec.logs, Some(dir.join("logs")));
        assert_eq!(spec.state, Some(dir.join("state")));
        assert_eq!(run.log_of("robot-2"), dir.join("logs/robot-2.log"));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
