//! Fault injection: a plan of kills and stops, carried out against a running swarm, with
//! every fault written into the run's recording (through the world's notes).
//!
//! A plan has one fault a line; `#` starts a comment:
//!
//! ```text
//! kill robot-2 at 12.5 s
//! stop pivot at 20 s for 3 s
//! kill random at 30 s
//! ```
//!
//! `at` is the swarm's simulated time, so that a fault lands at the same point of a run
//! whatever its clock; `for` is wall-clock time, for a stopped process hangs in wall time (it
//! is found by the heartbeat deadline). `random` draws from a generator seeded by the plan's
//! seed; `pivot` is whoever leads when the fault is due.

use crate::observer::{Observer, from_its_pivot, from_its_robot, from_the_world};
use std::collections::BTreeMap;
use std::path::Path;
use std::time::{Duration, Instant};

use anyhow::Context;
use formation::RobotId;
use ipc_types::Namespace;

use ipc_types::messages::Note;
use ipc_types::process::{monotonic_ns, pause};
use ipc_types::services::Sender;
use nix::sys::signal::{Signal, kill};
use nix::unistd::Pid;
use rand::rngs::ChaCha8Rng;
use rand::{RngExt, SeedableRng};

/// Whom a fault strikes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Target {
    /// Robot `id`.
    Robot(RobotId),
    /// Whoever leads when the fault is due.
    Pivot,
    /// A robot drawn at random.
    Random,
}

/// What a fault does.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Action {
    /// SIGKILL.
    Kill,
    /// SIGSTOP, then SIGCONT after this much wall time.
    Stop(Duration),
}

/// One line of a plan.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fault {
    /// Its line in the plan, from 1.
    pub line: usize,
    /// What it does.
    pub action: Action,
    /// Whom.
    pub target: Target,
    /// When, in the swarm's simulated seconds.
    pub at: f64,
}

/// Why a plan was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error(
    "fault plan line {line}: {message} (expected e.g. `kill robot-2 at 12.5 s` or `stop pivot at 20 s for 3 s`)"
)]
pub struct PlanError {
    /// The line, from 1.
    pub line: usize,
    /// What is wrong.
    pub message: String,
}

fn seconds(
    word: Option<&str>,
    unit: Option<&str>,
    line: usize,
    what: &str,
) -> Result<f64, PlanError> {
    let err = |message: String| PlanError { line, message };
    let v: f64 = word
        .ok_or_else(|| err(format!("{what} is missing")))?
        .parse()
        .map_err(|_| err(format!("{what} `{}` is not a number", word.unwrap_or(""))))?;
    if !v.is_finite() || v < 0.0 {
        return Err(err(format!("{what} {v} must be a time of 0 s or more")));
    }
    match unit {
        Some("s") => Ok(v),
        other => Err(err(format!(
            "{what} must be followed by `s`, found {other:?}"
        ))),
    }
}

/// Reads a plan for a swarm of `robots`; faults come out in the order of their times.
pub fn parse_plan(text: &str, robots: u16) -> Result<Vec<Fault>, PlanError> {
    let mut plan = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let line = i + 1;
        let body = raw.split('#').next().unwrap_or("").trim();
        if body.is_empty() {
            continue;
        }
        let err = |message: String| PlanError { line, message };
        let w: Vec<&str> = body.split_whitespace().collect();
        let target = match w.get(1).copied() {
            Some("pivot") => Target::Pivot,
            Some("random") => Target::Random,
            Some(t) => {
                let id: u16 = t
                    .strip_prefix("robot-")
                    .and_then(|n| n.parse().ok())
                    .ok_or_else(|| err(format!("`{t}` is not robot-N, pivot or random")))?;
                match RobotId::new(id) {
                    Ok(id) if id.get() <= robots => Target::Robot(id),
                    _ => return Err(err(format!("robot-{id} is not in this swarm of {robots}"))),
                }
            }
            None => return Err(err("a target is missing".to_string())),
        };
        if w.get(2) != Some(&"at") {
            return Err(err("`at` is missing".to_string()));
        }
        let at = seconds(w.get(3).copied(), w.get(4).copied(), line, "the time")?;
        let action = match w.first().copied() {
            Some("kill") if w.len() == 5 => Action::Kill,
            Some("kill") => {
                return Err(err("a kill takes no more words after its time".to_string()));
            }
            Some("stop") => {
                if w.get(5) != Some(&"for") || w.len() != 8 {
                    return Err(err("a stop needs `for DURATION s`".to_string()));
                }
                let d = seconds(w.get(6).copied(), w.get(7).copied(), line, "the duration")?;
                Action::Stop(Duration::from_secs_f64(d))
            }
            Some(other) => return Err(err(format!("`{other}` is neither kill nor stop"))),
            None => continue,
        };
        plan.push(Fault {
            line,
            action,
            target,
            at,
        });
    }
    plan.sort_by(|a, b| a.at.total_cmp(&b.at));
    Ok(plan)
}

