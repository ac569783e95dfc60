//! Steal time: how long the hypervisor ran something else while this machine's vCPUs had work.
//! On a virtual machine a vCPU held back for a few milliseconds swallows every round due in
//! that time, which no change to the swarm can prevent; the profile samples steal time while
//! the swarm runs, so that such rounds are told apart from the swarm's own.
//!
//! Linux counts steal per CPU in `/proc/stat` (the eighth number of a `cpu` line, in
//! `USER_HZ` ticks, usually 10 ms each). It is updated when a held-back vCPU runs again, so a
//! stall shows up in the count a little after it happened.

use serde::Serialize;

/// Milliseconds of steal time summed over all CPUs, from the text of `/proc/stat`; `None` if
/// the text has no `cpu` line with a steal field (a kernel without steal accounting).
pub fn steal_ms(proc_stat: &str, ticks_per_s: f64) -> Option<f64> {
    let line = proc_stat.lines().find(|l| l.starts_with("cpu "))?;
    let ticks: f64 = line.split_whitespace().nth(8)?.parse().ok()?;
    (ticks_per_s > 0.0).then(|| ticks * 1e3 / ticks_per_s)
}

/// Reads the machine's steal time now, in milliseconds summed over its CPUs.
pub fn read_steal_ms() -> Option<f64> {
    let ticks_per_s = nix::unistd::sysconf(nix::unistd::SysconfVar::CLK_TCK)
        .ok()
        .flatten()?;
    let text = std::fs::read_to_string("/proc/stat").ok()?;
    steal_ms(&text, ticks_per_s as f64)
}

/// The steal time seen over a run: every increase, with when it was seen.
#[derive(Debug, Clone, Default)]
pub struct StealLog {
    last_ms: Option<f64>,
    /// `(CLOCK_MONOTONIC ns when seen, ms stolen since the sample before)`.
    steps: Vec<(u64, f64)>,
}

impl StealLog {
    /// Takes one reading (`None`: none could be made) made at `now_ns`.
    pub fn sample(&mut self, now_ns: u64, total_ms: Option<f64>) {
        let Some(total) = total_ms else { return };
        if let Some(last) = self.last_ms
            && total > last
        {
            self.steps.push((now_ns, total - last));
        }
        self.last_ms = Some(total);
    }

    /// Milliseconds stolen since the first reading.
    pub fn stolen_ms(&self) -> f64 {
        // a fold from +0: an empty `sum` of floats is -0, which prints as "-0"
        self.steps.iter().fold(0.0, |total, (_, ms)| total + ms)
    }

    /// The run's steal time, and how many of the rounds never decided (due at `missing_ns`)
    /// came shortly before a steal was seen; `None` if no reading could be made.
    pub fn report(&self, missing_ns: &[u64]) -> Option<HostSteal> {
        self.last_ms.map(|_| HostSteal {
            stolen_ms: self.stolen_ms(),
            missing_near_steal: self.near_steal(missing_ns),
        })
    }

    /// How many of the moments `at_ns` fell shortly before a steal was seen: within
    /// [`STALL_WINDOW_BEFORE_NS`] before it or [`STALL_WINDOW_AFTER_NS`] after it (the count
    /// grows only once the vCPU runs again, and in whole ticks).
    pub fn near_steal(&self, at_ns: &[u64]) -> usize {
        at_ns
            .iter()
            .filter(|&&t| {
                self.steps.iter().any(|&(seen, _)| {
                    t <= seen + STALL_WINDOW_AFTER_NS
                        && seen <= t.saturating_add(STALL_WINDOW_BEFORE_NS)
                })
            })
            .count()
    }
}

/// How long before a steal increase is seen a round it swallowed may have been due: one 10 ms
/// tick for the count to show it, two of the profile's 2 ms samples, and some room for a stall
/// longer than a tick.
pub const STALL_WINDOW_BEFORE_NS: u64 = 25_000_000;

/// How long after a steal increase a round may still be counted against it: the sample that
/// saw it can come just after the stall's end.
pub const STALL_WINDOW_AFTER_NS: u64 = 5_000_000;

/// The host's share in a run's lost rounds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct HostSteal {
    /// Milliseconds of steal time summed over the CPUs while the swarm's rounds ran.
    pub stolen_ms: f64,
    /// Of the rounds never decided, those due shortly before a steal increase was seen.
    pub missing_near_steal: usize,
}

#[cfg(test)]
mod tests {
    use super::*;

    const STAT: &str = "cpu  1459522 0 473043 1973948 12586 0 3992 10664 0 0\n\
                        cpu0 722785 0 234822 994322 3943 0 544 5378 0 0\n\
                        cpu1 736736 0 238220 979626 8643 0 3448 5286 0 0\n\
                        intr 1 2 3\n";

    #[test]
    fn steal_is_the_eighth_number_of_the_cpu_line_in_ticks() {
        assert_eq!(steal_ms(STAT, 100.0), Some(106_640.0));
        assert_eq!(steal_ms(STAT, 1000.0), Some(10_664.0));
    }

    #[test]
    fn a_stat_without_steal_or_a_bad_tick_rate_gives_none() {
        assert_eq!(steal_ms("cpu  1 2 3 4 5 6 7\n", 100.0), None);
        assert_eq!(steal_ms("cpu0 1 2 3 4 5 6 7 8\n", 100.0), None);
        assert_eq!(steal_ms("cpu  1 2 3 4 5 6 7 x\n", 100.0), None);
        assert_eq!(steal_ms(STAT, 0.0), None);
    }

    #[test]
    fn the_log_keeps_increases_only_and_sums_them() {
        let mut log = StealLog::default();
        log.sample(1, Some(100.0));
        log.sample(2, Some(100.0));
        log.sample(3, None);
        log.sample(4, Some(110.0));
        log.sample(5, Some(130.0));
        assert_eq!(log.steps, vec![(4, 10.0), (5, 20.0)]);
        assert_eq!(log.stolen_ms(), 30.0);
        assert!(StealLog::default().stolen_ms().is_sign_positive());
    }

    #[test]
    fn rounds_count_against_a_steal_seen_shortly_after_them() {
        let ms = 1_000_000;
        let mut log = StealLog::default();
        log.sample(0, Some(0.0));
        log.sample(100 * ms, Some(10.0));
        let rounds = [
            70 * ms,  // 30 ms before: too early
            80 * ms,  // 20 ms before
            100 * ms, // when it was seen
            104 * ms, // just after
            110 * ms, // too late
        ];
        assert_eq!(log.near_steal(&rounds), 3);
        assert_eq!(StealLog::default().near_steal(&rounds), 0);
        let report = log.report(&rounds).unwrap();
        assert_eq!((report.stolen_ms, report.missing_near_steal), (10.0, 3));
        assert_eq!(
            StealLog::default().report(&rounds),
            None,
            "no reading, no report"
        );
    }
}
