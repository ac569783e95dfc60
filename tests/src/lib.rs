//! The harness of the end-to-end tests: the workspace's programs, a directory per test, and
//! swarms of real processes that each live in a namespace of their own and are ended, with
//! their shared-memory files, when the test ends, also when it fails.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use ipc_types::Namespace;
use ipc_types::messages::{
    ActuationFrame, GroupBroadcast, Heartbeat, RelayFrame, SensorFrame, WorldStatus,
};
use ipc_types::services::{self, Receiver, Sender};
use supervisor::run_dir::RunDir;
use supervisor::supervise::{Ending, Programs, RunningSwarm, SwarmSpec};
use swarm_config::SwarmConfig;
use world_engine::recording::{Record, read_recording};

pub mod hosts;

/// The directory the workspace's programs are built into (`target/debug` for `cargo test`).
pub fn bin_dir() -> anyhow::Result<PathBuf> {
    let exe = std::env::current_exe().context("locating the test executable")?;
    let deps = exe.parent().context("test executable has no directory")?;
    let dir = if deps.ends_with("deps") {
        deps.parent().context("deps has no parent")?
    } else {
        deps
    };
    Ok(dir.to_path_buf())
}

/// A command for the workspace program `name`, with a clear error when it has not been built.
pub fn program(name: &str) -> anyhow::Result<Command> {
    let path = bin_dir()?.join(name);
    if !path.is_file() {
        bail!(
            "{} is missing: build the programs first (scripts/test.sh does, or `cargo build --workspace --bins`)",
            path.display()
        );
    }
    Ok(Command::new(path))
}

/// Robot `n` of a test's swarm (a test names only robots its swarm has).
pub fn robot_id(n: u16) -> formation::RobotId {
    formation::RobotId::new(n).expect("a robot id of the test's swarm")
}

static COUNTER: AtomicU32 = AtomicU32::new(0);

/// A swarm id no other test of this run uses: `tag` (up to 6 characters) and a number.
pub fn unique_swarm_id(tag: &str) -> String {
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    let tag: String = tag
        .chars()
        .filter(|c| c.is_ascii_lowercase() || c.is_ascii_digit())
        .take(6)
        .collect();
    format!("{tag}-{:x}", (std::process::id() % 0xf_ffff) * 64 + n % 64)
}

/// A fresh, empty directory for one test, removed when dropped (also when the test fails).
pub struct Scratch {
    path: PathBuf,
}

impl Scratch {
    /// A new directory under the system's temporary directory, named after `tag`.
    pub fn new(tag: &str) -> anyhow::Result<Self> {
        let n = COUNTER.fetch_add(1, Ordering::Relaxed);
        let path = std::env::temp_dir().join(format!("cirba-{tag}-{}-{n}", std::process::id()));
        if path.exists() {
            std::fs::remove_dir_all(&path)
                .with_context(|| format!("clearing {}", path.display()))?;
        }
        std::fs::create_dir_all(&path).with_context(|| format!("creating {}", path.display()))?;
        Ok(Self { path })
    }

    /// The directory.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.path);
    }
}

/// A swarm of real processes for one test.
///
/// Its configuration is the defaults with a TOML overlay; its recording, report and logs go
/// into a scratch directory. Dropping it ends every process and removes the namespace's files.
pub struct TestSwarm {
    // declared first, so it is dropped (processes ended) before the directory goes
    running: RunningSwarm,
    config: SwarmConfig,
    dir: Scratch,
}

impl TestSwarm {
    /// Starts a world and every robot of `overlay` (TOML laid over the defaults); the robots
    /// keep what they learn in [`TestSwarm::state_dir`].
    pub fn start(tag: &str, overlay: &str) -> anyhow::Result<Self> {
        Self::start_with(tag, overlay, true, None)
    }

    /// Starts only the world; start robots with `running().start_robot(id)`.
    pub fn start_world(tag: &str, overlay: &str) -> anyhow::Result<Self> {
        Self::start_with(tag, overlay, false, None)
    }

    /// Starts a world and every robot, the robots keeping what they learn in `state` (from
    /// an earlier swarm, say).
    pub fn start_in_state(tag: &str, overlay: &str, state: &Path) -> anyhow::Result<Self> {
        Self::start_with(tag, overlay, true, Some(state.to_path_buf()))
    }

