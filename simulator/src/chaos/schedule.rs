//! A fault schedule: the swarm and every fault a simulated run suffers, decided by one seed.

use rand::rngs::ChaCha8Rng;
use rand::{RngExt, SeedableRng};

/// Nanoseconds in a millisecond.
pub const MS: u64 = 1_000_000;

/// What a forged message is made of.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Forgery {
    /// Every field drawn at random.
    Garbage,
    /// A genuine message of the swarm with one to three fields changed: a newer epoch, a huge
    /// round, absurd gains, another sender, a new incarnation.
    Mutated,
}

/// Which service a forged message goes on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Channel {
    /// `group/broadcast`.
    Broadcast,
    /// `group/relay/<to>`.
    Relay,
    /// `group/heartbeat`.
    Heartbeat,
    /// `world/sensors/<to>`.
    Frame,
    /// `robot/<id>/actuation`, to the world.
    Actuation,
}

/// How a robot's files are damaged while it is down.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Damage {
    /// Bytes flipped at random places of the journal's records.
    FlipJournal {
        /// How many.
        bytes: u8,
    },
    /// The journal cut short at a random place among its records.
    TruncateJournal,
    /// The journal emptied, header and all.
    EmptyJournal,
    /// A byte flipped in the newest snapshot.
    FlipSnapshot,
    /// A byte flipped in the previous snapshot.
    FlipPreviousSnapshot,
}

/// One fault.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Fault {
    /// SIGKILL of robot `robot` (0: whoever leads then).
    Kill {
        /// The robot, 0 for the pivot of the moment.
        robot: u16,
    },
    /// SIGKILL in the middle of robot `robot`'s next journal append, after `cut` of its bytes.
    KillMidWrite {
        /// The robot.
        robot: u16,
        /// Bytes of the append that reach the file.
        cut: usize,
    },
    /// SIGSTOP for `for_ns`, then SIGCONT.
    Stop {
        /// The robot, 0 for the pivot of the moment.
        robot: u16,
        /// How long, ns.
        for_ns: u64,
    },
    /// Robot `robot` is killed (if it runs) and its files damaged before it restarts.
    Damage {
        /// The robot.
        robot: u16,
        /// How.
        how: Damage,
    },
    /// `count` forged messages from a process that holds no identity of the swarm.
    Foreign {
        /// What they are made of.
        forgery: Forgery,
        /// Their service.
        channel: Channel,
        /// The robot they are for (relays and frames), or whose name they take.
        robot: u16,
        /// How many, 10 µs apart.
        count: u16,
    },
    /// Robot `robot` is killed and, until it restarts, another process holds its identity and
    /// sends `count` mutated messages in its name over `for_ns`, then dies.
    Impostor {
        /// The robot.
        robot: u16,
        /// How long the impostor lives, ns.
        for_ns: u64,
        /// How many messages it sends.
        count: u16,
    },
}

/// Message faults of the network while faults last.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct NetFaults {
    /// Chance a message is lost.
    pub drop: f64,
    /// Chance a message arrives twice.
    pub duplicate: f64,
    /// Chance a message is held back (by up to 300 ms), which reorders it.
    pub delay: f64,
}

impl NetFaults {
    /// Whether the network is perfect.
    pub fn none(&self) -> bool {
        self.drop == 0.0 && self.duplicate == 0.0 && self.delay == 0.0
    }
}

/// A simulated run: the swarm, and every fault it suffers.
#[derive(Debug, Clone, PartialEq)]
pub struct Schedule {
    /// The seed that decided all of it.
    pub seed: u64,
    /// Robots.
    pub robots: u16,
    /// Lockstep (the world waits for every answer) or real time.
    pub lockstep: bool,
    /// Journal records between snapshots: small, so that snapshots come and go.
    pub compact_every: u32,
    /// Message faults, from the start to the end of the fault window.
    pub net: NetFaults,
    /// Faults, by time (ns from the start of the run, robots starting included).
    pub faults: Vec<(u64, Fault)>,
    /// Faults fall in `[0, window_ns)`.
    pub window_ns: u64,
}

fn pick_robot(rng: &mut ChaCha8Rng, robots: u16, pivot_too: bool) -> u16 {
    if pivot_too && rng.random_bool(0.3) {
        0
    } else {
        rng.random_range(1..=robots)
    }
}

