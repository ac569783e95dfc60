//! Who sent a sample. Any process that can open a swarm's shared memory can publish on its
//! services, so the name a message gives for its sender proves nothing. Two facts do:
//!
//! - iceoryx2 names every sample's publisher (`sample.origin()`), and a publisher's id holds
//!   the id of the process that made it;
//! - every process of a swarm holds the lock of its identity (`world.lock`, `robot-<id>.lock`)
//!   for its life, and the kernel lists who holds each lock (`/proc/locks`).
//!
//! A sample speaks for robot `n` only when its publisher's process holds robot `n`'s lock.
//! [`Holders`] keeps who holds which lock, looked up again when a publisher of an unknown
//! process turns up (a restarted robot), at most every [`Holders::REFRESH`].

use std::path::PathBuf;
use std::time::{Duration, Instant};

use iceoryx2::identifiers::UniquePublisherId;
use iceoryx2_bb_posix::unique_system_id::UniqueSystemId;

use crate::{Namespace, WORLD_PROCESS, robot_process};

/// Who published a sample, as the locks of the swarm's identities tell.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Origin {
    /// The process that holds the world's identity.
    World,
    /// The process that holds robot `n`'s identity.
    Robot(u16),
    /// A process that holds none of the swarm's identities: an observer, a tool, a stranger.
    Unknown,
}

impl std::fmt::Display for Origin {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Origin::World => write!(f, "the world"),
            Origin::Robot(n) => write!(f, "robot-{n}"),
            Origin::Unknown => write!(f, "a process that holds no identity of the swarm"),
        }
    }
}

/// The process that made the publisher `id`.
pub fn publisher_pid(id: UniquePublisherId) -> u32 {
    UniqueSystemId::from(id.value()).pid().value() as u32
}

/// Who holds each identity of a swarm, as last looked up.
#[derive(Debug)]
pub struct Holders {
    /// Each identity with its lock file.
    locks: Vec<(Origin, PathBuf)>,
    /// The process holding each identity's lock, as last read.
    held: Vec<(u32, Origin)>,
    refreshed: Option<Instant>,
}

impl Holders {
    /// Shortest time between two lookups: a flood of samples from a stranger costs one lookup
    /// per this long, not one per sample.
    pub const REFRESH: Duration = Duration::from_millis(2);

    /// The identities of swarm `ns` with `robots` robots: the world and robots 1 to `robots`.
    pub fn new(ns: &Namespace, robots: u16) -> Self {
        let mut locks = vec![(Origin::World, ns.lock_path(WORLD_PROCESS))];
        locks.extend((1..=robots).map(|r| (Origin::Robot(r), ns.lock_path(&robot_process(r)))));
        Self {
            locks,
            held: Vec::new(),
            refreshed: None,
        }
    }

    /// Who published a sample whose publisher is `id`.
    pub fn origin_of(&mut self, id: UniquePublisherId) -> Origin {
        self.origin_of_pid(publisher_pid(id))
    }

    /// Which identity the process `pid` holds.
    pub fn origin_of_pid(&mut self, pid: u32) -> Origin {
        if let Some(o) = self.lookup(pid) {
            return o;
        }
        if self.refreshed.is_none_or(|t| t.elapsed() >= Self::REFRESH) {
            self.refresh();
        }
        self.lookup(pid).unwrap_or(Origin::Unknown)
    }

    fn lookup(&self, pid: u32) -> Option<Origin> {
        self.held.iter().find(|(p, _)| *p == pid).map(|(_, o)| *o)
    }

    /// Reads again who holds each lock.
    pub fn refresh(&mut self) {
        self.refreshed = Some(Instant::now());
        let table = std::fs::read_to_string("/proc/locks").unwrap_or_default();
        let flocks = flock_holders(&table);
        self.held = self
            .locks
            .iter()
            .filter_map(|(origin, path)| {
                let key = file_key(path)?;
                let pid = flocks.iter().find(|(k, _)| *k == key)?.1;
                Some((pid, *origin))
            })
            .collect();
    }
}

/// A file as the kernel names it in `/proc/locks`: device major, minor, and inode.
type FileKey = (u64, u64, u64);

fn file_key(path: &std::path::Path) -> Option<FileKey> {
    use std::os::unix::fs::MetadataExt as _;
    let m = std::fs::metadata(path).ok()?;
    let dev = m.dev();
    Some((libc::major(dev) as u64, libc::minor(dev) as u64, m.ino()))
}

/// The holder of every whole-file lock (`flock`) in a `/proc/locks` table: lines such as
/// `1: FLOCK  ADVISORY  WRITE 7682 fe:00:10010669 0 EOF`; waiters (`-> FLOCK ...`) hold nothing.
fn flock_holders(table: &str) -> Vec<(FileKey, u32)> {
    table
        .lines()
        .filter_map(|line| {
            let mut w = line.split_whitespace().skip(1);
            if w.next()? != "FLOCK" {
                return None;
            }
            let pid: u32 = w.nth(2)?.parse().ok()?;
            let mut dev = w.next()?.split(':');
            let major = u64::from_str_radix(dev.next()?, 16).ok()?;
            let minor = u64::from_str_radix(dev.next()?, 16).ok()?;
            let inode = dev.next()?.parse().ok()?;
            Some(((major, minor, inode), pid))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_lock_table_names_who_holds_each_whole_file_lock() {
        let table = "1: FLOCK  ADVISORY  WRITE 7682 fe:00:10010669 0 EOF\n\
                     1: -> FLOCK  ADVISORY  WRITE 9999 fe:00:10010669 0 EOF\n\
                     2: POSIX  ADVISORY  WRITE 123 00:1a:42 0 EOF\n\
                     3: FLOCK  ADVISORY  WRITE 55 00:2b:7 0 EOF\n";
        assert_eq!(
            flock_holders(table),
            vec![((0xfe, 0, 10010669), 7682), ((0, 0x2b, 7), 55)]
        );
    }

    #[test]
    fn a_publisher_of_the_process_that_holds_a_robots_lock_speaks_for_that_robot() {
        use crate::RemovedOnDrop as Removed;
        use crate::services::{self, ServiceLimits};
        let ns =
            Removed(Namespace::new(&format!("ident-{}", std::process::id() % 100_000)).unwrap());
        let _lock = ns.0.lock_process(&robot_process(2)).unwrap();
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
        assert_eq!(holders.origin_of(sample.origin()), Origin::Robot(2));
        // a process that holds no lock is nobody the swarm knows
        assert_eq!(holders.origin_of_pid(1), Origin::Unknown);
    }
}
