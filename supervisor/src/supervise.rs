//! Starting, signalling and ending the processes of one swarm, and removing what they leave in
//! shared memory. The launcher and the multi-process tests both stand on this.

use std::fs::File;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use formation::RobotId;
use iceoryx2::node::Node;
use ipc_types::process::EXIT_WITH_PARENT_ENV;
use ipc_types::services::ServiceLimits;
use ipc_types::{
    GATEWAY_JOINED_NODE, IpcError, Namespace, ServiceKeeper, Transport, host_namespace_id,
    robot_process,
};
use nix::sys::signal::{Signal, kill};
use nix::unistd::Pid;

/// Why a swarm could not be started or ended.
#[derive(Debug, thiserror::Error)]
pub enum SuperviseError {
    /// A program is not where it should be.
    #[error(
        "{0} is missing: build the workspace's programs first (cargo build --workspace --bins)"
    )]
    MissingProgram(PathBuf),
    /// A process could not be started.
    #[error("cannot start {what}: {cause}")]
    Spawn {
        /// Which process.
        what: String,
        /// What the OS said.
        cause: std::io::Error,
    },
    /// A log file could not be created.
    #[error("cannot create log {path}: {cause}")]
    Log {
        /// The file.
        path: PathBuf,
        /// What the OS said.
        cause: std::io::Error,
    },
    /// The namespace failed.
    #[error(transparent)]
    Ipc(#[from] IpcError),
    /// This host's gateway ended before it met the other hosts.
    #[error("the gateway ended before it met the other hosts ({0}): its log says why")]
    GatewayEnded(String),
    /// This host's gateway did not meet every other host's in time.
    #[error(
        "the gateway did not meet every other host within {0:?}: are their gateways up, and reachable?"
    )]
    NotJoined(Duration),
    /// A robot that is still running was asked to start.
    #[error("{0} is still running")]
    RobotRunning(RobotId),
    /// A robot id outside the swarm.
    #[error("robot {id} is not in this swarm of {robots}")]
    NoSuchRobot {
        /// The id.
        id: u16,
        /// The swarm's size.
        robots: u16,
    },
}

/// The exit code of a robot that refused the memory kept in its state directory.
pub const REFUSED_STATE_EXIT: i32 = 3;

/// Where the swarm's programs are.
#[derive(Debug, Clone)]
pub struct Programs {
    /// `world-proc`.
    pub world: PathBuf,
    /// `robot-proc`.
    pub robot: PathBuf,
    /// `swarm-gateway`, when it was built: only a swarm that spans hosts needs it.
    pub gateway: Option<PathBuf>,
}

impl Programs {
    /// The programs in `dir` (a cargo target directory such as `target/release`).
    pub fn in_dir(dir: &Path) -> Result<Self, SuperviseError> {
        let find = |name: &str| {
            let p = dir.join(name);
            if p.is_file() {
                Ok(p)
            } else {
                Err(SuperviseError::MissingProgram(p))
            }
        };
        Ok(Self {
            world: find("world-proc")?,
            robot: find("robot-proc")?,
            gateway: find("swarm-gateway").ok(),
        })
    }

    /// The programs built beside the running executable.
    pub fn beside_this_program() -> Result<Self, SuperviseError> {
        let exe = std::env::current_exe().map_err(|cause| SuperviseError::Spawn {
            what: "(locating this program)".to_string(),
            cause,
        })?;
        let mut dir = exe.parent().map(Path::to_path_buf).unwrap_or_default();
        // test executables live one level down, in deps/
        if dir.ends_with("deps") {
            dir.pop();
        }
        Self::in_dir(&dir)
    }

    /// The programs in `dir` when given, else those beside the running executable.
    pub fn in_dir_or_beside(dir: Option<&Path>) -> Result<Self, SuperviseError> {
        match dir {
            Some(dir) => Self::in_dir(dir),
            None => Self::beside_this_program(),
        }
    }
}

