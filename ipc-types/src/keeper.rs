//! Every service of a swarm, made before any of its processes starts and held until it ends.
//!
//! A process killed while it creates a service leaves the service half-made: iceoryx2 refuses
//! to open it from then on, and removing the dead process's resources does not mend it. If a
//! robot could be the first to open a service, a kill in its first moments would cut the
//! swarm off that service for the rest of the run. The process that starts the swarm makes
//! every service first and holds it, so that the swarm's processes only ever open services
//! that exist, and none is made or removed while the swarm runs.

use std::any::Any;
use std::path::PathBuf;

use iceoryx2::prelude::*;

use crate::messages::MAX_ROBOTS;
use crate::services::{self, ServiceLimits};
use crate::{IpcError, Transport, WORLD_PROCESS, robot_process};

/// Every service of one swarm, held open. Dropping it lets the services go once the swarm's
/// processes have let go of them too.
pub struct ServiceKeeper {
    held: Vec<Box<dyn Any>>,
    remade: Vec<String>,
}

impl std::fmt::Debug for ServiceKeeper {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ServiceKeeper")
            .field("held", &self.held.len())
            .field("remade", &self.remade)
            .finish()
    }
}

impl ServiceKeeper {
    /// Makes (or opens) every service of a swarm with `limits` on `node`, before any process of
    /// the swarm starts. A service found half-made is removed and made again: no process of
    /// the swarm runs yet, so none holds it.
    pub fn hold(node: &Node<Transport>, limits: &ServiceLimits) -> Result<Self, IpcError> {
        let mut keeper = Self {
            held: Vec::new(),
            remade: Vec::new(),
        };
        let robots = u16::try_from(limits.robots()).unwrap_or(MAX_ROBOTS);
        let pubsub = MessagingPattern::PublishSubscribe;
        let event = MessagingPattern::Event;
        for robot in 1..=robots {
            keeper.keep(node, pubsub, || services::sensors(node, limits, robot))?;
            keeper.keep(node, pubsub, || services::actuation(node, limits, robot))?;
            keeper.keep(node, pubsub, || services::relay(node, limits, robot))?;
            let process = robot_process(robot);
            keeper.keep(node, event, || services::wake(node, limits, &process))?;
        }
        keeper.keep(node, event, || services::wake(node, limits, WORLD_PROCESS))?;
        keeper.keep(node, pubsub, || services::broadcast(node, limits))?;
        keeper.keep(node, pubsub, || services::heartbeat(node, limits))?;
        keeper.keep(node, pubsub, || services::stats(node, limits))?;
        keeper.keep(node, pubsub, || services::notes(node, limits))?;
        keeper.keep(node, pubsub, || services::world_status(node, limits))?;
        Ok(keeper)
    }

    /// How many services it holds.
    pub fn len(&self) -> usize {
        self.held.len()
    }

    /// Whether it holds none.
    pub fn is_empty(&self) -> bool {
        self.held.is_empty()
    }

    /// The services it found half-made, removed and made again.
    pub fn remade(&self) -> &[String] {
        &self.remade
    }

    fn keep<S: Any>(
        &mut self,
        node: &Node<Transport>,
        pattern: MessagingPattern,
        open: impl Fn() -> Result<S, IpcError>,
    ) -> Result<(), IpcError> {
        let service = match open() {
            Err(IpcError::HalfMade { service }) => {
                remove_half_made(node, &service, pattern)?;
                self.remade.push(service);
                open()?
            }
            other => other?,
        };
        self.held.push(Box::new(service));
        Ok(())
    }
}

/// Removes a half-made service. iceoryx2 removes one whose configuration was finished but
/// whose shared state was never made; one whose configuration was never finished it does not
/// even see, so that file is removed here.
#[allow(unsafe_code)]
fn remove_half_made(
    node: &Node<Transport>,
    name: &str,
    pattern: MessagingPattern,
) -> Result<(), IpcError> {
    let service = services::service_name(name)?;
    // SAFETY: iceoryx2 asks that no process use the service. A half-made service has no
    // port anyone could use, and the keeper runs before any process of the swarm starts.
    let removed = unsafe { node.force_remove_service(&service, pattern) }
        .map_err(|e| IpcError::port("remove half-made service", name, e))?;
    if removed {
        return Ok(());
    }
    let path = unfinished_config_path(node.config(), &service, pattern);
    match std::fs::remove_file(&path) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(IpcError::Io {
            action: "remove the unfinished configuration",
            path,
            source: e,
        }),
        _ => Ok(()),
    }
}

