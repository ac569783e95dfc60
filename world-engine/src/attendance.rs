//! Who takes part in the world's ticks: a robot that heartbeats joins at the next tick; one
//! whose process died, or (in lockstep) that misses its answer deadline or falls silent past
//! the liveness deadline, is held still until it heartbeats again. The world process and the
//! simulators apply these rules the same way, on a clock of nanoseconds.

use formation::RobotId;

use crate::runner::WorldRunner;

/// Why a robot was held still.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Held {
    /// Its process died.
    Dead,
    /// Lockstep: it did not answer a tick by the answer deadline.
    Late,
    /// Lockstep: it was silent past the liveness deadline while the world waited for it.
    Silent,
}

impl std::fmt::Display for Held {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Held::Dead => "robot is gone: holding its body still",
            Held::Late => "no answer within the deadline: holding it still",
            Held::Silent => "robot has gone silent: holding it still",
        })
    }
}

/// What the world has heard of each robot.
#[derive(Debug, Clone)]
pub struct Attendance {
    /// Heard since it last left or was held: it takes part from the next tick.
    heard: Vec<bool>,
    /// When its last heartbeat arrived (ns).
    heard_at_ns: Vec<Option<u64>>,
    silence_ns: u64,
}

impl Attendance {
    /// A swarm of `robots`, none heard yet; silence past `silence_ns` counts.
    pub fn new(robots: u16, silence_ns: u64) -> Self {
        Self {
            heard: vec![false; usize::from(robots)],
            heard_at_ns: vec![None; usize::from(robots)],
            silence_ns,
        }
    }

    fn index(&self, robot: RobotId) -> Option<usize> {
        Some(robot.index()).filter(|&i| i < self.heard.len())
    }

    fn robots(&self) -> impl Iterator<Item = RobotId> + use<> {
        RobotId::all(u16::try_from(self.heard.len()).unwrap_or(u16::MAX))
    }

    /// A heartbeat of `robot` (verified as its own) arrived at `now_ns`; `leaving`: it said it
    /// is shutting down. Returns whether the robot is heard now.
    pub fn heartbeat(&mut self, robot: RobotId, leaving: bool, now_ns: u64) -> bool {
        let Some(i) = self.index(robot) else {
            return false;
        };
        // a robot that said it is leaving is not coming back on this heartbeat
        self.heard[i] = !leaving;
        self.heard_at_ns[i] = Some(now_ns);
        self.heard[i]
    }

    /// Whether `robot` has been heard since it last left or was held.
    pub fn heard(&self, robot: RobotId) -> bool {
        self.index(robot).is_some_and(|i| self.heard[i])
    }

    /// Before tick 0, with a listing of the nodes in (`alive`): whether the world may start.
    /// Every robot must have been heard and be alive, but one heard before and since dead and
    /// silent past the deadline (killed while the swarm came up) is not waited for: it joins
    /// when it comes back, as it would have later in the run.
    pub fn ready_to_start(&self, alive: impl Fn(RobotId) -> bool, now_ns: u64) -> bool {
        self.robots().all(|r| {
            let live = self.heard(r) && alive(r);
            let gone = !alive(r)
                && self
                    .index(r)
                    .and_then(|i| self.heard_at_ns[i])
                    .is_some_and(|t| now_ns.saturating_sub(t) > self.silence_ns);
            live || gone
        })
    }

    /// The robots not heard yet.
    pub fn missing(&self) -> Vec<RobotId> {
        self.robots().filter(|&r| !self.heard(r)).collect()
    }

    /// Holds `robot` still until it heartbeats again.
    pub fn hold(&mut self, runner: &mut WorldRunner, robot: RobotId) {
        runner.set_present(robot, false);
        if let Some(i) = self.index(robot) {
            self.heard[i] = false;
        }
    }

    /// At a tick's start: robots heard whose nodes are alive join. Returns who joined.
    pub fn joins(&self, runner: &mut WorldRunner, alive: impl Fn(RobotId) -> bool) -> Vec<RobotId> {
        let joined: Vec<RobotId> = self
            .robots()
            .filter(|&r| self.heard(r) && !runner.present(r) && alive(r))
            .collect();
        for &r in &joined {
            runner.set_present(r, true);
        }
        joined
    }