/// Carries a plan out as the swarm's simulated time passes.
pub struct Injector {
    plan: Vec<Fault>,
    next: usize,
    rng: ChaCha8Rng,
    robots: u16,
    stopped: Vec<(RobotId, u32, Instant)>,
}

impl Injector {
    /// An injector for `plan` in a swarm of `robots`, drawing `random` targets from `seed`.
    pub fn new(plan: Vec<Fault>, robots: u16, seed: u64) -> Self {
        Self {
            plan,
            next: 0,
            rng: ChaCha8Rng::seed_from_u64(seed),
            robots,
            stopped: Vec::new(),
        }
    }

    /// Whether every fault has been carried out and every stopped robot resumed.
    pub fn done(&self) -> bool {
        self.next >= self.plan.len() && self.stopped.is_empty()
    }

    /// Carries out what is due at simulated time `sim_time`, with `pivot` leading and
    /// `pid_of` giving each robot's process; returns what it did, each also sent as a note.
    pub fn step(
        &mut self,
        sim_time: f64,
        pivot: Option<RobotId>,
        pid_of: impl Fn(RobotId) -> Option<u32>,
        notes: Option<&Sender<Note>>,
    ) -> Vec<String> {
        let mut did = Vec::new();
        let now = Instant::now();
        let mut note = |text: String| {
            if let Some(n) = notes {
                let _ = n.send_copy(Note::new(&text, monotonic_ns()));
            }
            did.push(text);
        };
        self.stopped.retain(|&(robot, pid, until)| {
            if now < until {
                return true;
            }
            let _ = kill(Pid::from_raw(pid as i32), Signal::SIGCONT);
            note(format!("fault: resume {robot} (pid {pid})"));
            false
        });
        while let Some(f) = self.plan.get(self.next).copied() {
            if f.at > sim_time {
                break;
            }
            self.next += 1;
            note(self.strike(f, sim_time, pivot, &pid_of, now));
        }
        did
    }

    /// Carries out one fault of the plan; what was done, or why it could not be.
    fn strike(
        &mut self,
        f: Fault,
        sim_time: f64,
        pivot: Option<RobotId>,
        pid_of: impl Fn(RobotId) -> Option<u32>,
        now: Instant,
    ) -> String {
        let robot = match f.target {
            Target::Robot(id) => Some(id),
            Target::Pivot => pivot,
            Target::Random => RobotId::new(self.rng.random_range(1..=self.robots)).ok(),
        };
        let Some(robot) = robot else {
            return format!(
                "fault (line {}): no pivot to strike at {sim_time:.2} s",
                f.line
            );
        };
        let Some(pid) = pid_of(robot) else {
            return format!(
                "fault (line {}): {robot} has no process to strike at {sim_time:.2} s",
                f.line
            );
        };
        let role = if pivot == Some(robot) {
            ", the pivot"
        } else {
            ""
        };
        match f.action {
            Action::Kill => {
                let _ = kill(Pid::from_raw(pid as i32), Signal::SIGKILL);
                format!("fault: kill {robot} (pid {pid}{role}) at {sim_time:.2} s")
            }
            Action::Stop(d) => {
                let _ = kill(Pid::from_raw(pid as i32), Signal::SIGSTOP);
                self.stopped.push((robot, pid, now + d));
                format!(
                    "fault: stop {robot} (pid {pid}{role}) for {:.2} s at {sim_time:.2} s",
                    d.as_secs_f64()
                )
            }
        }
    }

    /// Resumes every robot still stopped (at the end of a run).
    pub fn resume_all(&mut self) {
        for (_, pid, _) in self.stopped.drain(..) {
            let _ = kill(Pid::from_raw(pid as i32), Signal::SIGCONT);
        }
    }
}

