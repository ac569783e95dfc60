//! The transport floor: a bare relay of the swarm's topology (member 0 → 1 → … → pivot, then
//! the pivot's broadcast to every other member) with no runtime around it, over iceoryx2 or
//! over Unix domain sockets. Each member is its own process (`swarm relay-node`); what it
//! measures is what the transport itself costs, to hold the swarm's rounds against.
//!
//! Every member writes `member-<i>.csv` (`round,sent_ns,received_ns`): when it sent its relay
//! hop (the pivot: its broadcast) and when it had the broadcast (the pivot: when it sent it).
//!
//! Started by a world ([`WorldStart`], iceoryx2 only), the relay runs the swarm's whole path:
//! one more process, as the swarm's world does, publishes a frame to every member and wakes
//! each; member 0 relays on its frame, and every member answers the world once it has the
//! round's broadcast (the pivot: once it sent it). The world writes `world.csv`
//! (`round,frames_ns,last_answer_sent_ns,answers`): sense to act, timed as the swarm's world
//! times it.

use std::io::{Read, Write};
use std::os::unix::net::{UnixListener, UnixStream};
use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use formation::Chains;
use iceoryx2::node::Node;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::Service;
use ipc_types::process::monotonic_ns;
use ipc_types::{FutexTransport, Namespace, Transport};
use serde::Serialize;
pub use swarm_config::WaitMode;

/// Which transport a bare relay runs over.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum FloorTransport {
    /// iceoryx2 publish-subscribe with one wake event per member, waited on directly.
    Iceoryx2,
    /// The same over a service variant whose event is a semaphore in shared memory (a futex):
    /// the fastest wake-up iceoryx2 offers, at the price of blocking waits.
    #[value(name = "iceoryx2-futex")]
    #[serde(rename = "iceoryx2-futex")]
    Iceoryx2Futex,
    /// Unix domain stream sockets, one per link.
    Uds,
}

/// One member of a bare relay.
#[derive(Debug, Clone)]
pub struct FloorMember {
    /// Its place in the relay, from 0; the last is the pivot.
    pub index: usize,
    /// Members in the relay.
    pub members: usize,
    /// Transport.
    pub transport: FloorTransport,
    /// Waiting.
    pub mode: WaitMode,
    /// Bytes of a relay message.
    pub relay_bytes: usize,
    /// Bytes of a broadcast.
    pub broadcast_bytes: usize,
    /// Rounds member 0 starts.
    pub rounds: u64,
    /// Rounds per second.
    pub rate_hz: f64,
    /// Directory of the sockets, the ready marks and the results.
    pub dir: PathBuf,
    /// iceoryx2 namespace id.
    pub swarm: String,
    /// A world-like process starts each round with a frame to every member, and takes their
    /// answers; it is the process of index `members`.
    pub world: Option<WorldStart>,
}

/// The message sizes of a relay started by a world.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WorldStart {
    /// Bytes of a frame from the world to a member.
    pub frame_bytes: usize,
    /// Bytes of a member's answer to the world.
    pub answer_bytes: usize,
}

impl FloorMember {
    /// The processes of the relay: its members, and its world if it has one.
    fn processes(&self) -> usize {
        self.members + usize::from(self.world.is_some())
    }

    /// Whether this process is the relay's world.
    fn is_world(&self) -> bool {
        self.world.is_some() && self.index == self.members
    }

    /// How the members before the pivot relay into it: started by a world, whose frames start
    /// every chain, as the swarm's roster does; else as one chain.
    fn chains(&self) -> Chains {
        let followers = self.members.saturating_sub(1);
        if self.world.is_some() {
            Chains::of(followers)
        } else {
            Chains::one(followers)
        }
    }

    /// Where member `i` relays: the next of its chain, or the pivot from a chain's last.
    fn next_of(&self, i: usize) -> usize {
        self.chains().next(i).unwrap_or(self.members - 1)
    }
}

/// The round number that tells every member to finish.
const END: u64 = u64::MAX;
/// Longest wait for one message before looking again (a lost wake-up costs this much).
const SLICE: Duration = Duration::from_millis(5);

