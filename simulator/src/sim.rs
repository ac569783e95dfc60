//! The whole swarm in one process, in lockstep: the world's runner and every robot's brain,
//! with the messages the processes would exchange handed from one to the other through the
//! same wire layouts. For one configuration it gives the recording a lockstep run of real
//! processes gives, byte for byte; it is the reference the processes are tested against, and a
//! fast way to study a configuration.

use std::collections::VecDeque;
use std::path::Path;
use supervisor::say;

use formation::RobotId;
use ipc_types::Origin;
use ipc_types::messages::{GroupBroadcast, Heartbeat, RelayFrame, SensorFrame};
use robot_mind::brain::brain_for;
use robot_mind::brain::{Brain, Start};
use robot_mind::member::{Incarnation, Member, Transmit};
use robot_mind::mind::RobotState;
use robot_mind::persist::MemStore;
use swarm_config::SwarmConfig;
use world_engine::recording::{Record, Recorder, RecordingError, TickRecord};
use world_engine::runner::WorldRunner;

/// The simulator's clock: one tick is 10 ms (stamps do not enter the recording).
const TICK_NS: u64 = 10_000_000;

/// A message on its way to a robot.
enum Delivery {
    Frame(Box<SensorFrame>),
    Relay(Box<RelayFrame>),
    Broadcast(Box<GroupBroadcast>),
    Heartbeat(Box<Heartbeat>),
}

/// A robot of the simulation: the member a robot process runs, keeping no journal.
type SimMember = Member<MemStore>;

/// A swarm simulated in one process.
pub struct Simulation {
    runner: WorldRunner,
    /// `None`: killed.
    members: Vec<Option<SimMember>>,
    /// Stopped (SIGSTOP): alive, but it hears nothing and says nothing.
    stopped: Vec<bool>,
    /// Each robot's starts: tells its incarnations apart.
    incarnations: Vec<u64>,
    robots: u16,
    heartbeat_ns: u64,
    dropped: u64,
    last_broadcast: Option<Box<GroupBroadcast>>,
}

impl Simulation {
    /// Every robot newborn, present from tick 0.
    pub fn new(config: &SwarmConfig) -> Self {
        let robots = config.swarm.robots;
        let mut sim = Self {
            runner: WorldRunner::new(config),
            members: (0..robots).map(|_| None).collect(),
            stopped: vec![false; usize::from(robots)],
            incarnations: vec![0; usize::from(robots)],
            robots,
            heartbeat_ns: config.liveness().heartbeat_ms * 1_000_000,
            dropped: 0,
            last_broadcast: None,
        };
        for id in RobotId::all(robots) {
            sim.start(config, id, RobotState::newborn(), Start::Fresh);
        }
        sim
    }

    fn start(&mut self, config: &SwarmConfig, id: RobotId, state: RobotState, start: Start) {
        let brain = brain_for(config, id, state, start);
        self.incarnations[id.index()] += 1;
        let me = Incarnation {
            pid: u32::from(id.get()),
            started_ns: self.incarnations[id.index()],
        };
        self.members[id.index()] =
            Some(Member::new(brain, None, self.robots, me, self.heartbeat_ns));
        self.stopped[id.index()] = false;
        self.runner.set_present(id, true);
    }

    /// Kills robot `id` (SIGKILL): its body holds still; its brain is gone.
    pub fn kill(&mut self, id: RobotId) {
        if let Some(slot) = self.members.get_mut(id.index()) {
            *slot = None;
            self.runner.set_present(id, false);
        }
    }

    /// Stops robot `id` (SIGSTOP): alive, but deaf and silent until resumed.
    pub fn stop(&mut self, id: RobotId) {
        if let Some(s) = self.stopped.get_mut(id.index()) {
            *s = true;
            self.runner.set_present(id, false);
        }
    }