/// `swarm inject`: carries out the plan in `plan_path` against the running swarm `swarm` of
/// `robots`, until the plan is done, the world stops, or Ctrl-C (which resumes any robot
/// the plan stopped).
pub fn inject_command(swarm: &str, robots: u16, plan_path: &Path, seed: u64) -> anyhow::Result<()> {
    let text = std::fs::read_to_string(plan_path)
        .with_context(|| format!("reading the fault plan {}", plan_path.display()))?;
    let plan = parse_plan(&text, robots).with_context(|| format!("in {}", plan_path.display()))?;
    let namespace = Namespace::new(swarm)?;
    // a pid comes from a heartbeat only if the robot it names sent it: a forged one would
    // have the plan kill a process of the stranger's choosing
    let observer = Observer::attach(
        &namespace,
        &format!("injector-{}", std::process::id()),
        robots,
    )?;
    let status = observer.world_status()?;
    let broadcasts = observer.broadcasts()?;
    let heartbeats = observer.heartbeats()?;
    let notes = observer.notes()?;
    let mut injector = Injector::new(plan, robots, seed);
    let mut pids: BTreeMap<RobotId, u32> = BTreeMap::new();
    let mut sim_time: Option<f64> = None;
    let mut pivot = None;
    let started = Instant::now();
    let outcome = loop {
        let mut world_stopped = false;
        for s in observer.take(&status, from_the_world) {
            sim_time = Some(s.sim_time);
            world_stopped |= !ipc_types::messages::is_set(s.running);
        }
        for b in observer.take(&broadcasts, from_its_pivot) {
            pivot = RobotId::new(b.lead).ok();
        }
        for h in observer.take(&heartbeats, from_its_robot) {
            if let Ok(id) = RobotId::new(h.robot_id) {
                pids.insert(id, h.pid);
            }
        }
        if let Some(t) = sim_time {
            for did in injector.step(t, pivot, |r| pids.get(&r).copied(), Some(&notes)) {
                crate::say!("{did}");
            }
        } else if started.elapsed() > Duration::from_secs(10) {
            break Err(anyhow::anyhow!(
                "no world is running in swarm `{swarm}` (nothing heard for 10 s)"
            ));
        }
        if injector.done() {
            break Ok(());
        }
        if world_stopped {
            break Err(anyhow::anyhow!(
                "the world stopped before the plan was done"
            ));
        }
        if !pause(observer.node(), Duration::from_millis(5)) {
            break Err(anyhow::anyhow!("interrupted before the plan was done"));
        }
    };
    injector.resume_all();
    outcome
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_plan_reads_as_written() {
        let plan = parse_plan(
            "# a faulted run\nkill robot-2 at 12.5 s\nstop pivot at 20 s for 3 s  # the lead\n\nkill random at 30 s\n",
            3,
        )
        .unwrap();
        assert_eq!(
            plan,
            vec![
                Fault {
                    line: 2,
                    action: Action::Kill,
                    target: Target::Robot(RobotId::new(2).unwrap()),
                    at: 12.5
                },
                Fault {
                    line: 3,
                    action: Action::Stop(Duration::from_secs(3)),
                    target: Target::Pivot,
                    at: 20.0
                },
                Fault {
                    line: 5,
                    action: Action::Kill,
                    target: Target::Random,
                    at: 30.0
                },
            ]
        );
    }

    #[test]
    fn faults_come_out_in_time_order() {
        let plan = parse_plan("kill robot-1 at 9 s\nkill robot-2 at 3 s\n", 3).unwrap();
        assert_eq!(plan[0].at, 3.0);
    }

    #[test]
    fn bad_lines_are_refused_with_their_number() {
        for (text, says) in [
            ("kill robot-4 at 1 s", "robot-4 is not in this swarm of 3"),
            ("kill robot at 1 s", "`robot` is not robot-N"),
            ("kill robot-1 1 s", "`at` is missing"),
            ("kill robot-1 at soon s", "`soon` is not a number"),
            ("kill robot-1 at 5 min", "must be followed by `s`"),
            ("stop robot-1 at 5 s", "a stop needs `for DURATION s`"),
            ("pause robot-1 at 5 s", "`pause` is neither kill nor stop"),
            ("kill robot-1 at -5 s", "must be a time of 0 s or more"),
        ] {
            let e = parse_plan(&format!("\n{text}\n"), 3).unwrap_err();
            assert_eq!(e.line, 2, "{text}");
            assert!(e.to_string().contains(says), "{text}: {e}");
        }
    }

    #[test]
    fn random_targets_repeat_with_the_seed() {
        let plan = parse_plan(
            "kill random at 1 s\nkill random at 2 s\nkill random at 3 s\n",
            9,
        )
        .unwrap();
        let draw = |seed| {
            let mut inj = Injector::new(plan.clone(), 9, seed);
            // no such processes: the injector reports it has no robot to strike
            inj.step(10.0, None, |_| None, None)
        };
        assert_eq!(draw(4), draw(4));
        assert!(draw(4)[0].contains("robot-"), "{:?}", draw(4));
        let seeds: std::collections::BTreeSet<Vec<String>> = (0..10).map(draw).collect();
        assert!(seeds.len() > 1, "ten seeds drew the same robots");
    }
}