/// The links of a member, whatever the transport.
trait Links {
    /// Sends round `round` to the next member.
    fn relay(&mut self, round: u64) -> anyhow::Result<()>;
    /// Sends round `round` to every other member (pivot).
    fn broadcast(&mut self, round: u64) -> anyhow::Result<()>;
    /// The next relay message that has come, if any.
    fn take_relay(&mut self) -> anyhow::Result<Option<u64>>;
    /// The next broadcast that has come, if any.
    fn take_broadcast(&mut self) -> anyhow::Result<Option<u64>>;
    /// Sleeps until a message may have come, or `timeout`.
    fn wait(&mut self, timeout: Duration) -> anyhow::Result<()>;
    /// The next frame from the world that has come, if any (none without a world).
    fn take_frame(&mut self) -> anyhow::Result<Option<u64>> {
        Ok(None)
    }
    /// Answers the world for round `round` (nothing without a world).
    fn answer(&mut self, _round: u64) -> anyhow::Result<()> {
        Ok(())
    }
}

/// Marks `stage` reached by member `m.index` and waits until every member has reached it:
/// members are separate processes that start in any order.
fn barrier(m: &FloorMember, stage: &str) -> anyhow::Result<()> {
    let mark = |i: usize| m.dir.join(format!("{stage}-{i}"));
    std::fs::write(mark(m.index), b"")?;
    let end = Instant::now() + Duration::from_secs(20);
    while (0..m.processes()).any(|i| !mark(i).exists()) {
        if Instant::now() > end {
            bail!("the other members did not reach `{stage}` within 20 s");
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    Ok(())
}

/// Runs one member to the end and writes its `member-<i>.csv`.
pub fn run_member(m: &FloorMember) -> anyhow::Result<()> {
    if m.members < 2 || m.index >= m.processes() {
        bail!(
            "member {} of {}: a relay needs 2 or more members",
            m.index,
            m.members
        );
    }
    if m.world.is_some() && m.transport == FloorTransport::Uds {
        bail!("a relay started by a world runs over iceoryx2 only");
    }
    if m.is_world() {
        return match m.transport {
            FloorTransport::Iceoryx2Futex => run_world::<FutexTransport>(m),
            _ => run_world::<Transport>(m),
        };
    }
    let mut links: Box<dyn Links> = match m.transport {
        FloorTransport::Iceoryx2 => Box::new(IoxLinks::<Transport>::open(m, false)?),
        FloorTransport::Iceoryx2Futex => Box::new(IoxLinks::<FutexTransport>::open(m, true)?),
        FloorTransport::Uds => Box::new(UdsLinks::open(m)?),
    };
    // up: then every link is made before the first round
    barrier(m, "up")?;
    let records = relay_loop(m, links.as_mut())?;
    let mut csv = String::from("round,sent_ns,received_ns\n");
    for (round, sent, received) in records {
        csv.push_str(&format!("{round},{sent},{received}\n"));
    }
    std::fs::write(m.dir.join(format!("member-{}.csv", m.index)), csv)?;
    Ok(())
}

/// Stamps: `(round, CLOCK_MONOTONIC ns)`.
type Stamps = Vec<(u64, u64)>;

/// The member's part of every round: `(round, sent_ns, received_ns)`.
fn relay_loop(m: &FloorMember, links: &mut dyn Links) -> anyhow::Result<Vec<(u64, u64, u64)>> {
    let (sent, received) = if m.index == 0 && m.world.is_none() {
        start_rounds(m, links)?
    } else {
        pass_rounds_on(m, links)?
    };
    let mut out = Vec::new();
    for (round, at) in sent.into_iter().filter(|(r, _)| *r != END) {
        if let Some((_, got)) = received.iter().find(|(r, _)| *r == round) {
            out.push((round, at, *got));
        }
    }
    Ok(out)
}

/// Waits for the member's wake, or yields when it spins, until `until` at the latest.
fn floor_wait(
    m: &FloorMember,
    links: &mut dyn Links,
    until: Option<Instant>,
) -> anyhow::Result<()> {
    match m.mode {
        WaitMode::Event => {
            let t = until.map_or(SLICE, |u| u.saturating_duration_since(Instant::now()));
            links.wait(t.min(SLICE))
        }
        WaitMode::Spin => {
            std::thread::yield_now();
            Ok(())
        }
    }
}

/// The first member: starts a round at the rate, each once the last is back (or lost).
fn start_rounds(m: &FloorMember, links: &mut dyn Links) -> anyhow::Result<(Stamps, Stamps)> {
    let period = Duration::from_secs_f64(1.0 / m.rate_hz.max(1e-3));
    let mut sent = Stamps::new();
    let mut received = Stamps::new();
    // a moment for the links to connect, then rounds at the rate
    let start = Instant::now() + Duration::from_millis(50);
    for round in 0..=m.rounds {
        let due = start + period * round as u32;
        // rounds never overlap: the next starts when due and once the last is back (or
        // lost); two large rounds in flight at once would deadlock full socket buffers
        let last_back = |received: &[(u64, u64)]| {
            round == 0 || received.last().is_some_and(|(r, _)| *r == round - 1)
        };
        let lost_after = Instant::now() + Duration::from_millis(100);
        loop {
            drain_broadcasts(links, &mut received)?;
            let now = Instant::now();
            if now >= due && (last_back(&received) || now >= lost_after) {
                break;
            }
            floor_wait(m, links, Some(if now < due { due } else { lost_after }))?;
        }
        let r = if round == m.rounds { END } else { round };
        let at = monotonic_ns();
        links.relay(r)?;
        sent.push((r, at));
    }
    // the last broadcasts
    let end = Instant::now() + Duration::from_secs(2);
    while Instant::now() < end && !received.iter().any(|(r, _)| *r == END) {
        drain_broadcasts(links, &mut received)?;
        floor_wait(m, links, None)?;
    }
    Ok((sent, received))
}

/// Every other member (and, started by a world, every chain's first too): passes each relay
/// on (a chain's first: each frame; the pivot broadcasts once every chain's relay is in) until
/// the last round, answering the world, if there is one, once it has the round's broadcast.
fn pass_rounds_on(m: &FloorMember, links: &mut dyn Links) -> anyhow::Result<(Stamps, Stamps)> {
    let pivot = m.index == m.members - 1;
    let period = Duration::from_secs_f64(1.0 / m.rate_hz.max(1e-3));
    let give_up = Instant::now() + period * (m.rounds as u32 + 10) + Duration::from_secs(20);
    let mut sent = Stamps::new();
    let mut received = Stamps::new();
    let mut gathered: std::collections::BTreeMap<u64, usize> = Default::default();
    let mut done = false;
    while !done && Instant::now() < give_up {
        while let Some(r) = links.take_frame()? {
            if m.chains().starts(m.index) {
                let at = monotonic_ns();
                links.relay(r)?;
                sent.push((r, at));
            }
        }
        while let Some(r) = links.take_relay()? {
            let at = monotonic_ns();
            if pivot {
                let heard = gathered.entry(r).or_default();
                *heard += 1;
                if *heard < m.chains().count() {
                    continue;
                }
                gathered.remove(&r);
                links.broadcast(r)?;
                received.push((r, at));
                links.answer(r)?;
                done |= r == END;
            } else {
                links.relay(r)?;
            }
            sent.push((r, at));
        }
        if !pivot {
            let before = received.len();
            drain_broadcasts(links, &mut received)?;
            for &(r, _) in &received[before..] {
                links.answer(r)?;
                done |= r == END;
            }
        }
        if !done {
            floor_wait(m, links, None)?;
        }
    }
    Ok((sent, received))
}

fn drain_broadcasts(links: &mut dyn Links, received: &mut Vec<(u64, u64)>) -> anyhow::Result<()> {
    while let Some(r) = links.take_broadcast()? {
        received.push((r, monotonic_ns()));
    }
    Ok(())
}

/// A message's first 8 bytes are its round; the rest is payload of the requested size, made
/// once: each hop copies its message into the transport (shared memory, or the socket).
fn stamp_round(buf: &mut [u8], round: u64) {
    buf[..8].copy_from_slice(&round.to_le_bytes());
}

fn round_of(bytes: &[u8]) -> Option<u64> {
    let head: [u8; 8] = bytes.get(..8)?.try_into().ok()?;
    Some(u64::from_le_bytes(head))
}

struct IoxLinks<S: Service> {
    _node: Node<S>,
    relay_out: Option<Publisher<S, [u8], ()>>,
    relay_in: Option<Subscriber<S, [u8], ()>>,
    broadcast_out: Option<Publisher<S, [u8], ()>>,
    broadcast_in: Option<Subscriber<S, [u8], ()>>,
    wake_next: Option<Notifier<S>>,
    wake_all: Vec<Notifier<S>>,
    listener: Listener<S>,
    relay_buf: Vec<u8>,
    broadcast_buf: Vec<u8>,
    /// Sleep in the listener's blocking wait whenever a message is owed (the semaphore
    /// event's timed wait is a busy one), and in `nanosleep` otherwise.
    blocking: bool,
    /// Broadcasts owed to the first member: relays it started that have not come back.
    owed: u64,
    /// Its ports to the relay's world, if it has one.
    world: Option<ToWorld<S>>,
}

/// A member's ports to the relay's world.
struct ToWorld<S: Service> {
    frames: Subscriber<S, [u8], ()>,
    answers: Option<Publisher<S, [u8], ()>>,
    /// An answer: its round, then when it was sent.
    buf: Vec<u8>,
}

impl<S: Service> ToWorld<S> {
    /// The member's frame subscriber, made before the `ready` barrier so that no frame is
    /// missed; `None` without a world.
    fn subscribe(node: &Node<S>, m: &FloorMember) -> anyhow::Result<Option<Self>> {
        let Some(world) = m.world else {
            return Ok(None);
        };
        let name = format!("floor/frame/{}", m.index);
        Ok(Some(Self {
            frames: floor_subscriber(&floor_pubsub(node, &name, m.members)?)?,
            answers: None,
            buf: vec![3; world.answer_bytes.max(16)],
        }))
    }

    /// The member's answer publisher. It wakes no one, as the swarm's robots do not wake a
    /// real-time world: the world takes the answers between its ticks.
    fn connect(&mut self, node: &Node<S>, m: &FloorMember) -> anyhow::Result<()> {
        let name = format!("floor/answer/{}", m.index);
        let svc = floor_pubsub(node, &name, m.members)?;
        self.answers = Some(floor_publisher(&svc, self.buf.len())?);
        Ok(())
    }

    fn answer(&mut self, round: u64) -> anyhow::Result<()> {
        stamp_round(&mut self.buf, round);
        self.buf[8..16].copy_from_slice(&monotonic_ns().to_le_bytes());
        match &self.answers {
            Some(p) => publish_bytes(p, &self.buf),
            None => Ok(()),
        }
    }
}

/// A publish-subscribe service of the floor's relay, for `members` members.
type FloorPubSub<S> = iceoryx2::service::port_factory::publish_subscribe::PortFactory<S, [u8], ()>;

fn floor_pubsub<S: Service>(
    node: &Node<S>,
    name: &str,
    members: usize,
) -> anyhow::Result<FloorPubSub<S>> {
    node.service_builder(&ServiceName::new(name)?)
        .publish_subscribe::<[u8]>()
        // the pivot's relay comes from every chain's last
        .max_publishers(members.max(2))
        .max_subscribers(members + 1)
        .max_nodes(members + 2)
        .subscriber_max_buffer_size(16)
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(|e| anyhow::anyhow!("service {name}: {e:?}"))
}

/// Member `i`'s wake event.
fn floor_event<S: Service>(
    node: &Node<S>,
    i: usize,
    members: usize,
) -> anyhow::Result<iceoryx2::service::port_factory::event::PortFactory<S>> {
    let name = format!("floor/wake/{i}");
    node.service_builder(&ServiceName::new(&name)?)
        .event()
        .max_notifiers(members + 1)
        .max_listeners(2)
        .max_nodes(members + 2)
        // fewer ids, fewer counters to drain on every wake
        .event_id_max_value(1)
        .open_or_create()
        .map_err(|e| anyhow::anyhow!("service {name}: {e:?}"))
}

fn floor_publisher<S: Service>(
    svc: &FloorPubSub<S>,
    bytes: usize,
) -> anyhow::Result<Publisher<S, [u8], ()>> {
    svc.publisher_builder()
        .initial_max_slice_len(bytes)
        .backpressure_strategy(BackpressureStrategy::DiscardData)
        .create()
        .map_err(|e| anyhow::anyhow!("publisher: {e:?}"))
}

fn floor_subscriber<S: Service>(svc: &FloorPubSub<S>) -> anyhow::Result<Subscriber<S, [u8], ()>> {
    svc.subscriber_builder()
        .create()
        .map_err(|e| anyhow::anyhow!("subscriber: {e:?}"))
}

fn floor_notifier<S: Service>(
    node: &Node<S>,
    i: usize,
    members: usize,
) -> anyhow::Result<Notifier<S>> {
    floor_event(node, i, members)?
        .notifier_builder()
        .create()
        .map_err(|e| anyhow::anyhow!("notifier: {e:?}"))
}

impl<S: Service> IoxLinks<S> {
    fn open(m: &FloorMember, blocking: bool) -> anyhow::Result<Self> {
        let ns = Namespace::new(&m.swarm)?;
        let node = ns.create_node_of::<S>(&format!("floor-{}", m.index))?;
        let members = m.members;
        let pivot = m.index == members - 1;
        let listener = floor_event(&node, m.index, members)?
            .listener_builder()
            .create()
            .map_err(|e| anyhow::anyhow!("listener: {e:?}"))?;
        let relay_in = match m.index {
            0 => None,
            i => Some(floor_subscriber(&floor_pubsub(
                &node,
                &format!("floor/relay/{i}"),
                members,
            )?)?),
        };
        let broadcast = floor_pubsub(&node, "floor/broadcast", members)?;
        let broadcast_in = if pivot {
            None
        } else {
            Some(floor_subscriber(&broadcast)?)
        };
        let mut world = ToWorld::subscribe(&node, m)?;
        // the subscribers exist before anyone publishes
        barrier(m, "ready")?;
        if let Some(w) = world.as_mut() {
            w.connect(&node, m)?;
        }
        // spinning members look for themselves, as the swarm's robots do: a notification would
        // be a system call per hop for nothing
        let wakes = m.mode == WaitMode::Event;
        let (relay_out, wake_next) = if pivot {
            (None, None)
        } else {
            let next = m.next_of(m.index);
            let svc = floor_pubsub(&node, &format!("floor/relay/{next}"), members)?;
            let notifier = floor_notifier(&node, next, members)?;
            (
                Some(floor_publisher(&svc, m.relay_bytes)?),
                wakes.then_some(notifier),
            )
        };
        let (broadcast_out, wake_all) = if pivot {
            let mut all = Vec::new();
            for i in 0..members - 1 {
                all.push(floor_notifier(&node, i, members)?);
            }
            if !wakes {
                all.clear();
            }
            (Some(floor_publisher(&broadcast, m.broadcast_bytes)?), all)
        } else {
            (None, Vec::new())
        };
        Ok(Self {
            _node: node,
            relay_out,
            relay_in,
            broadcast_out,
            broadcast_in,
            wake_next,
            wake_all,
            listener,
            relay_buf: vec![1; m.relay_bytes.max(8)],
            broadcast_buf: vec![2; m.broadcast_bytes.max(8)],
            blocking,
            owed: 0,
            world,
        })
    }
}

/// Stamps `round` into `buf` and publishes a copy of it in a loaned sample.
fn publish_round<S: Service>(
    p: &Publisher<S, [u8], ()>,
    buf: &mut [u8],
    round: u64,
) -> anyhow::Result<()> {
    stamp_round(buf, round);
    publish_bytes(p, buf)
}

/// Publishes a copy of `buf` in a loaned sample.
fn publish_bytes<S: Service>(p: &Publisher<S, [u8], ()>, buf: &[u8]) -> anyhow::Result<()> {
    p.loan_slice_uninit(buf.len())
        .map_err(|e| anyhow::anyhow!("loan: {e:?}"))?
        .write_from_slice(buf)
        .send()
        .map_err(|e| anyhow::anyhow!("send: {e:?}"))?;
    Ok(())
}

impl<S: Service> Links for IoxLinks<S> {
    fn relay(&mut self, round: u64) -> anyhow::Result<()> {
        if let Some(p) = &self.relay_out {
            publish_round(p, &mut self.relay_buf, round)?;
        }
        if self.relay_in.is_none() {
            self.owed += 1;
        }
        if let Some(n) = &self.wake_next {
            let _ = n.notify();
        }
        Ok(())
    }

    fn broadcast(&mut self, round: u64) -> anyhow::Result<()> {
        if let Some(p) = &self.broadcast_out {
            publish_round(p, &mut self.broadcast_buf, round)?;
        }
        for n in &self.wake_all {
            let _ = n.notify();
        }
        Ok(())
    }

    fn take_relay(&mut self) -> anyhow::Result<Option<u64>> {
        take(self.relay_in.as_ref())
    }

    fn take_frame(&mut self) -> anyhow::Result<Option<u64>> {
        take(self.world.as_ref().map(|w| &w.frames))
    }

    fn answer(&mut self, round: u64) -> anyhow::Result<()> {
        match self.world.as_mut() {
            Some(w) => w.answer(round),
            None => Ok(()),
        }
    }

    fn take_broadcast(&mut self) -> anyhow::Result<Option<u64>> {
        let got = take(self.broadcast_in.as_ref())?;
        if got.is_some() {
            self.owed = self.owed.saturating_sub(1);
        }
        Ok(got)
    }

    fn wait(&mut self, timeout: Duration) -> anyhow::Result<()> {
        // the first member owes nothing between a round's broadcast and the next round's start
        // (unless a world starts the rounds); every other member always waits for a message
        let owed = self.relay_in.is_some() || self.world.is_some() || self.owed > 0;
        let waited = if self.blocking && !owed {
            std::thread::sleep(timeout);
            Ok(0)
        } else if self.blocking {
            self.listener.blocking_wait(|_| {})
        } else if timeout < Duration::from_micros(1) {
            // a zero timeout would be taken as none at all: the socket would block for good
            self.listener.try_wait(|_| {})
        } else {
            self.listener.timed_wait(|_| {}, timeout)
        };
        waited.map_err(|e| anyhow::anyhow!("wait: {e:?}"))?;
        // drained after every wait, as the swarm's processes do: iceoryx2 0.10's event can
        // be left "notified" with nothing to read, and then swallows every later wake-up
        let _ = self.listener.try_wait(|_| {});
        Ok(())
    }
}

fn take<S: Service>(sub: Option<&Subscriber<S, [u8], ()>>) -> anyhow::Result<Option<u64>> {
    let Some(sub) = sub else { return Ok(None) };
    match sub.receive() {
        Ok(Some(sample)) => Ok(round_of(sample.payload())),
        Ok(None) => Ok(None),
        Err(e) => bail!("receive: {e:?}"),
    }
}

/// One tick of the relay's world: when its frames went out, and the answers it took.
#[derive(Debug, Clone, Copy)]
struct WorldTick {
    round: u64,
    frames_ns: u64,
    answers: usize,
    /// When the last answer taken was sent, CLOCK_MONOTONIC ns.
    last_answer_ns: u64,
}

/// The relay's world: a frame to every member, and its wake in event mode, at the rate, as
/// the swarm's real-time world sends them; the answers taken between ticks.
struct WorldLinks<S: Service> {
    _node: Node<S>,
    frames: Vec<Publisher<S, [u8], ()>>,
    wakes: Vec<Notifier<S>>,
    answers: Vec<Subscriber<S, [u8], ()>>,
    frame_buf: Vec<u8>,
}

impl<S: Service> WorldLinks<S> {
    fn open(m: &FloorMember, world: WorldStart) -> anyhow::Result<Self> {
        let ns = Namespace::new(&m.swarm)?;
        let node = ns.create_node_of::<S>("floor-world")?;
        let mut answers = Vec::new();
        for i in 0..m.members {
            let svc = floor_pubsub(&node, &format!("floor/answer/{i}"), m.members)?;
            answers.push(floor_subscriber(&svc)?);
        }
        barrier(m, "ready")?;
        let (mut frames, mut wakes) = (Vec::new(), Vec::new());
        for i in 0..m.members {
            let svc = floor_pubsub(&node, &format!("floor/frame/{i}"), m.members)?;
            frames.push(floor_publisher(&svc, world.frame_bytes)?);
            // spinning members look for their frames themselves, as the swarm's robots do
            if m.mode == WaitMode::Event {
                wakes.push(floor_notifier(&node, i, m.members)?);
            }
        }
        Ok(Self {
            _node: node,
            frames,
            wakes,
            answers,
            frame_buf: vec![4; world.frame_bytes.max(8)],
        })
    }

    /// Publishes round `round`'s frame to every member and wakes each.
    fn frames(&mut self, round: u64) -> anyhow::Result<()> {
        for (i, p) in self.frames.iter().enumerate() {
            publish_round(p, &mut self.frame_buf, round)?;
            if let Some(n) = self.wakes.get(i) {
                let _ = n.notify();
            }
        }
        Ok(())
    }

    /// Takes every answer that has come, each into its tick.
    fn take_answers(&mut self, ticks: &mut [WorldTick]) -> anyhow::Result<()> {
        for sub in &self.answers {
            while let Some(sample) = sub.receive().map_err(|e| anyhow::anyhow!("{e:?}"))? {
                let bytes = sample.payload();
                let sent = bytes.get(8..16).and_then(|b| b.try_into().ok());
                let (Some(round), Some(sent)) = (round_of(bytes), sent.map(u64::from_le_bytes))
                else {
                    continue;
                };
                if let Some(t) = ticks.iter_mut().rev().find(|t| t.round == round) {
                    t.answers += 1;
                    t.last_answer_ns = t.last_answer_ns.max(sent);
                }
            }
        }
        Ok(())
    }
}

/// Runs the relay's world to the end and writes its `world.csv`.
fn run_world<S: Service>(m: &FloorMember) -> anyhow::Result<()> {
    let Some(world) = m.world else {
        bail!("process {} is no world: the relay has none", m.index);
    };
    let mut links = WorldLinks::<S>::open(m, world)?;
    barrier(m, "up")?;
    let ticks = drive_ticks(m, &mut links)?;
    let mut csv = String::from("round,frames_ns,last_answer_sent_ns,answers\n");
    for t in ticks.iter().filter(|t| t.round != END) {
        let WorldTick {
            round,
            frames_ns,
            answers,
            last_answer_ns,
        } = t;
        csv.push_str(&format!("{round},{frames_ns},{last_answer_ns},{answers}\n"));
    }
    std::fs::write(m.dir.join("world.csv"), csv)?;
    Ok(())
}

/// The world's ticks: frames at the rate, whether or not the last tick's answers are all in
/// (a real-time world keeps its schedule), then the last answers.
fn drive_ticks<S: Service>(
    m: &FloorMember,
    w: &mut WorldLinks<S>,
) -> anyhow::Result<Vec<WorldTick>> {
    let period = Duration::from_secs_f64(1.0 / m.rate_hz.max(1e-3));
    let start = Instant::now() + Duration::from_millis(50);
    let mut ticks = Vec::new();
    for round in 0..=m.rounds {
        let due = start + period * round as u32;
        loop {
            w.take_answers(&mut ticks)?;
            let now = Instant::now();
            if now >= due {
                break;
            }
            // a timer, as the swarm's real-time world waits: no member wakes it
            std::thread::sleep(due.saturating_duration_since(now).min(SLICE));
        }
        let round = if round == m.rounds { END } else { round };
        let frames_ns = monotonic_ns();
        w.frames(round)?;
        ticks.push(WorldTick {
            round,
            frames_ns,
            answers: 0,
            last_answer_ns: 0,
        });
    }
    let end = Instant::now() + Duration::from_secs(2);
    while Instant::now() < end && ticks.last().is_some_and(|t| t.answers < m.members) {
        w.take_answers(&mut ticks)?;
        std::thread::sleep(Duration::from_micros(200));
    }
    Ok(ticks)
}

struct UdsLinks {
    relay_out: Option<UnixStream>,
    relay_in: Option<UnixStream>,
    broadcast_out: Vec<UnixStream>,
    broadcast_in: Option<UnixStream>,
    relay_buf: Vec<u8>,
    broadcast_buf: Vec<u8>,
}

impl UdsLinks {
    fn open(m: &FloorMember) -> anyhow::Result<Self> {
        let path = |i: usize| m.dir.join(format!("member-{i}.sock"));
        let _ = std::fs::remove_file(path(m.index));
        let listener = UnixListener::bind(path(m.index))
            .with_context(|| format!("binding {}", path(m.index).display()))?;
        barrier(m, "ready")?;
        let pivot = m.index == m.members - 1;
        // a link's first byte says what it carries: 1 relay, 2 broadcast
        let connect = |to: usize, kind: u8| -> anyhow::Result<UnixStream> {
            let mut s = UnixStream::connect(path(to))
                .with_context(|| format!("connecting to {}", path(to).display()))?;
            s.write_all(&[kind])?;
            Ok(s)
        };
        let relay_out = if pivot {
            None
        } else {
            Some(connect(m.index + 1, 1)?)
        };
        let mut broadcast_out = Vec::new();
        if pivot {
            for i in 0..m.members - 1 {
                broadcast_out.push(connect(i, 2)?);
            }
        }
        let expected = usize::from(m.index > 0) + usize::from(!pivot);
        let (mut relay_in, mut broadcast_in) = (None, None);
        for _ in 0..expected {
            let (mut s, _) = listener.accept()?;
            let mut kind = [0u8];
            s.read_exact(&mut kind)?;
            match kind[0] {
                1 => relay_in = Some(s),
                _ => broadcast_in = Some(s),
            }
        }
        for s in relay_in
            .iter()
            .chain(broadcast_in.iter())
            .chain(relay_out.iter())
            .chain(broadcast_out.iter())
        {
            // non-blocking in both modes: event mode sleeps in poll(2), spin mode yields
            s.set_nonblocking(true)?;
        }
        let _ = std::fs::remove_file(path(m.index));
        Ok(Self {
            relay_out,
            relay_in,
            broadcast_out,
            broadcast_in,
            relay_buf: vec![1; m.relay_bytes.max(8)],
            broadcast_buf: vec![2; m.broadcast_bytes.max(8)],
        })
    }
}

/// Fills `buf` as the message of `round` and writes it whole.
fn write_message(s: &mut UnixStream, buf: &mut [u8], round: u64) -> anyhow::Result<()> {
    stamp_round(buf, round);
    let mut at = 0;
    while at < buf.len() {
        match s.write(&buf[at..]) {
            Ok(n) => at += n,
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => std::thread::yield_now(),
            Err(e) => return Err(e.into()),
        }
    }
    Ok(())
}

/// The next message on `link`, if one has come; a link its peer closed (it finished first)
/// is let go.
fn take_from(link: &mut Option<UnixStream>, buf: &mut [u8]) -> anyhow::Result<Option<u64>> {
    let Some(s) = link.as_mut() else {
        return Ok(None);
    };
    match read_message(s, buf)? {
        Received::Message(round) => Ok(round),
        Received::Nothing => Ok(None),
        Received::Closed => {
            *link = None;
            Ok(None)
        }
    }
}

enum Received {
    Message(Option<u64>),
    Nothing,
    Closed,
}

/// Reads one whole message if its first bytes have come.
fn read_message(s: &mut UnixStream, buf: &mut [u8]) -> anyhow::Result<Received> {
    let mut at = match s.read(&mut buf[..]) {
        Ok(0) => return Ok(Received::Closed),
        Ok(n) => n,
        Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => return Ok(Received::Nothing),
        Err(e) => return Err(e.into()),
    };
    while at < buf.len() {
        match s.read(&mut buf[at..]) {
            Ok(0) => bail!("link closed in the middle of a message"),
            Ok(n) => at += n,
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => std::thread::yield_now(),
            Err(e) => return Err(e.into()),
        }
    }
    Ok(Received::Message(round_of(buf)))
}

impl Links for UdsLinks {
    fn relay(&mut self, round: u64) -> anyhow::Result<()> {
        if let Some(s) = self.relay_out.as_mut() {
            write_message(s, &mut self.relay_buf, round)?;
        }
        Ok(())
    }

    fn broadcast(&mut self, round: u64) -> anyhow::Result<()> {
        // member 0 last: once it has the round, every other member has read all but what its
        // socket buffer holds, so member 0's next round cannot meet a broadcast still being
        // written (full buffers both ways would deadlock large messages)
        for s in self.broadcast_out.iter_mut().rev() {
            write_message(s, &mut self.broadcast_buf, round)?;
        }
        Ok(())
    }

    fn take_relay(&mut self) -> anyhow::Result<Option<u64>> {
        take_from(&mut self.relay_in, &mut self.relay_buf)
    }

    fn take_broadcast(&mut self) -> anyhow::Result<Option<u64>> {
        take_from(&mut self.broadcast_in, &mut self.broadcast_buf)
    }

    fn wait(&mut self, timeout: Duration) -> anyhow::Result<()> {
        use nix::poll::{PollFd, PollFlags, PollTimeout, poll};
        use std::os::fd::AsFd;
        let mut fds: Vec<PollFd> = self
            .relay_in
            .iter()
            .chain(self.broadcast_in.iter())
            .map(|s| PollFd::new(s.as_fd(), PollFlags::POLLIN))
            .collect();
        let ms = PollTimeout::try_from(timeout.as_millis().clamp(1, 1000) as i32)
            .unwrap_or(PollTimeout::ZERO);
        if fds.is_empty() {
            std::thread::sleep(timeout);
        } else {
            poll(&mut fds, ms)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_floor_started_by_a_world_relays_as_the_swarms_chains() {
        let member = |index: usize, members: usize| FloorMember {
            index,
            members,
            transport: FloorTransport::Iceoryx2,
            mode: WaitMode::Event,
            relay_bytes: 8,
            broadcast_bytes: 8,
            rounds: 1,
            rate_hz: 1.0,
            dir: PathBuf::new(),
            swarm: String::new(),
            world: Some(WorldStart {
                frame_bytes: 8,
                answer_bytes: 16,
            }),
        };
        // sixteen: fifteen followers in chains of four into the pivot, member 15
        let nexts: Vec<usize> = (0..15).map(|i| member(i, 16).next_of(i)).collect();
        assert_eq!(nexts, [1, 2, 3, 15, 5, 6, 7, 15, 9, 10, 11, 15, 13, 14, 15]);
        assert_eq!(member(0, 16).chains().count(), 4);
        let heads: Vec<usize> = (0..15)
            .filter(|&i| member(0, 16).chains().starts(i))
            .collect();
        assert_eq!(heads, [0, 4, 8, 12]);
        // three: the paper's chain, with or without a world
        let three = member(0, 3);
        assert_eq!(
            (three.next_of(0), three.next_of(1), three.chains().count()),
            (1, 2, 1)
        );
        let rate_started = FloorMember {
            world: None,
            ..member(0, 16)
        };
        assert_eq!(
            (rate_started.next_of(3), rate_started.chains().count()),
            (4, 1)
        );
    }
}