    /// Resumes robot `id` (SIGCONT): it finds the newest broadcast in its buffer.
    pub fn resume(&mut self, id: RobotId) {
        let index = id.index();
        if let Some(s) = self.stopped.get_mut(index) {
            *s = false;
            self.runner.set_present(id, true);
            if let (Some(b), Some(Some(member))) =
                (self.last_broadcast.clone(), self.members.get_mut(index))
            {
                let _ = member.handle_broadcast(&b, Origin::Robot(b.pivot), 0);
            }
        }
    }

    /// Starts robot `id` again with `state` (its restored memory).
    pub fn respawn(&mut self, config: &SwarmConfig, id: RobotId, state: RobotState) {
        if id.get() <= self.robots {
            self.start(config, id, state, Start::Rejoin);
        }
    }

    fn live(&self, index: usize) -> bool {
        self.members[index].is_some() && !self.stopped[index]
    }

    /// The world's runner.
    pub fn runner(&self) -> &WorldRunner {
        &self.runner
    }

    /// Robot `id`'s brain, if it lives.
    pub fn brain(&self, id: RobotId) -> Option<&Brain> {
        self.members
            .get(id.index())
            .and_then(Option::as_ref)
            .map(Member::brain)
    }

    /// Group messages dropped so far (none in a healthy run).
    pub fn dropped(&self) -> u64 {
        self.dropped
    }

    /// One lockstep tick: every frame, relay and broadcast delivered, every answer taken.
    pub fn tick(&mut self) -> TickRecord {
        let now_ns = self.runner.world().tick() * TICK_NS;
        let mut queue: VecDeque<(RobotId, Delivery, Origin)> = self
            .runner
            .frames()
            .into_iter()
            .filter_map(|f| {
                let to = RobotId::new(f.robot_id).ok()?;
                Some((to, Delivery::Frame(Box::new(f)), Origin::World))
            })
            .collect();
        self.housekeeping(now_ns, &mut queue);
        while let Some((to, delivery, from)) = queue.pop_front() {
            if self.deliver(to, delivery, from, now_ns) {
                self.dispatch(to, now_ns, &mut queue);
            }
        }
        self.runner.advance()
    }

    /// Every living robot lists the nodes, looks for the gone and heartbeats when due.
    fn housekeeping(&mut self, now_ns: u64, queue: &mut VecDeque<(RobotId, Delivery, Origin)>) {
        let alive: formation::MemberSet = RobotId::all(self.robots)
            .filter(|id| self.members[id.index()].is_some())
            .collect();
        for id in RobotId::all(self.robots) {
            if !self.live(id.index()) {
                continue;
            }
            if let Some(member) = self.members[id.index()].as_mut() {
                let _ = member.handle_listing(alive, now_ns);
                let _ = member.handle_timeout(now_ns);
            }
            self.dispatch(id, now_ns, queue);
        }
    }

    /// Hands `delivery`, published by `from`, to robot `to`; whether a living robot took it
    /// (one that dropped it counts).
    fn deliver(&mut self, to: RobotId, delivery: Delivery, from: Origin, now_ns: u64) -> bool {
        let index = to.index();
        if index >= self.members.len() || !self.live(index) {
            return false;
        }
        let Some(member) = self.members[index].as_mut() else {
            return false;
        };
        let dropped = match delivery {
            Delivery::Frame(f) => member.handle_frame(&f, from, now_ns).ok().flatten(),
            Delivery::Relay(r) => member.handle_relay(&r, from, now_ns).ok().flatten(),
            Delivery::Broadcast(b) => member.handle_broadcast(&b, from, now_ns).ok().flatten(),
            Delivery::Heartbeat(h) => member.handle_heartbeat(&h, from, now_ns),
        };
        if dropped.is_some() {
            self.dropped += 1;
        }
        true
    }

