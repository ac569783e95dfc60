//! Every service of a swarm, opened one way by every process.
//!
//! iceoryx2 fixes a service's limits when the first process creates it and checks them when
//! others open it, so they are set here and only here, from the swarm's size.

use std::time::Duration;

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::builder::event::{EventOpenError, EventOpenOrCreateError};
use iceoryx2::service::builder::publish_subscribe::{
    PublishSubscribeOpenError, PublishSubscribeOpenOrCreateError,
};
use iceoryx2::service::port_factory::{event, publish_subscribe};

use crate::messages::{
    ActuationFrame, GroupBroadcast, Heartbeat, MAX_ROBOTS, Note, RelayFrame, RoundReport,
    SensorFrame, WorldStatus,
};
use crate::{IpcError, Transport, names};

/// A publish-subscribe service of payload `T`.
pub type PubSub<T> = publish_subscribe::PortFactory<Transport, T, ()>;
/// An event service.
pub type Event = event::PortFactory<Transport>;
/// A publisher of `T`.
pub type Sender<T> = Publisher<Transport, T, ()>;
/// A subscriber of `T`.
pub type Receiver<T> = Subscriber<Transport, T, ()>;
/// A notifier of a process's wake event.
pub type WakeNotifier = Notifier<Transport>;
/// The listener of a process's own wake event.
pub type WakeListener = Listener<Transport>;

/// The one event id senders notify with: "something for you". Receivers drain every
/// subscriber after a wake, so one id is enough, and the listener has few counters to drain.
pub const WAKE: EventId = EventId::new(1);
/// Emitted by iceoryx2 to a wake event's listener when a process that held a notifier on it
/// has died and its stale resources are removed: a peer is gone, look who.
pub const PEER_GONE: EventId = EventId::new(2);
const EVENT_ID_MAX: usize = 2;

/// The limits of every service of a swarm of `robots` robots.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ServiceLimits {
    robots: usize,
}

impl ServiceLimits {
    /// Read-only observers (launcher, recorder, profiler, `iox2`) a service admits besides its
    /// own processes.
    pub const OBSERVERS: usize = 4;

    /// The limits for a swarm of `robots` robots (at least 1, at most [`MAX_ROBOTS`]).
    pub fn for_swarm(robots: u16) -> Self {
        Self {
            robots: usize::from(robots.clamp(1, MAX_ROBOTS)),
        }
    }

    /// Robots the limits are for.
    pub fn robots(&self) -> usize {
        self.robots
    }

    /// Processes that may open any one service: the keeper, the world, every robot, a
    /// respawned robot whose dead predecessor is not yet cleaned, and the observers.
    fn nodes(&self) -> usize {
        self.robots + 3 + Self::OBSERVERS
    }
}

pub(crate) fn service_name(name: &str) -> Result<ServiceName, IpcError> {
    ServiceName::new(name).map_err(|e| IpcError::port("name service", name, e))
}

struct PubSubShape {
    publishers: usize,
    subscribers: usize,
    buffer: usize,
    history: usize,
}

/// How long opening a service waits, beyond iceoryx2's own creation timeout, for a process
/// that is creating it to finish. One that is still half-made after that was left by a
/// process that died creating it, and stays so: only a [`crate::ServiceKeeper`] removes it.
const HALF_MADE_PATIENCE: Duration = Duration::from_secs(2);