/// What to start.
#[derive(Debug, Clone)]
pub struct SwarmSpec {
    /// The swarm id, its namespace.
    pub swarm: String,
    /// The configuration file every process loads.
    pub config: PathBuf,
    /// Robots, ids `1..=robots`.
    pub robots: u16,
    /// Where the world writes its recording.
    pub record: Option<PathBuf>,
    /// Where each robot writes its flight record; `None` writes none.
    pub flights: Option<PathBuf>,
    /// Where the world writes its closing report (JSON).
    pub report: Option<PathBuf>,
    /// Directory of the per-process logs; `None` discards them.
    pub logs: Option<PathBuf>,
    /// Seconds the world waits for every robot before tick 0.
    pub startup_timeout: f64,
    /// Extra environment for every process (`RUST_LOG`, say).
    pub env: Vec<(String, String)>,
    /// Where robots keep what they learn; `None` keeps nothing.
    pub state: Option<PathBuf>,
    /// This host's part, when the swarm spans hosts; `None`: every process runs here.
    pub host: Option<HostPart>,
}

impl SwarmSpec {
    /// The namespace of this host's processes: the swarm's, or on a host of a swarm that
    /// spans hosts, the host's own.
    pub fn namespace_id(&self) -> String {
        namespace_id(&self.swarm, self.host.as_ref())
    }

    /// Whether the world runs here.
    pub fn runs_world(&self) -> bool {
        self.host.as_ref().is_none_or(|h| h.world)
    }

    /// The robots that run here.
    pub fn local_robots(&self) -> Vec<RobotId> {
        match &self.host {
            Some(h) => h.robots.clone(),
            None => RobotId::all(self.robots).collect(),
        }
    }
}

/// The namespace of swarm `swarm`'s processes on this host: the swarm's, or on host `host` of
/// a swarm that spans hosts, the host's own.
pub fn namespace_id(swarm: &str, host: Option<&HostPart>) -> String {
    match host {
        Some(h) => host_namespace_id(swarm, &h.name),
        None => swarm.to_string(),
    }
}

/// One host's part of a swarm that spans hosts.
#[derive(Debug, Clone)]
pub struct HostPart {
    /// The host's name in the layout.
    pub name: String,
    /// The layout every host's gateway reads.
    pub hosts: PathBuf,
    /// Whether the world runs here.
    pub world: bool,
    /// The robots that run here.
    pub robots: Vec<RobotId>,
    /// The network namespace its processes run in (`ip netns exec`), for hosts that share
    /// one machine.
    pub netns: Option<String>,
    /// The directory of the swarm's credentials its gateway shows; `None`: plain TCP, any
    /// process that reaches the port may join.
    pub credentials: Option<PathBuf>,
}

impl HostPart {
    /// The part of host `entry` of the layout in file `hosts`, its processes in network
    /// namespace `netns` if given, its gateway showing the credentials in `credentials`.
    pub fn of(
        entry: &swarm_config::HostEntry,
        hosts: PathBuf,
        netns: Option<String>,
        credentials: Option<PathBuf>,
    ) -> Result<Self, formation::RosterError> {
        Ok(Self {
            name: entry.name.clone(),
            hosts,
            world: entry.world,
            robots: entry
                .robots
                .iter()
                .map(|&r| RobotId::new(r))
                .collect::<Result<_, _>>()?,
            netns,
            credentials,
        })
    }
}

/// When to restart a robot that died, and when to stop trying.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RespawnPolicy {
    /// Wait before the first restart.
    pub first_backoff: Duration,
    /// Longest wait between restarts (the wait doubles with each death in the window).
    pub max_backoff: Duration,
    /// More deaths than this within `window` and the robot is given up on.
    pub max_deaths: usize,
    /// The window deaths are counted in.
    pub window: Duration,
}

impl Default for RespawnPolicy {
    fn default() -> Self {
        Self {
            first_backoff: Duration::from_millis(50),
            max_backoff: Duration::from_secs(2),
            max_deaths: 3,
            window: Duration::from_secs(5),
        }
    }
}