    /// Carries out what robot `to` has to publish: messages onto the queue, answers to the
    /// world.
    fn dispatch(
        &mut self,
        to: RobotId,
        now_ns: u64,
        queue: &mut VecDeque<(RobotId, Delivery, Origin)>,
    ) {
        let from = Origin::Robot(to.get());
        loop {
            let Some(Some(member)) = self.members.get_mut(to.index()) else {
                return;
            };
            let Ok(Some(transmit)) = member.poll_transmit(now_ns) else {
                return;
            };
            match transmit {
                Transmit::Relay {
                    to: next, frame, ..
                } => {
                    queue.push_back((next, Delivery::Relay(frame), from));
                }
                Transmit::Broadcast { frame, .. } => {
                    self.last_broadcast = Some(frame.clone());
                    for id in RobotId::all(self.robots).filter(|&id| id != to) {
                        queue.push_back((id, Delivery::Broadcast(frame.clone()), from));
                    }
                }
                Transmit::Heartbeat(hb) => {
                    for id in RobotId::all(self.robots).filter(|&id| id != to) {
                        queue.push_back((id, Delivery::Heartbeat(hb.clone()), from));
                    }
                }
                Transmit::Actuation(frame) => {
                    let _ = self.runner.answer(&frame, true);
                }
                Transmit::Report(_) => {}
            }
        }
    }

    /// Runs until `duration` simulated seconds (the configuration's when `None`).
    pub fn run(&mut self, config: &SwarmConfig) -> Vec<Record> {
        let mut records = vec![WorldRunner::header(config)];
        while self.runner.world().time() < config.swarm.duration - 1e-9 {
            records.push(Record::Tick(self.tick()));
        }
        records.push(Record::End {
            ticks: self.runner.world().tick(),
            time: self.runner.world().time(),
        });
        records
    }
}

/// Simulates `config` for its duration and writes the recording to `path`.
pub fn simulate_to_file(config: &SwarmConfig, path: &Path) -> Result<Vec<Record>, RecordingError> {
    let records = Simulation::new(config).run(config);
    let mut r = Recorder::create(path)?;
    for record in &records {
        r.write(record)?;
    }
    r.flush()?;
    Ok(records)
}

/// `swarm simulate`: runs `config`, writes its recording, trajectory and summary into `out`,
/// and prints the robots' summary and the formation's slot errors after `settle` seconds.
pub fn simulate_command(config: &SwarmConfig, out: &Path, settle: f64) -> anyhow::Result<()> {
    std::fs::create_dir_all(out)?;
    let started = std::time::Instant::now();
    let records = simulate_to_file(config, &out.join("recording.bin"))?;
    let wall = started.elapsed().as_secs_f64();
    let summary = world_engine::stats::RunStats::of_records(&records)
        .ok_or_else(|| anyhow::anyhow!("the recording has no header"))?;
    std::fs::write(
        out.join("summary.json"),
        serde_json::to_string_pretty(&summary)?,
    )?;
    paper_figures::plot::write_trajectory(
        &out.join("trajectory.png"),
        config,
        &supervisor::launch::paths_of(&records),
    )?;
    say!(
        "simulated {} robots for {:.1} s in {wall:.2} wall s",
        config.swarm.robots,
        summary.sim_time
    );
    supervisor::launch::print_robot_table(&summary.robots);
    let mut errors: Vec<f64> =
        supervisor::analysis::slot_errors(&records, config.formation.spacing)
            .into_iter()
            .filter(|s| s.time >= settle)
            .map(|s| s.error)
            .collect();
    if !errors.is_empty() {
        errors.sort_by(f64::total_cmp);
        let at = |q: f64| errors[((errors.len() - 1) as f64 * q).round() as usize];
        let within = errors
            .iter()
            .filter(|&&e| e <= config.formation.slot_tolerance)
            .count() as f64
            / errors.len() as f64;
        say!(
            "slot error after {settle} s: p50 {:.3} m, p95 {:.3} m, max {:.3} m; {:.1}% within {} m",
            at(0.5),
            at(0.95),
            at(1.0),
            within * 100.0,
            config.formation.slot_tolerance
        );
    }
    for (tick, e) in supervisor::analysis::epochs(&records) {
        say!("tick {tick:6}: {e}");
    }
    say!("written into {}", out.display());
    Ok(())
}

