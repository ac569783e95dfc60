//! When real-time ticks are due. Ticks keep to a fixed schedule, one period apart, so the
//! rate holds on average. A tick that starts more than half a period behind it (the world was
//! held up: the host took its vCPU, or the machine stalled) moves the schedule instead of
//! catching up. Catching up would hand out the missed ticks' frames back to back, and each
//! tick's frames would overtake the round the one before had started, so the rounds would be
//! lost.
//!
//! Times are offsets from the world's start, passed in: the pacer reads no clock.

use std::time::Duration;

/// The schedule of real-time ticks.
#[derive(Debug, Clone)]
pub struct TickPacer {
    period: Duration,
    /// When the tick now running was due to start.
    due: Duration,
    /// Ticks that started too late and moved the schedule.
    slips: u64,
}

impl TickPacer {
    /// A schedule of ticks `period` apart, the first due at the start.
    pub fn new(period: Duration) -> Self {
        Self {
            period,
            due: Duration::ZERO,
            slips: 0,
        }
    }

    /// The tick due now started at `started` (after the world's start); returns when the next
    /// one is due.
    pub fn next_due(&mut self, started: Duration) -> Duration {
        if started > self.due + self.period / 2 {
            // held up: the late tick keeps a whole period, and the ticks after it follow on
            self.due = started;
            self.slips += 1;
        }
        self.due += self.period;
        self.due
    }

    /// Ticks that started more than half a period late, each of which moved the schedule.
    pub fn slips(&self) -> u64 {
        self.slips
    }
}

/// How the world advances time: in lockstep with the robots' answers, or on a real-time
/// schedule.
#[derive(Debug, Clone)]
pub enum TickClock {
    /// Tick `t+1` starts once every present robot answered tick `t`; with no robot present,
    /// time stands still.
    Lockstep,
    /// Ticks follow the wall clock; a robot's late answer leaves its last command in force.
    RealTime(TickPacer),
}

impl TickClock {
    /// The clock a configuration asks for, with ticks `period` apart in real time.
    pub fn new(lockstep: bool, period: Duration) -> Self {
        if lockstep {
            TickClock::Lockstep
        } else {
            TickClock::RealTime(TickPacer::new(period))
        }
    }

    /// Whether ticks wait for every present robot's answer.
    pub fn waits_for_answers(&self) -> bool {
        matches!(self, TickClock::Lockstep)
    }

    /// The tick now starting began `started` after the world's start: when the next is due
    /// (after the start), or `None` when the answers decide it.
    pub fn next_due(&mut self, started: Duration) -> Option<Duration> {
        match self {
            TickClock::Lockstep => None,
            TickClock::RealTime(pacer) => Some(pacer.next_due(started)),
        }
    }

    /// Real-time ticks that started more than half a period late (always 0 in lockstep).
    pub fn late_ticks(&self) -> u64 {
        match self {
            TickClock::Lockstep => 0,
            TickClock::RealTime(pacer) => pacer.slips(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: Duration = Duration::from_millis(1);
    const US: Duration = Duration::from_micros(1);

    #[test]
    fn ticks_on_time_or_a_little_late_keep_the_schedule() {
        let mut p = TickPacer::new(MS);
        assert_eq!(p.next_due(Duration::ZERO), MS);
        // woken 80 µs late by the timer: the next tick is still due on the schedule
        assert_eq!(p.next_due(MS + 80 * US), 2 * MS);
        assert_eq!(p.next_due(2 * MS + 400 * US), 3 * MS);
        assert_eq!(p.slips(), 0);
    }

    #[test]
    fn a_tick_held_up_moves_the_schedule_instead_of_a_burst() {
        let mut p = TickPacer::new(MS);
        assert_eq!(p.next_due(Duration::ZERO), MS);
        // the world was held up for 3 ms: tick 1 starts at 3.7 ms; catching up would have
        // made ticks 2 and 3 due at once (2 ms and 3 ms are past)
        assert_eq!(p.next_due(3 * MS + 700 * US), 4 * MS + 700 * US);
        assert_eq!(p.next_due(4 * MS + 720 * US), 5 * MS + 700 * US);
        assert_eq!(p.slips(), 1);
    }

    #[test]
    fn the_rate_holds_over_many_ticks_with_jitter() {
        let mut p = TickPacer::new(MS);
        let mut started = Duration::ZERO;
        for i in 0..1000u32 {
            let due = p.next_due(started);
            // every wake-up up to 300 µs late
            started = due + (i % 4) * 100 * US;
        }
        assert_eq!(p.slips(), 0);
        assert!(started <= 1000 * MS + 300 * US, "{started:?}");
    }

    #[test]
    fn a_lockstep_clock_keeps_no_schedule_and_a_real_time_one_does() {
        let mut lockstep = TickClock::new(true, MS);
        assert!(lockstep.waits_for_answers());
        assert_eq!(lockstep.next_due(5 * MS), None);
        assert_eq!(lockstep.late_ticks(), 0);
        let mut real = TickClock::new(false, MS);
        assert!(!real.waits_for_answers());
        assert_eq!(real.next_due(Duration::ZERO), Some(MS));
        // held up for 3 ms: the schedule moves on from the late start
        assert_eq!(real.next_due(4 * MS), Some(5 * MS));
        assert_eq!(real.late_ticks(), 1);
    }
}
