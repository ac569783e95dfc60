//! Decision rounds as their members report them: when a round started (the first member's
//! send), when the pivot broadcast, and when the last member had the result.

use std::collections::{BTreeMap, BTreeSet, HashMap};

use formation::{MemberSet, RobotId};
use ipc_types::messages::RoundReport;
use serde::Serialize;

/// One round, once every contributor has reported it.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct RoundTiming {
    /// The epoch (packed).
    pub epoch: u64,
    /// The round number.
    pub round: u64,
    /// Members that contributed.
    pub hops: u16,
    /// CLOCK_MONOTONIC of the first member's send, nanoseconds.
    pub first_ns: u64,
    /// CLOCK_MONOTONIC of the pivot's broadcast.
    pub broadcast_ns: u64,
    /// CLOCK_MONOTONIC of the last member's receipt of the broadcast.
    pub last_received_ns: u64,
    /// Each member's hop, by place in the relay (the pivot's last); 0 where unknown.
    pub sent_ns: Vec<u64>,
    /// The last receipt of the broadcast by a member other than the pivot (0: none).
    pub followers_received_ns: u64,
    /// The robot at each place in the relay (the pivot's last); 0 where unknown.
    pub robots: Vec<u16>,
}

impl RoundTiming {
    /// The round's legs: each relay hop (from one member's send to the next one's, the last
    /// into the pivot's broadcast), then the broadcast (to the last follower's receipt). They
    /// add up to the round end to end. `None` when a stamp is missing or out of order, and
    /// for a roster that relays as several chains, whose places are no one path (see
    /// [`Self::relay_and_broadcast`]).
    pub fn legs(&self) -> Option<RoundLegs> {
        let n = self.sent_ns.len();
        if n < 2 || !formation::runs_one_chain(n) || self.followers_received_ns == 0 {
            return None;
        }
        let mut points: Vec<u64> = self.sent_ns[..n - 1].to_vec();
        points.push(self.broadcast_ns);
        points.push(self.followers_received_ns);
        if points.contains(&0) || points.windows(2).any(|w| w[1] < w[0]) {
            return None;
        }
        let gaps: Vec<u64> = points.windows(2).map(|w| w[1] - w[0]).collect();
        let (broadcast, hops) = gaps.split_last()?;
        Some(RoundLegs {
            round: self.round,
            hops: hops.to_vec(),
            broadcast: *broadcast,
        })
    }
    /// The round's legs as the relay (from the first member's send to the pivot's broadcast)
    /// and the broadcast: the breakdown of a round whose roster relays as several chains,
    /// where the hops by place in the fold are not one path. They add up as [`Self::legs`]'
    /// do; `None` when a stamp is missing or out of order.
    pub fn relay_and_broadcast(&self) -> Option<RoundLegs> {
        let points = [self.first_ns, self.broadcast_ns, self.followers_received_ns];
        if points.contains(&0) || points.windows(2).any(|w| w[1] < w[0]) {
            return None;
        }
        Some(RoundLegs {
            round: self.round,
            hops: vec![points[1] - points[0]],
            broadcast: points[2] - points[1],
        })
    }

    /// From the first member's send to the last member's receipt, nanoseconds.
    pub fn end_to_end_ns(&self) -> u64 {
        self.last_received_ns.saturating_sub(self.first_ns)
    }

    /// From the first member's send to the pivot's broadcast: the relay.
    pub fn relay_ns(&self) -> u64 {
        self.broadcast_ns.saturating_sub(self.first_ns)
    }
}

#[derive(Debug, Clone)]
struct Partial {
    hops: u16,
    /// Members of the roster it ran over: each reports it once.
    members: u16,
    /// Who has reported it.
    reported: MemberSet,
    first_ns: u64,
    broadcast_ns: u64,
    last_received_ns: u64,
    sent_ns: Vec<u64>,
    followers_received_ns: u64,
    robots: Vec<u16>,
}

/// The legs of one round, nanoseconds: they add up to the round end to end.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct RoundLegs {
    /// The round.
    pub round: u64,
    /// Each relay hop in order: member 0 → 1, …, the last into the pivot's broadcast.
    pub hops: Vec<u64>,
    /// From the pivot's broadcast to the last follower's receipt.
    pub broadcast: u64,
}

