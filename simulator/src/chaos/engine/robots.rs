//! The simulated robot processes: each a real [`Member`] over its files in memory, started and
//! restarted by the supervisor's rule, fed its samples as its process would be, and publishing
//! what its member asks.

use formation::{GroupGains, MemberSet, RobotId};
use ipc_types::Origin;
use ipc_types::messages::RoundReport;
use rand::RngExt;

use super::{
    Dest, Event, Incarnation, Journal, KILLED_MID_WRITE, Life, MemStore, Member, MemberRole, Msg,
    PersistError, RobotState, Sim, Start, Transmit, brain_for,
};
use crate::chaos::schedule::MS;
use supervisor::supervise::AfterDeath;

/// What a member asked for in one drain, with the gains it drove with when it reported a
/// round.
struct Drained {
    transmits: Vec<(Transmit, Option<GroupGains>)>,
    appended: Vec<Vec<u8>>,
    failed: Option<PersistError>,
}

impl Sim {
    /// The robots whose nodes a listing would show alive.
    pub(super) fn alive_set(&self) -> MemberSet {
        self.robots
            .iter()
            .filter(|r| r.listed_alive())
            .map(|r| r.id)
            .collect()
    }

    fn member_mut(&mut self, id: RobotId) -> Option<&mut Member<MemStore>> {
        match &mut self.robot(id).life {
            Life::Running { member, .. } => Some(member),
            _ => None,
        }
    }

    /// Robot `id`'s process starts: it restores its memory and takes its ports.
    pub(super) fn start(&mut self, id: RobotId) {
        if matches!(self.robot(id).life, Life::Impostor) {
            // the impostor holds its lock: the supervisor tries again after its longest wait
            let retry = self.now + u64::try_from(self.policy.max_backoff.as_nanos()).unwrap_or(0);
            self.robot(id).ledger.restarted(Some(retry));
            self.at(retry, Event::Start { robot: id });
            return;
        }
        if !matches!(self.robot(id).life, Life::Down) {
            return;
        }
        self.robot(id).ledger.restarted(None);
        let Some(store) = self.robot(id).store.take() else {
            return;
        };
        let before = store.clone();
        let every = self.config.memory.compact_every as usize;
        let (journal, restored) = match Journal::open_in(store, id, every) {
            Ok(opened) => opened,
            Err(e) => {
                self.check
                    .stuck(self.now, format!("{id} refused its memory: {e}"));
                self.robot(id).store = Some(before);
                self.robot(id).life = Life::GivenUp;
                return;
            }
        };
        self.check.restored(self.now, id, &before, &restored);
        self.launch_member(id, journal, RobotState::with_memory(restored.memory));
    }

    fn launch_member(&mut self, id: RobotId, journal: Journal<MemStore>, state: RobotState) {
        let rejoin = self.robot(id).started_before;
        let start = if rejoin { Start::Rejoin } else { Start::Fresh };
        let brain = brain_for(&self.config, id, state, start);
        self.next_pid += 1;
        let me = Incarnation {
            pid: self.next_pid,
            started_ns: self.now,
        };
        let heartbeat_ns = self.config.liveness().heartbeat_ms * MS;
        let member = Member::new(brain, Some(journal), self.schedule.robots, me, heartbeat_ns);
        let slot = self.robot(id);
        slot.life = Life::Running {
            member: Box::new(member),
            stopped: false,
            held: Default::default(),
        };
        slot.life_no += 1;
        slot.started_before = true;
        slot.timer_at = None;
        let life = slot.life_no;
        if rejoin {
            self.outcome.restarts += 1;
        }
        self.disturbed();
        self.trace(|| format!("{id} starts ({start:?})"));
        self.subscribe(id);
        self.at(self.now, Event::Timer { robot: id, life });
        self.at(
            self.now,
            Event::Listing {
                robot: id,
                life,
                periodic: true,
            },
        );
        let sees = self.now + self.rng.random_range(1..=3) * MS;
        self.at(sees, Event::WorldSees);
    }

