//! The whole swarm in one process, in lockstep: the world's runner and every robot's brain,
//! with the messages the processes would exchange handed from one to the other through the
//! same wire layouts. For one configuration it gives the recording a lockstep run of real
//! processes gives, byte for byte; it is the reference the processes are tested against, and a
//! fast way to study a configuration.

use std::collections::VecDeque;
use std::path::Path;

use formation::RobotId;
use ipc_types::messages::{GroupBroadcast, RelayFrame, SensorFrame};
use robot_proc::brain::{Brain, Output};
use robot_proc::mind::RobotState;
use robot_proc::process::brain_for;
use robot_proc::wire::{
    actuation_frame, broadcast_frame, broadcast_msg, relay_frame, relay_msg, sensation_of,
};
use swarm_config::SwarmConfig;
use world_proc::recording::{Record, Recorder, RecordingError, TickRecord};
use world_proc::runner::WorldRunner;

/// A message on its way to a robot.
enum Delivery {
    Frame(Box<SensorFrame>),
    Relay(Box<RelayFrame>),
    Broadcast(Box<GroupBroadcast>),
}

/// A swarm simulated in one process.
pub struct Simulation {
    runner: WorldRunner,
    brains: Vec<Brain>,
    robots: u16,
    dropped: u64,
}

impl Simulation {
    /// Every robot newborn, present from tick 0.
    pub fn new(config: &SwarmConfig) -> Self {
        let robots = config.swarm.robots;
        let mut runner = WorldRunner::new(config);
        let brains = RobotId::all(robots)
            .map(|id| {
                runner.set_present(id.get(), true);
                brain_for(config, id, RobotState::newborn())
            })
            .collect();
        Self {
            runner,
            brains,
            robots,
            dropped: 0,
        }
    }

    /// The world's runner.
    pub fn runner(&self) -> &WorldRunner {
        &self.runner
    }

    /// Robot `id`'s brain.
    pub fn brain(&self, id: u16) -> Option<&Brain> {
        self.brains.get(usize::from(id).wrapping_sub(1))
    }

    /// Group messages dropped so far (none in a healthy run).
    pub fn dropped(&self) -> u64 {
        self.dropped
    }

    /// One lockstep tick: every frame, relay and broadcast delivered, every answer taken.
    pub fn tick(&mut self) -> TickRecord {
        // a fake clock: stamps do not enter the recording
        let now_ns = self.runner.world().tick() * 10_000_000;
        let mut queue: VecDeque<(u16, Delivery)> = self
            .runner
            .frames()
            .into_iter()
            .map(|f| (f.robot_id, Delivery::Frame(Box::new(f))))
            .collect();
        while let Some((to, delivery)) = queue.pop_front() {
            let Some(brain) = self.brains.get_mut(usize::from(to).wrapping_sub(1)) else {
                continue;
            };
            let outputs = match delivery {
                Delivery::Frame(f) => Ok(brain.on_frame(f.tick, sensation_of(&f), now_ns)),
                Delivery::Relay(r) => {
                    relay_msg(&r, self.robots).and_then(|m| brain.on_relay(m, now_ns))
                }
                Delivery::Broadcast(b) => {
                    broadcast_msg(&b, self.robots).and_then(|m| brain.on_broadcast(m, now_ns))
                }
            };
            let outputs = match outputs {
                Ok(o) => o,
                Err(_) => {
                    self.dropped += 1;
                    continue;
                }
            };
            for output in outputs {
                match output {
                    Output::Relay(m) => {
                        queue.push_back((m.to.get(), Delivery::Relay(Box::new(relay_frame(&m)))))
                    }
                    Output::Broadcast(m) => {
                        let frame = Box::new(broadcast_frame(&m));
                        for id in 1..=self.robots {
                            if id != to {
                                queue.push_back((id, Delivery::Broadcast(frame.clone())));
                            }
                        }
                    }
                    Output::Applied(..) => {}
                    Output::Answer(a) => {
                        self.runner.answer(&actuation_frame(to, &a), true);
                    }
                }
            }
        }
        self.runner.advance()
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
    let summary = world_proc::stats::RunStats::of_records(&records)
        .ok_or_else(|| anyhow::anyhow!("the recording has no header"))?;
    std::fs::write(
        out.join("summary.json"),
        serde_json::to_string_pretty(&summary)?,
    )?;
    crate::plot::write_trajectory(
        &out.join("trajectory.png"),
        config,
        &crate::launch::paths_of(&records),
    )?;
    say!(
        "simulated {} robots for {:.1} s in {wall:.2} wall s",
        config.swarm.robots,
        summary.sim_time
    );
    crate::launch::print_robot_table(&summary.robots);
    let mut errors: Vec<f64> = crate::analysis::slot_errors(&records, config.formation.spacing)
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
    for (tick, e) in crate::analysis::epochs(&records) {
        say!("tick {tick:6}: {e}");
    }
    say!("written into {}", out.display());
    Ok(())
}

#[cfg(test)]
mod tests {
    use robot_proc::brain::MemberRole;

    use super::*;

    fn config(text: &str) -> SwarmConfig {
        SwarmConfig::from_toml(text, "test").unwrap()
    }

    #[test]
    fn every_member_applies_every_round_at_its_tick() {
        let c = config("[swarm]\nduration = 10.0\n");
        let mut sim = Simulation::new(&c);
        let records = sim.run(&c);
        assert_eq!(sim.dropped(), 0);
        for id in 1..=3 {
            let counters = sim.brain(id).unwrap().counters();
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
        assert_eq!(sim.brain(3).unwrap().role(), MemberRole::Pivot);
        assert_eq!(sim.brain(1).unwrap().role(), MemberRole::Follower);
    }
}