    /// Holds still every present robot whose process has died. Returns who was held.
    pub fn hold_dead(
        &mut self,
        runner: &mut WorldRunner,
        alive: impl Fn(RobotId) -> bool,
    ) -> Vec<RobotId> {
        let dead: Vec<RobotId> = self
            .robots()
            .filter(|&r| runner.present(r) && !alive(r))
            .collect();
        for &r in &dead {
            self.hold(runner, r);
        }
        dead
    }

    /// Lockstep: holds still every robot of `pending` silent past the deadline at `now_ns`,
    /// and keeps in `pending` only those still present. Returns who was held.
    pub fn hold_silent(
        &mut self,
        runner: &mut WorldRunner,
        pending: &mut Vec<RobotId>,
        now_ns: u64,
    ) -> Vec<RobotId> {
        let silent: Vec<RobotId> = pending
            .iter()
            .copied()
            .filter(|&r| {
                self.index(r)
                    .and_then(|i| self.heard_at_ns[i])
                    .is_some_and(|t| now_ns.saturating_sub(t) > self.silence_ns)
            })
            .collect();
        for &r in &silent {
            self.hold(runner, r);
        }
        pending.retain(|&r| runner.present(r));
        silent
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use swarm_config::SwarmConfig;

    const MS: u64 = 1_000_000;

    fn r(n: u16) -> RobotId {
        RobotId::new(n).unwrap()
    }

    fn rs(ns: &[u16]) -> Vec<RobotId> {
        ns.iter().map(|&n| r(n)).collect()
    }

    #[test]
    fn the_world_starts_without_a_robot_that_died_as_the_swarm_came_up_but_not_one_still_coming() {
        let mut a = Attendance::new(3, 300 * MS);
        let all_but_3 = |id: RobotId| id != r(3);
        a.heartbeat(r(1), false, 0);
        a.heartbeat(r(2), false, 0);
        assert!(!a.ready_to_start(|_| true, 0), "robot 3 not heard yet");
        assert!(
            !a.ready_to_start(all_but_3, 10 * 1_000 * MS),
            "never heard: it may still be coming"
        );
        a.heartbeat(r(3), false, MS);
        assert!(a.ready_to_start(|_| true, 2 * MS));
        // robot 3 dies before tick 0 and stays dead
        assert!(
            !a.ready_to_start(all_but_3, 100 * MS),
            "not silent long enough"
        );
        assert!(a.ready_to_start(all_but_3, 302 * MS));
    }

    #[test]
    fn robots_join_when_heard_and_alive_and_are_held_when_dead_or_silent() {
        let config = SwarmConfig::default();
        let mut runner = WorldRunner::new(&config);
        let mut a = Attendance::new(3, 300 * MS);
        assert_eq!(a.missing(), rs(&[1, 2, 3]));
        assert!(a.heartbeat(r(1), false, 0));
        assert!(a.heartbeat(r(2), false, 0));
        assert!(!a.heartbeat(r(3), true, 0), "a leaving robot is not heard");
        assert_eq!(
            a.joins(&mut runner, |id| id != r(2)),
            rs(&[1]),
            "robot 2's node is not alive yet"
        );
        assert_eq!(a.joins(&mut runner, |_| true), rs(&[2]));
        assert_eq!(a.hold_dead(&mut runner, |id| id != r(1)), rs(&[1]));
        assert!(!runner.present(r(1)) && !a.heard(r(1)));
        let mut pending = rs(&[2]);
        assert!(
            a.hold_silent(&mut runner, &mut pending, 200 * MS)
                .is_empty()
        );
        assert_eq!(a.hold_silent(&mut runner, &mut pending, 301 * MS), rs(&[2]));
        assert!(pending.is_empty() && !runner.present(r(2)));
        assert!(
            a.heartbeat(r(2), false, 400 * MS),
            "heard again, it joins again"
        );
        assert_eq!(a.joins(&mut runner, |_| true), rs(&[2]));
    }
}