/// Something the supervisor saw or did.
#[derive(Debug, Clone, PartialEq)]
pub enum SupervisorEvent {
    /// A robot's process ended on its own (or was killed).
    Died {
        /// The robot.
        robot: RobotId,
        /// How it ended.
        how: String,
    },
    /// A robot was started again.
    Restarted {
        /// The robot.
        robot: RobotId,
        /// Its new pid.
        pid: u32,
    },
    /// A robot could not be started again; it is tried again after the next backoff.
    RestartFailed {
        /// The robot.
        robot: RobotId,
        /// Why.
        why: String,
    },
    /// A robot died too often and is not restarted again.
    GaveUp {
        /// The robot.
        robot: RobotId,
        /// Deaths within the window.
        deaths: usize,
    },
    /// A robot refused the memory kept in its state directory; it is not restarted.
    Refused {
        /// The robot.
        robot: RobotId,
    },
}

impl SupervisorEvent {
    /// The robot the event is about.
    pub fn robot(&self) -> RobotId {
        match self {
            SupervisorEvent::Died { robot, .. }
            | SupervisorEvent::Restarted { robot, .. }
            | SupervisorEvent::RestartFailed { robot, .. }
            | SupervisorEvent::GaveUp { robot, .. }
            | SupervisorEvent::Refused { robot } => *robot,
        }
    }
}

impl std::fmt::Display for SupervisorEvent {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            SupervisorEvent::Died { robot, how } => write!(f, "{robot} died ({how})"),
            SupervisorEvent::Restarted { robot, pid } => {
                write!(f, "{robot} restarted (pid {pid})")
            }
            SupervisorEvent::RestartFailed { robot, why } => {
                write!(f, "{robot} could not be restarted: {why}")
            }
            SupervisorEvent::GaveUp { robot, deaths } => write!(
                f,
                "{robot} died {deaths} times within the window: given up, not restarted"
            ),
            SupervisorEvent::Refused { robot } => write!(
                f,
                "{robot} refused the memory in its state directory (its log says why): not restarted"
            ),
        }
    }
}

/// What happens to a robot that died, by the supervisor's rule.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AfterDeath {
    /// It is started again at this time (ns on the supervisor's clock).
    RestartAt(u64),
    /// It died more often than the policy allows: it is not started again.
    GiveUp {
        /// Deaths within the window.
        deaths: usize,
    },
    /// It refused its kept memory: starting it again would not help.
    Refused,
}

/// One robot's deaths and its next restart: the supervisor's rule without its processes, on a
/// clock of nanoseconds, so that the simulator restarts robots by the same rule.
#[derive(Debug, Clone, Default)]
pub struct DeathLedger {
    at_ns: Vec<u64>,
    restart_at_ns: Option<u64>,
    given_up: bool,
}

impl DeathLedger {
    /// The robot died at `now_ns`; `refused` when it ended because it refused its memory.
    pub fn died(&mut self, now_ns: u64, policy: &RespawnPolicy, refused: bool) -> AfterDeath {
        let window = u64::try_from(policy.window.as_nanos()).unwrap_or(u64::MAX);
        self.at_ns.retain(|&t| now_ns.saturating_sub(t) <= window);
        self.at_ns.push(now_ns);
        if refused {
            self.given_up = true;
            return AfterDeath::Refused;
        }
        if self.at_ns.len() > policy.max_deaths {
            self.given_up = true;
            return AfterDeath::GiveUp {
                deaths: self.at_ns.len(),
            };
        }
        let doublings = (self.at_ns.len() - 1).min(16) as u32;
        let wait = policy
            .first_backoff
            .saturating_mul(1 << doublings)
            .min(policy.max_backoff);
        let at = now_ns.saturating_add(u64::try_from(wait.as_nanos()).unwrap_or(u64::MAX));
        self.restart_at_ns = Some(at);
        AfterDeath::RestartAt(at)
    }

    /// Whether its restart is due at `now_ns`.
    pub fn due(&self, now_ns: u64) -> bool {
        !self.given_up && self.restart_at_ns.is_some_and(|t| now_ns >= t)
    }

    /// When its restart is due, if one is.
    pub fn restart_at(&self) -> Option<u64> {
        self.restart_at_ns.filter(|_| !self.given_up)
    }

