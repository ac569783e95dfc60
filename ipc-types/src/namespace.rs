//! A swarm's namespace: the iceoryx2 configuration that isolates one swarm from every other on
//! the machine, its processes, and the files it leaves in `/dev/shm` and under its root.

use std::fs::{File, OpenOptions};
use std::io::{Read, Seek, Write};
use std::path::{Path, PathBuf};

use iceoryx2::node::NodeView;
use iceoryx2::prelude::*;

use crate::IpcError;

/// The service variant every process of a swarm uses.
pub type Transport = ipc::Service;

/// Where POSIX shared memory lives on Linux.
const SHM_DIR: &str = "/dev/shm";

/// Longest swarm id: iceoryx2 puts the root path and the prefix into Unix socket paths, which
/// may not exceed 108 bytes.
pub const MAX_SWARM_ID_LEN: usize = 16;

/// The namespace id of host `host` of swarm `swarm`, when the swarm spans hosts. Each host's
/// processes share a namespace of their own, and only its gateway joins it to the others: so
/// two hosts of one machine (network namespaces) cannot meet through shared memory instead.
pub fn host_namespace_id(swarm: &str, host: &str) -> String {
    format!("{swarm}-{host}")
}

/// The name of robot `id`'s node and process: `robot-<id>`.
pub fn robot_process(id: u16) -> String {
    format!("robot-{id}")
}

/// The name of the world's node and process.
pub const WORLD_PROCESS: &str = "world";

/// The node a host's gateway makes once it has met the gateway of every other host of the
/// swarm: the host's supervisor starts the world and the robots then.
pub const GATEWAY_JOINED_NODE: &str = "gateway-joined";

/// The robot id of a process named by [`robot_process`].
pub fn robot_of_process(name: &str) -> Option<u16> {
    name.strip_prefix("robot-")?.parse().ok()
}

/// The ids of the robots whose nodes are alive in `nodes`, a listing of [`Namespace::nodes`].
pub fn live_robots(nodes: &[NodeEntry]) -> impl Iterator<Item = u16> + '_ {
    nodes
        .iter()
        .filter(|n| n.alive)
        .filter_map(|n| n.name.as_deref().and_then(robot_of_process))
}

/// One node of the namespace, as listed.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NodeEntry {
    /// The node's name, when its details could be read.
    pub name: Option<String>,
    /// The owning process, when known.
    pub pid: Option<u32>,
    /// Whether the owning process is alive (dead nodes await cleanup).
    pub alive: bool,
}

/// An exclusive claim on a process name within a swarm, held for the process's life.
///
/// The kernel releases it when the process dies, however it dies, so a restarted robot can
/// claim its name again at once while a second live copy cannot.
#[derive(Debug)]
pub struct ProcessLock {
    file: File,
    path: PathBuf,
}

impl ProcessLock {
    /// The lock file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Writes this process's holding anew, with a new stamp: readers take it as a new holder,
    /// whatever a listing said of the old one (a gateway whose remote robot is back).
    pub fn renew(&mut self) -> Result<(), IpcError> {
        write_holding(&mut self.file).map_err(|source| IpcError::Io {
            action: "renew the process lock",
            path: self.path.clone(),
            source,
        })
    }
}

/// Writes `<pid> <stamp>` into a held lock file: the process, and when it took the lock.
fn write_holding(file: &mut File) -> std::io::Result<()> {
    file.set_len(0)?;
    file.rewind()?;
    write!(
        file,
        "{} {}",
        std::process::id(),
        crate::process::monotonic_ns()
    )?;
    file.flush()
}

/// The swarms running on this host: those whose world (or, on a host of a swarm that spans
/// hosts, the gateway standing in for it) is alive. Sorted by id.
pub fn running_swarms() -> Vec<String> {
    let Ok(entries) = std::fs::read_dir("/tmp") else {
        return Vec::new();
    };
    let mut ids: Vec<String> = entries
        .flatten()
        .filter_map(|e| {
            e.file_name()
                .to_str()?
                .strip_prefix("cirba_")
                .map(str::to_string)
        })
        .filter(|id| {
            Namespace::new(id).is_ok_and(|ns| ns.holder_alive(crate::WORLD_PROCESS).is_some())
        })
        .collect();
    ids.sort();
    ids
}

/// The iceoryx2 namespace of one swarm.
#[derive(Debug, Clone)]
pub struct Namespace {
    id: String,
    config: Config,
}

