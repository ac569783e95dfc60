//! What crosses a process boundary in a CIRBA swarm, and what every swarm process shares at its
//! boundary (docs/ARCHITECTURE.md, "Processes and services").
//!
//! - [`messages`]: the `#[repr(C)]` `ZeroCopySend` layouts, with a protocol version;
//! - [`names`]: the service names, spelled once;
//! - [`services`]: the one place that sets every service's limits and opens it;
//! - [`Namespace`]: the iceoryx2 configuration of one swarm, its process locks, node list and
//!   files;
//! - [`ServiceKeeper`]: every service of a swarm, made before its processes start and held
//!   until it ends;
//! - [`Holders`]: who published a sample, by the process locks of the swarm's identities;
//! - [`FutexTransport`]: the service variant with the semaphore event, for the transport floor;
//! - [`process`]: logging, the monotonic clock and file-descriptor limits of a swarm process.

#[cfg(feature = "shm")]
mod futex;
#[cfg(feature = "shm")]
mod identity;
#[cfg(feature = "shm")]
mod keeper;
pub mod messages;
#[cfg(feature = "shm")]
mod namespace;
mod origin;
#[cfg(feature = "shm")]
pub mod process;
#[cfg(feature = "shm")]
pub mod services;

#[cfg(feature = "shm")]
pub use futex::FutexTransport;
#[cfg(feature = "shm")]
pub use identity::{Holders, Holding, parse_holding, publisher_pid};
#[cfg(feature = "shm")]
pub use keeper::ServiceKeeper;
pub use messages::{MAX_NEIGHBOURS, MAX_ROBOTS, PROTOCOL_VERSION, ROBOT_SLOTS};
#[cfg(feature = "shm")]
pub use namespace::{
    GATEWAY_JOINED_NODE, MAX_SWARM_ID_LEN, Namespace, NodeEntry, ProcessLock, RemovedOnDrop,
    Transport, WORLD_PROCESS, host_namespace_id, live_robots, robot_of_process, robot_process,
    running_swarms,
};
pub use origin::{Claimed, Origin};

/// What went wrong at the process boundary.
#[cfg(feature = "shm")]
#[derive(Debug, thiserror::Error)]
pub enum IpcError {
    /// A swarm id that cannot name a namespace.
    #[error(
        "swarm id `{0}` must be 1 to {MAX_SWARM_ID_LEN} characters of a-z, 0-9 and `-` (it becomes part of socket paths)"
    )]
    InvalidSwarmId(String),
    /// The namespace configuration was refused.
    #[error("cannot configure the namespace of swarm `{id}`: {detail}")]
    Namespace {
        /// The swarm id.
        id: String,
        /// What iceoryx2 said.
        detail: String,
    },
    /// Another live process holds this process's name.
    #[error("{name} is already running in swarm `{swarm}`{}", pid.map(|p| format!(" (pid {p})")).unwrap_or_default())]
    AlreadyRunning {
        /// The process name.
        name: String,
        /// The swarm.
        swarm: String,
        /// The holder's pid, when it could be read.
        pid: Option<u32>,
    },
    /// A live process of the swarm holds a node: the swarm is in use.
    #[error("swarm `{swarm}` is in use: its node {node} lives{}", pid.map(|p| format!(" (pid {p})")).unwrap_or_default())]
    InUse {
        /// The swarm.
        swarm: String,
        /// The live node's name.
        node: String,
        /// Its process.
        pid: Option<u32>,
    },
    /// iceoryx2 refused to create or open something.
    #[error("cannot {action} `{name}`: {detail}")]
    Port {
        /// What was being done.
        action: &'static str,
        /// The node, service or port.
        name: String,
        /// What iceoryx2 said.
        detail: String,
    },
    /// A service of the swarm was left half-made: a process died while it created it, and
    /// iceoryx2 refuses to open it for good.
    #[error("service `{service}` is half-made: a process died while it created it")]
    HalfMade {
        /// The service.
        service: String,
    },
    /// A file of the namespace could not be used.
    #[error("cannot {action} {path}")]
    Io {
        /// What was being done.
        action: &'static str,
        /// The file.
        path: std::path::PathBuf,
        /// What the OS said.
        #[source]
        source: std::io::Error,
    },
}

#[cfg(feature = "shm")]
impl IpcError {
    /// An iceoryx2 failure while doing `action` on `name`.
    pub fn port(action: &'static str, name: &str, error: impl std::fmt::Debug) -> Self {
        IpcError::Port {
            action,
            name: name.to_string(),
            detail: format!("{error:?}"),
        }
    }
}

/// The service names of a swarm, spelled once.
pub mod names {
    /// What comes before the robot's id in [`sensors_service`].
    pub const SENSORS_PREFIX: &str = "world/sensors/";
    /// What comes before the robot's id in [`actuation_service`].
    pub const ACTUATION_PREFIX: &str = "robot/";
    /// What comes after the robot's id in [`actuation_service`].
    pub const ACTUATION_SUFFIX: &str = "/actuation";
    /// What comes before the robot's id in [`relay_service`].
    pub const RELAY_PREFIX: &str = "group/relay/";

