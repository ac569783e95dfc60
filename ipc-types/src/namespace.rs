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

/// The name of robot `id`'s node and process: `robot-<id>`.
pub fn robot_process(id: u16) -> String {
    format!("robot-{id}")
}

/// The name of the world's node and process.
pub const WORLD_PROCESS: &str = "world";

/// The robot id of a process named by [`robot_process`].
pub fn robot_of_process(name: &str) -> Option<u16> {
    name.strip_prefix("robot-")?.parse().ok()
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
    _file: File,
    path: PathBuf,
}

impl ProcessLock {
    /// The lock file.
    pub fn path(&self) -> &Path {
        &self.path
    }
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

    /// A node named `name` in this namespace. Signals are left to the WaitSets, which report
    /// SIGINT and SIGTERM as termination requests.
    pub fn create_node(&self, name: &str) -> Result<Node<Transport>, IpcError> {
        let node_name = NodeName::new(name).map_err(|e| IpcError::port("name node", name, e))?;
        NodeBuilder::new()
            .name(&node_name)
            .config(&self.config)
            .create::<Transport>()
            .map_err(|e| IpcError::port("create node", name, e))
    }

    /// Claims process name `name` in this swarm, or says who holds it.
    pub fn lock_process(&self, name: &str) -> Result<ProcessLock, IpcError> {
        let root = self.root();
        std::fs::create_dir_all(&root).map_err(|e| IpcError::Io {
            action: "create the namespace directory",
            path: root.clone(),
            source: e,
        })?;
        let path = root.join(format!("{name}.lock"));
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
                    pid: holder.trim().parse().ok(),
                });
            }
            Err(std::fs::TryLockError::Error(e)) => return Err(io(e)),
        }
        file.set_len(0).map_err(io)?;
        file.rewind().map_err(io)?;
        write!(file, "{}", std::process::id()).map_err(io)?;
        file.flush().map_err(io)?;
        Ok(ProcessLock { _file: file, path })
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
            let name = view
                .details()
                .as_ref()
                .map(|d| d.name().to_string())
                .unwrap_or_default();
            // another process may be cleaning the same node: that is not a failure
            if view.try_remove_stale_resources().is_ok() {
                removed.push(name);
            }
        }
        Ok(removed)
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

#[cfg(test)]
mod tests {
    use super::*;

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