/// Runs `open` again while it fails because a service is half-made (`half_made`), up to
/// [`HALF_MADE_PATIENCE`]; then returns what it last gave, a half-made service as
/// [`IpcError::HalfMade`].
fn until_not_half_made<R, E: std::fmt::Debug>(
    mut open: impl FnMut() -> Result<R, E>,
    half_made: impl Fn(&E) -> bool,
    (action, name): (&'static str, &str),
) -> Result<R, IpcError> {
    let give_up = std::time::Instant::now() + HALF_MADE_PATIENCE;
    loop {
        match open() {
            Err(e) if half_made(&e) && std::time::Instant::now() < give_up => {
                std::thread::sleep(Duration::from_millis(20));
            }
            Err(e) if half_made(&e) => {
                return Err(IpcError::HalfMade {
                    service: name.to_string(),
                });
            }
            other => return other.map_err(|e| IpcError::port(action, name, e)),
        }
    }
}

fn open_pubsub<T: std::fmt::Debug + ZeroCopySend + 'static>(
    node: &Node<Transport>,
    limits: &ServiceLimits,
    name: &str,
    shape: PubSubShape,
) -> Result<PubSub<T>, IpcError> {
    let service = service_name(name)?;
    until_not_half_made(
        || {
            node.service_builder(&service)
                .publish_subscribe::<T>()
                .max_publishers(shape.publishers)
                .max_subscribers(shape.subscribers)
                .max_nodes(limits.nodes())
                .subscriber_max_buffer_size(shape.buffer)
                .history_size(shape.history)
                .subscriber_max_borrowed_samples(2)
                // a full buffer drops the oldest sample: a sender never blocks on a slow or
                // dead peer
                .enable_safe_overflow(true)
                .open_or_create()
        },
        |e| {
            matches!(
                e,
                PublishSubscribeOpenOrCreateError::PublishSubscribeOpenError(
                    PublishSubscribeOpenError::HangsInCreation
                )
            )
        },
        ("open service", name),
    )
}

/// `world/sensors/<robot>`: the world's frames for one robot. A late subscriber gets the last
/// frame.
pub fn sensors(
    node: &Node<Transport>,
    limits: &ServiceLimits,
    robot: u16,
) -> Result<PubSub<SensorFrame>, IpcError> {
    let shape = PubSubShape {
        publishers: 2,
        subscribers: 2 + ServiceLimits::OBSERVERS,
        buffer: 4,
        history: 1,
    };
    open_pubsub(node, limits, &names::sensors_service(robot), shape)
}

/// `robot/<robot>/actuation`: one robot's commands. Two publishers, so that a respawned robot
/// can start before its dead predecessor's port is cleaned away.
pub fn actuation(
    node: &Node<Transport>,
    limits: &ServiceLimits,
    robot: u16,
) -> Result<PubSub<ActuationFrame>, IpcError> {
    let shape = PubSubShape {
        publishers: 2,
        subscribers: 1 + ServiceLimits::OBSERVERS,
        buffer: 4,
        history: 0,
    };
    open_pubsub(node, limits, &names::actuation_service(robot), shape)
}

/// `group/relay/<robot>`: a round's contributions from `robot`'s predecessor, whoever that is.
pub fn relay(
    node: &Node<Transport>,
    limits: &ServiceLimits,
    robot: u16,
) -> Result<PubSub<RelayFrame>, IpcError> {
    let shape = PubSubShape {
        publishers: limits.robots + 1,
        subscribers: 2 + ServiceLimits::OBSERVERS,
        buffer: 4,
        history: 0,
    };
    open_pubsub(node, limits, &names::relay_service(robot), shape)
}

/// `group/broadcast`: the pivot's round results to every member. A late subscriber (a robot
/// rejoining) gets the last broadcast, and with it the current epoch.
pub fn broadcast(
    node: &Node<Transport>,
    limits: &ServiceLimits,
) -> Result<PubSub<GroupBroadcast>, IpcError> {
    let shape = PubSubShape {
        publishers: limits.robots + 1,
        subscribers: limits.robots + 2 + ServiceLimits::OBSERVERS,
        buffer: 4,
        history: 1,
    };
    open_pubsub(node, limits, names::BROADCAST_SERVICE, shape)
}

/// `group/heartbeat`: every robot's liveness, to every robot and the world.
pub fn heartbeat(
    node: &Node<Transport>,
    limits: &ServiceLimits,
) -> Result<PubSub<Heartbeat>, IpcError> {
    let shape = PubSubShape {
        publishers: limits.robots + 1,
        subscribers: limits.robots + 2 + ServiceLimits::OBSERVERS,
        buffer: 4,
        history: 1,
    };
    open_pubsub(node, limits, names::HEARTBEAT_SERVICE, shape)
}