    /// `world/sensors/<id>`: the world's sensor frames for robot `id`.
    pub fn sensors_service(robot: u16) -> String {
        format!("{SENSORS_PREFIX}{robot}")
    }

    /// `robot/<id>/actuation`: robot `id`'s commands to the world.
    pub fn actuation_service(robot: u16) -> String {
        format!("{ACTUATION_PREFIX}{robot}{ACTUATION_SUFFIX}")
    }

    /// `group/relay/<id>`: a round's contributions, from robot `id`'s predecessor.
    pub fn relay_service(robot: u16) -> String {
        format!("{RELAY_PREFIX}{robot}")
    }

    /// `group/broadcast`: the pivot's group gains and decisions, to every member.
    pub const BROADCAST_SERVICE: &str = "group/broadcast";

    /// `group/heartbeat`: every robot's liveness, light and epoch.
    pub const HEARTBEAT_SERVICE: &str = "group/heartbeat";

    /// `group/stats`: every member's round reports, for observers.
    pub const STATS_SERVICE: &str = "group/stats";

    /// `world/notes`: what was done to the swarm from outside, for the recording.
    pub const NOTES_SERVICE: &str = "world/notes";

    /// `world/status`: the world's progress, for observers.
    pub const WORLD_STATUS_SERVICE: &str = "world/status";

    /// `<process>/wake`: the one event service a process waits on.
    pub fn wake_service(process: &str) -> String {
        format!("{process}/wake")
    }

    /// A publish-subscribe service of a swarm, as its name says.
    #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
    pub enum Service {
        /// `world/sensors/<id>`.
        Sensors(u16),
        /// `robot/<id>/actuation`.
        Actuation(u16),
        /// `group/relay/<id>`.
        Relay(u16),
        /// `group/broadcast`.
        Broadcast,
        /// `group/heartbeat`.
        Heartbeat,
        /// `group/stats`.
        Stats,
        /// `world/notes`.
        Notes,
        /// `world/status`.
        Status,
    }

    impl Service {
        /// Every service of a swarm of `robots`, those of each robot first.
        pub fn all(robots: u16) -> Vec<Service> {
            let mut all: Vec<Service> = (1..=robots)
                .flat_map(|id| {
                    [
                        Service::Sensors(id),
                        Service::Actuation(id),
                        Service::Relay(id),
                    ]
                })
                .collect();
            all.extend([
                Service::Broadcast,
                Service::Heartbeat,
                Service::Stats,
                Service::Notes,
                Service::Status,
            ]);
            all
        }

        /// Its name.
        pub fn name(self) -> String {
            match self {
                Service::Sensors(id) => sensors_service(id),
                Service::Actuation(id) => actuation_service(id),
                Service::Relay(id) => relay_service(id),
                Service::Broadcast => BROADCAST_SERVICE.to_string(),
                Service::Heartbeat => HEARTBEAT_SERVICE.to_string(),
                Service::Stats => STATS_SERVICE.to_string(),
                Service::Notes => NOTES_SERVICE.to_string(),
                Service::Status => WORLD_STATUS_SERVICE.to_string(),
            }
        }

        /// The service called `name` in a swarm of `robots`; robot ids only as the swarm
        /// spells them (no `+3` or `03`), and within the swarm.
        pub fn parse(name: &str, robots: u16) -> Option<Service> {
            let fixed = match name {
                BROADCAST_SERVICE => Some(Service::Broadcast),
                HEARTBEAT_SERVICE => Some(Service::Heartbeat),
                STATS_SERVICE => Some(Service::Stats),
                NOTES_SERVICE => Some(Service::Notes),
                WORLD_STATUS_SERVICE => Some(Service::Status),
                _ => None,
            };
            if fixed.is_some() {
                return fixed;
            }
            let id = |n: &str| {
                let canonical = n.bytes().all(|b| b.is_ascii_digit()) && !n.starts_with('0');
                canonical
                    .then(|| n.parse::<u16>().ok())
                    .flatten()
                    .filter(|&id| id >= 1 && id <= robots.min(crate::messages::MAX_ROBOTS))
            };
            if let Some(n) = name.strip_prefix(SENSORS_PREFIX) {
                Some(Service::Sensors(id(n)?))
            } else if let Some(n) = name.strip_prefix(RELAY_PREFIX) {
                Some(Service::Relay(id(n)?))
            } else {
                let n = name
                    .strip_prefix(ACTUATION_PREFIX)?
                    .strip_suffix(ACTUATION_SUFFIX)?;
                Some(Service::Actuation(id(n)?))
            }
        }
    }

    #[cfg(test)]
    mod tests {
        use super::*;

        #[test]
        fn names_follow_the_architecture() {
            assert_eq!(sensors_service(2), "world/sensors/2");
            assert_eq!(actuation_service(3), "robot/3/actuation");
            assert_eq!(relay_service(1), "group/relay/1");
            assert_eq!(wake_service("robot-1"), "robot-1/wake");
        }
    }
}
