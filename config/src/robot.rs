//! What makes one robot: its body, gains, decisions, senses, motion, reflex and energy.

use serde::{Deserialize, Serialize};

use crate::validate::{HUGE, all_positive, finite, invalid, non_negative, positive, unit_closed};
use crate::{CallParams, ConfigError};

/// The robot's body, eq. 5 and 7.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlantParams {
    /// Moment of inertia `m`.
    pub mass: f64,
    /// Spring `k` pulling the heading toward 0.
    pub spring: f64,
    /// Damping `c`.
    pub damping: f64,
    /// Radius of the body disc, metres.
    pub radius: f64,
}

impl PlantParams {
    /// Checks the rules of this section; the first broken one is returned.
    pub(crate) fn check(&self) -> Result<(), ConfigError> {
        let p = self;
        positive("plant.mass", p.mass, 1e3)?;
        if p.mass < 1e-3 {
            return Err(invalid("plant.mass", p.mass, "may not be below 0.001"));
        }
        all_positive(
            &[("plant.spring", p.spring), ("plant.damping", p.damping)],
            1e3,
        )?;
        positive("plant.radius", p.radius, 10.0)
    }
}

/// Gains learned per place, eq. 9.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GainParams {
    /// Initial proportional gain.
    pub kp0: f64,
    /// Initial derivative gain.
    pub kd0: f64,
    /// Saturation of the proportional gain.
    pub kps: f64,
    /// Saturation of the derivative gain.
    pub kds: f64,
    /// Scale of a visit's random kp step.
    pub s1: f64,
    /// Scale of a visit's random kd step.
    pub s2: f64,
    /// Side of a place (grid cell), metres.
    pub cell_size: f64,
}

impl GainParams {
    /// Checks the rules of this section; the first broken one is returned.
    pub(crate) fn check(&self, p: &PlantParams, physics_dt: f64) -> Result<(), ConfigError> {
        let g = self;
        all_positive(
            &[
                ("gains.kp0", g.kp0),
                ("gains.kd0", g.kd0),
                ("gains.kps", g.kps),
                ("gains.kds", g.kds),
            ],
            1e3,
        )?;
        all_positive(&[("gains.s1", g.s1), ("gains.s2", g.s2)], 100.0)?;
        positive("gains.cell_size", g.cell_size, 100.0)?;
        if g.kp0 <= p.spring {
            let rule = format!(
                "must exceed plant.spring (k) = {}, else the robot cannot turn",
                p.spring
            );
            return Err(invalid("gains.kp0", g.kp0, rule));
        }
        if g.kp0 <= g.kd0 {
            let rule = format!("must exceed gains.kd0 = {} (the paper's kp0 > kd0)", g.kd0);
            return Err(invalid("gains.kp0", g.kp0, rule));
        }
        for (field, sat, start, start_name) in [
            ("gains.kps", g.kps, g.kp0, "kp0"),
            ("gains.kds", g.kds, g.kd0, "kd0"),
        ] {
            if sat < start {
                let rule = format!(
                    "is a saturation and may not be below its start gains.{start_name} = {start}"
                );
                return Err(invalid(field, sat, rule));
            }
        }
        // the closed loop's fastest rate, against the RK4 substep: beyond ~2.8 the integration
        // diverges and the heading goes to infinity
        let rate = (g.kds + p.damping) / p.mass + ((g.kps + p.spring) / p.mass).sqrt();
        if rate * physics_dt > 2.0 {
            let rule = format!(
                "is too small for gains up to kps = {}, kds = {}: the heading's RK4 substep of {physics_dt} s would diverge (rate x substep = {:.3}, at most 2)",
                g.kps,
                g.kds,
                rate * physics_dt
            );
            return Err(invalid("plant.mass", p.mass, rule));
        }
        Ok(())
    }
}

/// Decisions and learning, eq. 3, 4, 13.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DecisionParams {
    /// Weight of the mood, `w_m`.
    pub mood_weight: f64,
    /// Learning resolution `dL`.
    pub learning_rate: f64,
    /// Fall of `P_exp_call` after an unrewarded return.
    pub unlearn_penalty: f64,
    /// Floor of both experiences.
    pub p_exp_min: f64,
    /// A probability above this means act.
    pub act_threshold: f64,
    /// Seconds between light-search decisions of a hungry wanderer.
    pub interval: f64,
}

impl DecisionParams {
    /// Checks the rules of this section; the first broken one is returned.
    pub(crate) fn check(&self) -> Result<(), ConfigError> {
        let d = self;
        finite("decision.mood_weight", d.mood_weight)?;
        if !(d.mood_weight > 0.0 && d.mood_weight <= 1.0) {
            return Err(invalid(
                "decision.mood_weight",
                d.mood_weight,
                "must lie in (0, 1]",
            ));
        }
        positive("decision.learning_rate", d.learning_rate, 10.0)?;
        positive("decision.unlearn_penalty", d.unlearn_penalty, 1e3)?;
        non_negative("decision.p_exp_min", d.p_exp_min, 1e3)?;
        finite("decision.act_threshold", d.act_threshold)?;
        if d.act_threshold <= 0.0 || d.act_threshold >= 1.0 {
            return Err(invalid(
                "decision.act_threshold",
                d.act_threshold,
                "must lie strictly between 0 and 1",
            ));
        }
        positive("decision.interval", d.interval, HUGE)
    }
}

