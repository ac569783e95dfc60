//! A histogram of latencies with a fixed footprint, and the world's timing of each tick from
//! its first frame to its last answer (sense to act) kept in one, without allocating. The
//! world process hands the clock in.

use crate::stats::SenseToActReport;

/// Sub-buckets per power of two: a value is kept to within 1/32 (3%) of itself.
const SUB_BITS: u32 = 5;
const SUB: usize = 1 << SUB_BITS;
/// Buckets for every `u64`.
const BUCKETS: usize = (64 - SUB_BITS as usize + 1) * SUB;

/// Counts of nanosecond latencies in log-linear buckets.
#[derive(Debug, Clone, PartialEq)]
pub struct LatencyHistogram {
    counts: Box<[u64; BUCKETS]>,
    total: u64,
    max: u64,
}

impl Default for LatencyHistogram {
    fn default() -> Self {
        Self {
            counts: Box::new([0; BUCKETS]),
            total: 0,
            max: 0,
        }
    }
}

/// The bucket of `v`: exact below [`SUB`], then [`SUB`] buckets per power of two.
fn bucket_of(v: u64) -> usize {
    if v < SUB as u64 {
        return v as usize;
    }
    let exp = 63 - v.leading_zeros();
    let sub = (v >> (exp - SUB_BITS)) as usize & (SUB - 1);
    (exp - SUB_BITS + 1) as usize * SUB + sub
}

/// The smallest value in bucket `b`, and the bucket's width.
fn bucket_range(b: usize) -> (u64, u64) {
    if b < SUB {
        return (b as u64, 1);
    }
    let exp = (b / SUB) as u32 + SUB_BITS - 1;
    let width = 1u64 << (exp - SUB_BITS);
    ((1u64 << exp) + (b % SUB) as u64 * width, width)
}

impl LatencyHistogram {
    /// Counts one latency.
    pub fn record(&mut self, ns: u64) {
        self.counts[bucket_of(ns)] += 1;
        self.total += 1;
        self.max = self.max.max(ns);
    }

    /// Latencies counted.
    pub fn count(&self) -> u64 {
        self.total
    }

    /// The largest latency counted.
    pub fn max(&self) -> u64 {
        self.max
    }

    /// The `q` quantile (nearest rank, 0 < q ≤ 1), as the middle of its bucket (never above
    /// the largest counted); 0 when nothing was counted.
    pub fn quantile(&self, q: f64) -> u64 {
        if self.total == 0 {
            return 0;
        }
        let rank = ((q * self.total as f64).ceil() as u64).clamp(1, self.total);
        let mut seen = 0;
        for (b, &n) in self.counts.iter().enumerate() {
            seen += n;
            if seen >= rank {
                let (low, width) = bucket_range(b);
                return (low + width / 2).min(self.max);
            }
        }
        self.max
    }
}

/// How long each tick took from its first frame to its last answer, and the figures of it a
/// status carries.
#[derive(Debug, Clone, Default)]
pub struct SenseToAct {
    histogram: LatencyHistogram,
    /// When the current tick's first frame went out, while its answers are awaited.
    awaiting_since_ns: Option<u64>,
    /// The latest publication among the tick's answers taken so far.
    latest_sent_ns: u64,
    unanswered_ticks: u64,
    figures: SenseToActFigures,
    refreshed_ns: u64,
}

/// What a status says of the ticks' sense to act.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SenseToActFigures {
    /// Ticks every asked robot answered.
    pub answered_ticks: u64,
    /// Their median, ns.
    pub p50_ns: u64,
    /// Their 99th percentile, ns.
    pub p99_ns: u64,
}

/// How often [`SenseToAct::figures`] reads the percentiles again from the histogram.
pub const FIGURES_PERIOD_NS: u64 = 100_000_000;

impl SenseToAct {
    /// The tick's frames went out from `at_ns`; `asked` whether any robot was sent one (a tick
    /// that asked nobody is not timed).
    pub fn frames_out(&mut self, at_ns: u64, asked: bool) {
        self.awaiting_since_ns = asked.then_some(at_ns);
        self.latest_sent_ns = 0;
    }

    /// A pass over the answers left nobody to answer (`all_in`) or some; the answers it took
    /// were published by `sent_ns` at the latest, when the world looks only now and then. The
    /// first time nobody is left, the tick is counted: to the latest publication if that is a
    /// stamp of this host's clock since the frames went out (a remote robot's clock is
    /// another, and a stamp is the publisher's word), else to `now_ns`.
    pub fn answers_in(&mut self, all_in: bool, sent_ns: Option<u64>, now_ns: u64) {
        self.latest_sent_ns = self.latest_sent_ns.max(sent_ns.unwrap_or(0));
        if !all_in {
            return;
        }
        let Some(since) = self.awaiting_since_ns.take() else {
            return;
        };
        let latest = std::mem::take(&mut self.latest_sent_ns);
        let end = if sent_ns.is_some() && (since..=now_ns).contains(&latest) {
            latest
        } else {
            now_ns
        };
        self.histogram.record(end.saturating_sub(since));
    }