/// `group/stats`: round reports, to observers. Deep buffers: an observer that polls every few
/// milliseconds still sees every round of a fast lockstep run.
pub fn stats(
    node: &Node<Transport>,
    limits: &ServiceLimits,
) -> Result<PubSub<RoundReport>, IpcError> {
    let shape = PubSubShape {
        publishers: limits.robots + 1,
        subscribers: ServiceLimits::OBSERVERS,
        buffer: 512,
        history: 0,
    };
    open_pubsub(node, limits, names::STATS_SERVICE, shape)
}

/// `world/notes`: notes from observers (the launcher, a fault injector) to the world.
pub fn notes(node: &Node<Transport>, limits: &ServiceLimits) -> Result<PubSub<Note>, IpcError> {
    let shape = PubSubShape {
        publishers: ServiceLimits::OBSERVERS,
        subscribers: 1 + ServiceLimits::OBSERVERS,
        buffer: 64,
        history: 0,
    };
    open_pubsub(node, limits, names::NOTES_SERVICE, shape)
}

/// `world/status`: the world's progress, to observers.
pub fn world_status(
    node: &Node<Transport>,
    limits: &ServiceLimits,
) -> Result<PubSub<WorldStatus>, IpcError> {
    let shape = PubSubShape {
        publishers: 1,
        subscribers: ServiceLimits::OBSERVERS,
        buffer: 2,
        history: 1,
    };
    open_pubsub(node, limits, names::WORLD_STATUS_SERVICE, shape)
}

/// `<process>/wake`: the one event service a process waits on; everyone who sends it
/// something notifies it.
pub fn wake(
    node: &Node<Transport>,
    limits: &ServiceLimits,
    process: &str,
) -> Result<Event, IpcError> {
    let name = names::wake_service(process);
    let service = service_name(&name)?;
    until_not_half_made(
        || {
            node.service_builder(&service)
                .event()
                .max_notifiers(limits.robots + 2 + ServiceLimits::OBSERVERS)
                .max_listeners(2)
                .max_nodes(limits.nodes())
                .event_id_max_value(EVENT_ID_MAX)
                .notifier_dead_event(PEER_GONE)
                .open_or_create()
        },
        |e| {
            matches!(
                e,
                EventOpenOrCreateError::EventOpenError(EventOpenError::HangsInCreation)
            )
        },
        ("open event service", &name),
    )
}

/// A publisher on `service`.
pub fn sender<T: std::fmt::Debug + ZeroCopySend + 'static>(
    service: &PubSub<T>,
) -> Result<Sender<T>, IpcError> {
    service
        .publisher_builder()
        .backpressure_strategy(BackpressureStrategy::DiscardData)
        .create()
        .map_err(|e| IpcError::port("create publisher on", &service.name().to_string(), e))
}

/// A subscriber on `service`.
pub fn receiver<T: std::fmt::Debug + ZeroCopySend + 'static>(
    service: &PubSub<T>,
) -> Result<Receiver<T>, IpcError> {
    service
        .subscriber_builder()
        .create()
        .map_err(|e| IpcError::port("create subscriber on", &service.name().to_string(), e))
}

/// A notifier of `service` that sends [`WAKE`].
pub fn notifier(service: &Event) -> Result<WakeNotifier, IpcError> {
    service
        .notifier_builder()
        .default_event_id(WAKE)
        .create()
        .map_err(|e| IpcError::port("create notifier on", &service.name().to_string(), e))
}

/// The listener of `service`.
pub fn listener(service: &Event) -> Result<WakeListener, IpcError> {
    service
        .listener_builder()
        .create()
        .map_err(|e| IpcError::port("create listener on", &service.name().to_string(), e))
}

/// How a wait on a process's wake event ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Wake {
    /// A notification arrived.
    Woken,
    /// iceoryx2 reported that a process holding a notifier on this wake event died (its
    /// resources have been removed): list the nodes to learn who.
    PeerGone,
    /// The timeout passed (or a signal other than SIGINT/SIGTERM interrupted the wait).
    TimedOut,
    /// SIGINT or SIGTERM: the process should end.
    Stop,
}

