//! The network between the simulated processes: a few microseconds a hop, the order of each
//! link kept, and while the schedule's faults last, messages lost, doubled and held back.

use formation::RobotId;
use ipc_types::Origin;
use rand::RngExt;

use super::{Dest, Event, Msg, Sim};
use crate::chaos::schedule::MS;

impl Sim {
    fn link(&self, from: Origin, to: Dest) -> Option<usize> {
        let n = usize::from(self.schedule.robots) + 1;
        let from = match from {
            Origin::World => 0,
            Origin::Robot(r) => usize::from(r),
            Origin::Unknown => return None,
        };
        let to = match to {
            Dest::World => 0,
            Dest::Robot(r) => usize::from(r.get()),
        };
        (from < n && to < n).then_some(from * n + to)
    }

    /// Sends `msg` from `from` to `to`.
    pub(super) fn send(&mut self, from: Origin, to: Dest, msg: Msg) {
        let net = self.schedule.net;
        let faulty = self.now < self.schedule.window_ns && !net.none();
        if faulty && self.rng.random_bool(net.drop) {
            self.trace(|| format!("lost on the way to {to}"));
            return;
        }
        let mut at = self.now + 3_000 + self.rng.random_range(0..20_000);
        if faulty && self.rng.random_bool(net.delay) {
            at += self.rng.random_range(1..300) * MS;
            // a message held back is a fault until it arrives
            self.last_disturbance = self.last_disturbance.max(at);
        } else if let Some(i) = self.link(from, to) {
            // one publisher's samples reach a subscriber in the order sent
            at = at.max(self.links[i] + 1);
            self.links[i] = at;
        }
        let life = self.life_of(from);
        if faulty && self.rng.random_bool(net.duplicate) {
            let again = at + self.rng.random_range(0..5_000_000);
            self.last_disturbance = self.last_disturbance.max(again);
            self.at(
                again,
                Event::Deliver {
                    to,
                    msg: msg.clone(),
                    from,
                    life,
                },
            );
        }
        self.at(
            at,
            Event::Deliver {
                to,
                msg,
                from,
                life,
            },
        );
    }

    /// Sends `msg` from `from` to every robot but `except`.
    pub(super) fn send_to_robots(&mut self, from: Origin, except: RobotId, msg: &Msg) {
        for r in RobotId::all(self.schedule.robots) {
            if r != except {
                self.send(from, Dest::Robot(r), msg.clone());
            }
        }
    }
}
