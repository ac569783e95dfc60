//! The schedule's faults, carried out on the simulated processes and their files.

use formation::RobotId;
use ipc_types::Origin;
use rand::RngExt;

use super::{Dest, Event, JOURNAL, Life, Msg, Sim};
use crate::chaos::forge::forge;
use crate::chaos::schedule::{Channel, Damage, Fault, Forgery, MS};
use robot_mind::persist::{JOURNAL_HEADER, PREVIOUS_SNAPSHOT, SNAPSHOT};

/// Bytes of a snapshot's header, which damage leaves alone: a damaged header is refused, not
/// repaired (the robot says which file, and its supervisor gives up on it).
const SNAPSHOT_HEADER: usize = 16;

impl Sim {
    /// Fault `i` of the schedule is due.
    pub(super) fn fault(&mut self, i: usize) {
        let (_, fault) = self.schedule.faults[i];
        self.disturbed();
        self.trace(|| format!("fault: {fault:?}"));
        match fault {
            Fault::Kill { robot } => {
                if let Some(r) = self.target(robot) {
                    self.kill(r, false);
                }
            }
            Fault::KillMidWrite { robot, cut } => {
                if let Ok(id) = RobotId::new(robot) {
                    self.arm_mid_write(id, cut);
                }
            }
            Fault::Stop { robot, for_ns } => {
                if let Some(r) = self.target(robot) {
                    self.stop(r, for_ns);
                }
            }
            Fault::Damage { robot, how } => {
                if let Ok(id) = RobotId::new(robot) {
                    self.damage(id, how);
                }
            }
            Fault::Foreign {
                forgery,
                channel,
                robot,
                count,
            } => self.foreign(forgery, channel, robot, count),
            Fault::Impostor {
                robot,
                for_ns,
                count,
            } => {
                if let Ok(id) = RobotId::new(robot) {
                    self.impostor(id, for_ns, count);
                }
            }
        }
    }

    /// The running robot a fault strikes: `robot`, or for 0 the pivot of the moment.
    fn target(&self, robot: u16) -> Option<RobotId> {
        let id = if robot == 0 {
            self.pivot_now()?
        } else {
            RobotId::new(robot).ok()?
        };
        self.robots.get(id.index())?.running().then_some(id)
    }

    fn stop(&mut self, id: RobotId, for_ns: u64) {
        let life = self.robot(id).life_no;
        if let Life::Running { stopped, .. } = &mut self.robot(id).life {
            if *stopped {
                return;
            }
            *stopped = true;
        }
        self.at(self.now + for_ns, Event::Resume { robot: id, life });
    }

    /// SIGCONT: a stopped robot takes what came meanwhile, as its process would after its wait:
    /// broadcasts, relays, sensor frames, then its housekeeping.
    pub(super) fn resume(&mut self, id: RobotId, life: u32) {
        self.disturbed();
        if self.robot(id).life_no != life {
            return;
        }
        let held = match &mut self.robot(id).life {
            Life::Running { stopped, held, .. } => {
                *stopped = false;
                std::mem::take(held)
            }
            _ => return,
        };
        self.trace(|| format!("{id} resumes with {} samples waiting", held.len()));
        let order = |m: &Msg| match m {
            Msg::Broadcast(_) => 0,
            Msg::Relay(_) => 1,
            Msg::Frame(_) => 2,
            _ => 3,
        };
        let mut held: Vec<(Msg, Origin, u32)> = held.into_iter().collect();
        held.sort_by_key(|(m, _, _)| order(m));
        for (msg, from, life) in held {
            let from = self.verified_on_arrival(from, life);
            self.hand_over(id, msg, from);
        }
        let at = self.now + 1_000;
        let slot = self.robot(id);
        slot.timer_at = Some(at);
        let life = slot.life_no;
        self.at(at, Event::Timer { robot: id, life });
        // its listing thread, overdue, lists at once
        self.at(
            at,
            Event::Listing {
                robot: id,
                life,
                periodic: false,
            },
        );
    }

    fn arm_mid_write(&mut self, id: RobotId, cut: usize) {
        let life = self.robot(id).life_no;
        let Life::Running { member, .. } = &mut self.robot(id).life else {
            return;
        };
        if let Some(j) = member.journal_mut() {
            j.store_mut().cut_next_append(cut);
        }
        // no append within 100 ms: killed anyway
        self.at(self.now + 100 * MS, Event::KillIfArmed { robot: id, life });
    }

    pub(super) fn kill_if_armed(&mut self, id: RobotId, life: u32) {
        if self.robot(id).life_no == life {
            self.kill(id, false);
        }
    }

    /// Damages robot `id`'s files, first killing it if it runs: files are damaged at rest.
    fn damage(&mut self, id: RobotId, how: Damage) {
        if self.robot(id).running() {
            self.kill(id, false);
        }
        let Some(mut store) = self.robot(id).store.take() else {
            return;
        };
        let (file, header) = match how {
            Damage::FlipSnapshot => (SNAPSHOT, SNAPSHOT_HEADER),
            Damage::FlipPreviousSnapshot => (PREVIOUS_SNAPSHOT, SNAPSHOT_HEADER),
            _ => (JOURNAL, JOURNAL_HEADER),
        };
        let len = store.file(file).map_or(0, <[u8]>::len);
        if len > header {
            self.damage_file(id, &mut store, file, header, len, how);
        }
        self.robot(id).store = Some(store);
    }