/// Waits up to `timeout` on a process's wake event: one `ppoll` on its listener's socket, then
/// a drain of the listener.
///
/// A process here has one event source, so it needs no WaitSet: against one, this leaves out
/// epoll's second wake-up layer and the WaitSet's bookkeeping on every wake. The listener's
/// own timed wait would save as much, but it sleeps in a socket receive under `SO_RCVTIMEO`,
/// which the kernel counts in scheduler ticks: here a 100 µs timeout slept 8 ms, and so would
/// every round's relay deadline. ppoll's timeout is a high-resolution timer.
///
/// The listener is drained after every wait, also after a timeout. iceoryx2 0.10's event can
/// swallow a wake-up: when a notifier sends between the listener's reset of its state and its
/// emptying of the socket, the state is left "notified" with nothing to read, and every later
/// `notify` sends nothing until the listener is drained again. Draining here bounds the cost
/// of such a lost wake-up to one timeout instead of every wake-up that follows.
///
/// A signal cuts the wait short; only SIGINT or SIGTERM (as iceoryx2's handler records them)
/// is a stop, so that SIGSTOP/SIGCONT is not.
pub fn wait_on_listener(listener: &WakeListener, timeout: Duration) -> Result<Wake, IpcError> {
    use iceoryx2_bb_posix::signal::SignalHandler;
    if SignalHandler::termination_requested() {
        return Ok(Wake::Stop);
    }
    let readable = poll_readable(listener, timeout)
        .map_err(|e| IpcError::port("wait on", &listener.id().value().to_string(), e))?;
    Ok(drained(std::slice::from_ref(listener), readable))
}

/// How a wait ended, once every listener of it is drained; `readable`: the poll saw a
/// descriptor readable.
fn drained(listeners: &[WakeListener], readable: bool) -> Wake {
    use iceoryx2_bb_posix::signal::SignalHandler;
    let (mut fired, mut gone) = (readable, false);
    for listener in listeners {
        let _ = listener.try_wait(|a| {
            fired = true;
            gone |= a.id == PEER_GONE;
        });
    }
    if SignalHandler::termination_requested() {
        Wake::Stop
    } else if gone {
        Wake::PeerGone
    } else if fired {
        Wake::Woken
    } else {
        Wake::TimedOut
    }
}

/// Waits up to `timeout` on several wake events and one more descriptor (`also`, an eventfd
/// that threads of the process write to, say), as [`wait_on_listener`] does on one: a `ppoll`
/// on all of them, then a drain of every listener.
pub fn wait_on_listeners(
    listeners: &[WakeListener],
    also: Option<std::os::fd::BorrowedFd<'_>>,
    timeout: Duration,
) -> Result<Wake, IpcError> {
    use iceoryx2_bb_posix::signal::SignalHandler;
    use std::os::fd::AsRawFd;
    if SignalHandler::termination_requested() {
        return Ok(Wake::Stop);
    }
    let mut fds: Vec<libc::pollfd> = listeners
        .iter()
        .map(native_fd)
        .chain(also.map(|fd| fd.as_raw_fd()))
        .map(readable_fd)
        .collect();
    let readable =
        poll_any(&mut fds, timeout).map_err(|e| IpcError::port("wait on", "wake events", e))?;
    Ok(drained(listeners, readable))
}

#[allow(unsafe_code)]
fn native_fd(listener: &WakeListener) -> i32 {
    // SAFETY: the number is only polled, while the caller keeps `listener` (and so the
    // descriptor) open
    unsafe { listener.file_descriptor().native_handle() }
}

/// Whether `listener`'s socket became readable within `timeout`; `false` also when a signal
/// interrupted the wait.
fn poll_readable(listener: &WakeListener, timeout: Duration) -> std::io::Result<bool> {
    poll_any(&mut [readable_fd(native_fd(listener))], timeout)
}

fn readable_fd(fd: i32) -> libc::pollfd {
    libc::pollfd {
        fd,
        events: libc::POLLIN,
        revents: 0,
    }
}

