//! The simulated world process: the real [`WorldRunner`] and attendance rules, on the world's
//! two clocks: in real time a tick every control period, in lockstep a tick once every present
//! robot has answered (or died, fell silent, or missed its deadline).

use formation::RobotId;
use ipc_types::Origin;
use ipc_types::messages::{PROTOCOL_VERSION, Status};

use super::{Dest, Event, LOCKSTEP_TICK_NS, Msg, SILENCE_CHECK_NS, Sim};
use crate::chaos::schedule::MS;

impl Sim {
    fn lockstep(&self) -> bool {
        self.schedule.lockstep
    }

    fn period_ns(&self) -> u64 {
        (self.config.control_dt() * 1e9).round() as u64
    }

    fn next_world_tick(&mut self, at: u64) {
        let tick_gen = self.world.tick_gen;
        self.at(at, Event::WorldTick { tick_gen });
    }

    /// The world's clock came round.
    pub(super) fn world_tick(&mut self, tick_gen: u64) {
        if tick_gen != self.world.tick_gen {
            return;
        }
        if !self.world.started {
            return self.world_startup();
        }
        if self.lockstep() {
            if self.world.in_tick {
                self.lockstep_wait();
                if !self.world.pending.is_empty() {
                    return;
                }
                self.end_tick();
            }
        } else if self.world.in_tick {
            self.end_tick();
        }
        self.start_tick();
    }

    /// Before tick 0: every robot heard and seen alive by a listing, but those that died as
    /// the swarm came up.
    fn world_startup(&mut self) {
        let alive = self.world.alive;
        let ready = self.world.listed
            && self
                .world
                .attendance
                .ready_to_start(|id| alive.contains(id), self.now);
        if ready {
            self.world.started = true;
            self.trace(|| "the world starts tick 0".to_string());
            self.start_tick();
        } else {
            self.next_world_tick(self.now + 20 * MS);
        }
    }

    fn alive_in_world(&self, robot: RobotId) -> bool {
        self.world.alive.contains(robot)
    }

    fn start_tick(&mut self) {
        self.world.tick_gen += 1;
        let alive = self.world.alive;
        let w = &mut self.world;
        let is_alive = |id: RobotId| alive.contains(id);
        w.attendance.joins(&mut w.runner, is_alive);
        w.attendance.hold_dead(&mut w.runner, is_alive);
        let robots = self.schedule.robots;
        if self.lockstep() && RobotId::all(robots).all(|r| !self.world.runner.present(r)) {
            // nobody to step with: time stands still until a robot comes (back)
            return self.next_world_tick(self.now + 20 * MS);
        }
        let mut frames = self.world.runner.frames();
        self.world.runner.handout_order(&mut frames);
        self.world.pending.clear();
        for mut f in frames {
            f.sent_ns = self.now;
            let Ok(id) = RobotId::new(f.robot_id) else {
                continue;
            };
            self.world.pending.push(id);
            let frame = Box::new(f);
            self.world.last_frames[id.index()] = Some(frame.clone());
            self.genuine.frame = Some(*frame);
            self.send(Origin::World, Dest::Robot(id), Msg::Frame(frame));
        }
        self.world.in_tick = true;
        self.world.asked_at = self.now;
        self.world.tick_started.push(self.now);
        let next = if self.lockstep() {
            self.now + SILENCE_CHECK_NS
        } else {
            self.now + self.period_ns()
        };
        self.next_world_tick(next);
    }

    /// Lockstep, while it waits: the dead, the silent and the late are held still.
    fn lockstep_wait(&mut self) {
        let alive = self.world.alive;
        let is_alive = |id: RobotId| alive.contains(id);
        let now = self.now;
        let deadline = self.config.swarm.answer_deadline_ms * MS;
        let w = &mut self.world;
        w.attendance.hold_dead(&mut w.runner, is_alive);
        w.attendance.hold_silent(&mut w.runner, &mut w.pending, now);
        if now.saturating_sub(w.asked_at) >= deadline {
            for r in std::mem::take(&mut w.pending) {
                w.attendance.hold(&mut w.runner, r);
            }
        }
        let runner = &w.runner;
        w.pending.retain(|&r| runner.present(r));
        if !w.pending.is_empty() {
            let tick_gen = w.tick_gen;
            self.at(now + SILENCE_CHECK_NS, Event::WorldTick { tick_gen });
        }
    }

    fn end_tick(&mut self) {
        let record = self.world.runner.advance();
        let bytes = postcard::to_allocvec(&record).unwrap_or_default();
        self.world.digest = super::fnv(self.world.digest, &bytes);
        self.outcome.ticks += 1;
        self.world.in_tick = false;
    }

    /// A sample for the world arrives.
    pub(super) fn deliver_to_world(&mut self, msg: Msg, from: Origin) {
        match msg {
            Msg::Actuation(a) => {
                if from != Origin::Robot(a.robot_id) || !self.world.in_tick {
                    return;
                }
                let lockstep = self.lockstep();
                if self.world.runner.answer(&a, lockstep) == Ok(true) {
                    self.world.pending.retain(|&r| r.get() != a.robot_id);
                    if lockstep && self.world.pending.is_empty() {
                        self.next_world_tick(self.now + LOCKSTEP_TICK_NS);
                    }
                }
            }
            Msg::Heartbeat(h) => {
                if from != Origin::Robot(h.robot_id) || h.protocol != PROTOCOL_VERSION {
                    return;
                }
                let Ok(id) = RobotId::new(h.robot_id) else {
                    return;
                };
                let leaving = h.status == Status::Leaving as u8;
                self.world.attendance.heartbeat(id, leaving, self.now);
            }
            _ => {}
        }
    }

    /// The world's liveness thread has listed the nodes.
    pub(super) fn world_sees(&mut self) {
        self.world.alive = self.alive_set();
        self.world.listed = true;
        if !(self.lockstep() && self.world.in_tick) {
            return;
        }
        let gone: Vec<RobotId> = self
            .world
            .pending
            .iter()
            .copied()
            .filter(|&r| !self.alive_in_world(r))
            .collect();
        if gone.is_empty() {
            return;
        }
        let w = &mut self.world;
        for r in gone {
            w.attendance.hold(&mut w.runner, r);
        }
        let runner = &w.runner;
        w.pending.retain(|&r| runner.present(r));
        if w.pending.is_empty() {
            self.next_world_tick(self.now + LOCKSTEP_TICK_NS);
        }
    }

    /// A message arrives where it was sent, from `from` in its `life`.
    pub(super) fn deliver(&mut self, to: Dest, msg: Msg, from: Origin, life: u32) {
        match to {
            Dest::World => {
                let from = self.verified_on_arrival(from, life);
                self.deliver_to_world(msg, from)
            }
            Dest::Robot(r) => self.deliver_to_robot(r, msg, from, life),
        }
    }
}
