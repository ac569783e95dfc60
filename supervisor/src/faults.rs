//! Fault injection: a plan of kills and stops, carried out against a running swarm, with
//! every fault written into the run's recording (through the world's notes).
//!
//! A plan has one fault a line; `#` starts a comment:
//!
//! ```text
//! kill robot-2 at 12.5 s
//! stop pivot at 20 s for 3 s
//! kill random at 30 s
//! cut host-b at 40 s for 5 s
//! ```
//!
//! `at` is the swarm's simulated time, so that a fault lands at the same point of a run
//! whatever its clock; `for` is wall-clock time, for a stopped process hangs in wall time (it
//! is found by the heartbeat deadline). `random` draws from a generator seeded by the plan's
//! seed; `pivot` is whoever leads when the fault is due. `cut host-NAME` takes every link of a
//! host of a swarm that spans hosts down (`ip link set DEV down`), and up again after `for`.
//!
//! Across hosts every host's launch may be given the same plan: each carries out what strikes
//! its own host, a kill of one of its robots or a cut of its own links.

use crate::observer::Observer;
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
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Target {
    /// Robot `id`.
    Robot(RobotId),
    /// Whoever leads when the fault is due.
    Pivot,
    /// A robot drawn at random.
    Random,
    /// The host of this name, of a swarm that spans hosts.
    Host(String),
}

/// What a fault does.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Action {
    /// SIGKILL.
    Kill,
    /// SIGSTOP, then SIGCONT after this much wall time.
    Stop(Duration),
    /// Every link of a host down, then up again after this much wall time.
    Cut(Duration),
}

/// One line of a plan.
#[derive(Debug, Clone, PartialEq)]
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
    "fault plan line {line}: {message} (expected e.g. `kill robot-2 at 12.5 s`, `stop pivot at 20 s for 3 s` or `cut host-b at 30 s for 5 s`)"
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

/// Whom line `line` strikes: `word` is `robot-N`, `pivot`, `random` or `host-NAME`.
fn target(word: Option<&str>, robots: u16, line: usize) -> Result<Target, PlanError> {
    let err = |message: String| PlanError { line, message };
    match word {
        Some("pivot") => Ok(Target::Pivot),
        Some("random") => Ok(Target::Random),
        Some(t) if t.starts_with("host-") => {
            let name = &t["host-".len()..];
            let ok = !name.is_empty()
                && name
                    .bytes()
                    .all(|b| b.is_ascii_lowercase() || b.is_ascii_digit());
            match ok {
                true => Ok(Target::Host(name.to_string())),
                false => Err(err(format!("`{t}` is not host-NAME (a-z, 0-9)"))),
            }
        }
        Some(t) => {
            let id: u16 = t
                .strip_prefix("robot-")
                .and_then(|n| n.parse().ok())
                .ok_or_else(|| err(format!("`{t}` is not robot-N, pivot, random or host-NAME")))?;
            match RobotId::new(id) {
                Ok(id) if id.get() <= robots => Ok(Target::Robot(id)),
                _ => Err(err(format!("robot-{id} is not in this swarm of {robots}"))),
            }
        }
        None => Err(err("a target is missing".to_string())),
    }
}