    /// A new subscriber gets each live publisher's last sample (iceoryx2's history).
    fn subscribe(&mut self, id: RobotId) {
        let others: Vec<RobotId> = RobotId::all(self.schedule.robots)
            .filter(|&r| r != id)
            .collect();
        for &r in &others {
            if let Some(b) = self.robot(r).last_broadcast.clone() {
                self.send(Origin::Robot(r.get()), Dest::Robot(id), Msg::Broadcast(b));
            }
        }
        if let Some(f) = self.world.last_frames[id.index()].clone() {
            self.send(Origin::World, Dest::Robot(id), Msg::Frame(f));
        }
        for &r in &others {
            if let Some(h) = self.robot(r).last_heartbeat.clone() {
                self.send(Origin::Robot(r.get()), Dest::Robot(id), Msg::Heartbeat(h));
            }
        }
    }

    /// A sample for robot `id` arrives from `from` in its `life`. A stopped robot's
    /// subscribers keep the newest few of each publisher; it verifies them when it takes them.
    pub(super) fn deliver_to_robot(&mut self, id: RobotId, msg: Msg, from: Origin, life: u32) {
        match &mut self.robot(id).life {
            Life::Running {
                stopped: true,
                held,
                ..
            } => {
                let same = |(m, o, l): &(Msg, Origin, u32)| {
                    (*o, *l) == (from, life)
                        && std::mem::discriminant(m) == std::mem::discriminant(&msg)
                };
                if held.iter().filter(|h| same(h)).count() >= super::SUBSCRIBER_BUFFER
                    && let Some(oldest) = held.iter().position(same)
                {
                    held.remove(oldest);
                }
                held.push_back((msg, from, life));
            }
            Life::Running { .. } => {
                let from = self.verified_on_arrival(from, life);
                self.hand_over(id, msg, from);
            }
            _ => {}
        }
    }

    /// Hands a sample to robot `id`'s member, and publishes what follows.
    pub(super) fn hand_over(&mut self, id: RobotId, msg: Msg, from: Origin) {
        if self.tracing {
            let kind = match &msg {
                Msg::Frame(f) => format!("frame of tick {}", f.tick),
                Msg::Relay(r) => format!(
                    "relay of round {} epoch {:#x} from {}",
                    r.round, r.epoch, r.from
                ),
                Msg::Broadcast(b) => format!(
                    "broadcast kind {} of round {} epoch {:#x} next {:#x}",
                    b.kind, b.round, b.epoch, b.next_epoch
                ),
                Msg::Heartbeat(h) => format!(
                    "heartbeat of {} epoch {:#x} status {}",
                    h.robot_id, h.epoch, h.status
                ),
                Msg::Actuation(_) => "answer".to_string(),
            };
            self.trace(|| format!("{id} takes {kind} from {from}"));
        }
        let now = self.now;
        let Some(m) = self.member_mut(id) else {
            return;
        };
        let result = match &msg {
            Msg::Frame(f) => m.handle_frame(f, from, now),
            Msg::Relay(r) => m.handle_relay(r, from, now),
            Msg::Broadcast(b) => m.handle_broadcast(b, from, now),
            Msg::Heartbeat(h) => Ok(m.handle_heartbeat(h, from, now)),
            Msg::Actuation(_) => Ok(None),
        };
        match result {
            Ok(Some(why)) => {
                self.outcome.dropped += 1;
                self.trace(|| format!("{id} dropped a message from {from}: {why}"));
            }
            Ok(None) => {}
            Err(e) => return self.persist_failed(id, e),
        }
        self.drain(id);
    }

    /// Robot `id`'s member is due at its timeout.
    pub(super) fn timer(&mut self, id: RobotId, life: u32) {
        let now = self.now;
        let slot = self.robot(id);
        if slot.life_no != life || slot.timer_at != Some(now) {
            return;
        }
        slot.timer_at = None;
        match &mut slot.life {
            Life::Running {
                member,
                stopped: false,
                ..
            } => {
                if let Err(e) = member.handle_timeout(now) {
                    return self.persist_failed(id, e);
                }
            }
            _ => return,
        }
        self.drain(id);
    }

