//! A tap on any one service of a running swarm: every sample, with the identity that
//! published it, as JSON (`swarm echo`, `swarm hz`). A tap only subscribes: publishers never
//! wait on it, and a lockstep world does not know it is there.

use iceoryx2::prelude::ZeroCopySend;
use ipc_types::messages::{
    ActuationFrame, GroupBroadcast, Heartbeat, Note, RelayFrame, RoundReport, SensorFrame,
    WorldStatus,
};
use ipc_types::names::Service;
use ipc_types::services::{self, Receiver, ServiceLimits};
use ipc_types::{Claimed, IpcError, Namespace, Origin, Transport};
use swarm_export::json::Json;

use crate::observer::Observer;

/// One sample taken.
#[derive(Debug, Clone, PartialEq)]
pub struct Tapped {
    /// Who published it: the identity it claims when its publisher holds it, else unknown.
    pub from: Origin,
    /// Whether it names an identity its publisher does not hold (a note claims none: never).
    pub stranger: bool,
    /// When it was taken (CLOCK_MONOTONIC ns).
    pub taken_ns: u64,
    /// The message as JSON, when asked for.
    pub json: Option<String>,
}

enum AnyReceiver {
    Sensors(Receiver<SensorFrame>),
    Actuation(Receiver<ActuationFrame>),
    Relay(Receiver<RelayFrame>),
    Broadcast(Receiver<GroupBroadcast>),
    Heartbeat(Receiver<Heartbeat>),
    Stats(Receiver<RoundReport>),
    Notes(Receiver<Note>),
    Status(Receiver<WorldStatus>),
}

/// A subscriber to one service of a swarm.
pub struct Tap {
    // dropped before the observer's node it was made on
    rx: AnyReceiver,
    observer: Observer,
}

impl Tap {
    /// Subscribes to `service` of swarm `ns` of `robots` robots, as node `name`.
    pub fn attach(
        ns: &Namespace,
        name: &str,
        service: Service,
        robots: u16,
    ) -> Result<Self, IpcError> {
        let observer = Observer::attach(ns, name, robots)?;
        let rx = receiver(observer.node(), observer.limits(), service)?;
        Ok(Self { rx, observer })
    }

    /// Its node, for a signal-aware pause.
    pub fn node(&self) -> &iceoryx2::node::Node<Transport> {
        self.observer.node()
    }

    /// Every sample waiting, in order, into `out`; each as JSON too if `as_json`.
    pub fn take(&mut self, out: &mut Vec<Tapped>, as_json: bool) {
        let o = &self.observer;
        match &self.rx {
            AnyReceiver::Sensors(rx) => taken(o, rx, as_json, out),
            AnyReceiver::Actuation(rx) => taken(o, rx, as_json, out),
            AnyReceiver::Relay(rx) => taken(o, rx, as_json, out),
            AnyReceiver::Broadcast(rx) => taken(o, rx, as_json, out),
            AnyReceiver::Heartbeat(rx) => taken(o, rx, as_json, out),
            AnyReceiver::Stats(rx) => taken(o, rx, as_json, out),
            AnyReceiver::Notes(rx) => taken(o, rx, as_json, out),
            AnyReceiver::Status(rx) => taken(o, rx, as_json, out),
        }
    }
}

fn receiver(
    node: &iceoryx2::node::Node<Transport>,
    limits: &ServiceLimits,
    service: Service,
) -> Result<AnyReceiver, IpcError> {
    use services::receiver as rx;
    Ok(match service {
        Service::Sensors(id) => AnyReceiver::Sensors(rx(&services::sensors(node, limits, id)?)?),
        Service::Actuation(id) => {
            AnyReceiver::Actuation(rx(&services::actuation(node, limits, id)?)?)
        }
        Service::Relay(id) => AnyReceiver::Relay(rx(&services::relay(node, limits, id)?)?),
        Service::Broadcast => AnyReceiver::Broadcast(rx(&services::broadcast(node, limits)?)?),
        Service::Heartbeat => AnyReceiver::Heartbeat(rx(&services::heartbeat(node, limits)?)?),
        Service::Stats => AnyReceiver::Stats(rx(&services::stats(node, limits)?)?),
        Service::Notes => AnyReceiver::Notes(rx(&services::notes(node, limits)?)?),
        Service::Status => AnyReceiver::Status(rx(&services::world_status(node, limits)?)?),
    })
}

fn taken<T>(observer: &Observer, rx: &Receiver<T>, as_json: bool, out: &mut Vec<Tapped>)
where
    T: Copy + std::fmt::Debug + ZeroCopySend + Claimed + Json + 'static,
{
    let taken_ns = ipc_types::process::monotonic_ns();
    for (sample, from) in observer.take_with_origin(rx) {
        out.push(Tapped {
            from,
            stranger: sample.claimed().is_some_and(|claim| claim != from),
            taken_ns,
            json: as_json.then(|| sample.to_json()),
        });
    }
}