/// What line `line` does, from its words `w` (the target is `w[1]`).
fn action(w: &[&str], target: &Target, line: usize) -> Result<Action, PlanError> {
    let err = |message: &str| PlanError {
        line,
        message: message.to_string(),
    };
    let lasting = || -> Result<Duration, PlanError> {
        if w.get(5) != Some(&"for") || w.len() != 8 {
            return Err(err(&format!("a {} needs `for DURATION s`", w[0])));
        }
        let d = seconds(w.get(6).copied(), w.get(7).copied(), line, "the duration")?;
        Ok(Duration::from_secs_f64(d))
    };
    let host = matches!(target, Target::Host(_));
    match w.first().copied() {
        Some("cut") if host => Ok(Action::Cut(lasting()?)),
        Some("cut") => Err(err("only a host (host-NAME) can be cut")),
        Some("kill" | "stop") if host => Err(err("a host can only be cut")),
        Some("kill") if w.len() == 5 => Ok(Action::Kill),
        Some("kill") => Err(err("a kill takes no more words after its time")),
        Some("stop") => Ok(Action::Stop(lasting()?)),
        Some(other) => Err(err(&format!("`{other}` is neither kill, stop nor cut"))),
        None => Err(err("an action is missing")),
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
        let w: Vec<&str> = body.split_whitespace().collect();
        let target = target(w.get(1).copied(), robots, line)?;
        if w.get(2) != Some(&"at") {
            return Err(PlanError {
                line,
                message: "`at` is missing".to_string(),
            });
        }
        let at = seconds(w.get(3).copied(), w.get(4).copied(), line, "the time")?;
        let action = action(&w, &target, line)?;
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

/// The host an injector runs on, in a swarm that spans hosts: the faults that strike it are
/// its to carry out.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ThisHost {
    /// Its name in the layout.
    pub name: String,
    /// The network namespace whose links a cut takes down; a host that is a machine of its
    /// own is never cut by its launch (it would cut the launch's user off too).
    pub netns: Option<String>,
}

impl ThisHost {
    /// Sets every link of the host but loopback down (`up = false`) or up; the links set.
    fn set_links(&self, up: bool) -> anyhow::Result<Vec<String>> {
        let Some(ns) = &self.netns else {
            anyhow::bail!("host {} runs in no network namespace", self.name);
        };
        let out = std::process::Command::new("ip")
            .args(["-n", ns, "-o", "link", "show"])
            .output()
            .context("running `ip` (iproute2)")?;
        anyhow::ensure!(out.status.success(), "ip -n {ns} link show failed");
        let devices: Vec<String> = String::from_utf8_lossy(&out.stdout)
            .lines()
            .filter_map(|l| l.split(": ").nth(1))
            .map(|d| d.split('@').next().unwrap_or(d).to_string())
            .filter(|d| d != "lo")
            .collect();
        let state = if up { "up" } else { "down" };
        for dev in &devices {
            let done = std::process::Command::new("ip")
                .args(["-n", ns, "link", "set", dev, state])
                .status()
                .context("running `ip` (iproute2)")?;
            anyhow::ensure!(done.success(), "ip -n {ns} link set {dev} {state} failed");
        }
        Ok(devices)
    }
}

/// Checks that `plan` can be carried out on a swarm over `hosts` (their names), from
/// `here` (`None`: the swarm runs on one host).
pub fn check_hosts(plan: &[Fault], hosts: &[&str], here: Option<&ThisHost>) -> anyhow::Result<()> {
    for f in plan {
        let Target::Host(name) = &f.target else {
            continue;
        };
        let Some(here) = here else {
            anyhow::bail!(
                "fault plan line {}: host-{name}: this swarm runs on one host (cut needs --hosts)",
                f.line
            );
        };
        anyhow::ensure!(
            hosts.contains(&name.as_str()),
            "fault plan line {}: host-{name} is not in the layout ({})",
            f.line,
            hosts.join(", ")
        );
        anyhow::ensure!(
            *name != here.name || here.netns.is_some(),
            "fault plan line {}: host {name} runs in no network namespace (--netns): cutting a machine's own links would cut its user off too",
            f.line
        );
    }
    Ok(())
}

/// Carries a plan out as the swarm's simulated time passes.
pub struct Injector {
    plan: Vec<Fault>,
    next: usize,
    rng: ChaCha8Rng,
    robots: u16,
    stopped: Vec<(RobotId, u32, Instant)>,
    here: Option<ThisHost>,
    /// When this host's cut links go up again.
    cut_until: Option<Instant>,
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
            here: None,
            cut_until: None,
        }
    }

    /// The same, on host `here` of a swarm that spans hosts: it strikes only its own robots
    /// and its own links.
    pub fn on_host(self, here: ThisHost) -> Self {
        Self {
            here: Some(here),
            ..self
        }
    }

    /// Whether every fault has been carried out, every stopped robot resumed and every cut
    /// link healed.
    pub fn done(&self) -> bool {
        self.next >= self.plan.len() && self.stopped.is_empty() && self.cut_until.is_none()
    }

    /// Heals this host's links if a cut is over (or `now` is `None`: at once); what it did.
    fn heal(&mut self, now: Option<Instant>) -> Option<String> {
        let until = self.cut_until?;
        if now.is_some_and(|n| n < until) {
            return None;
        }
        self.cut_until = None;
        let here = self.here.as_ref()?;
        Some(match here.set_links(true) {
            Ok(devices) => format!("fault: heal host {} ({})", here.name, devices.join(", ")),
            Err(e) => format!("fault: cannot heal host {}: {e:#}", here.name),
        })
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
        if let Some(healed) = self.heal(Some(now)) {
            note(healed);
        }
        while let Some(f) = self.plan.get(self.next).cloned() {
            if f.at > sim_time {
                break;
            }
            self.next += 1;
            if let Some(text) = self.strike(f, sim_time, pivot, &pid_of, now) {
                note(text);
            }
        }
        did
    }

    /// Cuts this host's links for `d`, if `host` is this host; what it did.
    fn cut(&mut self, host: &str, d: Duration, sim_time: f64, now: Instant) -> Option<String> {
        let here = self.here.as_ref().filter(|h| h.name == host)?;
        let text = match here.set_links(false) {
            Ok(devices) => format!(
                "fault: cut host {host} ({}) for {:.2} s at {sim_time:.2} s",
                devices.join(", "),
                d.as_secs_f64()
            ),
            Err(e) => format!("fault: cannot cut host {host}: {e:#}"),
        };
        // healed even when it failed half-way: nothing is left down
        self.cut_until = Some(now + d);
        Some(text)
    }

    /// Carries out one fault of the plan; what was done, or why it could not be (nothing,
    /// when it strikes another host).
    fn strike(
        &mut self,
        f: Fault,
        sim_time: f64,
        pivot: Option<RobotId>,
        pid_of: impl Fn(RobotId) -> Option<u32>,
        now: Instant,
    ) -> Option<String> {
        let robot = match (&f.target, f.action) {
            (Target::Host(host), Action::Cut(d)) => return self.cut(host, d, sim_time, now),
            (Target::Host(_), _) => None,
            (Target::Robot(id), _) => Some(*id),
            (Target::Pivot, _) => pivot,
            (Target::Random, _) => RobotId::new(self.rng.random_range(1..=self.robots)).ok(),
        };
        let Some(robot) = robot else {
            return Some(format!(
                "fault (line {}): no pivot to strike at {sim_time:.2} s",
                f.line
            ));
        };
        let Some(pid) = pid_of(robot) else {
            // across hosts, a robot without a process here is another host's to strike
            return self.here.is_none().then(|| {
                format!(
                    "fault (line {}): {robot} has no process to strike at {sim_time:.2} s",
                    f.line
                )
            });
        };
        let role = if pivot == Some(robot) {
            ", the pivot"
        } else {
            ""
        };
        Some(match f.action {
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
            Action::Cut(_) => return None,
        })
    }

    /// Resumes every robot still stopped and heals a cut (at the end of a run).
    pub fn resume_all(&mut self) {
        for (_, pid, _) in self.stopped.drain(..) {
            let _ = kill(Pid::from_raw(pid as i32), Signal::SIGCONT);
        }
        self.heal(None);
    }
}