    /// Robot `id` lists the swarm's nodes: periodically, or because it was told of a death.
    pub(super) fn listing(&mut self, id: RobotId, life: u32, periodic: bool) {
        if self.robot(id).life_no != life {
            return;
        }
        if periodic {
            self.at(
                self.now + super::LISTING_PERIOD_NS,
                Event::Listing {
                    robot: id,
                    life,
                    periodic: true,
                },
            );
        }
        let alive = self.alive_set();
        let now = self.now;
        let slot = self.robot(id);
        let Life::Running {
            member,
            stopped: false,
            ..
        } = &mut slot.life
        else {
            return;
        };
        if let Err(e) = member.handle_listing(alive, now) {
            return self.persist_failed(id, e);
        }
        self.drain(id);
    }

    fn take_drained(&mut self, id: RobotId) -> Option<Drained> {
        let now = self.now;
        let m = self.member_mut(id)?;
        let mut d = Drained {
            transmits: Vec::new(),
            appended: Vec::new(),
            failed: None,
        };
        loop {
            match m.poll_transmit(now) {
                Ok(Some(t)) => {
                    let gains = matches!(t, Transmit::Report(_))
                        .then(|| m.brain().group().gains)
                        .flatten();
                    d.transmits.push((t, gains));
                }
                Ok(None) => break,
                Err(e) => {
                    d.failed = Some(e);
                    break;
                }
            }
        }
        d.appended = m
            .journal_mut()
            .map(|j| j.store_mut().take_appended())
            .unwrap_or_default();
        Some(d)
    }

    /// Publishes what robot `id`'s member asks for, and sets its next timeout.
    pub(super) fn drain(&mut self, id: RobotId) {
        let Some(d) = self.take_drained(id) else {
            return;
        };
        if self.tracing {
            self.trace_epoch(id);
        }
        self.check.appended(self.now, id, d.appended);
        for (t, gains) in d.transmits {
            self.route(id, t, gains);
        }
        if let Some(e) = d.failed {
            return self.persist_failed(id, e);
        }
        let Some(due) = self.member_mut(id).map(|m| m.poll_timeout()) else {
            return;
        };
        let due = due.max(self.now + 1_000);
        let slot = self.robot(id);
        if slot.timer_at.is_none_or(|t| due < t) {
            slot.timer_at = Some(due);
            let life = slot.life_no;
            self.at(due, Event::Timer { robot: id, life });
        }
    }

    /// Traces robot `id`'s epoch when it changed.
    fn trace_epoch(&mut self, id: RobotId) {
        let Some(m) = self.member_mut(id) else {
            return;
        };
        let b = m.brain();
        let now = (b.group().roster.epoch(), b.joining());
        let line = format!(
            "{id} is in {} ({:?}{}), roster {:?}",
            now.0,
            b.role(),
            match (now.1, b.last_resync()) {
                (true, Some(why)) => format!(", waiting to join, last resync {why:?}"),
                (true, None) => ", waiting to join".to_string(),
                _ => String::new(),
            },
            b.group()
                .roster
                .order()
                .iter()
                .map(|r| r.get())
                .collect::<Vec<_>>()
        );
        let slot = self.robot(id);
        if slot.traced_epoch != Some(now) {
            slot.traced_epoch = Some(now);
            self.trace(|| line);
        }
    }

    fn route(&mut self, id: RobotId, t: Transmit, gains: Option<GroupGains>) {
        let me = Origin::Robot(id.get());
        match t {
            Transmit::Relay { to, frame, .. } => {
                self.genuine.relay = Some(*frame);
                self.send(me, Dest::Robot(to), Msg::Relay(frame));
            }
            Transmit::Broadcast { frame, .. } => {
                if frame.kind == 1 {
                    self.trace(|| {
                        let e = formation::Epoch::from_wire(frame.next_epoch);
                        format!("{id} announces {e:?}, roster {:?}", frame.roster_in_use())
                    });
                }
                self.check.broadcast_sent(self.now, id, &frame, true);
                self.genuine.broadcast = Some(*frame);
                self.robot(id).last_broadcast = Some(frame.clone());
                self.send_to_robots(me, id, &Msg::Broadcast(frame));
            }
            Transmit::Actuation(a) => {
                self.check.actuation(self.now, id, &a);
                self.genuine.actuation = Some(*a);
                self.send(me, Dest::World, Msg::Actuation(a));
            }
            Transmit::Heartbeat(h) => {
                self.genuine.heartbeat = Some(*h);
                self.robot(id).last_heartbeat = Some(h.clone());
                self.send(me, Dest::World, Msg::Heartbeat(h.clone()));
                self.send_to_robots(me, id, &Msg::Heartbeat(h));
            }
            Transmit::Report(r) => self.report(id, &r, gains),
        }
    }

