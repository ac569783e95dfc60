//! The gateway process: its host's shared-memory ports on one side, a Zenoh session on the
//! other, and a loop that carries samples across by the rules of [`crate::routes`].

use std::collections::{HashMap, VecDeque};
use std::os::fd::{AsFd, OwnedFd};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use iceoryx2::node::Node;
use iceoryx2::prelude::ZeroCopySend;
use ipc_types::messages::{
    ActuationFrame, GroupBroadcast, Heartbeat, Note, RelayFrame, RoundReport, SensorFrame,
    WireBytes, WorldStatus,
};
use ipc_types::services::{
    self, Receiver, Sender, ServiceLimits, Wake, WakeListener, WakeNotifier,
};
use ipc_types::{
    Claimed, GATEWAY_JOINED_NODE, Holders, IpcError, Namespace, Origin, ProcessLock, Transport,
    host_namespace_id,
};
use swarm_config::{HostLayout, SwarmConfig};
use tracing::{info, warn};
use zenoh::Wait;
use zenoh::liveliness::LivelinessToken;
use zenoh::sample::SampleKind;

use crate::refusals::{LinkWarning, Refusals};
use crate::routes::{
    HostView, Identity, PlanError, Route, alive_key, alive_keys, gateway_key, gateway_keys,
    parse_alive_key, parse_gateway_key, parse_sample_key, sample_key, sample_keys, sample_prefix,
};
use crate::trust::{self, LinkSecurity};

/// How often the gateway looks without being woken: heartbeats and reports wake nobody.
const POLL: Duration = Duration::from_millis(2);
/// How often it lists its host's nodes, to say over Zenoh who lives here.
const LIST_EVERY: Duration = Duration::from_millis(50);
/// Samples taken from one port in one pass: a flood on one port cannot starve the others.
const SAMPLES_PER_PASS: usize = 64;
/// Arrivals from Zenoh kept until the loop takes them.
const INBOX_LIMIT: usize = 4096;

/// How to run a gateway.
#[derive(Debug, Clone)]
pub struct GatewayOptions {
    /// The swarm's configuration.
    pub config: SwarmConfig,
    /// Where every process of the swarm runs.
    pub layout: HostLayout,
    /// The swarm id, the same on every host.
    pub swarm: String,
    /// This host's name in the layout.
    pub host: String,
    /// Who its links let in.
    pub security: LinkSecurity,
    /// Zenoh's refusals of peers, heard in the log.
    pub refusals: Refusals,
}