impl RoundLegs {
    /// From the first member's send to the last follower's receipt.
    pub fn end_to_end(&self) -> u64 {
        self.hops.iter().sum::<u64>() + self.broadcast
    }
}

/// Gathers round reports into rounds: a round is complete once every member of the roster it
/// ran over has reported it, and counts once.
#[derive(Debug, Default)]
pub struct RoundTracker {
    open: HashMap<(u64, u64), Partial>,
    done: Vec<RoundTiming>,
    closed: BTreeSet<(u64, u64)>,
}

/// A report's stamps are in order (first send, broadcast, receipt) and within a minute of each
/// other: anything else is not a round this runtime ran.
fn plausible(r: &RoundReport) -> bool {
    const MINUTE_NS: u64 = 60_000_000_000;
    r.first_ns <= r.broadcast_ns
        && r.broadcast_ns <= r.received_ns
        && r.received_ns - r.first_ns <= MINUTE_NS
        && RobotId::new(r.robot_id).is_ok()
}

impl RoundTracker {
    /// An empty tracker.
    pub fn new() -> Self {
        Self::default()
    }

    /// Takes one member's report (its publisher checked by the caller).
    pub fn observe(&mut self, r: &RoundReport) {
        let key = (r.epoch, r.round);
        if self.closed.contains(&key) || !plausible(r) {
            return;
        }
        let p = self.open.entry(key).or_insert(Partial {
            hops: r.hops,
            members: r.members.max(r.hops),
            reported: MemberSet::EMPTY,
            first_ns: r.first_ns,
            broadcast_ns: r.broadcast_ns,
            last_received_ns: 0,
            sent_ns: vec![0; usize::from(r.hops)],
            followers_received_ns: 0,
            robots: vec![0; usize::from(r.hops)],
        });
        let Ok(robot) = RobotId::new(r.robot_id) else {
            return;
        };
        if !p.reported.insert(robot) {
            return;
        }
        p.last_received_ns = p.last_received_ns.max(r.received_ns);
        let place = usize::from(r.position);
        if let Some(s) = p.sent_ns.get_mut(place) {
            *s = r.sent_ns;
        }
        if let Some(robot) = p.robots.get_mut(place) {
            *robot = r.robot_id;
        }
        if place + 1 < usize::from(p.hops) {
            p.followers_received_ns = p.followers_received_ns.max(r.received_ns);
        }
        if p.reported.len() >= usize::from(p.members)
            && let Some(p) = self.open.remove(&key)
        {
            self.closed.insert(key);
            self.done.push(RoundTiming {
                epoch: key.0,
                round: key.1,
                hops: p.hops,
                first_ns: p.first_ns,
                broadcast_ns: p.broadcast_ns,
                last_received_ns: p.last_received_ns,
                sent_ns: p.sent_ns,
                followers_received_ns: p.followers_received_ns,
                robots: p.robots,
            });
        }
    }

    /// Rounds every contributor reported, in the order they completed.
    pub fn complete(&self) -> &[RoundTiming] {
        &self.done
    }

    /// The rounds completed since the last take, in order; a watcher that keeps only recent
    /// rounds takes them so that they are not kept here as well.
    pub fn take_complete(&mut self) -> Vec<RoundTiming> {
        std::mem::take(&mut self.done)
    }

    /// Rounds some member never reported (its report was lost, or it left).
    pub fn incomplete(&self) -> usize {
        self.open.len()
    }
}

/// Rounds in `(after, upto]` that are not in `completed`.
pub fn rounds_missing(completed: &BTreeSet<u64>, after: u64, upto: u64) -> u64 {
    if upto <= after {
        return 0;
    }
    let done = completed.range(after + 1..=upto).count() as u64;
    (upto - after) - done
}

/// Rounds decided and rounds never decided, over several epochs.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct RoundGaps {
    /// Distinct rounds decided.
    pub decided: u64,
    /// Round numbers between an epoch's first and last decided round that were not.
    pub missing: u64,
}