    fn report(&mut self, id: RobotId, r: &RoundReport, gains: Option<GroupGains>) {
        self.check.applied(self.now, id, r, gains);
    }

    /// A journal write failed: the simulated kill in the middle of it, or a failure no robot
    /// may meet.
    fn persist_failed(&mut self, id: RobotId, e: PersistError) {
        let killed = match &e {
            PersistError::Io { source, .. } => source.to_string() == KILLED_MID_WRITE,
            _ => false,
        };
        if !killed {
            self.check
                .stuck(self.now, format!("{id} could not keep its memory: {e}"));
        }
        self.kill(id, killed);
    }

    /// SIGKILL of robot `id`; `torn`: in the middle of a journal append.
    pub(super) fn kill(&mut self, id: RobotId, torn: bool) {
        let life = std::mem::replace(&mut self.robot(id).life, Life::Down);
        let Life::Running { member, .. } = life else {
            self.robot(id).life = life;
            return;
        };
        if let Some(journal) = member.into_journal() {
            let next_seq = journal.next_seq();
            let mut store = journal.into_store();
            store.disarm();
            // what reached the file before the kill, a torn write's whole records among it
            self.check.appended(self.now, id, store.take_appended());
            if torn {
                self.check.torn(id, next_seq);
            }
            self.robot(id).store = Some(store);
        }
        self.trace(|| {
            format!(
                "{id} dies{}",
                if torn {
                    " in the middle of a journal write"
                } else {
                    ""
                }
            )
        });
        self.died(id);
    }

    /// What follows a death: its publishers go, the world and the robots find out, and the
    /// supervisor restarts it or gives up.
    pub(super) fn died(&mut self, id: RobotId) {
        self.disturbed();
        let (now, policy) = (self.now, self.policy);
        let slot = self.robot(id);
        slot.life_no += 1;
        slot.last_broadcast = None;
        slot.last_heartbeat = None;
        match slot.ledger.died(now, &policy, false) {
            AfterDeath::RestartAt(at) => self.at(at, Event::Start { robot: id }),
            AfterDeath::GiveUp { .. } | AfterDeath::Refused => {
                self.robot(id).life = Life::GivenUp;
                self.trace(|| format!("the supervisor gives {id} up"));
            }
        }
        self.others_find_out_death_of(id);
    }

    /// The world notices a dead process and removes its node's resources, which tells every
    /// robot it had a notifier to; each lists the nodes at once.
    pub(super) fn others_find_out_death_of(&mut self, id: RobotId) {
        let sees = self.now + self.rng.random_range(200_000..5_000_000);
        self.at(sees, Event::WorldSees);
        for r in RobotId::all(self.schedule.robots) {
            let life = self.robot(r).life_no;
            if r != id && self.robot(r).running() {
                let at = self.now + self.rng.random_range(1..=6) * MS;
                self.at(
                    at,
                    Event::Listing {
                        robot: r,
                        life,
                        periodic: false,
                    },
                );
            }
        }
    }

    /// The robot of role pivot in its own view, if one runs (the lowest id if several).
    pub(super) fn pivot_now(&self) -> Option<RobotId> {
        self.robots.iter().find_map(|r| match &r.life {
            Life::Running { member, .. } if member.brain().role() == MemberRole::Pivot => {
                Some(r.id)
            }
            _ => None,
        })
    }
}
