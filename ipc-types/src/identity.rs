//! Who sent a sample. Any process that can open a swarm's shared memory can publish on its
//! services, so the name a message gives for its sender proves nothing. Two facts do:
//!
//! - iceoryx2 names every sample's publisher (`sample.origin()`), and a publisher's id holds
//!   the id of the process that made it;
//! - every process of a swarm holds the lock of its identity (`world.lock`, `robot-<id>.lock`)
//!   for its life, and writes its process id into the lock file once it holds it, before it
//!   makes any port.
//!
//! A sample speaks for robot `n` only when its publisher's process is the one robot `n`'s lock
//! file names, and no listing has shown that holding dead since. A lock file names the process
//! and the moment it took the lock: a gateway that stands in for a robot of another host takes
//! the lock again when that robot comes back, and so is a holder anew, after a listing that
//! showed its robot gone. [`Holders`] keeps
//! what each lock file said, and reads one again when a sample claims its identity from
//! another process (a restarted robot), at most every [`Holders::REFRESH`]. The kernel's own
//! table of locks (`/proc/locks`) would say who holds each lock, but reading it waits for an
//! RCU grace period, slowest right after a death, on the path of the roster change that
//! follows (docs/PROTOCOL.md has the figures).

use std::path::PathBuf;
use std::time::{Duration, Instant};

use iceoryx2::identifiers::UniquePublisherId;
use iceoryx2_bb_posix::unique_system_id::UniqueSystemId;

use crate::{Namespace, Origin, WORLD_PROCESS, robot_process};

/// The process that made the publisher `id`.
pub fn publisher_pid(id: UniquePublisherId) -> u32 {
    UniqueSystemId::from(id.value()).pid().value() as u32
}

/// A holding of an identity, as its lock file names it: the process and when it took the lock.
pub type Holding = (u32, u64);

/// The holding a lock file's text names: `<pid> <stamp>` (a bare pid is stamp 0).
pub fn parse_holding(text: &str) -> Option<Holding> {
    let mut words = text.split_whitespace();
    let pid = words.next()?.parse().ok()?;
    let stamp = words.next().map_or(Some(0), |w| w.parse().ok())?;
    Some((pid, stamp))
}

/// What one identity's lock file said, as last read.
#[derive(Debug, Clone)]
struct Holder {
    identity: Origin,
    path: PathBuf,
    /// The holding the file named, if it named one.
    held: Option<Holding>,
    /// When this process first read that holding (CLOCK_MONOTONIC ns).
    held_since_ns: u64,
    read_at: Option<Instant>,
    /// A holding a listing showed dead: it speaks for nobody until the file names another.
    dead: Option<Holding>,
}

impl Holder {
    fn read(&mut self, now: Instant) {
        self.read_at = Some(now);
        let held = std::fs::read_to_string(&self.path)
            .ok()
            .and_then(|s| parse_holding(&s));
        if held != self.held {
            self.held = held;
            self.held_since_ns = crate::process::monotonic_ns();
        }
        if self.held != self.dead {
            self.dead = None;
        }
    }

    fn is(&self, pid: u32) -> bool {
        self.held.is_some_and(|(p, _)| p == pid) && self.held != self.dead
    }
}

/// Who holds each identity of a swarm, as last looked up.
#[derive(Debug)]
pub struct Holders {
    /// The world, then robots 1 to n.
    holders: Vec<Holder>,
}

impl Holders {
    /// Shortest time between two readings of one lock file: a flood of samples from a
    /// stranger in one robot's name costs one reading per this long, not one per sample.
    pub const REFRESH: Duration = Duration::from_millis(2);

    /// The identities of swarm `ns` with `robots` robots: the world and robots 1 to `robots`.
    pub fn new(ns: &Namespace, robots: u16) -> Self {
        let holder = |identity, path| Holder {
            identity,
            path,
            held: None,
            held_since_ns: 0,
            read_at: None,
            dead: None,
        };
        let mut holders = vec![holder(Origin::World, ns.lock_path(WORLD_PROCESS))];
        holders.extend(
            (1..=robots).map(|r| holder(Origin::Robot(r), ns.lock_path(&robot_process(r)))),
        );
        Self { holders }
    }

    /// Who published a sample, whose publisher is `id`, that claims to come from `claimed`:
    /// `claimed` when the publisher's process holds that identity, else [`Origin::Unknown`].
    pub fn origin_of(&mut self, id: UniquePublisherId, claimed: Origin) -> Origin {
        self.origin_of_pid(publisher_pid(id), claimed)
    }

    /// Who published `message`, whose publisher is `id`: the identity it claims
    /// ([`crate::Claimed`]) when the publisher holds it, else [`Origin::Unknown`] (also for a
    /// message that claims none).
    pub fn sender_of<M: crate::Claimed>(&mut self, id: UniquePublisherId, message: &M) -> Origin {
        match message.claimed() {
            Some(claimed) => self.origin_of(id, claimed),
            None => Origin::Unknown,
        }
    }

