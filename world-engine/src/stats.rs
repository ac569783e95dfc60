//! What a run did, per robot: a fold over its tick records, so that the world's closing summary
//! and a summary read back from a recording are the same numbers.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::recording::{Record, TickRecord};

/// One robot's run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RobotSummary {
    /// Robot id.
    pub robot: u16,
    /// Ticks it took part in.
    pub ticks: u64,
    /// Times it was fed: by light (each stay in the light counts once) and at home.
    pub times_fed: u32,
    /// Of which by light.
    pub light_feedings: u32,
    /// Of which at home, after answering a call.
    pub home_meals: u32,
    /// Calls it answered and came home for (fed or not).
    pub calls_answered: u32,
    /// `P_exp_light` at the end.
    pub p_exp_light: f64,
    /// `P_exp_call` at the end.
    pub p_exp_call: f64,
    /// Its most-visited place `(ix, iy)` and the visits there.
    pub most_visited: Option<((i32, i32), u32)>,
    /// Its own gains `(kp, kd)` at that place.
    pub gains_at_most_visited: Option<(f64, f64)>,
    /// Final pose `(x, y, theta)`.
    pub final_pose: (f64, f64, f64),
    /// Path length, metres.
    pub distance: f64,
}

/// A whole run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunSummary {
    /// Ticks run.
    pub ticks: u64,
    /// Simulated seconds.
    pub sim_time: f64,
    /// Per robot, by id.
    pub robots: Vec<RobotSummary>,
}

/// What the world process reports as it ends (`world-proc --report FILE`, as JSON): written by
/// the world, read by the launch and the profile.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WorldReport {
    /// Ticks run.
    pub ticks: u64,
    /// Simulated seconds.
    pub sim_time_s: f64,
    /// Wall seconds from the first tick to the last.
    pub wall_s: f64,
    /// Simulated seconds per wall second.
    pub real_time_factor: f64,
    /// Whether SIGINT or SIGTERM ended the run rather than its duration.
    pub stopped_by_signal: bool,
    /// Real-time ticks that started more than half a period late (0 in lockstep).
    pub late_ticks: u64,
    /// From the world's first frame of a tick to its last answer, over the ticks every asked
    /// robot answered (those it had to go on without are not in it): to when the world took
    /// it in lockstep, to when it was published in real time (the world looks for answers
    /// only now and then).
    #[serde(default)]
    pub sense_to_act: Option<SenseToActReport>,
    /// Per robot, by id.
    pub robots: Vec<RobotSummary>,
}

/// Sense to act over a run, µs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SenseToActReport {
    /// Ticks every asked robot answered.
    pub answered_ticks: u64,
    /// Ticks the world went on without some answer (held, late, or, in real time, due).
    pub unanswered_ticks: u64,
    /// Median.
    pub p50_us: f64,
    /// 99th percentile.
    pub p99_us: f64,
    /// Largest.
    pub max_us: f64,
}

impl WorldReport {
    /// The report as pretty JSON.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).unwrap_or_default()
    }
}

/// What is known of one place a robot visited.
#[derive(Debug, Clone, Copy, Default)]
struct PlaceTally {
    visits: u32,
    kp: f64,
    kd: f64,
}

#[derive(Debug, Clone, Default)]
struct RobotTally {
    ticks: u64,
    light_feedings: u32,
    home_meals: u32,
    calls_answered: u32,
    was_fed_by_light: bool,
    p_exp_light: f64,
    p_exp_call: f64,
    places: BTreeMap<(i32, i32), PlaceTally>,
    last_pose: Option<(f64, f64, f64)>,
    distance: f64,
}

/// Accumulates a run's ticks into a [`RunSummary`].
#[derive(Debug, Clone)]
pub struct RunStats {
    tallies: Vec<RobotTally>,
    ticks: u64,
    time: f64,
}

impl RunStats {
    /// Stats of a swarm of `robots`.
    pub fn new(robots: u16) -> Self {
        Self {
            tallies: vec![RobotTally::default(); usize::from(robots)],
            ticks: 0,
            time: 0.0,
        }
    }

    /// Takes one tick in.
    pub fn observe(&mut self, tick: &TickRecord) {
        self.ticks = self.ticks.max(tick.tick + 1);
        self.time = self.time.max(tick.time);
        for f in &tick.frames {
            let Some(t) = self.tallies.get_mut(usize::from(f.robot).wrapping_sub(1)) else {
                continue;
            };
            t.ticks += 1;
            if f.fed_by_light && !t.was_fed_by_light {
                t.light_feedings += 1;
            }
            t.was_fed_by_light = f.fed_by_light;
            if let Some((_, fed)) = f.outcome {
                t.calls_answered += 1;
                t.home_meals += u32::from(fed);
            }
            if let Some((x, y, _)) = t.last_pose {
                t.distance += (f.x - x).hypot(f.y - y);
            }
            t.last_pose = Some((f.x, f.y, f.theta));
        }
        for a in &tick.actuations {
            let Some(t) = self.tallies.get_mut(usize::from(a.robot).wrapping_sub(1)) else {
                continue;
            };
            t.p_exp_light = a.p_exp_light;
            t.p_exp_call = a.p_exp_call;
            let place = PlaceTally {
                visits: a.place_visits,
                kp: a.own_kp,
                kd: a.own_kd,
            };
            t.places.insert(a.place, place);
        }
    }