#[cfg(test)]
mod tests {
    use robot_mind::brain::MemberRole;

    use super::*;

    fn r(n: u16) -> RobotId {
        RobotId::new(n).unwrap()
    }

    fn config(text: &str) -> SwarmConfig {
        SwarmConfig::from_toml(text, "test").unwrap()
    }

    /// Runs `sim` to `until` seconds, keeping the ticks.
    fn run_to(sim: &mut Simulation, until: f64, ticks: &mut Vec<TickRecord>) {
        while sim.runner().world().time() < until - 1e-9 {
            ticks.push(sim.tick());
        }
    }

    /// `(tick, robot, role, epoch)` of every actuation.
    fn roles(ticks: &[TickRecord]) -> Vec<(u64, u16, u8, formation::Epoch)> {
        ticks
            .iter()
            .flat_map(|t| {
                t.actuations.iter().filter_map(move |a| {
                    formation::Epoch::from_wire(a.epoch).map(|e| (t.tick, a.robot, a.role, e))
                })
            })
            .collect()
    }

    /// At most one robot ever acts as pivot in any one epoch, and it is the epoch's own.
    fn one_pivot_per_epoch(ticks: &[TickRecord]) {
        let mut pivots: std::collections::BTreeMap<formation::Epoch, Vec<u16>> = Default::default();
        for (_, robot, role, epoch) in roles(ticks) {
            if role == 2 {
                let v = pivots.entry(epoch).or_default();
                if !v.contains(&robot) {
                    v.push(robot);
                }
            }
        }
        for (epoch, robots) in &pivots {
            assert_eq!(
                robots,
                &vec![epoch.pivot.get()],
                "{epoch}: pivots {robots:?}"
            );
        }
    }

    #[test]
    fn a_killed_follower_leaves_the_roster_and_the_rest_go_on() {
        let c = config("[swarm]\nduration = 20.0\n");
        let mut sim = Simulation::new(&c);
        let mut ticks = Vec::new();
        run_to(&mut sim, 5.0, &mut ticks);
        sim.kill(r(1));
        run_to(&mut sim, 10.0, &mut ticks);
        let after: Vec<_> = ticks
            .iter()
            .filter(|t| t.tick > 505 && t.tick % 5 == 0)
            .collect();
        for t in &after {
            let robots: Vec<u16> = t.actuations.iter().map(|a| a.robot).collect();
            assert_eq!(robots, vec![2, 3], "tick {}", t.tick);
            assert!(
                t.actuations.iter().all(|a| a.round == t.tick / 5),
                "tick {}",
                t.tick
            );
        }
        let g = sim.brain(r(3)).unwrap().group();
        assert_eq!(
            g.roster.order(),
            &[RobotId::new(2).unwrap(), RobotId::new(3).unwrap()]
        );
        assert_eq!(g.roster.epoch().number, 2);
        one_pivot_per_epoch(&ticks);
    }

    #[test]
    fn a_killed_pivot_is_replaced_by_exactly_one_heir() {
        let c = config("[swarm]\nduration = 20.0\n");
        let mut sim = Simulation::new(&c);
        let mut ticks = Vec::new();
        run_to(&mut sim, 5.0, &mut ticks);
        sim.kill(r(3));
        run_to(&mut sim, 10.0, &mut ticks);
        let e1 = sim.brain(r(1)).unwrap().group().roster.epoch();
        let e2 = sim.brain(r(2)).unwrap().group().roster.epoch();
        assert_eq!(e1, e2, "the survivors agree");
        assert_ne!(e1.pivot.get(), 3);
        let last = ticks.last().unwrap();
        let pivots: Vec<u16> = last
            .actuations
            .iter()
            .filter(|a| a.role == 2)
            .map(|a| a.robot)
            .collect();
        assert_eq!(pivots, vec![e1.pivot.get()]);
        let taken_over: u64 = [1, 2]
            .iter()
            .map(|&id| sim.brain(r(id)).unwrap().counters().takeovers)
            .sum();
        assert_eq!(taken_over, 1, "one heir took over");
        one_pivot_per_epoch(&ticks);
    }