/// Whether any of `watched` became readable within `timeout`; `false` also when a signal
/// interrupted the wait.
#[allow(unsafe_code)]
fn poll_any(watched: &mut [libc::pollfd], timeout: Duration) -> std::io::Result<bool> {
    let timeout = libc::timespec {
        tv_sec: libc::time_t::try_from(timeout.as_secs()).unwrap_or(libc::time_t::MAX),
        tv_nsec: libc::c_long::from(timeout.subsec_nanos()),
    };
    let count = libc::nfds_t::try_from(watched.len()).unwrap_or(libc::nfds_t::MAX);
    // SAFETY: `count` valid pollfds and a valid timespec; the signal mask is left as it is
    let rc = unsafe { libc::ppoll(watched.as_mut_ptr(), count, &timeout, std::ptr::null()) };
    if rc < 0 {
        let e = std::io::Error::last_os_error();
        return if e.kind() == std::io::ErrorKind::Interrupted {
            Ok(false)
        } else {
            Err(e)
        };
    }
    Ok(rc > 0)
}

#[cfg(test)]
mod tests {
    use std::time::Instant;

    use super::*;
    use crate::{Namespace, RemovedOnDrop as Removed};

    #[test]
    fn opening_waits_out_a_half_made_service_and_no_other_failure() {
        let what = ("open service", "group/stats");
        let mut tries = 0;
        let opened = until_not_half_made(
            || {
                tries += 1;
                if tries < 3 { Err("half made") } else { Ok(7) }
            },
            |e| *e == "half made",
            what,
        );
        assert_eq!((opened.ok(), tries), (Some(7), 3));
        let mut tries = 0;
        let refused = until_not_half_made(
            || {
                tries += 1;
                Err::<u32, _>("refused")
            },
            |e| *e == "half made",
            what,
        );
        assert!(matches!(refused, Err(IpcError::Port { .. })), "{refused:?}");
        assert_eq!(tries, 1);
        let started = Instant::now();
        let left = until_not_half_made(|| Err::<u32, _>("half made"), |e| *e == "half made", what);
        assert!(
            matches!(&left, Err(IpcError::HalfMade { service }) if service == "group/stats"),
            "{left:?}"
        );
        assert!(started.elapsed() >= HALF_MADE_PATIENCE);
    }

    #[test]
    fn a_listener_wait_times_out_then_wakes_on_a_notification_and_drains_it() {
        let ns = Removed(Namespace::new(&format!("wait-{}", std::process::id())).unwrap());
        let node = ns.0.create_node("robot-1").unwrap();
        let wake = wake(&node, &ServiceLimits::for_swarm(3), "robot-1").unwrap();
        let (listener, notifier) = (listener(&wake).unwrap(), notifier(&wake).unwrap());
        let wait = |ms| wait_on_listener(&listener, Duration::from_millis(ms)).unwrap();
        assert_eq!(wait(2), Wake::TimedOut);
        assert_eq!(wait(0), Wake::TimedOut, "a zero wait looks and returns");
        notifier.notify().unwrap();
        assert_eq!(wait(5_000), Wake::Woken);
        assert_eq!(wait(2), Wake::TimedOut, "the notification was taken once");
        notifier.notify().unwrap();
        notifier.notify().unwrap();
        assert_eq!(wait(0), Wake::Woken, "a zero wait takes what is there");
        assert_eq!(wait(2), Wake::TimedOut);
        notifier.notify_with_custom_event_id(PEER_GONE).unwrap();
        assert_eq!(wait(5_000), Wake::PeerGone);
    }

    #[test]
    fn a_listener_wait_keeps_a_sub_millisecond_timeout() {
        let ns = Removed(Namespace::new(&format!("wait-ms-{}", std::process::id())).unwrap());
        let node = ns.0.create_node("robot-1").unwrap();
        let wake = wake(&node, &ServiceLimits::for_swarm(3), "robot-1").unwrap();
        let listener = listener(&wake).unwrap();
        // a socket receive timeout of 300 µs sleeps whole scheduler ticks (4 ms or more at
        // 250 Hz); the fastest of ten waits is what the timer allows, not the machine's noise
        let fastest = (0..10)
            .map(|_| {
                let start = Instant::now();
                let woke = wait_on_listener(&listener, Duration::from_micros(300)).unwrap();
                assert_eq!(woke, Wake::TimedOut);
                start.elapsed()
            })
            .min()
            .unwrap();
        assert!(fastest >= Duration::from_micros(300), "{fastest:?}");
        assert!(fastest < Duration::from_millis(3), "{fastest:?}");
    }
}