    fn start_with(
        tag: &str,
        overlay: &str,
        robots: bool,
        state: Option<PathBuf>,
    ) -> anyhow::Result<Self> {
        let config = SwarmConfig::from_toml(overlay, "the test's configuration")?;
        let dir = Scratch::new(tag)?;
        let run = RunDir::at(dir.path());
        run.prepare(&config)?;
        let state = state.unwrap_or_else(|| run.state());
        let spec = SwarmSpec {
            env: vec![("RUST_LOG".to_string(), "info".to_string())],
            ..run.spec(&unique_swarm_id(tag), config.swarm.robots, Some(state))
        };
        let programs = Programs::in_dir(&bin_dir()?)?;
        let running = if robots {
            RunningSwarm::launch(programs, spec)?
        } else {
            RunningSwarm::launch_world(programs, spec)?
        };
        Ok(Self {
            running,
            config,
            dir,
        })
    }

    /// The processes.
    pub fn running(&mut self) -> &mut RunningSwarm {
        &mut self.running
    }

    /// The configuration every process loaded.
    pub fn config(&self) -> &SwarmConfig {
        &self.config
    }

    /// The namespace.
    pub fn namespace(&self) -> &Namespace {
        self.running.namespace()
    }

    /// The scratch directory (recording, report, logs).
    pub fn dir(&self) -> &Path {
        self.dir.path()
    }

    /// Where the robots keep what they learn.
    pub fn state_dir(&self) -> PathBuf {
        self.running
            .spec()
            .state
            .clone()
            .unwrap_or_else(|| RunDir::at(self.dir.path()).state())
    }

    /// The log of `process` (`world`, `robot-2`), for failure messages.
    pub fn log(&self, process: &str) -> String {
        std::fs::read_to_string(RunDir::at(self.dir.path()).log_of(process))
            .unwrap_or_else(|e| format!("(no log: {e})"))
    }

    /// Every log, for failure messages.
    pub fn logs(&self) -> String {
        let mut out = format!("--- world\n{}", self.log("world"));
        for id in 1..=self.config.swarm.robots {
            out.push_str(&format!(
                "--- robot-{id}\n{}",
                self.log(&format!("robot-{id}"))
            ));
        }
        out
    }

    /// Waits up to `timeout` for the world to end its run by itself.
    pub fn wait_world(&mut self, timeout: Duration) -> anyhow::Result<()> {
        match self.running.wait_world(timeout) {
            Some(status) if status.success() => Ok(()),
            Some(status) => bail!("the world failed ({status}):\n{}", self.logs()),
            None => bail!(
                "the world did not finish within {timeout:?}:\n{}",
                self.logs()
            ),
        }
    }

    /// An observer of the world's progress.
    pub fn observer(&self) -> anyhow::Result<Observer> {
        Observer::new(self.namespace(), self.config.swarm.robots)
    }

    /// The recording, once the world has ended.
    pub fn recording(&self) -> anyhow::Result<Vec<Record>> {
        Ok(read_recording(&RunDir::at(self.dir.path()).recording())?)
    }

    /// The recording's bytes.
    pub fn recording_bytes(&self) -> anyhow::Result<Vec<u8>> {
        Ok(std::fs::read(RunDir::at(self.dir.path()).recording())?)
    }

    /// Ends every process (SIGTERM, SIGKILL after `grace`) and removes the namespace's files.
    pub fn finish(&mut self, grace: Duration) -> anyhow::Result<Vec<Ending>> {
        let endings = self.running.shutdown(grace);
        self.running.namespace().remove_files()?;
        Ok(endings)
    }
}

/// Reads a swarm's namespace as an observer: the world's status, the pivot's broadcasts, the
/// robots' heartbeats; and can send any message as a foreign process would (it holds no
/// identity of the swarm).
pub struct Observer {
    // the ports must go before their node
    status: Receiver<WorldStatus>,
    broadcasts: Receiver<GroupBroadcast>,
    heartbeats: Receiver<Heartbeat>,
    // kept for the observer's life: a sample whose publisher is gone before the subscriber
    // connected to it is lost
    relay_out: std::collections::HashMap<u16, Sender<RelayFrame>>,
    broadcast_out: Option<Sender<GroupBroadcast>>,
    heartbeat_out: Option<Sender<Heartbeat>>,
    frame_out: std::collections::HashMap<u16, Sender<SensorFrame>>,
    actuation_out: std::collections::HashMap<u16, Sender<ActuationFrame>>,
    last: Option<WorldStatus>,
    tap: supervisor::observer::Observer,
}

