//! The swarm as a whole: its clock, liveness, memory and formation sections.

use serde::{Deserialize, Serialize};

use crate::validate::{HUGE, LONGEST_MS, count, invalid, non_negative, positive};
use crate::{
    ClockMode, ConfigError, MAX_ROBOTS, MoodSource, PlantParams, RobotScheduling, WaitMode,
};

/// The swarm as a whole and its clock.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SwarmSettings {
    /// Number of robot processes.
    pub robots: u16,
    /// Seed of the world; each robot's generator derives from it and the robot's id.
    pub seed: u64,
    /// Simulated seconds a launch runs; 0 runs until stopped.
    pub duration: f64,
    /// Lockstep or real time.
    pub clock: ClockMode,
    /// Control ticks per simulated second.
    pub control_hz: f64,
    /// RK4 substep of the plant, seconds.
    pub physics_dt: f64,
    /// Lockstep: wall milliseconds the world waits for a robot's answer.
    pub answer_deadline_ms: u64,
    /// Where moods come from.
    pub mood_source: MoodSource,
    /// How robots wait for messages.
    pub wait: WaitMode,
    /// The scheduling policy of robot processes.
    pub scheduling: RobotScheduling,
}

impl SwarmSettings {
    /// Checks the rules of this section; the first broken one is returned.
    pub(crate) fn check(&self) -> Result<(), ConfigError> {
        let s = self;
        count(
            "swarm.robots",
            u64::from(s.robots),
            1,
            u64::from(MAX_ROBOTS),
        )?;
        non_negative("swarm.duration", s.duration, 1e7)?;
        positive("swarm.control_hz", s.control_hz, 10_000.0)?;
        positive("swarm.physics_dt", s.physics_dt, 0.1)?;
        let period = 1.0 / s.control_hz;
        let steps = period / s.physics_dt;
        if steps < 1.0 || (steps - steps.round()).abs() > 1e-6 || steps > 100_000.0 {
            return Err(invalid(
                "swarm.physics_dt",
                s.physics_dt,
                format!(
                    "must divide the control period 1/control_hz = {period} s a whole number of times, at most 100000"
                ),
            ));
        }
        count(
            "swarm.answer_deadline_ms",
            s.answer_deadline_ms,
            1,
            LONGEST_MS,
        )
    }
}

/// How robots tell each other they are alive.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LivenessParams {
    /// Wall milliseconds between a robot's heartbeats.
    pub heartbeat_ms: u64,
    /// Wall milliseconds of silence after which a robot is taken for hung.
    pub deadline_ms: u64,
    /// Wall milliseconds a follower lets its pivot heartbeat another epoch than its own (or a
    /// gone pivot go without a successor) before it asks to be taken in again; and how long a
    /// new epoch's pivot waits for a member that has not yet heard of it.
    pub resync_ms: u64,
}

impl LivenessParams {
    /// Robots a swarm may have for these timings to hold as written.
    pub const ROBOTS_AS_WRITTEN: u16 = 16;

    /// How many times longer a swarm of `robots` robots makes every timing of this section:
    /// one more for every further [`Self::ROBOTS_AS_WRITTEN`] robots. Every robot hears every
    /// other's heartbeats, so at fixed timings the swarm's liveness traffic grows as the square
    /// of its size; stretched so, it grows only as its size.
    pub fn stretch(robots: u16) -> u32 {
        u32::from(robots.div_ceil(Self::ROBOTS_AS_WRITTEN).max(1))
    }

    /// These timings as a swarm of `robots` robots keeps them ([`Self::stretch`]).
    pub fn for_swarm(&self, robots: u16) -> LivenessParams {
        let stretch = u64::from(Self::stretch(robots));
        LivenessParams {
            heartbeat_ms: self.heartbeat_ms.saturating_mul(stretch),
            deadline_ms: self.deadline_ms.saturating_mul(stretch),
            resync_ms: self.resync_ms.saturating_mul(stretch),
        }
    }

