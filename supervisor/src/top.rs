//! What `swarm top` shows, without a terminal or IPC: samples in, with the identity that
//! published each and the time they were taken, and a frame of rows out. The roster, the
//! epoch and its pivot, each robot's role, heartbeat age, incarnation, mood, gains at its
//! place and P_exp, the round rate and rolling percentiles of each hop and of the round, late
//! ticks, and the faults and restarts as they happen.

use std::collections::{BTreeMap, VecDeque};

use formation::Epoch;
use ipc_types::messages::{
    ActuationFrame, GroupBroadcast, Heartbeat, Role, RoundReport, Status, WorldStatus,
};
use ipc_types::{Claimed, Origin};
use robot_mind::mind::Activity;

use crate::rounds::{Percentiles, RoundTracker};

/// Rounds the rolling percentiles are taken over.
const ROLLING_ROUNDS: usize = 1000;
/// Events kept for the log pane.
const EVENTS_KEPT: usize = 200;
/// A robot silent this long is shown as gone.
const GONE_AFTER_NS: u64 = 1_000_000_000;
/// Seconds the round rate is taken over.
const RATE_WINDOW_NS: u64 = 5_000_000_000;

/// How the robots' rows are ordered.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SortBy {
    /// By id.
    #[default]
    Id,
    /// Most light first.
    Light,
    /// Oldest heartbeat first.
    HeartbeatAge,
    /// Most dropped messages first.
    Dropped,
}

impl SortBy {
    /// The next order, for the sort key.
    pub fn next(self) -> Self {
        match self {
            SortBy::Id => SortBy::Light,
            SortBy::Light => SortBy::HeartbeatAge,
            SortBy::HeartbeatAge => SortBy::Dropped,
            SortBy::Dropped => SortBy::Id,
        }
    }

    /// Its name.
    pub fn name(self) -> &'static str {
        match self {
            SortBy::Id => "id",
            SortBy::Light => "light",
            SortBy::HeartbeatAge => "heartbeat age",
            SortBy::Dropped => "dropped",
        }
    }
}

/// What is known of one robot.
#[derive(Debug, Clone, Default)]
struct RobotSeen {
    heartbeat: Option<(Heartbeat, u64)>,
    actuation: Option<ActuationFrame>,
    mood: Option<f64>,
    incarnations: u32,
}

/// One robot's row.
#[derive(Debug, Clone, PartialEq)]
pub struct RobotRow {
    /// Its id.
    pub id: u16,
    /// member, joining, leaving or gone.
    pub status: &'static str,
    /// pivot, follower or solo.
    pub role: &'static str,
    /// What it is doing.
    pub activity: &'static str,
    /// Milliseconds since its last heartbeat.
    pub heartbeat_age_ms: u64,
    /// Its process.
    pub pid: u32,
    /// Incarnations seen (1 until it restarts).
    pub incarnation: u32,
    /// Its mood in the latest round it contributed to.
    pub mood: Option<f64>,
    /// Its own gains at its place.
    pub kp: f64,
    /// Its own gains at its place.
    pub kd: f64,
    /// `P_exp_light`.
    pub p_exp_light: f64,
    /// `P_exp_call`.
    pub p_exp_call: f64,
    /// Its light reading.
    pub light: f64,
    /// Its learned records.
    pub learned: u64,
    /// Messages it dropped.
    pub dropped: u32,
}

/// One hop's rolling latency.
#[derive(Debug, Clone, PartialEq)]
pub struct HopRow {
    /// `1 → 2`, or `3 ⇒ all` for a broadcast.
    pub leg: String,
    /// Over the last rounds, microseconds.
    pub us: Percentiles,
}

/// Everything on screen, at one moment.
#[derive(Debug, Clone, PartialEq)]
pub struct TopFrame {
    /// The world's progress, the epoch and its pivot, the group's gains.
    pub header: Vec<String>,
    /// The robots, in the order asked.
    pub robots: Vec<RobotRow>,
    /// Each hop and the round end to end.
    pub hops: Vec<HopRow>,
    /// Faults, restarts and changes of lead, newest last.
    pub events: Vec<String>,
}