impl Observer {
    /// An observer of swarm `ns` of `robots` robots, started by someone else (a launch).
    pub fn attach(ns: &Namespace, robots: u16) -> anyhow::Result<Self> {
        Self::new(ns, robots)
    }

    fn new(ns: &Namespace, robots: u16) -> anyhow::Result<Self> {
        let name = format!("observer-test-{}", COUNTER.fetch_add(1, Ordering::Relaxed));
        let tap = supervisor::observer::Observer::attach(ns, &name, robots)?;
        Ok(Self {
            status: tap.world_status()?,
            broadcasts: tap.broadcasts()?,
            heartbeats: tap.heartbeats()?,
            relay_out: std::collections::HashMap::new(),
            broadcast_out: None,
            heartbeat_out: None,
            frame_out: std::collections::HashMap::new(),
            actuation_out: std::collections::HashMap::new(),
            last: None,
            tap,
        })
    }

    /// The broadcasts that arrived since the last call (a subscriber keeps only the newest
    /// few) from the robot each names as its pivot: not those a foreign process forged.
    pub fn broadcasts(&mut self) -> Vec<GroupBroadcast> {
        self.tap.take(&self.broadcasts)
    }

    /// Publishes `hb` on the heartbeat service, as a foreign process would.
    pub fn send_heartbeat(&mut self, hb: Heartbeat) -> anyhow::Result<()> {
        if self.heartbeat_out.is_none() {
            let sender =
                services::sender(&services::heartbeat(self.tap.node(), self.tap.limits())?)?;
            self.heartbeat_out = Some(sender);
        }
        if let Some(sender) = &self.heartbeat_out {
            sender.send_copy(hb)?;
        }
        Ok(())
    }

    /// Publishes `frame` on robot `to`'s sensor service and wakes it, as the world would.
    pub fn send_frame(&mut self, to: u16, frame: SensorFrame) -> anyhow::Result<()> {
        if !self.frame_out.contains_key(&to) {
            let sender =
                services::sender(&services::sensors(self.tap.node(), self.tap.limits(), to)?)?;
            self.frame_out.insert(to, sender);
        }
        if let Some(sender) = self.frame_out.get(&to) {
            sender.send_copy(frame)?;
        }
        self.wake(to)
    }

    /// Publishes `answer` on robot `robot`'s actuation service, as that robot would.
    pub fn send_actuation(&mut self, robot: u16, answer: ActuationFrame) -> anyhow::Result<()> {
        if !self.actuation_out.contains_key(&robot) {
            let sender = services::sender(&services::actuation(
                self.tap.node(),
                self.tap.limits(),
                robot,
            )?)?;
            self.actuation_out.insert(robot, sender);
        }
        if let Some(sender) = self.actuation_out.get(&robot) {
            sender.send_copy(answer)?;
        }
        Ok(())
    }

    /// The heartbeats that arrived since the last call, from the robots they name.
    pub fn heartbeats(&mut self) -> Vec<Heartbeat> {
        self.tap.take(&self.heartbeats)
    }

    /// Sends `frame` on robot `to`'s relay service and wakes it, as its predecessor would.
    pub fn send_relay(&mut self, to: u16, frame: RelayFrame) -> anyhow::Result<()> {
        if !self.relay_out.contains_key(&to) {
            let sender =
                services::sender(&services::relay(self.tap.node(), self.tap.limits(), to)?)?;
            self.relay_out.insert(to, sender);
        }
        if let Some(sender) = self.relay_out.get(&to) {
            sender.send_copy(frame)?;
        }
        self.wake(to)
    }

    /// Broadcasts `frame` to the group and wakes every robot, as a pivot would.
    pub fn send_broadcast(&mut self, frame: GroupBroadcast, robots: u16) -> anyhow::Result<()> {
        if self.broadcast_out.is_none() {
            let sender =
                services::sender(&services::broadcast(self.tap.node(), self.tap.limits())?)?;
            self.broadcast_out = Some(sender);
        }
        if let Some(sender) = &self.broadcast_out {
            sender.send_copy(frame)?;
        }
        for id in 1..=robots {
            self.wake(id)?;
        }
        Ok(())
    }