/// The gaps among `rounds` (epoch, round number), epoch by epoch. A round runs every tick it
/// is due, so a gap is a round that no member completed: overtaken by the next tick's frames,
/// or cut short by a member's loss.
pub fn round_gaps(rounds: &[(u64, u64)]) -> RoundGaps {
    let mut by_epoch: BTreeMap<u64, BTreeSet<u64>> = BTreeMap::new();
    for &(epoch, round) in rounds {
        by_epoch.entry(epoch).or_default().insert(round);
    }
    by_epoch
        .values()
        .fold(RoundGaps::default(), |gaps, decided| RoundGaps {
            decided: gaps.decided + decided.len() as u64,
            missing: gaps.missing
                + match (decided.first(), decided.last()) {
                    (Some(&first), Some(&last)) => rounds_missing(decided, first, last),
                    _ => 0,
                },
        })
}

/// When the rounds never decided were due, estimated from the decided rounds `(epoch, round,
/// first send ns)` on either side of each gap: rounds run on the ticks, evenly spaced.
pub fn missing_round_times(decided: &[(u64, u64, u64)]) -> Vec<u64> {
    let mut by_epoch: BTreeMap<u64, BTreeMap<u64, u64>> = BTreeMap::new();
    for &(epoch, round, at) in decided {
        by_epoch
            .entry(epoch)
            .or_default()
            .entry(round)
            .or_insert(at);
    }
    let mut out = Vec::new();
    for rounds in by_epoch.values() {
        let mut before: Option<(u64, u64)> = None;
        for (&round, &at) in rounds {
            if let Some((r0, t0)) = before {
                let span = (round - r0) as f64;
                let time = at.saturating_sub(t0) as f64;
                out.extend(
                    (r0 + 1..round).map(|r| t0 + (time * (r - r0) as f64 / span).round() as u64),
                );
            }
            before = Some((round, at));
        }
    }
    out
}

/// Percentiles of a sample, in the sample's unit.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Percentiles {
    /// Values in the sample.
    pub count: usize,
    /// Median.
    pub p50: f64,
    /// 90th percentile.
    pub p90: f64,
    /// 99th percentile.
    pub p99: f64,
    /// 99.9th percentile.
    pub p999: f64,
    /// Largest.
    pub max: f64,
}

impl Percentiles {
    /// The count and the percentiles as table columns (count, p50, p90, p99, p99.9, max).
    pub fn columns(&self) -> String {
        format!(
            "{:>7} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>9.1}",
            self.count, self.p50, self.p90, self.p99, self.p999, self.max
        )
    }

