//! The end of a run: did every live robot decide again within the bound, and keep deciding?

use super::{LONGEST_RUN_NS, Life, Outcome, Sim};
use crate::chaos::schedule::MS;
use formation::RobotId;

impl Sim {
    /// What each live robot is and knows, for a failure's account.
    fn describe(&self) -> String {
        self.robots
            .iter()
            .map(|r| match &r.life {
                Life::Running {
                    member, stopped, ..
                } => {
                    let b = member.brain();
                    format!(
                        "robot-{}: {} {:?}{}, {} joining={} rounds={} resyncs={}",
                        r.id,
                        b.group().roster.epoch(),
                        b.role(),
                        if *stopped { " (stopped)" } else { "" },
                        b.group()
                            .applied_round
                            .map_or("no round".to_string(), |x| format!("last round {x}")),
                        b.joining(),
                        b.counters().rounds,
                        b.counters().resyncs,
                    )
                }
                Life::Down => format!("robot-{}: down", r.id),
                Life::Impostor => format!("robot-{}: held by an impostor", r.id),
                Life::GivenUp => format!("robot-{}: given up", r.id),
            })
            .collect::<Vec<_>>()
            .join("; ")
    }

    /// Ends the run: the liveness check, and the outcome.
    pub(super) fn finish(mut self) -> Outcome {
        let quiet = self.last_disturbance;
        self.outcome.quiet_ns = quiet;
        if self.now >= LONGEST_RUN_NS {
            let what = format!("the run never quieted down: {}", self.describe());
            self.check.stuck(self.now, what);
        }
        let live: Vec<RobotId> = self
            .robots
            .iter()
            .filter(|r| matches!(r.life, Life::Running { stopped: false, .. }))
            .map(|r| r.id)
            .collect();
        if live.len() >= 2 {
            self.check_deciding(&live, quiet);
        }
        self.outcome.violations = self.check.violations().to_vec();
        self.outcome.digest = self.world.digest;
        self.outcome
    }

    /// The first round after `quiet` that every robot of `live` applied in one epoch over a
    /// roster of them all; then every round due after it must be applied by them all.
    fn check_deciding(&mut self, live: &[RobotId], quiet: u64) {
        let n = live.len() as u16;
        let round_ticks = u64::from(self.config.formation.round_ticks.max(1));
        // the rounds due after the last fault: rounds due while it lasted may be lost for good
        let due = |round: u64| {
            usize::try_from(round * round_ticks)
                .ok()
                .and_then(|t| self.world.tick_started.get(t).copied())
        };
        let candidates: Vec<u64> = (0..)
            .map_while(|r| due(r).map(|at| (r, at)))
            .filter(|(_, at)| *at >= quiet)
            .map(|(r, _)| r)
            .collect();
        let converged = candidates.into_iter().find_map(|round| {
            let applied: Option<Vec<_>> = live
                .iter()
                .map(|&r| self.check.applied_rounds(r).get(&round).copied())
                .collect();
            let applied = applied?;
            let epoch = applied[0].epoch;
            applied
                .iter()
                .all(|a| a.epoch == epoch && a.members == n)
                .then(|| {
                    (
                        round,
                        applied.iter().map(|a| a.at_ns).max().unwrap_or(quiet),
                    )
                })
        });
        let Some((round, at)) = converged else {
            let what = format!(
                "after the last fault ({:.1} ms) no round was decided by all {n} live robots: {}",
                quiet as f64 / MS as f64,
                self.describe()
            );
            return self.check.stuck(self.now, what);
        };
        self.outcome.converged_ns = Some(at);
        let ticks = &self.world.tick_started;
        self.outcome.converged_ticks =
            Some(ticks.iter().filter(|&&t| t >= quiet && t <= at).count() as u64);
        let bound = self.bound_ns();
        if at > quiet + bound {
            let what = format!(
                "the live robots decided together again only {:.1} ms after the last fault, beyond the bound of {} ms",
                (at - quiet) as f64 / MS as f64,
                bound / MS
            );
            self.check.stuck(at, what);
        }
        let last_due = (self.world.runner.world().tick() / round_ticks).saturating_sub(2);
        for later in round + 1..=last_due {
            let missing: Vec<u16> = live
                .iter()
                .copied()
                .filter(|&r| !self.check.applied_rounds(r).contains_key(&later))
                .map(RobotId::get)
                .collect();
            if !missing.is_empty() {
                let what = format!(
                    "round {later}, due after the swarm had decided together again, was not decided by {missing:?}: {}",
                    self.describe()
                );
                return self.check.stuck(self.now, what);
            }
        }
    }
}