/// The state behind `swarm top`.
#[derive(Debug, Default)]
pub struct TopModel {
    robots: BTreeMap<u16, RobotSeen>,
    world: Option<(WorldStatus, u64)>,
    latest: Option<GroupBroadcast>,
    tracker: RoundTracker,
    /// Rounds decided since the view began.
    decided: u64,
    round_times: VecDeque<u64>,
    end_to_end: VecDeque<u64>,
    legs: BTreeMap<String, VecDeque<u64>>,
    events: VecDeque<String>,
    strangers: u64,
}

fn push_bounded<T>(q: &mut VecDeque<T>, value: T, keep: usize) {
    if q.len() == keep {
        q.pop_front();
    }
    q.push_back(value);
}

impl TopModel {
    /// Nothing seen yet.
    pub fn new() -> Self {
        Self::default()
    }

    fn event(&mut self, at_sim: Option<f64>, text: String) {
        let at = at_sim
            .or(self.world.map(|(w, _)| w.sim_time))
            .unwrap_or(0.0);
        push_bounded(
            &mut self.events,
            format!("{at:>8.2} s  {text}"),
            EVENTS_KEPT,
        );
    }

    /// Whether `message` came from the identity it claims ([`Claimed`]); a stranger's is
    /// counted.
    fn genuine(&mut self, message: &impl Claimed, from: Origin) -> bool {
        let ok = message.claimed().is_none_or(|claim| claim == from);
        self.strangers += u64::from(!ok);
        ok
    }

    /// The world's status, taken at `now_ns`.
    pub fn on_status(&mut self, s: &WorldStatus, from: Origin, now_ns: u64) {
        if !self.genuine(s, from) {
            return;
        }
        if self.world.is_some_and(|(w, _)| w.running != 0) && s.running == 0 {
            self.event(Some(s.sim_time), "the world has stopped".into());
        }
        self.world = Some((*s, now_ns));
    }

    /// A heartbeat, taken at `now_ns`.
    pub fn on_heartbeat(&mut self, hb: &Heartbeat, from: Origin, now_ns: u64) {
        if !self.genuine(hb, from) {
            return;
        }
        let r = self.robots.entry(hb.robot_id).or_default();
        let restarted = r
            .heartbeat
            .is_some_and(|(old, _)| old.incarnation != hb.incarnation);
        let first = r.heartbeat.is_none();
        if first || restarted {
            r.incarnations += 1;
        }
        let leaving = hb.status == Status::Leaving as u8
            && r.heartbeat.is_none_or(|(old, _)| old.status != hb.status);
        r.heartbeat = Some((*hb, now_ns));
        let id = hb.robot_id;
        if restarted {
            self.event(None, format!("robot-{id} restarted (pid {})", hb.pid));
        } else if first {
            self.event(None, format!("robot-{id} seen (pid {})", hb.pid));
        }
        if leaving {
            self.event(None, format!("robot-{id} is leaving"));
        }
    }

    /// A robot's answer to the world.
    pub fn on_actuation(&mut self, a: &ActuationFrame, from: Origin) {
        if self.genuine(a, from) {
            self.robots.entry(a.robot_id).or_default().actuation = Some(*a);
        }
    }

    /// A pivot's broadcast.
    pub fn on_broadcast(&mut self, b: &GroupBroadcast, from: Origin) {
        if !self.genuine(b, from) {
            return;
        }
        let changed = self.latest.is_none_or(|old| old.next_epoch != b.next_epoch);
        if changed && let Some(e) = Epoch::from_wire(b.next_epoch) {
            let roster: Vec<String> = b.roster_in_use().iter().map(u16::to_string).collect();
            let text = format!(
                "epoch {}: {} leads [{}]",
                e.number,
                e.pivot,
                roster.join(" ")
            );
            self.event(None, text);
        }
        let used = usize::from(b.count).min(b.contributions.len());
        for c in &b.contributions[..used] {
            if let Some(r) = self.robots.get_mut(&c.robot_id) {
                r.mood = Some(c.mood);
            }
        }
        self.latest = Some(*b);
    }

