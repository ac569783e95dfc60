//! Decision rounds as their members report them: when a round started (the first member's
//! send), when the pivot broadcast, and when the last member had the result.

use std::collections::HashMap;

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
}

impl RoundTiming {
    /// The round's legs: each relay hop (from one member's send to the next one's, the last
    /// into the pivot's broadcast), then the broadcast (to the last follower's receipt). They
    /// add up to the round end to end. `None` when a stamp is missing or out of order.
    pub fn legs(&self) -> Option<RoundLegs> {
        let n = self.sent_ns.len();
        if n < 2 || self.followers_received_ns == 0 {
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
    reports: u16,
    first_ns: u64,
    broadcast_ns: u64,
    last_received_ns: u64,
    sent_ns: Vec<u64>,
    followers_received_ns: u64,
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

/// Gathers round reports into rounds.
#[derive(Debug, Default)]
pub struct RoundTracker {
    open: HashMap<(u64, u64), Partial>,
    done: Vec<RoundTiming>,
}

impl RoundTracker {
    /// An empty tracker.
    pub fn new() -> Self {
        Self::default()
    }

    /// Takes one member's report.
    pub fn observe(&mut self, r: &RoundReport) {
        let key = (r.epoch, r.round);
        let p = self.open.entry(key).or_insert(Partial {
            hops: r.hops,
            reports: 0,
            first_ns: r.first_ns,
            broadcast_ns: r.broadcast_ns,
            last_received_ns: 0,
            sent_ns: vec![0; usize::from(r.hops)],
            followers_received_ns: 0,
        });
        p.reports += 1;
        p.last_received_ns = p.last_received_ns.max(r.received_ns);
        let place = usize::from(r.position);
        if let Some(s) = p.sent_ns.get_mut(place) {
            *s = r.sent_ns;
        }
        if place + 1 < usize::from(p.hops) {
            p.followers_received_ns = p.followers_received_ns.max(r.received_ns);
        }
        if p.reports >= p.hops
            && let Some(p) = self.open.remove(&key)
        {
            self.done.push(RoundTiming {
                epoch: key.0,
                round: key.1,
                hops: p.hops,
                first_ns: p.first_ns,
                broadcast_ns: p.broadcast_ns,
                last_received_ns: p.last_received_ns,
                sent_ns: p.sent_ns,
                followers_received_ns: p.followers_received_ns,
            });
        }
    }

    /// Rounds every contributor reported, in the order they completed.
    pub fn complete(&self) -> &[RoundTiming] {
        &self.done
    }

    /// Rounds some member never reported (its report was lost, or it left).
    pub fn incomplete(&self) -> usize {
        self.open.len()
    }
}

/// Rounds never decided among `rounds` (epoch, round number): in each epoch, the numbers
/// between its first and its last that are not there. A round runs every tick it is due, so a
/// gap is a round that no member completed: overtaken by the next tick's frames, or cut short
/// by a member's loss.
pub fn rounds_missing(rounds: &[(u64, u64)]) -> u64 {
    let mut by_epoch: HashMap<u64, Vec<u64>> = HashMap::new();
    for &(epoch, round) in rounds {
        by_epoch.entry(epoch).or_default().push(round);
    }
    by_epoch
        .into_values()
        .map(|mut r| {
            r.sort_unstable();
            r.dedup();
            match (r.first(), r.last()) {
                (Some(first), Some(last)) => last - first + 1 - r.len() as u64,
                _ => 0,
            }
        })
        .sum()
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
    fn missing_rounds_are_the_gaps_within_each_epoch() {
        assert_eq!(rounds_missing(&[]), 0);
        assert_eq!(rounds_missing(&[(1, 5), (1, 6), (1, 7)]), 0);
        // 3 and 4 of epoch 1 missing; epoch 2 starts afresh at 40 and lacks 41
        assert_eq!(
            rounds_missing(&[(1, 2), (1, 5), (2, 40), (2, 42), (1, 6)]),
            3
        );
        // a round reported twice is one round
        assert_eq!(rounds_missing(&[(1, 2), (1, 2), (1, 3)]), 0);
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