    #[test]
    fn a_stopped_pivot_is_replaced_and_rejoins_as_a_follower() {
        let c = config("[swarm]\nduration = 30.0\n");
        let mut sim = Simulation::new(&c);
        let mut ticks = Vec::new();
        run_to(&mut sim, 5.0, &mut ticks);
        sim.stop(r(3));
        run_to(&mut sim, 7.0, &mut ticks);
        let heir = sim.brain(r(1)).unwrap().group().roster.pivot();
        assert_ne!(heir.get(), 3, "someone took over while robot 3 was stopped");
        sim.resume(r(3));
        run_to(&mut sim, 10.0, &mut ticks);
        let old = sim.brain(r(3)).unwrap();
        assert!(!old.joining(), "robot 3 is back in a roster");
        assert_eq!(old.role(), robot_mind::brain::MemberRole::Follower);
        assert_eq!(old.group().roster.pivot(), heir);
        assert_eq!(old.group().roster.len(), 3);
        one_pivot_per_epoch(&ticks);
    }

    #[test]
    fn a_respawned_robot_rejoins_with_its_memory_in_a_later_epoch() {
        let c = config("[swarm]\nduration = 30.0\n");
        let mut sim = Simulation::new(&c);
        let mut ticks = Vec::new();
        run_to(&mut sim, 8.0, &mut ticks);
        let memory = sim.brain(r(2)).unwrap().state().conceptual.clone();
        assert!(!memory.is_void());
        sim.kill(r(2));
        run_to(&mut sim, 9.0, &mut ticks);
        let without = sim.brain(r(3)).unwrap().group().roster.epoch();
        sim.respawn(&c, r(2), RobotState::with_memory(memory.clone()));
        assert!(sim.brain(r(2)).unwrap().joining());
        run_to(&mut sim, 10.0, &mut ticks);
        let back = sim.brain(r(2)).unwrap();
        assert!(!back.joining());
        assert!(back.group().roster.epoch() > without);
        assert_eq!(back.group().roster.len(), 3);
        one_pivot_per_epoch(&ticks);
    }

    fn memory_of(sim: &Simulation, id: u16) -> RobotState {
        RobotState::with_memory(sim.brain(r(id)).unwrap().state().conceptual.clone())
    }

    /// Every robot alive is in one epoch of `n` members.
    fn one_roster_of(sim: &Simulation, n: usize) -> formation::Epoch {
        let epochs: Vec<_> = (1..=3)
            .filter_map(|id| sim.brain(r(id)))
            .map(|b| {
                assert!(!b.joining(), "robot {} still waits", b.id());
                assert_eq!(b.group().roster.len(), n);
                b.group().roster.epoch()
            })
            .collect();
        assert!(epochs.windows(2).all(|w| w[0] == w[1]), "{epochs:?}");
        epochs[0]
    }

    #[test]
    fn when_every_robot_was_restarted_the_lowest_id_forms_a_new_epoch() {
        let c = config("[swarm]\nduration = 30.0\n");
        let mut sim = Simulation::new(&c);
        let mut ticks = Vec::new();
        run_to(&mut sim, 5.0, &mut ticks);
        let memories: Vec<_> = (1..=3).map(|id| memory_of(&sim, id)).collect();
        for id in 1..=3 {
            sim.kill(r(id));
        }
        run_to(&mut sim, 5.5, &mut ticks);
        for (id, m) in (1..=3).zip(memories) {
            sim.respawn(&c, r(id), m);
        }
        run_to(&mut sim, 6.0, &mut ticks);
        let formed = one_roster_of(&sim, 3);
        assert_eq!(formed.pivot.get(), 1);
        assert!(formed.number >= 2, "{formed}");
        run_to(&mut sim, 9.0, &mut ticks);
        // every round after it completes over the three
        for t in ticks.iter().filter(|t| t.tick >= 610 && t.tick % 5 == 0) {
            assert_eq!(t.actuations.len(), 3, "tick {}", t.tick);
            assert!(
                t.actuations
                    .iter()
                    .all(|a| a.round == t.tick / 5 && a.role != 0),
                "tick {}: {:?}",
                t.tick,
                t.actuations
            );
        }
        one_pivot_per_epoch(&ticks);
    }