    /// A member's round report, taken at `now_ns`.
    pub fn on_report(&mut self, r: &RoundReport, from: Origin, now_ns: u64) {
        if !self.genuine(r, from) {
            return;
        }
        self.tracker.observe(r);
        for t in self.tracker.take_complete() {
            self.decided += 1;
            push_bounded(&mut self.end_to_end, t.end_to_end_ns(), ROLLING_ROUNDS);
            push_bounded(&mut self.round_times, now_ns, ROLLING_ROUNDS);
            if let Some(legs) = t.legs() {
                let pivot = t.robots.last().copied().unwrap_or(0);
                for (i, ns) in legs.hops.iter().enumerate() {
                    let (a, b) = (t.robots.get(i).copied(), t.robots.get(i + 1).copied());
                    let leg = format!("{} → {}", a.unwrap_or(0), b.unwrap_or(0));
                    push_bounded(self.legs.entry(leg).or_default(), *ns, ROLLING_ROUNDS);
                }
                let leg = format!("{pivot} ⇒ all");
                push_bounded(
                    self.legs.entry(leg).or_default(),
                    legs.broadcast,
                    ROLLING_ROUNDS,
                );
            }
        }
    }

    /// A note (a fault carried out, a restart by the supervisor).
    pub fn on_note(&mut self, text: &str) {
        self.event(None, text.to_string());
    }

    /// The frame to show at `now_ns`, robots in `sort` order.
    pub fn frame(&self, now_ns: u64, sort: SortBy) -> TopFrame {
        let mut robots: Vec<RobotRow> = self
            .robots
            .iter()
            .filter_map(|(&id, r)| row(id, r, now_ns))
            .collect();
        sort_rows(&mut robots, sort);
        TopFrame {
            header: self.header(now_ns),
            robots,
            hops: self.hops(),
            events: self.events.iter().cloned().collect(),
        }
    }

    fn header(&self, now_ns: u64) -> Vec<String> {
        let world = match self.world {
            Some((w, at)) => format!(
                "world: tick {}, {:.2} simulated s{}, {} robots present, {} late ticks{}",
                w.tick,
                w.sim_time,
                if w.duration > 0.0 {
                    format!(" of {:.0}", w.duration)
                } else {
                    String::new()
                },
                w.robots_present,
                w.late_ticks,
                if w.running == 0 || now_ns.saturating_sub(at) > GONE_AFTER_NS {
                    " (stopped)"
                } else {
                    ""
                },
            ),
            None => "world: not heard yet".to_string(),
        };
        let group = match self
            .latest
            .and_then(|b| Epoch::from_wire(b.next_epoch).map(|e| (b, e)))
        {
            Some((b, e)) => format!(
                "epoch {}, pivot {}, round {}: kp_g {:.3}, kd_g {:.3}",
                e.number, e.pivot, b.round, b.kp_g, b.kd_g
            ),
            None => "no broadcast yet".to_string(),
        };
        let window_start = now_ns.saturating_sub(RATE_WINDOW_NS);
        let recent = self
            .round_times
            .iter()
            .filter(|&&t| t >= window_start)
            .count();
        let rate = recent as f64 / (RATE_WINDOW_NS as f64 / 1e9);
        let mut rounds = format!("rounds: {rate:.1} per s, {} decided", self.decided);
        if self.strangers > 0 {
            rounds.push_str(&format!(
                ", {} samples from strangers ignored",
                self.strangers
            ));
        }
        vec![world, group, rounds]
    }

    fn hops(&self) -> Vec<HopRow> {
        let us = |q: &VecDeque<u64>| {
            let v: Vec<f64> = q.iter().map(|&ns| ns as f64 / 1e3).collect();
            Percentiles::of(&v)
        };
        let mut rows: Vec<HopRow> = self
            .legs
            .iter()
            .filter_map(|(leg, q)| {
                us(q).map(|us| HopRow {
                    leg: leg.clone(),
                    us,
                })
            })
            .collect();
        if let Some(us) = us(&self.end_to_end) {
            rows.push(HopRow {
                leg: "round, end to end".into(),
                us,
            });
        }
        rows
    }
}

fn role_name(code: u8) -> &'static str {
    match code {
        c if c == Role::Pivot as u8 => "pivot",
        c if c == Role::Follower as u8 => "follower",
        _ => "solo",
    }
}