impl Namespace {
    /// The namespace of swarm `id`: 1 to 16 characters of `a-z`, `0-9` and `-`.
    pub fn new(id: &str) -> Result<Self, IpcError> {
        let valid = !id.is_empty()
            && id.len() <= MAX_SWARM_ID_LEN
            && id
                .bytes()
                .all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || b == b'-');
        if !valid {
            return Err(IpcError::InvalidSwarmId(id.to_string()));
        }
        let mut config = Config::default();
        let bad = |detail: String| IpcError::Namespace {
            id: id.to_string(),
            detail,
        };
        config.global.prefix =
            FileName::new(Self::prefix_of(id).as_bytes()).map_err(|e| bad(format!("{e:?}")))?;
        let root = Self::root_of(id);
        let root = iceoryx2::prelude::Path::new(root.to_string_lossy().as_bytes())
            .map_err(|e| bad(format!("{e:?}")))?;
        config.global.set_root_path(&root);
        // one cleaner of dead nodes, the world, which fault injection does not kill: a
        // process killed halfway through removing another's resources leaves them in a
        // state iceoryx2 cannot clean any more, and robots are killed at any instant
        config.global.node.cleanup_dead_nodes_on_creation = false;
        config.global.node.cleanup_dead_nodes_on_destruction = false;
        config.global.service.cleanup_dead_nodes_on_open = false;
        Ok(Self {
            id: id.to_string(),
            config,
        })
    }

    fn prefix_of(id: &str) -> String {
        format!("cirba_{id}_")
    }

    fn root_of(id: &str) -> PathBuf {
        PathBuf::from(format!("/tmp/cirba_{id}/"))
    }

    /// The swarm id.
    pub fn id(&self) -> &str {
        &self.id
    }

    /// The iceoryx2 configuration every process of this swarm uses.
    pub fn config(&self) -> &Config {
        &self.config
    }

    /// The prefix of every shared-memory file of this swarm.
    pub fn prefix(&self) -> String {
        Self::prefix_of(&self.id)
    }

    /// The directory of its service and node records, sockets and process locks.
    pub fn root(&self) -> PathBuf {
        Self::root_of(&self.id)
    }

    /// The directory of the nodes' records and monitors.
    fn nodes_dir(&self) -> PathBuf {
        self.root().join("nodes")
    }

    /// The directory of node `id`'s records (its details, service and port tags).
    fn node_dir(&self, id: &str) -> PathBuf {
        self.nodes_dir().join(id)
    }

    /// A node named `name` in this namespace. Signals are left to the WaitSets, which report
    /// SIGINT and SIGTERM as termination requests.
    pub fn create_node(&self, name: &str) -> Result<Node<Transport>, IpcError> {
        self.create_node_of::<Transport>(name)
    }

    /// A node of service variant `S` named `name` in this namespace.
    pub fn create_node_of<S: iceoryx2::service::Service>(
        &self,
        name: &str,
    ) -> Result<Node<S>, IpcError> {
        let node_name = NodeName::new(name).map_err(|e| IpcError::port("name node", name, e))?;
        NodeBuilder::new()
            .name(&node_name)
            .config(&self.config)
            .create::<S>()
            .map_err(|e| IpcError::port("create node", name, e))
    }

    /// Writes this namespace's iceoryx2 configuration to `path` (its directory made if
    /// missing), for tools nobody here wrote: iceoryx2's own `iox2`, run where
    /// `config/iceoryx2.toml` is `path`, sees this swarm's nodes and services.
    pub fn write_config(&self, path: &Path) -> Result<(), IpcError> {
        let text = toml::to_string(&self.config).map_err(|e| IpcError::Namespace {
            id: self.id.clone(),
            detail: e.to_string(),
        })?;
        let io = |source| IpcError::Io {
            action: "write",
            path: path.to_path_buf(),
            source,
        };
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir).map_err(io)?;
        }
        std::fs::write(path, text).map_err(io)
    }

    /// Makes this namespace the process's global iceoryx2 configuration. iceoryx2 falls back
    /// on the global one to clean up a dead node whose details it cannot read (a process
    /// killed while its node was being made): without this, such a node's files would stay
    /// until the swarm ends. Call it once, before the first node, in a process of one swarm.
    pub fn adopt_as_global(&self) -> Result<(), IpcError> {
        let bad = |detail: String| IpcError::Namespace {
            id: self.id.clone(),
            detail,
        };
        let root = self.create_root()?;
        let text = toml::to_string(&self.config).map_err(|e| bad(e.to_string()))?;
        // one file per process: several start at once; it is read back at once and removed
        let path = root.join(format!("iceoryx2-{}.toml", std::process::id()));
        std::fs::write(&path, text).map_err(|e| IpcError::Io {
            action: "write",
            path: path.clone(),
            source: e,
        })?;
        let file =
            FilePath::new(path.to_string_lossy().as_bytes()).map_err(|e| bad(format!("{e:?}")));
        let loaded = file.and_then(|f| {
            Config::setup_global_config_from_file(&f).map_err(|e| bad(format!("{e:?}")))
        });
        let _ = std::fs::remove_file(&path);
        if loaded? != &self.config {
            return Err(bad(
                "this process already uses another iceoryx2 configuration".to_string(),
            ));
        }
        Ok(())
    }

    /// The namespace's root directory, made if missing.
    fn create_root(&self) -> Result<PathBuf, IpcError> {
        let root = self.root();
        std::fs::create_dir_all(&root).map_err(|e| IpcError::Io {
            action: "create the namespace directory",
            path: root.clone(),
            source: e,
        })?;
        Ok(root)
    }

    /// The lock file of process name `name`.
    pub fn lock_path(&self, name: &str) -> PathBuf {
        self.root().join(format!("{name}.lock"))
    }

    /// The process whose pid `name`'s lock file names, if that process runs. Read without
    /// touching the lock, so that a look never stands in the way of a process taking it.
    pub fn holder_alive(&self, name: &str) -> Option<u32> {
        let text = std::fs::read_to_string(self.lock_path(name)).ok()?;
        let (pid, _) = crate::identity::parse_holding(&text)?;
        Path::new("/proc")
            .join(pid.to_string())
            .exists()
            .then_some(pid)
    }

    /// The robots of this swarm as far as their lock files tell: the highest id that ever
    /// ran, 0 when none has.
    pub fn robots_seen(&self) -> u16 {
        (1..=crate::messages::MAX_ROBOTS)
            .rev()
            .find(|&n| self.lock_path(&robot_process(n)).exists())
            .unwrap_or(0)
    }

    /// Claims process name `name` in this swarm, or says who holds it.
    pub fn lock_process(&self, name: &str) -> Result<ProcessLock, IpcError> {
        self.create_root()?;
        let path = self.lock_path(name);
        let io = |source| IpcError::Io {
            action: "use the process lock",
            path: path.clone(),
            source,
        };
        let mut file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .map_err(io)?;
        match file.try_lock() {
            Ok(()) => {}
            Err(std::fs::TryLockError::WouldBlock) => {
                let mut holder = String::new();
                let _ = file.read_to_string(&mut holder);
                return Err(IpcError::AlreadyRunning {
                    name: name.to_string(),
                    swarm: self.id.clone(),
                    pid: crate::identity::parse_holding(&holder).map(|(pid, _)| pid),
                });
            }
            Err(std::fs::TryLockError::Error(e)) => return Err(io(e)),
        }
        write_holding(&mut file).map_err(io)?;
        Ok(ProcessLock { file, path })
    }

    /// Every node of this namespace, alive or dead.
    pub fn nodes(&self) -> Result<Vec<NodeEntry>, IpcError> {
        let mut out = Vec::new();
        Node::<Transport>::list(&self.config, |state| {
            let entry = match state {
                NodeState::Alive(v) => NodeEntry {
                    name: v.details().as_ref().map(|d| d.name().to_string()),
                    pid: v.details().as_ref().map(|d| d.process_id().value() as u32),
                    alive: true,
                },
                NodeState::Dead(v) => NodeEntry {
                    name: v.details().as_ref().map(|d| d.name().to_string()),
                    pid: v.details().as_ref().map(|d| d.process_id().value() as u32),
                    alive: false,
                },
                NodeState::Inaccessible(_) | NodeState::Undefined(_) => NodeEntry {
                    name: None,
                    pid: None,
                    alive: true,
                },
            };
            out.push(entry);
            CallbackProgression::Continue
        })
        .map_err(|e| IpcError::port("list nodes of", &self.id, e))?;
        Ok(out)
    }

    /// Removes the stale resources of dead nodes; returns the names of the nodes removed.
    pub fn remove_dead_nodes(&self) -> Result<Vec<String>, IpcError> {
        self.remove_dead_nodes_where(|_| true)
    }

    fn remove_dead_nodes_where(
        &self,
        wanted: impl Fn(Option<&str>) -> bool,
    ) -> Result<Vec<String>, IpcError> {
        let mut dead = Vec::new();
        Node::<Transport>::list(&self.config, |state| {
            if let NodeState::Dead(v) = state {
                dead.push(v);
            }
            CallbackProgression::Continue
        })
        .map_err(|e| IpcError::port("list nodes of", &self.id, e))?;
        let mut removed = Vec::new();
        for view in dead {
            let name = view.details().as_ref().map(|d| d.name().to_string());
            if !wanted(name.as_deref()) {
                continue;
            }
            finish_half_made_tags(&self.node_dir(&view.id().value().to_string()));
            // another process may be cleaning the same node: that is not a failure
            if view.try_remove_stale_resources().is_ok() {
                removed.push(name.unwrap_or_default());
            }
        }
        Ok(removed)
    }

    /// Waits until no dead node named `name` is left (a killed predecessor of the process
    /// about to start), for the world to clean it up, so that the new process finds its
    /// ports free; after `patience`, removes it itself. Returns how long it waited.
    pub fn await_dead_predecessor(
        &self,
        name: &str,
        patience: std::time::Duration,
    ) -> Result<std::time::Duration, IpcError> {
        let start = std::time::Instant::now();
        loop {
            let dead = self
                .nodes()?
                .iter()
                .any(|n| !n.alive && n.name.as_deref() == Some(name));
            if !dead {
                return Ok(start.elapsed());
            }
            if start.elapsed() >= patience {
                self.remove_dead_nodes_where(|n| n == Some(name))?;
                return Ok(start.elapsed());
            }
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
    }

    /// Files of this swarm that belong to no living process: node records of dead nodes,
    /// and shared memory (data segments, connections) of ports no living node owns. Empty
    /// in a healthy swarm at rest; a node being made right now may show for an instant.
    pub fn stale_files(&self) -> Result<Vec<PathBuf>, IpcError> {
        let mut alive: Vec<String> = Vec::new();
        Node::<Transport>::list(&self.config, |state| {
            match &state {
                NodeState::Alive(v) => alive.push(v.id().value().to_string()),
                // of unknown state: counted as alive, so that nothing is blamed wrongly
                NodeState::Inaccessible(id) | NodeState::Undefined(id) => {
                    alive.push(id.value().to_string())
                }
                NodeState::Dead(_) => {}
            }
            CallbackProgression::Continue
        })
        .map_err(|e| IpcError::port("list nodes of", &self.id, e))?;
        let prefix = self.prefix();
        let mut ports = std::collections::HashSet::new();
        for id in &alive {
            for e in std::fs::read_dir(self.node_dir(id))
                .into_iter()
                .flatten()
                .flatten()
            {
                let name = e.file_name().to_string_lossy().to_string();
                if let Some(port) = name
                    .strip_prefix(&prefix)
                    .and_then(|n| n.strip_suffix(".port_tag"))
                {
                    ports.insert(port.to_string());
                }
            }
        }
        let mut stale = Vec::new();
        let nodes_dir = self.nodes_dir();
        for e in std::fs::read_dir(&nodes_dir)
            .into_iter()
            .flatten()
            .flatten()
        {
            let name = e.file_name().to_string_lossy().to_string();
            // `<id>/` holds a node's details and tags; `<prefix><id>.node_monitor*` its monitor
            let id = name
                .strip_prefix(&prefix)
                .and_then(|n| n.split('.').next())
                .unwrap_or(&name);
            if !alive.iter().any(|a| a == id) {
                stale.push(e.path());
            }
        }
        for e in std::fs::read_dir(SHM_DIR).into_iter().flatten().flatten() {
            let name = e.file_name().to_string_lossy().to_string();
            let Some(rest) = name.strip_prefix(&prefix) else {
                continue;
            };
            let Some((stem, kind)) = rest.rsplit_once('.') else {
                continue;
            };
            if !matches!(kind, "data" | "connection" | "event") {
                continue;
            }
            // `<service hash>_<port>[_<port>]`
            let mut parts = stem.split('_');
            let _service = parts.next();
            if parts.any(|port| !ports.contains(port)) {
                stale.push(e.path());
            }
        }
        stale.sort();
        Ok(stale)
    }

    /// The files this swarm has in `/dev/shm` and under its root.
    pub fn files(&self) -> Vec<PathBuf> {
        let prefix = self.prefix();
        let mut files: Vec<PathBuf> = std::fs::read_dir(SHM_DIR)
            .into_iter()
            .flatten()
            .flatten()
            .filter(|e| e.file_name().to_string_lossy().starts_with(&prefix))
            .map(|e| e.path())
            .collect();
        if self.root().exists() {
            files.push(self.root());
        }
        files.sort();
        files
    }

    /// Removes what an earlier run of this swarm left when nothing of it lives (its launcher
    /// was killed, say, and its processes died with it); returns how many files went. A swarm
    /// of which a process still holds its lock, or has a live node, is refused: it runs.
    pub fn clear_if_abandoned(&self) -> Result<usize, IpcError> {
        if self.files().is_empty() {
            return Ok(0);
        }
        for entry in std::fs::read_dir(self.root())
            .into_iter()
            .flatten()
            .flatten()
        {
            let path = entry.path();
            let Some(name) = path
                .file_name()
                .and_then(|n| n.to_str())
                .and_then(|n| n.strip_suffix(".lock"))
            else {
                continue;
            };
            // taking the lock says nobody holds it; it is let go at once
            drop(self.lock_process(name)?);
        }
        if let Some(live) = self.nodes()?.into_iter().find(|n| n.alive) {
            return Err(IpcError::InUse {
                swarm: self.id.clone(),
                node: live.name.unwrap_or_else(|| "(unnamed)".to_string()),
                pid: live.pid,
            });
        }
        self.remove_files()
    }

    /// Removes every file of this swarm. Call it only when no process of the swarm is left.
    pub fn remove_files(&self) -> Result<usize, IpcError> {
        let files = self.files();
        for f in &files {
            let result = if f.is_dir() {
                std::fs::remove_dir_all(f)
            } else {
                std::fs::remove_file(f)
            };
            match result {
                Ok(()) => {}
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
                Err(source) => {
                    return Err(IpcError::Io {
                        action: "remove",
                        path: f.clone(),
                        source,
                    });
                }
            }
        }
        Ok(files.len())
    }
}