/// Sensors and the thresholds that read them.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SenseParams {
    /// `L_h`: light above this feeds.
    pub happiness_threshold: f64,
    /// Hungry below this energy.
    pub hunger_threshold: f64,
    /// Angle of each eye off the heading, degrees.
    pub eye_angle_deg: f64,
    /// Distance of the eyes from the body centre, metres.
    pub eye_offset: f64,
    /// Proximity range to other robots, metres.
    pub sense_range: f64,
    /// Standard deviation of the noise on each light reading.
    pub light_noise_std: f64,
}

impl SenseParams {
    /// Checks the rules of this section; the first broken one is returned.
    pub(crate) fn check(&self, e: &EnergyParams) -> Result<(), ConfigError> {
        let n = self;
        positive("senses.happiness_threshold", n.happiness_threshold, HUGE)?;
        positive("senses.hunger_threshold", n.hunger_threshold, HUGE)?;
        positive("senses.eye_angle_deg", n.eye_angle_deg, 90.0)?;
        if n.eye_angle_deg >= 90.0 {
            return Err(invalid(
                "senses.eye_angle_deg",
                n.eye_angle_deg,
                "must be below 90, else the eyes do not look ahead",
            ));
        }
        positive("senses.eye_offset", n.eye_offset, 10.0)?;
        positive("senses.sense_range", n.sense_range, HUGE)?;
        non_negative("senses.light_noise_std", n.light_noise_std, HUGE)?;
        if n.hunger_threshold >= e.max {
            let rule = format!(
                "must be below energy.max = {}, else the robot is never sated",
                e.max
            );
            return Err(invalid("senses.hunger_threshold", n.hunger_threshold, rule));
        }
        Ok(())
    }
}

/// Speeds and steering.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MotionParams {
    /// Speed of travel, m/s.
    pub cruise_speed: f64,
    /// `v_max`, m/s.
    pub max_speed: f64,
    /// `k_photo`: heading offset per unit of normalised eye difference.
    pub photo_gain: f64,
    /// Bound of the phototaxis offset, radians.
    pub max_heading_offset: f64,
    /// Seconds between random-walk turns.
    pub wander_interval: f64,
    /// Largest random-walk turn, radians.
    pub wander_turn: f64,
}

impl MotionParams {
    /// Checks the rules of this section; the first broken one is returned.
    pub(crate) fn check(&self, r: &ReflexParams) -> Result<(), ConfigError> {
        let m = self;
        positive("motion.max_speed", m.max_speed, 100.0)?;
        positive("motion.cruise_speed", m.cruise_speed, 100.0)?;
        let within_max = |field: &str, v: f64| {
            if v > m.max_speed {
                return Err(invalid(
                    field,
                    v,
                    format!("may not exceed motion.max_speed = {}", m.max_speed),
                ));
            }
            Ok(())
        };
        within_max("motion.cruise_speed", m.cruise_speed)?;
        positive("motion.photo_gain", m.photo_gain, HUGE)?;
        positive(
            "motion.max_heading_offset",
            m.max_heading_offset,
            std::f64::consts::PI,
        )?;
        positive("motion.wander_interval", m.wander_interval, HUGE)?;
        positive("motion.wander_turn", m.wander_turn, std::f64::consts::TAU)?;
        positive("reflex.stuck_eps", r.stuck_eps, 10.0)?;
        all_positive(
            &[
                ("reflex.stuck_time", r.stuck_time),
                ("reflex.escape_time", r.escape_time),
            ],
            HUGE,
        )?;
        positive("reflex.escape_speed", r.escape_speed, 100.0)?;
        within_max("reflex.escape_speed", r.escape_speed)?;
        positive("reflex.escape_turn", r.escape_turn, std::f64::consts::TAU)
    }
}

/// The reflex that frees a stuck robot.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReflexParams {
    /// Moving less than this ...
    pub stuck_eps: f64,
    /// ... over this many seconds while commanded to move means stuck.
    pub stuck_time: f64,
    /// Seconds the escape holds the motors.
    pub escape_time: f64,
    /// Reverse speed of the escape, m/s.
    pub escape_speed: f64,
    /// Largest random turn of the escape, radians.
    pub escape_turn: f64,
}

/// Energy, hunger and feeding.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EnergyParams {
    /// Energy at start.
    pub initial: f64,
    /// Largest energy.
    pub max: f64,
    /// Loss per second.
    pub decay: f64,
    /// Gain per second while the light reading exceeds `L_h`.
    pub feed_rate: f64,
    /// Energy of one reward at home.
    pub home_meal: f64,
}

impl EnergyParams {
    /// Checks the rules of this section; the first broken one is returned.
    pub(crate) fn check(&self, c: &CallParams) -> Result<(), ConfigError> {
        let e = self;
        positive("energy.max", e.max, HUGE)?;
        non_negative("energy.initial", e.initial, HUGE)?;
        if e.initial > e.max {
            return Err(invalid(
                "energy.initial",
                e.initial,
                format!("may not exceed energy.max = {}", e.max),
            ));
        }
        all_positive(
            &[
                ("energy.decay", e.decay),
                ("energy.feed_rate", e.feed_rate),
                ("energy.home_meal", e.home_meal),
            ],
            HUGE,
        )?;
        non_negative("calls.first", c.first, 1e7)?;
        positive("calls.period", c.period, 1e7)?;
        positive("calls.window", c.window, 1e7)?;
        if c.window > c.period {
            let rule = format!(
                "may not exceed calls.period = {}: calls would overlap",
                c.period
            );
            return Err(invalid("calls.window", c.window, rule));
        }
        unit_closed("calls.reward_probability", c.reward_probability)
    }
}