    /// Whether process `pid` holds the identity `claimed`: `claimed` if so, else `Unknown`.
    pub fn origin_of_pid(&mut self, pid: u32, claimed: Origin) -> Origin {
        // the world is holder 0 and robot n holder n: no search on every sample
        let index = match claimed {
            Origin::World => 0,
            Origin::Robot(n) if n > 0 => usize::from(n),
            _ => return Origin::Unknown,
        };
        let Some(h) = self.holders.get_mut(index) else {
            return Origin::Unknown;
        };
        if h.is(pid) {
            return claimed;
        }
        let now = Instant::now();
        if h.read_at
            .is_none_or(|t| now.duration_since(t) >= Self::REFRESH)
        {
            h.read(now);
        }
        if h.is(pid) { claimed } else { Origin::Unknown }
    }

    /// The robots a listing begun at `listed_ns` (CLOCK_MONOTONIC) shows dead (`alive(id)`
    /// false): the holdings of their identities speak for nobody from now on, though their
    /// samples are still on the way and their pids may be taken by other processes. A robot
    /// restarted since names its new holding in its lock file, which is read again at its first
    /// sample. A holding first read after the listing began is one the listing could not have
    /// seen, and it says nothing of it.
    pub fn forget_the_dead(&mut self, alive: impl Fn(u16) -> bool, listed_ns: u64) {
        for h in &mut self.holders {
            if let Origin::Robot(r) = h.identity
                && !alive(r)
                && h.held.is_some()
                && h.held_since_ns <= listed_ns
            {
                h.dead = h.held;
                h.read_at = None;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_publisher_of_the_process_that_holds_a_robots_lock_speaks_for_that_robot() {
        use crate::RemovedOnDrop as Removed;
        use crate::services::{self, ServiceLimits};
        let ns =
            Removed(Namespace::new(&format!("ident-{}", std::process::id() % 100_000)).unwrap());
        let lock = ns.0.lock_process(&robot_process(2)).unwrap();
        let node = ns.0.create_node("robot-2").unwrap();
        let limits = ServiceLimits::for_swarm(3);
        let service = services::heartbeat(&node, &limits).unwrap();
        let publisher = services::sender(&service).unwrap();
        let subscriber = services::receiver(&service).unwrap();
        publisher
            .send_copy(crate::messages::Heartbeat::default())
            .unwrap();
        let sample = subscriber.receive().unwrap().expect("a sample");
        assert_eq!(publisher_pid(sample.origin()), std::process::id());
        let mut holders = Holders::new(&ns.0, 3);
        let me = Origin::Robot(2);
        assert_eq!(holders.origin_of(sample.origin(), me), me);
        // in another robot's name, or the world's, it speaks for nobody
        assert_eq!(
            holders.origin_of(sample.origin(), Origin::Robot(1)),
            Origin::Unknown
        );
        assert_eq!(
            holders.origin_of(sample.origin(), Origin::World),
            Origin::Unknown
        );
        assert_eq!(
            holders.origin_of(sample.origin(), Origin::Robot(9)),
            Origin::Unknown
        );
        // a process that holds no lock is nobody the swarm knows
        assert_eq!(holders.origin_of_pid(1, me), Origin::Unknown);
        // a listing begun before the holding was first read says nothing of it
        holders.forget_the_dead(|r| r != 2, 0);
        assert_eq!(holders.origin_of(sample.origin(), me), me);
        // listed dead: its samples still on the way speak for nobody
        holders.forget_the_dead(|r| r != 2, crate::process::monotonic_ns());
        assert_eq!(holders.origin_of(sample.origin(), me), Origin::Unknown);
        std::thread::sleep(Holders::REFRESH);
        assert_eq!(holders.origin_of(sample.origin(), me), Origin::Unknown);
        // a new holder (restarted, it comes a backoff later) is believed at its first sample
        drop(lock);
        std::fs::write(ns.0.lock_path(&robot_process(2)), "4242").unwrap();
        std::thread::sleep(Holders::REFRESH);
        assert_eq!(holders.origin_of_pid(4242, me), me);
        assert_eq!(holders.origin_of(sample.origin(), me), Origin::Unknown);
    }

    #[test]
    fn a_holding_taken_anew_speaks_again_after_a_listing_showed_it_gone() {
        use crate::RemovedOnDrop as Removed;
        let ns =
            Removed(Namespace::new(&format!("renew-{}", std::process::id() % 100_000)).unwrap());
        let mut lock = ns.0.lock_process(&robot_process(3)).unwrap();
        let (me, pid) = (Origin::Robot(3), std::process::id());
        let mut holders = Holders::new(&ns.0, 3);
        assert_eq!(holders.origin_of_pid(pid, me), me);
        holders.forget_the_dead(|r| r != 3, crate::process::monotonic_ns());
        std::thread::sleep(Holders::REFRESH);
        assert_eq!(
            holders.origin_of_pid(pid, me),
            Origin::Unknown,
            "the same holding"
        );
        // the same process takes the identity anew (a gateway whose remote robot is back)
        let listed_before = crate::process::monotonic_ns();
        lock.renew().unwrap();
        // the file is read again at most once a refresh
        std::thread::sleep(Holders::REFRESH);
        assert_eq!(holders.origin_of_pid(pid, me), me);
        // a listing that began before the new holding was read cannot end it
        holders.forget_the_dead(|r| r != 3, listed_before);
        assert_eq!(holders.origin_of_pid(pid, me), me);
        assert_eq!(parse_holding("12 34\n"), Some((12, 34)));
        assert_eq!(parse_holding("12"), Some((12, 0)));
        assert_eq!(parse_holding("x 1"), None);
    }
}