/// Mode of an iceoryx2 0.10 static storage (a node's service and port tags) while it is made.
const TAG_MODE_MAKING: u32 = 0o600;
/// Mode of a finished one: read-only for its owner.
const TAG_MODE_DONE: u32 = 0o400;

/// Makes the tags a dead node was killed in the middle of making look finished, so that
/// iceoryx2's cleanup sees them. iceoryx2 0.10 makes a tag read-write, fsyncs it, then makes it
/// read-only, and lists only read-only ones: a process killed in between (opening a service or
/// a port) leaves a tag the cleanup skips, and the cleanup then fails to remove the node's
/// directory and gives the node up for good. Tags are empty, so nothing is half-written.
fn finish_half_made_tags(node_dir: &Path) {
    use std::os::unix::fs::PermissionsExt as _;
    for entry in std::fs::read_dir(node_dir).into_iter().flatten().flatten() {
        let name = entry.file_name();
        let name = name.to_string_lossy();
        if !(name.ends_with(".service_tag") || name.ends_with(".port_tag")) {
            continue;
        }
        let Ok(meta) = entry.metadata() else { continue };
        if meta.is_file() && meta.permissions().mode() & 0o777 == TAG_MODE_MAKING {
            let _ = std::fs::set_permissions(
                entry.path(),
                std::fs::Permissions::from_mode(TAG_MODE_DONE),
            );
        }
    }
}