fn damage(rng: &mut ChaCha8Rng) -> Damage {
    match rng.random_range(0..5) {
        0 => Damage::FlipJournal {
            bytes: rng.random_range(1..=4),
        },
        1 => Damage::TruncateJournal,
        2 => Damage::EmptyJournal,
        3 => Damage::FlipSnapshot,
        _ => Damage::FlipPreviousSnapshot,
    }
}

fn channel(rng: &mut ChaCha8Rng) -> Channel {
    match rng.random_range(0..10) {
        0..=3 => Channel::Broadcast,
        4..=5 => Channel::Relay,
        6..=7 => Channel::Heartbeat,
        8 => Channel::Frame,
        _ => Channel::Actuation,
    }
}

fn fault(rng: &mut ChaCha8Rng, robots: u16) -> Fault {
    match rng.random_range(0..100) {
        0..=24 => Fault::Kill {
            robot: pick_robot(rng, robots, true),
        },
        25..=34 => Fault::KillMidWrite {
            robot: pick_robot(rng, robots, false),
            cut: rng.random_range(0..40),
        },
        35..=49 => Fault::Stop {
            robot: pick_robot(rng, robots, true),
            for_ns: rng.random_range(20..=1200) * MS,
        },
        50..=59 => Fault::Damage {
            robot: pick_robot(rng, robots, false),
            how: damage(rng),
        },
        60..=89 => Fault::Foreign {
            forgery: if rng.random_bool(0.5) {
                Forgery::Mutated
            } else {
                Forgery::Garbage
            },
            channel: channel(rng),
            robot: rng.random_range(1..=robots),
            count: if rng.random_bool(0.2) {
                rng.random_range(50..=500)
            } else {
                rng.random_range(1..=5)
            },
        },
        _ => Fault::Impostor {
            robot: pick_robot(rng, robots, false),
            for_ns: rng.random_range(5..=150) * MS,
            count: rng.random_range(1..=30),
        },
    }
}

impl Schedule {
    /// The schedule of `seed`.
    pub fn of_seed(seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(swarm_config::derive_seed(seed, 0xC4A05));
        let robots = match rng.random_range(0..10) {
            0..=1 => 2,
            2..=6 => 3,
            7..=8 => 4,
            // half of these run the relay as chains into the pivot
            _ if rng.random_bool(0.5) => rng.random_range(9..=12),
            _ => 5,
        };
        let window_ns = rng.random_range(100..=2000) * MS;
        let net = if rng.random_bool(0.4) {
            NetFaults::default()
        } else {
            NetFaults {
                drop: rng.random_range(0.0..0.1),
                duplicate: rng.random_range(0.0..0.1),
                delay: rng.random_range(0.0..0.1),
            }
        };
        let count = rng.random_range(0..=8);
        let mut faults: Vec<(u64, Fault)> = (0..count)
            .map(|_| (rng.random_range(0..window_ns), fault(&mut rng, robots)))
            .collect();
        faults.sort_by_key(|(at, _)| *at);
        Schedule {
            seed,
            robots,
            lockstep: rng.random_bool(0.2),
            compact_every: rng.random_range(2..=60),
            net,
            faults,
            window_ns,
        }
    }
}

impl std::fmt::Display for Schedule {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "schedule {}: {} robots, {}, a snapshot every {} records; faults within {} ms",
            self.seed,
            self.robots,
            if self.lockstep {
                "lockstep"
            } else {
                "real time"
            },
            self.compact_every,
            self.window_ns / MS
        )?;
        if !self.net.none() {
            writeln!(
                f,
                "  network: {:.1}% lost, {:.1}% twice, {:.1}% held back",
                self.net.drop * 100.0,
                self.net.duplicate * 100.0,
                self.net.delay * 100.0
            )?;
        }
        for (at, fault) in &self.faults {
            writeln!(f, "  at {:8.3} ms: {fault:?}", *at as f64 / MS as f64)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_seed_is_one_schedule_and_seeds_differ() {
        assert_eq!(Schedule::of_seed(7), Schedule::of_seed(7));
        let differ = (0..20)
            .filter(|&s| Schedule::of_seed(s) != Schedule::of_seed(s + 1))
            .count();
        assert_eq!(differ, 20);
        for s in 0..200 {
            let sch = Schedule::of_seed(s);
            assert!((2..=5).contains(&sch.robots) || (9..=12).contains(&sch.robots));
            assert!(sch.faults.windows(2).all(|w| w[0].0 <= w[1].0));
            assert!(sch.faults.iter().all(|(at, _)| *at < sch.window_ns));
        }
    }
}