    fn wake(&self, robot: u16) -> anyhow::Result<()> {
        let service = services::wake(
            self.tap.node(),
            self.tap.limits(),
            &ipc_types::robot_process(robot),
        )?;
        let _ = services::notifier(&service)?.notify();
        Ok(())
    }

    /// The newest status seen.
    pub fn latest(&mut self) -> Option<WorldStatus> {
        let seen = self.tap.take(&self.status);
        if let Some(s) = seen.last() {
            self.last = Some(*s);
        }
        self.last
    }

    /// Waits until the world has reached `tick`, up to `timeout`.
    pub fn wait_for_tick(&mut self, tick: u64, timeout: Duration) -> anyhow::Result<WorldStatus> {
        let until = Instant::now() + timeout;
        loop {
            if let Some(s) = self.latest()
                && s.tick >= tick
            {
                return Ok(s);
            }
            if Instant::now() >= until {
                bail!(
                    "the world did not reach tick {tick} within {timeout:?} (last: {:?})",
                    self.last
                );
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }
}

/// Whether process `pid` still exists.
pub fn process_exists(pid: u32) -> bool {
    Path::new(&format!("/proc/{pid}")).exists()
}

/// A child process killed (SIGKILL) and reaped when dropped, also when a test fails.
pub struct KilledOnDrop(pub std::process::Child);

impl Drop for KilledOnDrop {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// The process id a swarm's process lock `name` names, once it is written.
pub fn lock_holder(ns: &Namespace, name: &str) -> Option<u32> {
    let text = std::fs::read_to_string(ns.lock_path(name)).ok()?;
    ipc_types::parse_holding(&text).map(|(pid, _)| pid)
}

/// The `--name value` pairs of a fixture program's command line.
pub fn parse_flags(
    args: impl Iterator<Item = String>,
) -> Result<std::collections::HashMap<String, String>, String> {
    let mut flags = std::collections::HashMap::new();
    let mut it = args;
    while let Some(flag) = it.next() {
        let (Some(name), Some(value)) = (flag.strip_prefix("--"), it.next()) else {
            return Err(format!("`{flag}` is not `--name value`"));
        };
        flags.insert(name.to_string(), value);
    }
    Ok(flags)
}

/// Whether broadcast `b` is a decision over exactly `roster` (ascending), every member of it
/// counted.
pub fn decides_over(b: &ipc_types::messages::GroupBroadcast, roster: &[u16]) -> bool {
    let mut members = b.roster_in_use().to_vec();
    members.sort_unstable();
    b.kind == 0 && members == roster && usize::from(b.count) == roster.len()
}

/// The Zenoh configuration of a fixture peer (a foreign host, a ping-pong end) from its flags:
/// peer mode, no scouting, `--listen ENDPOINT` (`listen`) or `--connect ENDPOINT`, and TLS from
/// `--ca`, `--cert` and `--key` when given (mutual, with a certificate).
pub fn fixture_peer(
    args: &std::collections::HashMap<String, String>,
    listen: bool,
) -> Result<zenoh::Config, String> {
    let (key, flag) = match listen {
        true => ("listen/endpoints", "listen"),
        false => ("connect/endpoints", "connect"),
    };
    let endpoint = args.get(flag).ok_or(format!("--{flag} ENDPOINT"))?;
    let mut set = vec![
        ("mode".to_string(), "\"peer\"".to_string()),
        (key.to_string(), format!("[\"{endpoint}\"]")),
        (
            "scouting/multicast/enabled".to_string(),
            "false".to_string(),
        ),
    ];
    if !listen {
        set.push(("listen/endpoints".to_string(), "[]".to_string()));
    }
    let side = if listen { "listen" } else { "connect" };
    for (arg, name) in [
        ("cert", format!("{side}_certificate")),
        ("key", format!("{side}_private_key")),
        ("ca", "root_ca_certificate".to_string()),
    ] {
        if let Some(file) = args.get(arg) {
            set.push((format!("transport/link/tls/{name}"), format!("\"{file}\"")));
        }
    }
    if args.contains_key("cert") {
        set.push((
            "transport/link/tls/enable_mtls".to_string(),
            "true".to_string(),
        ));
    }
    let mut c = zenoh::Config::default();
    for (key, value) in set {
        c.insert_json5(&key, &value)
            .map_err(|e| format!("{key}: {e}"))?;
    }
    Ok(c)
}