/// A namespace whose files are removed when it is dropped, also when the test or tool that
/// made it fails on the way.
#[derive(Debug)]
pub struct RemovedOnDrop(pub Namespace);

impl Drop for RemovedOnDrop {
    fn drop(&mut self) {
        let _ = self.0.remove_files();
    }
}

#[cfg(test)]
mod tests {
    use std::os::unix::fs::PermissionsExt as _;

    use super::*;

    #[test]
    fn a_dead_nodes_half_made_tags_are_finished_and_nothing_else_is_touched() {
        let dir = std::env::temp_dir().join(format!("cirba-tags-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = |name: &str, mode: u32| {
            let path = dir.join(name);
            std::fs::write(&path, b"").unwrap();
            std::fs::set_permissions(&path, std::fs::Permissions::from_mode(mode)).unwrap();
            path
        };
        let mode = |path: &Path| std::fs::metadata(path).unwrap().permissions().mode() & 0o777;
        let half_service = file("p_c6a6.service_tag", 0o600);
        let half_port = file("p_1029.port_tag", 0o600);
        let done = file("p_084b.service_tag", 0o400);
        let details = file("p_node.details", 0o600);
        let other = file("p_other.service_tag", 0o644);

        finish_half_made_tags(&dir);

        assert_eq!(mode(&half_service), 0o400);
        assert_eq!(mode(&half_port), 0o400);
        assert_eq!(mode(&done), 0o400);
        assert_eq!(
            mode(&details),
            0o600,
            "details may be half-written: left alone"
        );
        assert_eq!(mode(&other), 0o644, "not a mode iceoryx2 makes: left alone");
        std::fs::remove_dir_all(&dir).unwrap();
        finish_half_made_tags(&dir); // a node without a directory is no error
    }

    #[test]
    fn an_adopted_namespace_is_the_global_configuration() {
        let ns = Namespace::new("adopt-test").unwrap();
        ns.adopt_as_global().unwrap();
        assert_eq!(Config::global_config(), ns.config());
        assert!(
            ns.adopt_as_global().is_ok(),
            "adopting it again is harmless"
        );
        let other = Namespace::new("adopt-other").unwrap();
        let e = other.adopt_as_global().unwrap_err();
        assert!(
            e.to_string().contains("another iceoryx2 configuration"),
            "{e}"
        );
        for n in [&ns, &other] {
            assert!(
                !n.root()
                    .join(format!("iceoryx2-{}.toml", std::process::id()))
                    .exists()
            );
            n.remove_files().unwrap();
        }
    }

    #[test]
    fn an_abandoned_namespace_is_cleared_and_a_live_one_refused() {
        let ns = Namespace::new(&format!("abandon-{}", std::process::id() % 100_000)).unwrap();
        assert_eq!(ns.clear_if_abandoned().unwrap(), 0, "nothing to clear");
        // a run whose processes are gone: a lock nobody holds, a node that was dropped
        drop(ns.lock_process("world").unwrap());
        drop(ns.create_node("world").unwrap());
        assert!(!ns.files().is_empty());
        assert!(ns.clear_if_abandoned().unwrap() > 0);
        assert!(ns.files().is_empty());
        // a live process's lock, then a live node, refuse
        let held = ns.lock_process("robot-1").unwrap();
        let e = ns.clear_if_abandoned().unwrap_err();
        assert!(matches!(e, IpcError::AlreadyRunning { .. }), "{e}");
        drop(held);
        let node = ns.create_node("observer").unwrap();
        let e = ns.clear_if_abandoned().unwrap_err();
        assert!(
            e.to_string().contains("is in use: its node observer lives"),
            "{e}"
        );
        drop(node);
        ns.remove_files().unwrap();
    }

    #[test]
    fn swarm_ids_are_short_and_plain() {
        assert!(Namespace::new("a").is_ok());
        assert!(Namespace::new("swarm-2026-ok").is_ok());
        for bad in ["", "UPPER", "a/b", "a_b", "seventeen-chars-x", "sp ace"] {
            assert!(
                matches!(Namespace::new(bad), Err(IpcError::InvalidSwarmId(_))),
                "{bad:?}"
            );
        }
    }

    #[test]
    fn names_of_processes_round_trip() {
        assert_eq!(robot_process(7), "robot-7");
        assert_eq!(robot_of_process("robot-7"), Some(7));
        assert_eq!(robot_of_process("world"), None);
        assert_eq!(robot_of_process("robot-x"), None);
    }

    #[test]
    fn a_process_name_can_be_claimed_once() {
        let ns = Namespace::new(&format!("lock-{}", std::process::id() % 100_000)).unwrap();
        let first = ns.lock_process("robot-1").unwrap();
        match ns.lock_process("robot-1") {
            Err(IpcError::AlreadyRunning { name, pid, .. }) => {
                assert_eq!(name, "robot-1");
                assert_eq!(pid, Some(std::process::id()));
            }
            other => panic!("second claim: {other:?}"),
        }
        drop(first);
        let again = ns.lock_process("robot-1").unwrap();
        drop(again);
        ns.remove_files().unwrap();
        assert!(ns.files().is_empty());
    }
}