    /// The tick ended: one not every robot answered is counted apart.
    pub fn tick_over(&mut self) {
        if self.awaiting_since_ns.take().is_some() {
            self.unanswered_ticks += 1;
        }
    }

    /// What the run's ticks showed; `None` before any tick asked a robot.
    pub fn report(&self) -> Option<SenseToActReport> {
        let h = &self.histogram;
        let us = |ns: u64| ns as f64 / 1e3;
        (h.count() + self.unanswered_ticks > 0).then(|| SenseToActReport {
            answered_ticks: h.count(),
            unanswered_ticks: self.unanswered_ticks,
            p50_us: us(h.quantile(0.5)),
            p99_us: us(h.quantile(0.99)),
            max_us: us(h.max()),
        })
    }

    /// The figures, read again from the histogram when they are older than
    /// [`FIGURES_PERIOD_NS`] at `now_ns` or `fresh` asks for it (a status of the last tick).
    pub fn figures(&mut self, now_ns: u64, fresh: bool) -> SenseToActFigures {
        if fresh || now_ns.saturating_sub(self.refreshed_ns) >= FIGURES_PERIOD_NS {
            self.refreshed_ns = now_ns;
            self.figures = SenseToActFigures {
                answered_ticks: self.histogram.count(),
                p50_ns: self.histogram.quantile(0.5),
                p99_ns: self.histogram.quantile(0.99),
            };
        }
        self.figures
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn buckets_cover_every_value_in_order() {
        let mut last = 0;
        for v in (0..5000u64).chain([u64::MAX / 3, u64::MAX - 1, u64::MAX]) {
            let b = bucket_of(v);
            assert!(b < BUCKETS && b >= last, "{v} in {b}");
            let (low, width) = bucket_range(b);
            assert!(low <= v && v - low < width, "{v} not in [{low}, +{width})");
            last = b;
        }
    }

    #[test]
    fn an_empty_histogram_says_zero_and_one_value_is_its_every_quantile() {
        let mut h = LatencyHistogram::default();
        assert_eq!((h.count(), h.quantile(0.5), h.max()), (0, 0, 0));
        h.record(12_345);
        for q in [0.01, 0.5, 0.99, 1.0] {
            let got = h.quantile(q);
            assert!(got.abs_diff(12_345) * 32 <= 12_345, "q {q}: {got}");
        }
    }

    #[test]
    fn a_tick_is_timed_to_its_last_answer_and_one_gone_on_without_is_counted_apart() {
        let mut t = SenseToAct::default();
        assert_eq!(t.report(), None);
        // lockstep: timed to when the world took the last answer
        t.frames_out(1_000, true);
        t.answers_in(false, None, 1_500);
        t.answers_in(true, None, 3_000);
        t.answers_in(true, None, 9_000);
        t.tick_over();
        // a tick some robot never answered
        t.frames_out(10_000, true);
        t.answers_in(false, None, 12_000);
        t.tick_over();
        // nobody asked: not a tick to time
        t.frames_out(20_000, false);
        t.tick_over();
        let r = t.report().expect("ticks were asked");
        assert_eq!((r.answered_ticks, r.unanswered_ticks), (1, 1));
        assert!((r.max_us - 2.0).abs() < 1e-9, "{r:?}");
    }

    #[test]
    fn in_real_time_a_tick_ends_at_the_last_publication_when_the_stamp_is_believable() {
        let mut t = SenseToAct::default();
        t.frames_out(1_000, true);
        t.answers_in(false, Some(1_400), 2_000);
        t.answers_in(true, Some(1_700), 6_000);
        t.tick_over();
        assert!((t.report().expect("a tick").max_us - 0.7).abs() < 1e-9);
        // a stamp from before the frames or from the future is not this host's: timed to now
        for stamp in [500, 70_000] {
            let mut t = SenseToAct::default();
            t.frames_out(1_000, true);
            t.answers_in(true, Some(stamp), 5_000);
            assert!(
                (t.report().expect("a tick").max_us - 4.0).abs() < 1e-9,
                "stamp {stamp}"
            );
        }
    }

    #[test]
    fn the_figures_are_read_again_only_now_and_then_or_when_asked_fresh() {
        let mut t = SenseToAct::default();
        let first = t.figures(FIGURES_PERIOD_NS, false);
        t.frames_out(0, true);
        t.answers_in(true, None, 10_000);
        assert_eq!(t.figures(FIGURES_PERIOD_NS + 1, false), first);
        assert_eq!(t.figures(FIGURES_PERIOD_NS + 2, true).answered_ticks, 1);
    }

    proptest! {
        #[test]
        fn quantiles_are_within_three_percent_of_the_exact_ones(
            mut values in prop::collection::vec(1u64..50_000_000, 1..400),
            q in 0.01f64..1.0,
        ) {
            let mut h = LatencyHistogram::default();
            for &v in &values {
                h.record(v);
            }
            values.sort_unstable();
            let exact = values[((q * values.len() as f64).ceil() as usize).clamp(1, values.len()) - 1];
            let got = h.quantile(q);
            prop_assert!(got.abs_diff(exact) * 32 <= exact, "{got} against {exact}");
        }
    }
}