    /// The percentiles of `values` (nearest rank); `None` for an empty sample.
    pub fn of(values: &[f64]) -> Option<Self> {
        if values.is_empty() {
            return None;
        }
        let mut v = values.to_vec();
        v.sort_by(f64::total_cmp);
        let at = |q: f64| v[((q * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1];
        Some(Self {
            count: v.len(),
            p50: at(0.5),
            p90: at(0.9),
            p99: at(0.99),
            p999: at(0.999),
            max: v[v.len() - 1],
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn report(robot: u16, round: u64, received_ns: u64) -> RoundReport {
        RoundReport {
            position: robot - 1,
            sent_ns: 1_000 * u64::from(robot),
            robot_id: robot,
            hops: 3,
            epoch: 7,
            round,
            first_ns: 1_000,
            broadcast_ns: 5_000,
            received_ns,
            ..RoundReport::default()
        }
    }

    #[test]
    fn a_round_of_chains_splits_into_its_relay_and_its_broadcast() {
        let mut t = RoundTracker::new();
        for (robot, received) in [(1, 9_000), (2, 7_000), (3, 5_000)] {
            t.observe(&report(robot, 1, received));
        }
        let r = &t.complete()[0];
        let legs = r.relay_and_broadcast().unwrap();
        assert_eq!((legs.hops.clone(), legs.broadcast), (vec![4_000], 4_000));
        assert_eq!(legs.end_to_end(), r.end_to_end_ns());
        let broken = RoundTiming {
            broadcast_ns: 500,
            ..r.clone()
        };
        assert!(broken.relay_and_broadcast().is_none());
    }

    #[test]
    fn a_round_completes_when_every_member_reported() {
        let mut t = RoundTracker::new();
        t.observe(&report(3, 1, 5_000));
        t.observe(&report(1, 1, 9_000));
        assert!(t.complete().is_empty());
        t.observe(&report(2, 1, 7_000));
        let r = &t.complete()[0];
        assert_eq!((r.end_to_end_ns(), r.relay_ns()), (8_000, 4_000));
        // hops 1000 -> 2000 -> broadcast 5000, then the last follower's receipt at 9000
        let legs = r.legs().unwrap();
        assert_eq!(
            (legs.hops.as_slice(), legs.broadcast),
            ([1_000, 3_000].as_slice(), 4_000)
        );
        assert_eq!(legs.end_to_end(), 8_000);
        t.observe(&report(1, 2, 9_000));
        assert_eq!(t.incomplete(), 1);
    }

    #[test]
    fn a_short_fold_counts_once_when_every_member_of_the_roster_reported() {
        // 32 members, a fold of 10 (the relay timed out before the rest): one round, once
        let mut t = RoundTracker::new();
        for robot in 1..=32 {
            t.observe(&RoundReport {
                hops: 10,
                members: 32,
                ..report(robot, 4, 9_000)
            });
            assert_eq!(
                t.complete().len(),
                usize::from(robot == 32),
                "after robot {robot}"
            );
        }
        // a report again, or a late one, adds nothing
        t.observe(&RoundReport {
            hops: 10,
            members: 32,
            ..report(1, 4, 9_500)
        });
        assert_eq!((t.complete().len(), t.incomplete()), (1, 0));
    }

    #[test]
    fn reports_with_stamps_out_of_order_or_far_apart_are_not_rounds() {
        let mut t = RoundTracker::new();
        t.observe(&RoundReport {
            received_ns: 1,
            ..report(1, 1, 0)
        });
        t.observe(&RoundReport {
            first_ns: 0,
            received_ns: 2_018_566_267_000_000,
            ..report(2, 1, 0)
        });
        assert_eq!((t.complete().len(), t.incomplete()), (0, 0));
    }

    #[test]
    fn rounds_missing_counts_the_gaps_only() {
        let done: BTreeSet<u64> = [1, 2, 3, 6, 7, 9].into_iter().collect();
        assert_eq!(rounds_missing(&done, 3, 9), 3, "4, 5 and 8 of 4..=9");
        assert_eq!(rounds_missing(&done, 1, 3), 0);
        assert_eq!(rounds_missing(&done, 9, 9), 0);
        assert_eq!(rounds_missing(&done, 9, 5), 0);
    }

    #[test]
    fn missing_rounds_are_placed_between_their_neighbours() {
        assert!(missing_round_times(&[]).is_empty());
        // epoch 1: 3 and 4 missing between 2 (at 2000) and 5 (at 5000); epoch 2 lacks 41
        let times = missing_round_times(&[(1, 2, 2_000), (1, 5, 5_000), (2, 40, 90), (2, 42, 110)]);
        assert_eq!(times, vec![3_000, 4_000, 100]);
        // a round decided twice counts once, at its first time
        assert!(missing_round_times(&[(1, 2, 2_000), (1, 2, 2_500), (1, 3, 3_000)]).is_empty());
    }

    #[test]
    fn round_gaps_are_counted_within_each_epoch() {
        assert_eq!(round_gaps(&[]), RoundGaps::default());
        let whole = round_gaps(&[(1, 5), (1, 6), (1, 7)]);
        assert_eq!((whole.decided, whole.missing), (3, 0));
        // 3 and 4 of epoch 1 missing; epoch 2 starts afresh at 40 and lacks 41
        let gaps = round_gaps(&[(1, 2), (1, 5), (2, 40), (2, 42), (1, 6)]);
        assert_eq!((gaps.decided, gaps.missing), (5, 3));
        // a round reported twice is one round
        let twice = round_gaps(&[(1, 2), (1, 2), (1, 3)]);
        assert_eq!((twice.decided, twice.missing), (2, 0));
    }

    #[test]
    fn percentiles_by_nearest_rank() {
        let v: Vec<f64> = (1..=100).map(f64::from).collect();
        let p = Percentiles::of(&v).unwrap();
        assert_eq!(
            (p.p50, p.p90, p.p99, p.max, p.count),
            (50.0, 90.0, 99.0, 100.0, 100)
        );
        assert_eq!(Percentiles::of(&[]), None);
        assert_eq!(Percentiles::of(&[3.0]).unwrap().p999, 3.0);
    }
}