/// Where iceoryx2 0.10 keeps a service's static configuration.
fn unfinished_config_path(
    config: &Config,
    service: &ServiceName,
    pattern: MessagingPattern,
) -> PathBuf {
    use iceoryx2::service::service_hash::ServiceHash;
    let hash = ServiceHash::new::<<Transport as iceoryx2::service::Service>::ServiceNameHasher>(
        service, pattern,
    );
    let global = &config.global;
    let file = format!(
        "{}{}{}",
        global.prefix,
        hash.as_str(),
        global.service.static_config_storage_suffix
    );
    PathBuf::from(global.root_path().to_string())
        .join(global.service.directory.to_string())
        .join(file)
}

#[cfg(test)]
mod tests {
    use std::os::unix::fs::PermissionsExt;
    use std::path::Path;

    use super::*;
    use crate::{Namespace, RemovedOnDrop as Removed, names};

    fn files_under(dir: &Path) -> Vec<PathBuf> {
        let mut found = Vec::new();
        for entry in std::fs::read_dir(dir).into_iter().flatten().flatten() {
            let path = entry.path();
            if path.is_dir() {
                found.extend(files_under(&path));
            } else {
                found.push(path);
            }
        }
        found
    }

    fn service_count(ns: &Namespace) -> usize {
        let mut count = 0;
        <Transport as iceoryx2::service::Service>::list(ns.config(), |_| {
            count += 1;
            CallbackProgression::Continue
        })
        .unwrap();
        count
    }

    /// Leaves `group/stats` as a process killed while it created it would: its static
    /// configuration written, with `mode` (0o600 while iceoryx2 writes it, 0o400 once
    /// finished), and nothing else.
    fn leave_stats_half_made(ns: &Namespace, limits: &ServiceLimits, mode: u32) {
        let node = ns.create_node("robot-1").unwrap();
        let before = files_under(&ns.root());
        let stats = services::stats(&node, limits).unwrap();
        let made: Vec<PathBuf> = files_under(&ns.root())
            .into_iter()
            .filter(|f| !before.contains(f) && f.to_string_lossy().ends_with(".service"))
            .collect();
        assert_eq!(made.len(), 1, "{made:?}");
        let expected = unfinished_config_path(
            node.config(),
            &services::service_name(names::STATS_SERVICE).unwrap(),
            MessagingPattern::PublishSubscribe,
        );
        assert_eq!(made[0], expected);
        let config = std::fs::read(&made[0]).unwrap();
        drop(stats);
        drop(node);
        std::fs::write(&made[0], config).unwrap();
        std::fs::set_permissions(&made[0], std::fs::Permissions::from_mode(mode)).unwrap();
    }

    #[test]
    fn the_keeper_holds_every_service_of_the_swarm() {
        let ns = Removed(Namespace::new(&format!("keep-{}", std::process::id())).unwrap());
        let node = ns.0.create_node("supervisor").unwrap();
        let keeper = ServiceKeeper::hold(&node, &ServiceLimits::for_swarm(3)).unwrap();
        assert_eq!(keeper.len(), 3 * 4 + 6);
        assert_eq!(service_count(&ns.0), keeper.len());
        assert!(keeper.remade().is_empty());
        drop(keeper);
        assert_eq!(service_count(&ns.0), 0, "dropped, the services go");
    }

    #[test]
    fn a_half_made_service_is_refused_by_name_and_remade_by_the_keeper() {
        for (mode, left) in [(0o600, "unfinished"), (0o400, "without its shared state")] {
            let id = format!("half-{mode:o}-{}", std::process::id());
            let ns = Removed(Namespace::new(&id).unwrap());
            let limits = ServiceLimits::for_swarm(2);
            leave_stats_half_made(&ns.0, &limits, mode);
            let node = ns.0.create_node("supervisor").unwrap();
            let refused = services::stats(&node, &limits).map(|_| ());
            assert!(
                matches!(&refused, Err(IpcError::HalfMade { service }) if service == names::STATS_SERVICE),
                "{left}: {refused:?}"
            );
            let keeper = ServiceKeeper::hold(&node, &limits).unwrap();
            assert_eq!(
                keeper.remade(),
                [names::STATS_SERVICE.to_string()],
                "{left}"
            );
            let robot = ns.0.create_node("robot-2").unwrap();
            let stats = services::stats(&robot, &limits).unwrap();
            let (tx, rx) = (
                services::sender(&stats).unwrap(),
                services::receiver(&stats).unwrap(),
            );
            tx.send_copy(crate::messages::RoundReport::default())
                .unwrap();
            assert!(
                rx.receive().unwrap().is_some(),
                "{left}: the remade service carries samples"
            );
        }
    }
}