    /// It was started again, or is to be tried again at `retry_ns`.
    pub fn restarted(&mut self, retry_ns: Option<u64>) {
        self.restart_at_ns = retry_ns;
    }

    /// Whether it was given up on.
    pub fn given_up(&self) -> bool {
        self.given_up
    }
}

/// A process of the swarm as it ended.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Ending {
    /// `world` or `robot-<id>`.
    pub process: String,
    /// Its exit code; `None` when a signal ended it.
    pub code: Option<i32>,
    /// Whether it had to be killed because it did not end on SIGTERM in time.
    pub forced: bool,
    /// How long it took to end after SIGTERM (zero if it had ended already).
    pub took: Duration,
}

/// A running swarm: its world, its robots, and its namespace.
///
/// Dropping it ends every process (SIGTERM, then SIGKILL) and removes the namespace's files,
/// also when a test panics.
#[derive(Debug)]
pub struct RunningSwarm {
    spec: SwarmSpec,
    programs: Programs,
    namespace: Namespace,
    /// Every service of the swarm, made before its first process starts and held until its
    /// last ends, so that no process of it is ever the one to make a service; and the node
    /// that holds them, dropped after them.
    services: Option<(ServiceKeeper, Node<Transport>)>,
    world: Option<Child>,
    /// This host's gateway, when the swarm spans hosts.
    gateway: Option<Child>,
    robots: Vec<Option<Child>>,
    /// Whether each robot has been started before: a robot started again rejoins the swarm
    /// under way instead of taking its place in epoch 1.
    started: Vec<bool>,
    ended: Vec<Ending>,
    deaths: Vec<DeathLedger>,
    /// The supervisor's clock starts here.
    epoch: Instant,
}

impl RunningSwarm {
    /// Starts the world, then every robot. On a host of a swarm that spans hosts: its
    /// gateway, then, once the gateway has met every other host's, the world if it runs here
    /// and the robots of the host.
    pub fn launch(programs: Programs, spec: SwarmSpec) -> Result<Self, SuperviseError> {
        let mut swarm = Self::join_hosts(programs, spec)?;
        let timeout = Duration::from_secs_f64(swarm.spec.startup_timeout.max(0.0));
        swarm.await_joined(timeout)?;
        swarm.start_here()?;
        Ok(swarm)
    }

    /// Starts only the world; robots are started one by one with [`RunningSwarm::start_robot`].
    pub fn launch_world(programs: Programs, spec: SwarmSpec) -> Result<Self, SuperviseError> {
        let mut swarm = Self::join_hosts(programs, spec)?;
        if swarm.spec.runs_world() {
            swarm.start_world()?;
        }
        Ok(swarm)
    }

    /// Starts what the world and the robots need first: the services, and on a host of a
    /// swarm that spans hosts, its gateway. [`RunningSwarm::start_here`] starts the rest.
    pub fn join_hosts(programs: Programs, spec: SwarmSpec) -> Result<Self, SuperviseError> {
        let namespace = Namespace::new(&spec.namespace_id())?;
        let node = namespace.create_node("supervisor")?;
        let keeper = ServiceKeeper::hold(&node, &ServiceLimits::for_swarm(spec.robots))?;
        for service in keeper.remade() {
            crate::say!("supervisor: service `{service}` was left half-made; it was made again");
        }
        let robots = (0..spec.robots).map(|_| None).collect();
        let started = vec![false; usize::from(spec.robots)];
        let deaths = vec![DeathLedger::default(); usize::from(spec.robots)];
        let mut swarm = Self {
            spec,
            programs,
            namespace,
            services: Some((keeper, node)),
            world: None,
            gateway: None,
            robots,
            started,
            ended: Vec::new(),
            deaths,
            epoch: Instant::now(),
        };
        if swarm.spec.host.is_some() {
            swarm.start_gateway()?;
        }
        Ok(swarm)
    }