    fn damage_file(
        &mut self,
        id: RobotId,
        store: &mut robot_mind::persist::MemStore,
        file: &'static str,
        header: usize,
        len: usize,
        how: Damage,
    ) {
        match how {
            Damage::TruncateJournal | Damage::EmptyJournal => {
                let cut = if how == Damage::EmptyJournal {
                    0
                } else {
                    self.rng.random_range(header..len)
                };
                self.check.damaging(id, store, file);
                if let Some(f) = store.file_mut(file) {
                    f.truncate(cut);
                }
            }
            _ => {
                let n = match how {
                    Damage::FlipJournal { bytes } => usize::from(bytes),
                    _ => 1,
                };
                let mut at: Vec<usize> =
                    (0..n).map(|_| self.rng.random_range(header..len)).collect();
                // a byte flipped twice is not damaged
                at.sort_unstable();
                at.dedup();
                self.check.damaging(id, store, file);
                let bit = 1u8 << self.rng.random_range(0..8);
                if let Some(f) = store.file_mut(file) {
                    for &o in &at {
                        f[o] ^= bit;
                    }
                }
            }
        }
    }

    /// Forged messages from a process that holds no identity of the swarm.
    fn foreign(&mut self, forgery: Forgery, channel: Channel, robot: u16, count: u16) {
        for k in 0..u64::from(count) {
            let msg = forge(
                &mut self.rng,
                forgery,
                channel,
                robot,
                self.schedule.robots,
                &self.genuine,
                None,
            );
            self.outcome.forged += 1;
            let at = self.now + k * 10_000;
            self.post(at, Origin::Unknown, channel, robot, msg);
        }
    }

    /// Sends a forged message where its service takes it.
    fn post(&mut self, at: u64, from: Origin, channel: Channel, robot: u16, msg: Msg) {
        let robots = self.schedule.robots;
        let one = |n: u16| RobotId::new(n.clamp(1, robots)).ok().map(Dest::Robot);
        let dests: Vec<Dest> = match (&msg, channel) {
            (Msg::Relay(r), _) => one(r.to).into_iter().collect(),
            (Msg::Frame(_), _) => one(robot).into_iter().collect(),
            (Msg::Actuation(_), _) => vec![Dest::World],
            (Msg::Heartbeat(_), _) => std::iter::once(Dest::World)
                .chain(RobotId::all(robots).map(Dest::Robot))
                .collect(),
            (Msg::Broadcast(_), _) => RobotId::all(robots).map(Dest::Robot).collect(),
        };
        let life = self.life_of(from);
        for to in dests {
            self.at(
                at,
                Event::Deliver {
                    to,
                    msg: msg.clone(),
                    from,
                    life,
                },
            );
        }
    }

    /// Robot `id` is killed, and until it restarts another process holds its identity and
    /// speaks in its name.
    fn impostor(&mut self, id: RobotId, for_ns: u64, count: u16) {
        if self.robot(id).running() {
            self.kill(id, false);
        }
        if !matches!(self.robot(id).life, Life::Down) {
            return;
        }
        self.robot(id).life = Life::Impostor;
        let life = self.robot(id).life_no;
        for _ in 0..count {
            let at = self.now + self.rng.random_range(0..for_ns.max(1));
            self.at(at, Event::ImpostorSends { robot: id, life });
        }
        self.at(self.now + for_ns, Event::ImpostorEnds { robot: id, life });
        let sees = self.now + self.rng.random_range(1..=3) * MS;
        self.at(sees, Event::WorldSees);
    }

    pub(super) fn impostor_sends(&mut self, id: RobotId, life: u32) {
        if self.robot(id).life_no != life || !matches!(self.robot(id).life, Life::Impostor) {
            return;
        }
        let channel = match self.rng.random_range(0..4) {
            0 => Channel::Broadcast,
            1 => Channel::Relay,
            2 => Channel::Heartbeat,
            _ => Channel::Actuation,
        };
        let forgery = if self.rng.random_bool(0.8) {
            Forgery::Mutated
        } else {
            Forgery::Garbage
        };
        let robots = self.schedule.robots;
        let to = self.rng.random_range(1..=robots);
        let msg = forge(
            &mut self.rng,
            forgery,
            channel,
            to,
            robots,
            &self.genuine,
            Some(id.get()),
        );
        if let Msg::Broadcast(b) = &msg {
            self.check.broadcast_sent(self.now, id, b, false);
        }
        self.outcome.forged += 1;
        self.post(self.now, Origin::Robot(id.get()), channel, to, msg);
    }

    pub(super) fn impostor_ends(&mut self, id: RobotId, life: u32) {
        if self.robot(id).life_no != life || !matches!(self.robot(id).life, Life::Impostor) {
            return;
        }
        self.robot(id).life = Life::Down;
        self.disturbed();
        self.trace(|| format!("the impostor of {id} dies"));
        // its process is gone: the world and the robots find out as for any death
        self.others_find_out_death_of(id);
    }
}