    #[test]
    fn a_pivot_restarted_before_it_was_missed_loses_its_place_and_rejoins() {
        let c = config("[swarm]\nduration = 30.0\n");
        let mut sim = Simulation::new(&c);
        let mut ticks = Vec::new();
        run_to(&mut sim, 5.0, &mut ticks);
        let before = one_roster_of(&sim, 3);
        let memory = memory_of(&sim, 3);
        // no tick between the kill and the restart: its node is never seen dead
        sim.kill(r(3));
        sim.respawn(&c, r(3), memory);
        run_to(&mut sim, 7.0, &mut ticks);
        let after = one_roster_of(&sim, 3);
        assert!(after > before);
        assert_ne!(
            after.pivot.get(),
            3,
            "the restarted pivot came back as a follower"
        );
        assert_eq!(sim.brain(r(3)).unwrap().role(), MemberRole::Follower);
        one_pivot_per_epoch(&ticks);
    }

    #[test]
    fn a_robot_left_alone_takes_back_the_restarted() {
        let c = config("[swarm]\nduration = 30.0\n");
        let mut sim = Simulation::new(&c);
        let mut ticks = Vec::new();
        run_to(&mut sim, 5.0, &mut ticks);
        let memories: Vec<_> = (1..=2).map(|id| memory_of(&sim, id)).collect();
        sim.kill(r(1));
        sim.kill(r(2));
        run_to(&mut sim, 7.0, &mut ticks);
        assert_eq!(sim.brain(r(3)).unwrap().role(), MemberRole::Solo);
        for (id, m) in (1..=2).zip(memories) {
            sim.respawn(&c, r(id), m);
        }
        run_to(&mut sim, 8.0, &mut ticks);
        let e = one_roster_of(&sim, 3);
        assert_eq!(e.pivot.get(), 3);
        one_pivot_per_epoch(&ticks);
    }

    #[test]
    fn every_member_applies_every_round_at_its_tick() {
        let c = config("[swarm]\nduration = 10.0\n");
        let mut sim = Simulation::new(&c);
        let records = sim.run(&c);
        assert_eq!(sim.dropped(), 0);
        for id in 1..=3 {
            let counters = sim.brain(r(id)).unwrap().counters();
            assert_eq!(counters.rounds, 200, "robot {id}: {counters:?}");
            assert_eq!(counters.timeouts, 0);
        }
        let ticks: Vec<&TickRecord> = records
            .iter()
            .filter_map(|r| match r {
                Record::Tick(t) => Some(t),
                _ => None,
            })
            .collect();
        for t in ticks.iter().filter(|t| t.tick % 5 == 0) {
            assert_eq!(t.actuations.len(), 3);
            let round = t.tick / 5;
            assert!(
                t.actuations.iter().all(|a| a.round == round),
                "tick {}",
                t.tick
            );
            // the reflex drives with innate gains, whatever the group says
            let steered: Vec<_> = t.actuations.iter().filter(|a| a.activity != 3).collect();
            let (kp, kd) = (steered[0].kp, steered[0].kd);
            assert!(
                steered.iter().all(|a| a.kp == kp && a.kd == kd),
                "tick {}",
                t.tick
            );
        }
        assert_eq!(sim.brain(r(3)).unwrap().role(), MemberRole::Pivot);
        assert_eq!(sim.brain(r(1)).unwrap().role(), MemberRole::Follower);
    }
}