    /// Waits up to `timeout` for this host's gateway to have met every other host's (at once
    /// when the swarm runs on one host).
    pub fn await_joined(&mut self, timeout: Duration) -> Result<(), SuperviseError> {
        if self.spec.host.is_none() {
            return Ok(());
        }
        let until = Instant::now() + timeout;
        loop {
            let nodes = self.namespace.nodes()?;
            if nodes
                .iter()
                .any(|n| n.alive && n.name.as_deref() == Some(GATEWAY_JOINED_NODE))
            {
                return Ok(());
            }
            if let Some(status) = self
                .gateway
                .as_mut()
                .and_then(|g| g.try_wait().ok().flatten())
            {
                return Err(SuperviseError::GatewayEnded(status.to_string()));
            }
            if Instant::now() >= until {
                return Err(SuperviseError::NotJoined(timeout));
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    /// Starts the world if it runs here, then every robot of this host.
    pub fn start_here(&mut self) -> Result<(), SuperviseError> {
        if self.spec.runs_world() {
            self.start_world()?;
        }
        for id in self.spec.local_robots() {
            self.start_robot(id)?;
        }
        Ok(())
    }

    fn start_gateway(&mut self) -> Result<(), SuperviseError> {
        let (Some(host), Some(program)) = (self.spec.host.clone(), self.programs.gateway.clone())
        else {
            return Err(SuperviseError::MissingProgram(PathBuf::from(
                "swarm-gateway",
            )));
        };
        let mut cmd = self.command(
            &program,
            &format!("gateway-{}", host.name),
            &self.spec.swarm,
        )?;
        cmd.arg("--host")
            .arg(&host.name)
            .arg("--hosts")
            .arg(&host.hosts);
        match &host.credentials {
            Some(dir) => cmd.arg("--credentials").arg(dir),
            None => cmd.arg("--insecure"),
        };
        let child = cmd.spawn().map_err(|cause| SuperviseError::Spawn {
            what: "swarm-gateway".to_string(),
            cause,
        })?;
        self.gateway = Some(child);
        Ok(())
    }

    /// Starts this host's gateway again if it died; how it had ended, if it had.
    pub fn restart_gateway_if_dead(&mut self) -> Result<Option<ExitStatus>, SuperviseError> {
        let ended = self
            .gateway
            .as_mut()
            .and_then(|g| g.try_wait().ok().flatten());
        if ended.is_some() {
            self.gateway = None;
            self.start_gateway()?;
        }
        Ok(ended)
    }

    /// Kills this host's gateway (SIGKILL) and reaps it, as a fault would; it stays dead
    /// until [`RunningSwarm::restart_gateway_if_dead`].
    pub fn kill_gateway(&mut self) -> Option<ExitStatus> {
        let child = self.gateway.as_mut()?;
        let _ = child.kill();
        child.wait().ok()
    }

    /// The namespace.
    pub fn namespace(&self) -> &Namespace {
        &self.namespace
    }

    /// What was started.
    pub fn spec(&self) -> &SwarmSpec {
        &self.spec
    }

    fn command(
        &self,
        program: &Path,
        process: &str,
        swarm: &str,
    ) -> Result<Command, SuperviseError> {
        let mut cmd = match self.spec.host.as_ref().and_then(|h| h.netns.as_ref()) {
            Some(netns) => {
                // `ip netns exec` execs the program: the child's pid is the program's
                let mut c = Command::new("ip");
                c.args(["netns", "exec", netns]).arg(program);
                c
            }
            None => Command::new(program),
        };
        cmd.arg("--swarm")
            .arg(swarm)
            .arg("--config")
            .arg(&self.spec.config)
            .env(EXIT_WITH_PARENT_ENV, "1")
            .stdin(Stdio::null());
        for (k, v) in &self.spec.env {
            cmd.env(k, v);
        }
        match &self.spec.logs {
            Some(dir) => {
                let path = dir.join(format!("{process}.log"));
                // appended to: a restarted robot's log follows what its predecessor wrote
                let log = File::options()
                    .create(true)
                    .append(true)
                    .open(&path)
                    .map_err(|cause| SuperviseError::Log {
                        path: path.clone(),
                        cause,
                    })?;
                let err = log
                    .try_clone()
                    .map_err(|cause| SuperviseError::Log { path, cause })?;
                cmd.stdout(log).stderr(err);
            }
            None => {
                cmd.stdout(Stdio::null()).stderr(Stdio::null());
            }
        }
        Ok(cmd)
    }

    fn start_world(&mut self) -> Result<(), SuperviseError> {
        let ns = self.spec.namespace_id();
        let mut cmd = self.command(&self.programs.world.clone(), "world", &ns)?;
        cmd.arg("--startup-timeout")
            .arg(self.spec.startup_timeout.to_string());
        if let Some(r) = &self.spec.record {
            cmd.arg("--record").arg(r);
        }
        if let Some(r) = &self.spec.report {
            cmd.arg("--report").arg(r);
        }
        let child = cmd.spawn().map_err(|cause| SuperviseError::Spawn {
            what: "world-proc".to_string(),
            cause,
        })?;
        self.world = Some(child);
        Ok(())
    }

    /// Starts robot `id`, or starts it again after it ended: then it rejoins the swarm under
    /// way (`robot-proc --rejoin`).
    pub fn start_robot(&mut self, id: RobotId) -> Result<(), SuperviseError> {
        let slot = self.slot(id)?;
        if let Some(old) = self.robots[slot].as_mut() {
            match old.try_wait() {
                Ok(Some(_)) => self.robots[slot] = None,
                _ => return Err(SuperviseError::RobotRunning(id)),
            }
        }
        let ns = self.spec.namespace_id();
        let mut cmd = self.command(&self.programs.robot.clone(), &robot_process(id.get()), &ns)?;
        cmd.arg("--id").arg(id.get().to_string());
        if let Some(state) = &self.spec.state {
            cmd.arg("--state-dir").arg(state);
        }
        if let Some(dir) = &self.spec.flights {
            cmd.arg("--flight-dir").arg(dir);
        }
        if self.started[slot] {
            cmd.arg("--rejoin");
        }
        let child = cmd.spawn().map_err(|cause| SuperviseError::Spawn {
            what: format!("robot-proc --id {id}"),
            cause,
        })?;
        self.robots[slot] = Some(child);
        self.started[slot] = true;
        Ok(())
    }

    fn slot(&self, id: RobotId) -> Result<usize, SuperviseError> {
        if id.get() > self.spec.robots {
            return Err(SuperviseError::NoSuchRobot {
                id: id.get(),
                robots: self.spec.robots,
            });
        }
        Ok(id.index())
    }

    /// The pid of the world, if it runs.
    pub fn world_pid(&self) -> Option<u32> {
        self.world.as_ref().map(Child::id)
    }

    /// The pid of robot `id`, if it runs.
    pub fn robot_pid(&self, id: RobotId) -> Option<u32> {
        let slot = self.slot(id).ok()?;
        self.robots[slot].as_ref().map(Child::id)
    }

    /// Sends `signal` to robot `id`.
    pub fn signal_robot(&self, id: RobotId, signal: Signal) -> Result<(), SuperviseError> {
        if let Some(pid) = self.robot_pid(id) {
            let _ = kill(Pid::from_raw(pid as i32), signal);
        }
        Ok(())
    }

    /// Kills robot `id` with SIGKILL and reaps it.
    pub fn kill_robot(&mut self, id: RobotId) -> Result<Option<ExitStatus>, SuperviseError> {
        let slot = self.slot(id)?;
        let Some(mut child) = self.robots[slot].take() else {
            return Ok(None);
        };
        let _ = child.kill();
        Ok(child.wait().ok())
    }

    /// Reaps robots that died and restarts them by `policy`; returns what happened.
    pub fn supervise(&mut self, policy: &RespawnPolicy) -> Vec<SupervisorEvent> {
        let mut events = Vec::new();
        let now_ns = u64::try_from(self.epoch.elapsed().as_nanos()).unwrap_or(u64::MAX);
        for robot in RobotId::all(self.spec.robots) {
            let i = robot.index();
            if let Some(status) = self.reap(i) {
                events.push(SupervisorEvent::Died {
                    robot,
                    how: status.to_string(),
                });
                let refused = status.code() == Some(REFUSED_STATE_EXIT);
                match self.deaths[i].died(now_ns, policy, refused) {
                    AfterDeath::RestartAt(_) => {}
                    AfterDeath::GiveUp { deaths } => {
                        events.push(SupervisorEvent::GaveUp { robot, deaths })
                    }
                    AfterDeath::Refused => events.push(SupervisorEvent::Refused { robot }),
                }
            }
            if self.deaths[i].due(now_ns) && self.robots[i].is_none() {
                events.extend(self.restart(robot, now_ns, policy));
            }
        }
        events
    }

    fn restart(
        &mut self,
        robot: RobotId,
        now_ns: u64,
        policy: &RespawnPolicy,
    ) -> Option<SupervisorEvent> {
        let i = robot.index();
        match self.start_robot(robot) {
            Ok(()) => {
                self.deaths[i].restarted(None);
                let pid = self.robot_pid(robot)?;
                Some(SupervisorEvent::Restarted { robot, pid })
            }
            Err(e) => {
                let backoff = u64::try_from(policy.max_backoff.as_nanos()).unwrap_or(u64::MAX);
                self.deaths[i].restarted(Some(now_ns.saturating_add(backoff)));
                Some(SupervisorEvent::RestartFailed {
                    robot,
                    why: e.to_string(),
                })
            }
        }
    }

    /// Robots the supervisor gave up on (they died too often, or refused their memory).
    pub fn given_up(&self) -> Vec<RobotId> {
        RobotId::all(self.spec.robots)
            .filter(|r| self.deaths[r.index()].given_up())
            .collect()
    }

    /// Reaps robots that died, without restarting them; returns what happened.
    pub fn reap_robots(&mut self) -> Vec<SupervisorEvent> {
        RobotId::all(self.spec.robots)
            .filter_map(|robot| {
                self.reap(robot.index())
                    .map(|status| SupervisorEvent::Died {
                        robot,
                        how: status.to_string(),
                    })
            })
            .collect()
    }

    /// The exit status of robot slot `i`'s process if it has ended, which empties the slot.
    fn reap(&mut self, i: usize) -> Option<std::process::ExitStatus> {
        let status = self.robots[i].as_mut()?.try_wait().ok().flatten()?;
        self.robots[i] = None;
        Some(status)
    }

    /// Whether every robot has ended and none is waiting to be restarted.
    pub fn no_robot_left(&mut self) -> bool {
        RobotId::all(self.spec.robots).all(|id| {
            let i = id.index();
            let running = self.robots[i]
                .as_mut()
                .is_some_and(|c| c.try_wait().ok().flatten().is_none());
            !running && self.deaths[i].restart_at().is_none()
        })
    }

    /// Whether the world has exited, and how.
    pub fn world_exited(&mut self) -> Option<ExitStatus> {
        self.world
            .as_mut()
            .and_then(|c| c.try_wait().ok().flatten())
    }

    /// Whether robot `id` has exited, and how.
    pub fn robot_exited(&mut self, id: RobotId) -> Option<ExitStatus> {
        let slot = self.slot(id).ok()?;
        self.robots[slot]
            .as_mut()
            .and_then(|c| c.try_wait().ok().flatten())
    }

    /// Waits up to `timeout` for the world to exit by itself.
    pub fn wait_world(&mut self, timeout: Duration) -> Option<ExitStatus> {
        let until = Instant::now() + timeout;
        loop {
            if let Some(s) = self.world_exited() {
                return Some(s);
            }
            if Instant::now() >= until {
                return None;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    /// The peak resident memory of `pid` so far (VmHWM), in KiB.
    pub fn peak_rss_kib(pid: u32) -> Option<u64> {
        let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
        status
            .lines()
            .find_map(|l| l.strip_prefix("VmHWM:"))
            .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
    }

    /// Ends every process: SIGTERM, then SIGKILL for any still running after `grace`. Robots
    /// go first, so the world's recording holds their last answers. Returns how each ended.
    pub fn shutdown(&mut self, grace: Duration) -> Vec<Ending> {
        let mut robots: Vec<(String, Child)> = self
            .robots
            .iter_mut()
            .enumerate()
            .filter_map(|(i, c)| c.take().map(|c| (format!("robot-{}", i + 1), c)))
            .collect();
        let mut endings = end_all(&mut robots, grace);
        if let Some(world) = self.world.take() {
            let mut world = vec![("world".to_string(), world)];
            endings.extend(end_all(&mut world, grace));
        }
        if let Some(gateway) = self.gateway.take() {
            let mut gateway = vec![("gateway".to_string(), gateway)];
            endings.extend(end_all(&mut gateway, grace));
        }
        self.ended.extend(endings.clone());
        self.services = None;
        endings
    }

    /// Ends every process and removes the namespace's files; returns how each ended and how
    /// many files were removed.
    pub fn finish(mut self, grace: Duration) -> Result<(Vec<Ending>, usize), SuperviseError> {
        let endings = self.shutdown(grace);
        let removed = self.namespace.remove_files()?;
        Ok((endings, removed))
    }
}

/// Sends SIGTERM to every child, waits up to `grace` for all, then kills the rest.
fn end_all(children: &mut [(String, Child)], grace: Duration) -> Vec<Ending> {
    let asked = Instant::now();
    let mut endings: Vec<Option<Ending>> = children.iter().map(|_| None).collect();
    for (i, (name, child)) in children.iter_mut().enumerate() {
        if let Ok(Some(status)) = child.try_wait() {
            endings[i] = Some(Ending {
                process: name.clone(),
                code: status.code(),
                forced: false,
                took: Duration::ZERO,
            });
        } else {
            let _ = kill(Pid::from_raw(child.id() as i32), Signal::SIGTERM);
        }
    }
    while endings.iter().any(Option::is_none) && asked.elapsed() < grace {
        for (i, (name, child)) in children.iter_mut().enumerate() {
            if endings[i].is_none()
                && let Ok(Some(status)) = child.try_wait()
            {
                endings[i] = Some(Ending {
                    process: name.clone(),
                    code: status.code(),
                    forced: false,
                    took: asked.elapsed(),
                });
            }
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    for (i, (name, child)) in children.iter_mut().enumerate() {
        if endings[i].is_none() {
            let _ = child.kill();
            let status = child.wait().ok();
            endings[i] = Some(Ending {
                process: name.clone(),
                code: status.and_then(|s| s.code()),
                forced: true,
                took: asked.elapsed(),
            });
        }
    }
    endings.into_iter().flatten().collect()
}

impl Drop for RunningSwarm {
    fn drop(&mut self) {
        self.shutdown(Duration::from_secs(2));
        let _ = self.namespace.remove_files();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    #[test]
    fn restarts_back_off_doubling_and_a_robot_that_dies_too_often_is_given_up() {
        let policy = RespawnPolicy::default();
        let mut d = DeathLedger::default();
        assert_eq!(d.died(0, &policy, false), AfterDeath::RestartAt(50 * MS));
        assert!(!d.due(49 * MS) && d.due(50 * MS));
        d.restarted(None);
        assert_eq!(
            d.died(100 * MS, &policy, false),
            AfterDeath::RestartAt(200 * MS)
        );
        d.restarted(None);
        assert_eq!(
            d.died(300 * MS, &policy, false),
            AfterDeath::RestartAt(500 * MS)
        );
        d.restarted(None);
        assert_eq!(
            d.died(600 * MS, &policy, false),
            AfterDeath::GiveUp { deaths: 4 }
        );
        assert!(d.given_up() && !d.due(u64::MAX));
        // deaths older than the window do not count
        let mut d = DeathLedger::default();
        for at in [0, 6_000, 12_000, 18_000] {
            assert_eq!(
                d.died(at * MS, &policy, false),
                AfterDeath::RestartAt(at * MS + 50 * MS)
            );
        }
    }

    #[test]
    fn a_robot_that_refuses_its_memory_is_not_started_again() {
        let mut d = DeathLedger::default();
        assert_eq!(
            d.died(0, &RespawnPolicy::default(), true),
            AfterDeath::Refused
        );
        assert!(d.given_up() && d.restart_at().is_none());
    }
}