/// One host of a swarm that spans hosts, as `swarm inject` strikes it.
#[derive(Debug, Clone)]
pub struct InjectHost {
    /// The host, and the namespace of its links.
    pub here: ThisHost,
    /// The robots it runs: only their processes are struck (a remote robot's heartbeat, as
    /// the gateway republishes it, names a pid on another machine).
    pub robots: Vec<RobotId>,
    /// Every host of the layout.
    pub hosts: Vec<String>,
}

/// `swarm inject`: carries out the plan in `plan_path` against the running swarm `swarm` of
/// `robots` (on host `host` of it, when it spans hosts), until the plan is done, the world
/// stops, or Ctrl-C (which resumes any robot the plan stopped, and heals a cut).
pub fn inject_command(
    swarm: &str,
    robots: u16,
    plan_path: &Path,
    seed: u64,
    host: Option<InjectHost>,
) -> anyhow::Result<()> {
    let text = std::fs::read_to_string(plan_path)
        .with_context(|| format!("reading the fault plan {}", plan_path.display()))?;
    let plan = parse_plan(&text, robots).with_context(|| format!("in {}", plan_path.display()))?;
    let names: Vec<&str> = host
        .iter()
        .flat_map(|h| h.hosts.iter().map(String::as_str))
        .collect();
    check_hosts(&plan, &names, host.as_ref().map(|h| &h.here))?;
    let namespace = match &host {
        Some(h) => Namespace::new(&ipc_types::host_namespace_id(swarm, &h.here.name))?,
        None => Namespace::new(swarm)?,
    };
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
    if let Some(h) = &host {
        injector = injector.on_host(h.here.clone());
    }
    let local = |r: &RobotId| host.as_ref().is_none_or(|h| h.robots.contains(r));
    let mut pids: BTreeMap<RobotId, u32> = BTreeMap::new();
    let mut sim_time: Option<f64> = None;
    let mut pivot = None;
    let started = Instant::now();
    let outcome = loop {
        let mut world_stopped = false;
        for s in observer.take(&status) {
            sim_time = Some(s.sim_time);
            world_stopped |= !ipc_types::messages::is_set(s.running);
        }
        for b in observer.take(&broadcasts) {
            pivot = RobotId::new(b.lead).ok();
        }
        for h in observer.take(&heartbeats) {
            if let Ok(id) = RobotId::new(h.robot_id)
                && local(&id)
            {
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
    fn a_cut_reads_as_written_and_is_checked_against_the_layout() {
        let plan = parse_plan("cut host-b at 10 s for 5 s\n", 3).unwrap();
        assert_eq!(
            plan[0],
            Fault {
                line: 1,
                action: Action::Cut(Duration::from_secs(5)),
                target: Target::Host("b".to_string()),
                at: 10.0
            }
        );
        let b = |netns: Option<&str>| ThisHost {
            name: "b".to_string(),
            netns: netns.map(str::to_string),
        };
        assert!(check_hosts(&plan, &["a", "b"], Some(&b(Some("ns-b")))).is_ok());
        let refused = [
            check_hosts(&plan, &["a", "b"], None),
            check_hosts(&plan, &["a", "c"], Some(&b(Some("ns-b")))),
            check_hosts(&plan, &["a", "b"], Some(&b(None))),
        ];
        for (r, says) in
            refused
                .iter()
                .zip(["one host", "not in the layout", "no network namespace"])
        {
            let e = r.as_ref().expect_err(says).to_string();
            assert!(e.contains(says), "{e}");
        }
    }

    #[test]
    fn across_hosts_a_host_strikes_only_what_is_its_own() {
        let plan = parse_plan("kill robot-3 at 1 s\ncut host-b at 2 s for 1 s\n", 3).unwrap();
        let here = ThisHost {
            name: "a".to_string(),
            netns: None,
        };
        let mut a = Injector::new(plan, 3, 1).on_host(here);
        assert!(a.step(5.0, None, |_| None, None).is_empty());
        assert!(a.done());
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
            (
                "pause robot-1 at 5 s",
                "`pause` is neither kill, stop nor cut",
            ),
            (
                "cut robot-1 at 5 s for 1 s",
                "only a host (host-NAME) can be cut",
            ),
            ("kill host-b at 5 s", "a host can only be cut"),
            ("cut host-b at 5 s", "a cut needs `for DURATION s`"),
            ("cut host-B at 5 s for 1 s", "`host-B` is not host-NAME"),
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
