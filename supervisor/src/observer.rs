//! A process that watches a swarm from outside (the launcher, a fault injector, a benchmark,
//! a test): its node on the swarm's services, and the samples it takes, each only from the
//! process that holds the identity it claims. A stranger's world status, broadcast or
//! heartbeat moves no observer: a forged heartbeat's pid, say, would otherwise be a process
//! a fault plan kills.

use std::cell::RefCell;

use iceoryx2::node::Node;
use ipc_types::messages::{
    ActuationFrame, GroupBroadcast, Heartbeat, Note, RoundReport, WorldStatus,
};
use ipc_types::services::{self, Receiver, Sender, ServiceLimits};
use ipc_types::{Claimed, Holders, IpcError, Namespace, Transport};

/// Most samples taken from one service in one look: a flood does not hold the observer up.
const SAMPLES_PER_LOOK: usize = 1024;

/// An observer's node on one swarm, and who holds each of its identities.
pub struct Observer {
    // taking a sample reads the holders' lock files again now and then, behind `&self`
    holders: RefCell<Holders>,
    limits: ServiceLimits,
    node: Node<Transport>,
}

impl Observer {
    /// Attaches to swarm `ns` of `robots` robots as the node `name`.
    pub fn attach(ns: &Namespace, name: &str, robots: u16) -> Result<Self, IpcError> {
        Ok(Self {
            holders: RefCell::new(Holders::new(ns, robots)),
            limits: ServiceLimits::for_swarm(robots),
            node: ns.create_node(name)?,
        })
    }

    /// Its node, for pauses and ports of its own. Ports made on it must be dropped first.
    pub fn node(&self) -> &Node<Transport> {
        &self.node
    }

    /// The limits of the swarm's services.
    pub fn limits(&self) -> &ServiceLimits {
        &self.limits
    }

    /// A subscriber to the world's progress.
    pub fn world_status(&self) -> Result<Receiver<WorldStatus>, IpcError> {
        services::receiver(&services::world_status(&self.node, &self.limits)?)
    }

    /// A subscriber to the pivots' broadcasts.
    pub fn broadcasts(&self) -> Result<Receiver<GroupBroadcast>, IpcError> {
        services::receiver(&services::broadcast(&self.node, &self.limits)?)
    }

    /// A subscriber to every robot's heartbeats.
    pub fn heartbeats(&self) -> Result<Receiver<Heartbeat>, IpcError> {
        services::receiver(&services::heartbeat(&self.node, &self.limits)?)
    }

    /// A subscriber to the members' round reports.
    pub fn round_reports(&self) -> Result<Receiver<RoundReport>, IpcError> {
        services::receiver(&services::stats(&self.node, &self.limits)?)
    }

    /// A subscriber to robot `robot`'s answers to the world.
    pub fn actuations(&self, robot: u16) -> Result<Receiver<ActuationFrame>, IpcError> {
        services::receiver(&services::actuation(&self.node, &self.limits, robot)?)
    }

    /// A subscriber to the notes published into the world's recording.
    pub fn notes_taken(&self) -> Result<Receiver<Note>, IpcError> {
        services::receiver(&services::notes(&self.node, &self.limits)?)
    }

    /// A publisher of notes into the world's recording.
    pub fn notes(&self) -> Result<Sender<Note>, IpcError> {
        services::sender(&services::notes(&self.node, &self.limits)?)
    }

    /// Every sample waiting in `rx`, in order, with who published it: the identity it claims
    /// when its publisher holds it, else [`ipc_types::Origin::Unknown`].
    pub fn take_with_origin<T>(&self, rx: &Receiver<T>) -> Vec<(T, ipc_types::Origin)>
    where
        T: Copy + std::fmt::Debug + iceoryx2::prelude::ZeroCopySend + Claimed + 'static,
    {
        let mut out = Vec::new();
        let mut holders = self.holders.borrow_mut();
        for _ in 0..SAMPLES_PER_LOOK {
            let Ok(Some(sample)) = rx.receive() else {
                break;
            };
            let from = holders.sender_of(sample.origin(), &*sample);
            out.push((*sample, from));
        }
        out
    }

    /// The samples waiting in `rx` that the identity each claims ([`Claimed`]) published, in
    /// order; the others are dropped.
    pub fn take<T>(&self, rx: &Receiver<T>) -> Vec<T>
    where
        T: Copy + std::fmt::Debug + iceoryx2::prelude::ZeroCopySend + Claimed + 'static,
    {
        self.take_with_origin(rx)
            .into_iter()
            .filter(|(s, from)| s.claimed().is_none_or(|claim| *from == claim))
            .map(|(s, _)| s)
            .collect()
    }
}