/// Why a gateway could not run.
#[derive(Debug, thiserror::Error)]
pub enum GatewayError {
    /// This host is not one of the layout's.
    #[error(transparent)]
    Plan(#[from] PlanError),
    /// Its host's shared memory failed.
    #[error(transparent)]
    Ipc(#[from] IpcError),
    /// Zenoh refused its configuration or its session.
    #[error("zenoh: {0}")]
    Zenoh(String),
    /// The descriptor that wakes it on a Zenoh arrival could not be made.
    #[error("cannot make the gateway's eventfd")]
    EventFd(#[source] std::io::Error),
    /// The thread that lists the host's nodes could not be started.
    #[error("cannot start the gateway's listing thread")]
    Thread(#[source] std::io::Error),
}

fn zenoh_error(e: impl std::fmt::Display) -> GatewayError {
    GatewayError::Zenoh(e.to_string())
}

/// What a gateway carried over its life.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Carried {
    /// Local samples sent to other hosts.
    pub sent: u64,
    /// Samples from other hosts published here.
    pub taken: u64,
    /// Samples from other hosts refused: from a host that does not run the identity they
    /// name, of the wrong length, or for a service this host does not need.
    pub refused: u64,
    /// Local samples not sent: their publisher does not hold the identity they name.
    pub unverified: u64,
    /// Peers turned away: they showed no certificate of the swarm's.
    pub refused_peers: u64,
}

/// What the Zenoh side hands the loop.
enum Arrival {
    Sample {
        from: String,
        route: Route,
        bytes: Vec<u8>,
    },
    Alive {
        from: String,
        id: Identity,
        alive: bool,
    },
    Gateway {
        host: String,
        alive: bool,
    },
}

/// Arrivals from Zenoh's threads, and the eventfd that wakes the loop for them.
#[derive(Clone)]
struct Inbox {
    queue: Arc<Mutex<VecDeque<Arrival>>>,
    bell: Arc<OwnedFd>,
}

impl Inbox {
    fn new() -> Result<Self, GatewayError> {
        use rustix::event::{EventfdFlags, eventfd};
        let bell = eventfd(0, EventfdFlags::CLOEXEC | EventfdFlags::NONBLOCK)
            .map_err(|e| GatewayError::EventFd(e.into()))?;
        Ok(Self {
            queue: Arc::default(),
            bell: Arc::new(bell),
        })
    }

    fn push(&self, arrival: Arrival) {
        if let Ok(mut q) = self.queue.lock() {
            // a flood from a peer cannot grow the gateway without bound: the oldest goes, as
            // from a full subscriber buffer
            if q.len() >= INBOX_LIMIT {
                q.pop_front();
            }
            q.push_back(arrival);
        }
        let _ = rustix::io::write(&*self.bell, &1u64.to_ne_bytes());
    }

    fn take(&self) -> VecDeque<Arrival> {
        let mut count = [0u8; 8];
        let _ = rustix::io::read(&*self.bell, &mut count);
        self.queue
            .lock()
            .map(|mut q| std::mem::take(&mut *q))
            .unwrap_or_default()
    }
}

/// What one lane needs to send a sample out.
struct Out<'a> {
    view: &'a HostView,
    holders: &'a mut Holders,
    carried: &'a mut Carried,
}

/// Sends what every lane has for the other hosts, keeping the order in which one process
/// published them across services: the lanes are read against the causal order (a sample
/// seen on a later lane was published after any it may follow, which the earlier lanes, read
/// after it, then hold) and sent along it.
fn send_out(lanes: &[Box<dyn Lane>], out: &mut Out<'_>, session: &zenoh::Session) {
    let mut batches: Vec<Vec<Vec<u8>>> = lanes.iter().rev().map(|l| l.take_out(out)).collect();
    batches.reverse();
    for (lane, batch) in lanes.iter().zip(batches) {
        let key = lane.key();
        for bytes in batch {
            // blocked, never dropped: a lockstep world waits for every answer, and a member for
            // every hop of its round
            let sent = session
                .put(key, bytes)
                .express(true)
                .priority(zenoh::qos::Priority::RealTime)
                .congestion_control(zenoh::qos::CongestionControl::Block)
                .wait();
            if sent.is_ok() {
                out.carried.sent += 1;
            }
        }
    }
}

/// One service's ports, typed by what it carries.
trait Lane {
    fn route(&self) -> Route;
    /// The Zenoh key its samples leave this host on, spelled once when the lane opens.
    fn key(&self) -> &str;
    /// Takes every local sample that a peer elsewhere needs, as the bytes to send.
    fn take_out(&self, out: &mut Out<'_>) -> Vec<Vec<u8>>;
    /// Publishes `bytes` from host `from`; whether the rules let them in.
    fn take_in(&self, view: &HostView, from: &str, bytes: &[u8]) -> bool;
}

/// What a lane carries: a message of the swarm's, with the identity it claims.
trait Message: std::fmt::Debug + ZeroCopySend + WireBytes + Claimed + 'static {}

impl<T: std::fmt::Debug + ZeroCopySend + WireBytes + Claimed + 'static> Message for T {}

struct TypedLane<T: Message> {
    route: Route,
    key: String,
    rx: Option<Receiver<T>>,
    tx: Option<Sender<T>>,
}

/// The identity of the swarm's that `origin` names, if it names one.
fn identity_of(origin: Origin) -> Option<Identity> {
    match origin {
        Origin::World => Some(Identity::World),
        Origin::Robot(n) => formation::RobotId::new(n).ok().map(Identity::Robot),
        Origin::Unknown => None,
    }
}

impl<T: Message> Lane for TypedLane<T> {
    fn route(&self) -> Route {
        self.route
    }

    fn key(&self) -> &str {
        &self.key
    }

    fn take_out(&self, out: &mut Out<'_>) -> Vec<Vec<u8>> {
        let mut taken = Vec::new();
        let Some(rx) = &self.rx else { return taken };
        for _ in 0..SAMPLES_PER_PASS {
            let Ok(Some(sample)) = rx.receive() else {
                break;
            };
            let (message, publisher) = (*sample, sample.origin());
            drop(sample);
            let claim = message.claimed();
            let verified = claim.is_none_or(|c| out.holders.origin_of(publisher, c) == c);
            if !verified {
                out.carried.unverified += 1;
                continue;
            }
            if out.view.exports(self.route, claim.and_then(identity_of)) {
                taken.push(message.as_wire_bytes().to_vec());
            }
        }
        taken
    }

    fn take_in(&self, view: &HostView, from: &str, bytes: &[u8]) -> bool {
        let (Some(tx), Some(message)) = (&self.tx, T::from_wire_bytes(bytes)) else {
            return false;
        };
        if !view.imports(from, self.route, message.claimed().and_then(identity_of)) {
            return false;
        }
        tx.send_copy(message).is_ok()
    }
}

fn lane<T: Message>(
    (route, key): (Route, String),
    service: &services::PubSub<T>,
    (takes_out, brings_in): (bool, bool),
) -> Result<Box<dyn Lane>, IpcError> {
    Ok(Box::new(TypedLane {
        route,
        key,
        rx: takes_out.then(|| services::receiver(service)).transpose()?,
        tx: brings_in.then(|| services::sender(service)).transpose()?,
    }))
}

/// Whether any sample on `route` could go out from here, or come in: a port is opened only
/// where one could (a publisher too many would take a respawned robot's slot).
fn directions(view: &HostView, route: Route) -> (bool, bool) {
    let ids: Vec<Option<Identity>> = match route {
        Route::Notes => vec![None],
        _ => view.identities().map(Some).collect(),
    };
    let out = ids.iter().any(|&c| view.exports(route, c));
    let hosts: Vec<String> = view
        .identities()
        .map(|i| view.host_of(i).to_string())
        .collect();
    let back = hosts
        .iter()
        .any(|h| ids.iter().any(|&c| view.imports(h, route, c)));
    (out, back)
}

/// Where a route comes in the order samples cross: a process publishes what its peers act on
/// before it answers (a pivot its broadcast before its actuation; the world answers no one),
/// so a sample that may follow another from the same process crosses after it.
fn causal_rank(route: Route) -> u8 {
    match route {
        Route::Sensors(_) => 0,
        Route::Heartbeat => 1,
        Route::Relay(_) => 2,
        Route::Broadcast => 3,
        Route::Stats => 4,
        Route::Actuation(_) => 5,
        Route::Notes => 6,
        Route::Status => 7,
    }
}

fn open_lanes(
    node: &Node<Transport>,
    limits: &ServiceLimits,
    view: &HostView,
    swarm: &str,
) -> Result<Vec<Box<dyn Lane>>, IpcError> {
    let mut lanes = Vec::new();
    let mut routes = Route::all(view.robots());
    routes.sort_by_key(|&r| causal_rank(r));
    for route in routes {
        let dirs = directions(view, route);
        if dirs == (false, false) {
            continue;
        }
        let route_key = (route, sample_key(swarm, view.here(), route));
        let lane = match route {
            Route::Sensors(id) => {
                lane::<SensorFrame>(route_key, &services::sensors(node, limits, id.get())?, dirs)?
            }
            Route::Actuation(id) => lane::<ActuationFrame>(
                route_key,
                &services::actuation(node, limits, id.get())?,
                dirs,
            )?,
            Route::Relay(id) => {
                lane::<RelayFrame>(route_key, &services::relay(node, limits, id.get())?, dirs)?
            }
            Route::Broadcast => {
                lane::<GroupBroadcast>(route_key, &services::broadcast(node, limits)?, dirs)?
            }
            Route::Heartbeat => {
                lane::<Heartbeat>(route_key, &services::heartbeat(node, limits)?, dirs)?
            }
            Route::Stats => lane::<RoundReport>(route_key, &services::stats(node, limits)?, dirs)?,
            Route::Notes => lane::<Note>(route_key, &services::notes(node, limits)?, dirs)?,
            Route::Status => {
                lane::<WorldStatus>(route_key, &services::world_status(node, limits)?, dirs)?
            }
        };
        lanes.push(lane);
    }
    Ok(lanes)
}

fn zenoh_config(options: &GatewayOptions) -> Result<zenoh::Config, GatewayError> {
    let here = options
        .layout
        .get(&options.host)
        .ok_or_else(|| GatewayError::Zenoh(format!("no host `{}`", options.host)))?;
    let protocol = options.security.protocol();
    // each pair of hosts has one link, dialled by the later of the two in the layout: two
    // dialling each other at once made two sessions, and the one Zenoh closed took samples
    // with it (and a restarted host dials again, or is dialled again, all the same)
    let earlier: Vec<String> = options
        .layout
        .host
        .iter()
        .take_while(|h| h.name != options.host)
        .map(|h| format!("\"{}\"", h.endpoint_over(protocol)))
        .collect();
    // a lost peer is found within the robots' own liveness deadline
    let lease = options.config.liveness().deadline_ms.clamp(100, 10_000);
    let mut config = zenoh::Config::default();
    let base = [
        ("mode", "\"peer\"".to_string()),
        (
            "listen/endpoints",
            format!("[\"{}\"]", here.endpoint_over(protocol)),
        ),
        ("connect/endpoints", format!("[{}]", earlier.join(","))),
        ("scouting/multicast/enabled", "false".to_string()),
        ("scouting/gossip/enabled", "false".to_string()),
        ("transport/link/tx/lease", lease.to_string()),
        // a host back from a long cut is dialled again within a second: Zenoh's own back-off
        // grows to seconds, and a dial begun during a cut waits out QUIC's handshake retries
        // (seconds apart by then) for Zenoh's whole open timeout (docs/PERFORMANCE.md)
        ("transport/unicast/open_timeout", "500".to_string()),
        (
            "connect/retry",
            "{period_init_ms:100,period_max_ms:500,period_increase_factor:2}".to_string(),
        ),
    ]
    .map(|(k, v)| (k.to_string(), v));
    let trust = trust::settings(&options.swarm, &options.layout, &options.security);
    for (key, value) in base.into_iter().chain(trust) {
        config
            .insert_json5(&key, &value)
            .map_err(|e| GatewayError::Zenoh(format!("{key}: {e}")))?;
    }
    Ok(config)
}

/// Says, once each, which peers Zenoh turned away since the last look, and what else its
/// links warned of.
fn report_refusals(refusals: &Refusals, carried: &mut Carried) {
    for warning in refusals.take() {
        match warning {
            LinkWarning::Refused(cause) => {
                carried.refused_peers += 1;
                warn!(
                    %cause,
                    refused_peers = carried.refused_peers,
                    "refused a peer: it did not show the swarm's credentials"
                );
            }
            LinkWarning::Other(what) => warn!(%what, "zenoh link"),
        }
    }
}

/// The gateway's hold on its host: the identities it stands in for, the nodes that show the
/// remote ones alive, and what it tells the other hosts lives here.
struct StandIn {
    locks: HashMap<Identity, ProcessLock>,
    listeners: Vec<WakeListener>,
    wake: HashMap<Identity, WakeNotifier>,
    proxies: HashMap<Identity, Node<Transport>>,
    tokens: HashMap<Identity, LivelinessToken>,
    /// The other hosts whose gateways are up.
    gateways: std::collections::BTreeSet<String>,
    /// Held while every other host's gateway is met.
    joined: Option<Node<Transport>>,
}

impl StandIn {
    fn take(
        ns: &Namespace,
        node: &Node<Transport>,
        limits: &ServiceLimits,
        view: &HostView,
    ) -> Result<Self, GatewayError> {
        let mut locks = HashMap::new();
        let mut listeners = Vec::new();
        for id in view.stands_in_for() {
            locks.insert(id, ns.lock_process(&id.process())?);
            listeners.push(services::listener(&services::wake(
                node,
                limits,
                &id.process(),
            )?)?);
        }
        let mut wake = HashMap::new();
        for id in view.identities().filter(|&i| view.is_local(i)) {
            let service = services::wake(node, limits, &id.process())?;
            wake.insert(id, services::notifier(&service)?);
        }
        Ok(Self {
            locks,
            listeners,
            wake,
            proxies: HashMap::new(),
            tokens: HashMap::new(),
            gateways: Default::default(),
            joined: None,
        })
    }

    /// A remote identity came alive or went: its node here follows.
    fn remote(&mut self, ns: &Namespace, view: &HostView, from: &str, id: Identity, alive: bool) {
        if view.is_local(id) || view.host_of(id) != from {
            return;
        }
        if !alive {
            if self.proxies.remove(&id).is_some() {
                info!(identity = %id.process(), host = from, "gone on its host");
            }
            return;
        }
        if let std::collections::hash_map::Entry::Vacant(slot) = self.proxies.entry(id) {
            match ns.create_node(&id.process()) {
                Ok(node) => {
                    info!(identity = %id.process(), host = from, "alive on its host");
                    slot.insert(node);
                    // a holder anew, after the node: a listing that showed the identity gone
                    // cannot speak of this holding, and one before the node never read it
                    if let Some(lock) = self.locks.get_mut(&id)
                        && let Err(e) = lock.renew()
                    {
                        warn!(identity = %id.process(), "cannot renew its lock: {e}");
                    }
                }
                Err(e) => warn!(identity = %id.process(), "cannot stand in: {e}"),
            }
        }
    }

    /// Host `host`'s gateway came up or went; while every other host's is up, the supervisor
    /// here is shown (by a node) that the hosts are joined.
    fn gateway(&mut self, ns: &Namespace, layout: &HostLayout, here: &str, host: String, up: bool) {
        if host == here || layout.get(&host).is_none() {
            return;
        }
        if !up {
            warn!(host = %host, "its gateway is gone");
            self.gateways.remove(&host);
            // the supervisor here tells a cut (the hosts apart) from a world that ended
            self.joined = None;
            return;
        }
        info!(host = %host, "met its gateway");
        self.gateways.insert(host);
        self.join_if_all_met(ns, layout, here);
    }

    fn join_if_all_met(&mut self, ns: &Namespace, layout: &HostLayout, here: &str) {
        let all = layout
            .host
            .iter()
            .filter(|h| h.name != here)
            .all(|h| self.gateways.contains(&h.name));
        if all && self.joined.is_none() {
            match ns.create_node(GATEWAY_JOINED_NODE) {
                Ok(node) => {
                    info!("joined to every host");
                    self.joined = Some(node);
                }
                Err(e) => warn!("cannot say the hosts are joined: {e}"),
            }
        }
    }

    /// Tells the other hosts which of this host's identities live: `alive`, as listed.
    fn announce(
        &mut self,
        alive: Vec<Identity>,
        view: &HostView,
        session: &zenoh::Session,
        swarm: &str,
    ) {
        self.tokens.retain(|id, _| alive.contains(id));
        for id in alive {
            if self.tokens.contains_key(&id) {
                continue;
            }
            let key = alive_key(swarm, view.here(), id);
            match session.liveliness().declare_token(key).wait() {
                Ok(token) => {
                    self.tokens.insert(id, token);
                }
                Err(e) => warn!(identity = %id.process(), "cannot announce: {e}"),
            }
        }
    }
}

/// This host's identities whose nodes are alive, listed every [`LIST_EVERY`] in a thread of
/// its own: a listing reads a few files per node, about a millisecond, and in the loop it held
/// every sample crossing up that long (the p99 of a hop between hosts). With no world here,
/// the thread is also its host's cleaner of dead nodes.
struct LocalListing {
    newest: Arc<Mutex<Option<Vec<Identity>>>>,
    stop: Arc<std::sync::atomic::AtomicBool>,
}

impl LocalListing {
    fn spawn(ns: Namespace, view: &HostView) -> Result<Self, GatewayError> {
        let local: Vec<Identity> = view.identities().filter(|&i| view.is_local(i)).collect();
        let cleans = !view.is_local(Identity::World);
        let listing = Self {
            newest: Arc::default(),
            stop: Arc::default(),
        };
        let (newest, stop) = (listing.newest.clone(), listing.stop.clone());
        std::thread::Builder::new()
            .name("listing".into())
            .spawn(move || {
                while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                    if let Ok(nodes) = ns.nodes() {
                        let alive = nodes
                            .iter()
                            .filter(|n| n.alive)
                            .filter_map(|n| n.name.as_deref().and_then(Identity::of_process))
                            .filter(|i| local.contains(i))
                            .collect();
                        if let Ok(mut slot) = newest.lock() {
                            *slot = Some(alive);
                        }
                        if cleans && nodes.iter().any(|n| !n.alive) {
                            let _ = ns.remove_dead_nodes();
                        }
                    }
                    std::thread::sleep(LIST_EVERY);
                }
            })
            .map_err(GatewayError::Thread)?;
        Ok(listing)
    }

    /// The newest listing not yet taken.
    fn take(&self) -> Option<Vec<Identity>> {
        self.newest.try_lock().ok()?.take()
    }
}

impl Drop for LocalListing {
    fn drop(&mut self) {
        self.stop.store(true, std::sync::atomic::Ordering::Relaxed);
    }
}

/// Hands the loop every change of the liveliness tokens of `keys`, as `arrival` reads them
/// (a token's key, and whether it came or went), those already declared first.
fn liveliness(
    session: &zenoh::Session,
    keys: String,
    inbox: &Inbox,
    arrival: impl Fn(&str, bool) -> Option<Arrival> + Send + Sync + 'static,
) -> Result<(), GatewayError> {
    let inbox = inbox.clone();
    session
        .liveliness()
        .declare_subscriber(keys)
        .history(true)
        .callback(move |sample| {
            let alive = sample.kind() == SampleKind::Put;
            if let Some(a) = arrival(sample.key_expr().as_str(), alive) {
                inbox.push(a);
            }
        })
        .background()
        .wait()
        .map_err(zenoh_error)
}

fn subscribe(
    session: &zenoh::Session,
    swarm: &str,
    robots: u16,
    inbox: &Inbox,
) -> Result<(), GatewayError> {
    let (prefix, i) = (sample_prefix(swarm), inbox.clone());
    session
        .declare_subscriber(sample_keys(swarm))
        // what this gateway sends is for the others
        .allowed_origin(zenoh::sample::Locality::Remote)
        .callback(move |sample| {
            if let Some((from, route)) =
                parse_sample_key(&prefix, sample.key_expr().as_str(), robots)
            {
                let bytes = sample.payload().to_bytes().into_owned();
                i.push(Arrival::Sample { from, route, bytes });
            }
        })
        .background()
        .wait()
        .map_err(zenoh_error)?;
    let s = swarm.to_string();
    liveliness(session, alive_keys(swarm), inbox, move |key, alive| {
        let (from, id) = parse_alive_key(&s, key)?;
        Some(Arrival::Alive { from, id, alive })
    })?;
    let s = swarm.to_string();
    liveliness(session, gateway_keys(swarm), inbox, move |key, alive| {
        let host = parse_gateway_key(&s, key)?;
        Some(Arrival::Gateway { host, alive })
    })?;
    Ok(())
}

/// How long a gateway on the world's host waits for the world to free a dead predecessor's
/// ports, before it frees them itself.
const PREDECESSOR_PATIENCE: Duration = Duration::from_secs(2);

/// A killed gateway leaves its node and its stand-ins' nodes dead, with their ports. On a
/// host without the world the gateway is the cleaner of dead nodes, so a new one frees them
/// itself; on the world's host it waits for the world to, as a restarted robot does.
fn free_a_dead_predecessor(ns: &Namespace, view: &HostView) -> Result<(), GatewayError> {
    let waited = if view.is_local(Identity::World) {
        ns.await_dead_predecessor("gateway", PREDECESSOR_PATIENCE)?
    } else {
        let start = Instant::now();
        for name in ns.remove_dead_nodes()? {
            info!(node = %name, "removed the stale resources of a dead process");
        }
        start.elapsed()
    };
    if waited >= Duration::from_millis(1) {
        info!(
            waited_ms = waited.as_millis() as u64,
            "freed a dead predecessor's ports"
        );
    }
    Ok(())
}

/// Publishes a sample that came in from host `from` on `route`, if the rules let it in, and
/// wakes those it is for; counts it either way.
fn take_in(
    lane: Option<&dyn Lane>,
    view: &HostView,
    stand_in: &StandIn,
    (from, route, bytes): (&str, Route, &[u8]),
    carried: &mut Carried,
) {
    if !lane.is_some_and(|l| l.take_in(view, from, bytes)) {
        carried.refused += 1;
        if carried.refused <= 10 || carried.refused.is_power_of_two() {
            warn!(from = %from, ?route, refused = carried.refused, "refused a sample");
        }
        return;
    }
    carried.taken += 1;
    for id in view.wakes(route) {
        if let Some(n) = stand_in.wake.get(&id) {
            let _ = n.notify();
        }
    }
}

/// The gateway's Zenoh session and what it declared on it.
struct Link {
    session: zenoh::Session,
    _up: LivelinessToken,
}

impl Link {
    /// Opens the session, subscribes and says this host's gateway is up.
    fn open(options: &GatewayOptions, inbox: &Inbox) -> Result<Self, GatewayError> {
        let session = zenoh::open(zenoh_config(options)?)
            .wait()
            .map_err(zenoh_error)?;
        subscribe(&session, &options.swarm, options.config.swarm.robots, inbox)?;
        let up = session
            .liveliness()
            .declare_token(gateway_key(&options.swarm, &options.host))
            .wait()
            .map_err(zenoh_error)?;
        Ok(Self { session, _up: up })
    }
}

/// Runs the gateway of host `options.host` until SIGINT or SIGTERM.
pub fn run(options: &GatewayOptions) -> Result<Carried, GatewayError> {
    let robots = options.config.swarm.robots;
    let view = HostView::new(&options.layout, &options.host, robots)?;
    let ns = Namespace::new(&host_namespace_id(&options.swarm, &options.host))?;
    ns.adopt_as_global()?;
    free_a_dead_predecessor(&ns, &view)?;
    let node = ns.create_node("gateway")?;
    let limits = ServiceLimits::for_swarm(robots);
    let mut stand_in = StandIn::take(&ns, &node, &limits, &view)?;
    let lanes = open_lanes(&node, &limits, &view, &options.swarm)?;
    let by_route: HashMap<Route, usize> = lanes
        .iter()
        .enumerate()
        .map(|(i, l)| (l.route(), i))
        .collect();
    let mut holders = Holders::new(&ns, robots);
    let inbox = Inbox::new()?;
    let link = Link::open(options, &inbox)?;
    stand_in.join_if_all_met(&ns, &options.layout, &options.host);
    if options.security == LinkSecurity::Insecure {
        warn!("links are plain TCP: any process that reaches this host's port may join");
    }
    info!(
        host = %options.host,
        links = options.security.protocol(),
        stands_in_for = ?view.stands_in_for().iter().map(|i| i.process()).collect::<Vec<_>>(),
        lanes = lanes.len(),
        "gateway up"
    );
    let mut carried = Carried::default();
    let listing = LocalListing::spawn(ns.clone(), &view)?;
    loop {
        let woke =
            services::wait_on_listeners(&stand_in.listeners, Some(inbox.bell.as_fd()), POLL)?;
        if woke == Wake::Stop {
            break;
        }
        let mut out = Out {
            view: &view,
            holders: &mut holders,
            carried: &mut carried,
        };
        send_out(&lanes, &mut out, &link.session);
        for arrival in inbox.take() {
            match arrival {
                Arrival::Sample { from, route, bytes } => {
                    let lane = by_route.get(&route).map(|&i| lanes[i].as_ref());
                    take_in(lane, &view, &stand_in, (&from, route, &bytes), &mut carried);
                }
                Arrival::Alive { from, id, alive } => stand_in.remote(&ns, &view, &from, id, alive),
                Arrival::Gateway { host, alive } => {
                    stand_in.gateway(&ns, &options.layout, &options.host, host, alive)
                }
            }
        }
        if let Some(alive) = listing.take() {
            stand_in.announce(alive, &view, &link.session, &options.swarm);
            report_refusals(&options.refusals, &mut carried);
        }
    }
    info!(?carried, "gateway stops");
    Ok(carried)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zenoh_takes_a_gateways_whole_configuration() {
        let layout = HostLayout::from_toml(
            "[[host]]\nname = \"a\"\naddress = \"10.77.0.1\"\nrobots = [1, 2]\nworld = true\n\n[[host]]\nname = \"b\"\naddress = \"10.77.0.2\"\nrobots = [3]\n",
            "hosts.toml",
            3,
        )
        .unwrap();
        for host in ["a", "b"] {
            let options = GatewayOptions {
                config: SwarmConfig::default(),
                layout: layout.clone(),
                swarm: "s1".to_string(),
                host: host.to_string(),
                security: LinkSecurity::Insecure,
                refusals: Refusals::default(),
            };
            let config = zenoh_config(&options).unwrap();
            let dials = config.get_json("connect/endpoints").unwrap();
            // the later host dials the earlier, never both ways
            let expected = if host == "b" {
                "[\"tcp/10.77.0.1:7447\"]"
            } else {
                "[]"
            };
            assert_eq!(
                dials.replace(' ', ""),
                expected.replace(' ', ""),
                "host {host}"
            );
        }
    }
}