    /// Checks the rules of this section; the first broken one is returned.
    pub(crate) fn check(&self) -> Result<(), ConfigError> {
        let l = self;
        count("liveness.heartbeat_ms", l.heartbeat_ms, 1, LONGEST_MS)?;
        let after_heartbeat = |field: &str, v: u64, why: &str| {
            if v <= l.heartbeat_ms {
                return Err(invalid(
                    field,
                    v,
                    format!(
                        "must exceed liveness.heartbeat_ms = {}, else {why}",
                        l.heartbeat_ms
                    ),
                ));
            }
            count(field, v, 1, LONGEST_MS)
        };
        after_heartbeat(
            "liveness.deadline_ms",
            l.deadline_ms,
            "every robot looks hung",
        )?;
        after_heartbeat(
            "liveness.resync_ms",
            l.resync_ms,
            "a heartbeat still on its way makes a follower leave its epoch",
        )
    }
}

/// How conceptual memory is kept.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MemoryParams {
    /// Journal records between snapshots.
    pub compact_every: u32,
}

/// Formation and the group protocol (docs/MODEL.md §6).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FormationParams {
    /// Side of the triangle, and row pitch of the wedge, metres.
    pub spacing: f64,
    /// Sideways speed toward the slot per metre of cross-track error, 1/s (0 = the paper's
    /// rule alone: the follower steers by the lead's heading).
    pub slot_gain: f64,
    /// Bound of the follower's heading correction off the lead's heading, radians.
    pub max_slot_correction: f64,
    /// Speed toward the slot per metre of along-track error, 1/s.
    pub speed_gain: f64,
    /// A follower within this distance of its slot holds formation.
    pub slot_tolerance: f64,
    /// A challenger must exceed the lead's light by this ...
    pub lead_margin: f64,
    /// ... for this many seconds to take the lead.
    pub lead_dwell: f64,
    /// Control ticks between decision rounds.
    pub round_ticks: u32,
    /// Largest heading error a pivot with followers steers by, radians: it turns gently so that
    /// the outer slots can keep up.
    pub max_lead_turn: f64,
    /// Slot error of the worst follower at which the lead's speed halves, metres.
    pub lead_slowdown: f64,
    /// Wall milliseconds a member waits for the relay or the broadcast before going on alone.
    pub relay_timeout_ms: u64,
}

impl FormationParams {
    /// Checks the rules of this section; the first broken one is returned.
    pub(crate) fn check(&self, p: &PlantParams) -> Result<(), ConfigError> {
        let f = self;
        positive("formation.spacing", f.spacing, 100.0)?;
        if f.spacing < 2.0 * p.radius {
            let rule = format!(
                "must be at least two body radii ({}): slots would overlap",
                2.0 * p.radius
            );
            return Err(invalid("formation.spacing", f.spacing, rule));
        }
        non_negative("formation.slot_gain", f.slot_gain, 1e3)?;
        non_negative(
            "formation.max_slot_correction",
            f.max_slot_correction,
            std::f64::consts::PI,
        )?;
        non_negative("formation.speed_gain", f.speed_gain, 1e3)?;
        positive("formation.slot_tolerance", f.slot_tolerance, 1e3)?;
        non_negative("formation.lead_margin", f.lead_margin, HUGE)?;
        non_negative("formation.lead_dwell", f.lead_dwell, HUGE)?;
        count(
            "formation.round_ticks",
            u64::from(f.round_ticks),
            1,
            100_000,
        )?;
        positive(
            "formation.max_lead_turn",
            f.max_lead_turn,
            std::f64::consts::PI,
        )?;
        positive("formation.lead_slowdown", f.lead_slowdown, 1e3)?;
        count(
            "formation.relay_timeout_ms",
            f.relay_timeout_ms,
            1,
            LONGEST_MS,
        )
    }
}