fn status_name(code: u8, age_ns: u64) -> &'static str {
    if age_ns > GONE_AFTER_NS {
        return "gone";
    }
    match code {
        c if c == Status::Joining as u8 => "joining",
        c if c == Status::Leaving as u8 => "leaving",
        _ => "member",
    }
}

fn row(id: u16, r: &RobotSeen, now_ns: u64) -> Option<RobotRow> {
    let (hb, at) = r.heartbeat?;
    let age = now_ns.saturating_sub(at);
    let a = r.actuation.unwrap_or_default();
    Some(RobotRow {
        id,
        status: status_name(hb.status, age),
        role: role_name(a.role),
        activity: Activity::from_code(a.activity).map_or("?", Activity::name),
        heartbeat_age_ms: age / 1_000_000,
        pid: hb.pid,
        incarnation: r.incarnations,
        mood: r.mood,
        kp: a.own_kp,
        kd: a.own_kd,
        p_exp_light: a.p_exp_light,
        p_exp_call: a.p_exp_call,
        light: hb.light,
        learned: hb.learned_seq,
        dropped: hb.dropped,
    })
}

fn sort_rows(rows: &mut [RobotRow], sort: SortBy) {
    match sort {
        SortBy::Id => rows.sort_by_key(|r| r.id),
        SortBy::Light => rows.sort_by(|a, b| b.light.total_cmp(&a.light)),
        SortBy::HeartbeatAge => rows.sort_by_key(|r| std::cmp::Reverse(r.heartbeat_age_ms)),
        SortBy::Dropped => rows.sort_by_key(|r| std::cmp::Reverse(r.dropped)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn beat(robot_id: u16, incarnation: u64, light: f64) -> Heartbeat {
        Heartbeat {
            robot_id,
            incarnation,
            light,
            pid: 100 + u32::from(robot_id),
            status: Status::Member as u8,
            ..Heartbeat::default()
        }
    }

    #[test]
    fn a_restart_is_told_and_counted_and_a_strangers_heartbeat_moves_nothing() {
        let mut top = TopModel::new();
        top.on_heartbeat(&beat(1, 10, 0.2), Origin::Robot(1), 1_000);
        top.on_heartbeat(&beat(2, 20, 0.9), Origin::Robot(2), 1_000);
        top.on_heartbeat(&beat(1, 11, 0.3), Origin::Robot(1), 2_000);
        // robot 2's name, from a process that does not hold it
        top.on_heartbeat(&beat(2, 99, 5.0), Origin::Unknown, 3_000);
        let f = top.frame(3_000, SortBy::Light);
        assert_eq!(f.robots.iter().map(|r| r.id).collect::<Vec<_>>(), [2, 1]);
        assert_eq!(
            f.robots[0].light, 0.9,
            "the stranger's light is not robot 2's"
        );
        assert_eq!(f.robots[1].incarnation, 2);
        assert!(
            f.events.iter().any(|e| e.contains("robot-1 restarted")),
            "{:?}",
            f.events
        );
        assert!(
            f.header[2].contains("1 samples from strangers ignored"),
            "{:?}",
            f.header
        );
    }

    #[test]
    fn a_silent_robot_is_shown_gone_and_a_new_epoch_is_told() {
        let mut top = TopModel::new();
        top.on_heartbeat(&beat(3, 1, 0.5), Origin::Robot(3), 0);
        let epoch = Epoch {
            number: 2,
            pivot: formation::RobotId::new(3).expect("robot 3"),
        };
        let mut b = GroupBroadcast {
            pivot: 3,
            next_epoch: epoch.to_wire(),
            roster_len: 1,
            ..GroupBroadcast::default()
        };
        b.roster[0] = 3;
        top.on_broadcast(&b, Origin::Robot(3));
        let f = top.frame(2 * GONE_AFTER_NS, SortBy::Id);
        assert_eq!(f.robots[0].status, "gone");
        assert!(
            f.header[1].starts_with("epoch 2, pivot robot-3"),
            "{:?}",
            f.header
        );
        assert!(
            f.events
                .iter()
                .any(|e| e.contains("epoch 2: robot-3 leads [3]"))
        );
    }
}