    /// The summary so far.
    pub fn summary(&self) -> RunSummary {
        let robots =
            self.tallies
                .iter()
                .enumerate()
                .map(|(i, t)| {
                    // the most visits; ties go to the lowest place
                    let most = t.places.iter().fold(
                        None,
                        |best: Option<(&(i32, i32), &PlaceTally)>, e| match best {
                            Some((_, b)) if b.visits >= e.1.visits => best,
                            _ => Some(e),
                        },
                    );
                    RobotSummary {
                        robot: i as u16 + 1,
                        ticks: t.ticks,
                        times_fed: t.light_feedings + t.home_meals,
                        light_feedings: t.light_feedings,
                        home_meals: t.home_meals,
                        calls_answered: t.calls_answered,
                        p_exp_light: t.p_exp_light,
                        p_exp_call: t.p_exp_call,
                        most_visited: most.map(|(p, v)| (*p, v.visits)),
                        gains_at_most_visited: most.map(|(_, v)| (v.kp, v.kd)),
                        final_pose: t.last_pose.unwrap_or_default(),
                        distance: t.distance,
                    }
                })
                .collect();
        RunSummary {
            ticks: self.ticks,
            sim_time: self.time,
            robots,
        }
    }

    /// The summary of a whole recording.
    pub fn of_records(records: &[Record]) -> Option<RunSummary> {
        let robots = records.iter().find_map(|r| match r {
            Record::Header { robots, .. } => Some(*robots),
            _ => None,
        })?;
        let mut stats = RunStats::new(robots);
        for r in records {
            if let Record::Tick(t) = r {
                stats.observe(t);
            }
        }
        Some(stats.summary())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::recording::{ActuationRecord, FrameRecord};

    fn frame(robot: u16, x: f64, fed: bool, outcome: Option<(u32, bool)>) -> FrameRecord {
        FrameRecord {
            robot,
            x,
            y: 0.0,
            theta: 0.0,
            omega: 0.0,
            light_left: 0.0,
            light_right: 0.0,
            energy: 1.0,
            bump: false,
            fed_by_light: fed,
            call: 0,
            outcome,
            neighbours: vec![],
        }
    }

    fn actuation(robot: u16, place: (i32, i32), visits: u32, kp: f64) -> ActuationRecord {
        ActuationRecord {
            robot,
            torque: 0.0,
            speed: 0.0,
            answering_call: 0,
            activity: 0,
            role: 0,
            hungry: false,
            place,
            place_visits: visits,
            learned: 0,
            epoch: 0,
            round: 0,
            kp,
            kd: 1.0,
            own_kp: kp,
            own_kd: 1.0,
            p_exp_light: f64::from(visits),
            p_exp_call: 2.0,
            p_sl: None,
            p_rsp: None,
            group_verdict: None,
        }
    }

    #[test]
    fn counts_feedings_calls_places_and_distance() {
        let mut s = RunStats::new(1);
        let ticks = [
            (frame(1, 0.0, false, None), actuation(1, (0, 0), 1, 2.6)),
            (frame(1, 1.0, true, None), actuation(1, (2, 0), 1, 2.7)),
            (frame(1, 2.0, true, None), actuation(1, (0, 0), 2, 2.8)),
            (
                frame(1, 2.0, false, Some((1, true))),
                actuation(1, (0, 0), 2, 2.8),
            ),
            (
                frame(1, 2.0, true, Some((2, false))),
                actuation(1, (0, 0), 2, 2.8),
            ),
        ];
        for (i, (f, a)) in ticks.into_iter().enumerate() {
            s.observe(&TickRecord {
                tick: i as u64,
                time: i as f64 * 0.01,
                frames: vec![f],
                actuations: vec![a],
                events: vec![],
                present: vec![1],
            });
        }
        let r = &s.summary().robots[0];
        assert_eq!(r.light_feedings, 2);
        assert_eq!(r.home_meals, 1);
        assert_eq!(r.times_fed, 3);
        assert_eq!(r.calls_answered, 2);
        assert_eq!(r.most_visited, Some(((0, 0), 2)));
        assert_eq!(r.gains_at_most_visited, Some((2.8, 1.0)));
        assert_eq!(r.distance, 2.0);
        assert_eq!(r.ticks, 5);
        assert_eq!(s.summary().ticks, 5);
    }
}
