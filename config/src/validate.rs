//! The rules of a configuration, section by section. Every number has a range: within it the
//! model and its integration stay meaningful; outside it a value is refused with the field,
//! the value and the rule, before any process starts.

use crate::{
    ArenaParams, CallParams, ConfigError, DecisionParams, EnergyParams, FigureParams,
    FormationParams, GainParams, LivenessParams, MAX_ROBOTS, MotionParams, Obstacle, PlantParams,
    ReflexParams, SenseParams, SwarmConfig, SwarmSettings,
};

pub(crate) fn invalid(
    field: &str,
    value: impl std::fmt::Display,
    rule: impl Into<String>,
) -> ConfigError {
    ConfigError::Invalid {
        origin: "configuration".to_string(),
        field: field.to_string(),
        value: value.to_string(),
        rule: rule.into(),
    }
}

fn finite(field: &str, v: f64) -> Result<(), ConfigError> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(invalid(field, v, "is not a finite number"))
    }
}

fn at_most(field: &str, v: f64, hi: f64) -> Result<(), ConfigError> {
    if v <= hi {
        Ok(())
    } else {
        Err(invalid(field, v, format!("may not exceed {hi}")))
    }
}

/// `v` in `(0, hi]`.
fn positive(field: &str, v: f64, hi: f64) -> Result<(), ConfigError> {
    finite(field, v)?;
    if v <= 0.0 {
        return Err(invalid(field, v, "must be positive"));
    }
    at_most(field, v, hi)
}

/// `v` in `[0, hi]`.
fn non_negative(field: &str, v: f64, hi: f64) -> Result<(), ConfigError> {
    finite(field, v)?;
    if v < 0.0 {
        return Err(invalid(field, v, "may not be negative"));
    }
    at_most(field, v, hi)
}

fn unit_closed(field: &str, v: f64) -> Result<(), ConfigError> {
    finite(field, v)?;
    if (0.0..=1.0).contains(&v) {
        Ok(())
    } else {
        Err(invalid(field, v, "is a probability and must lie in [0, 1]"))
    }
}

fn count(field: &str, v: u64, lo: u64, hi: u64) -> Result<(), ConfigError> {
    if (lo..=hi).contains(&v) {
        Ok(())
    } else {
        Err(invalid(field, v, format!("must be between {lo} and {hi}")))
    }
}

/// A sequence of (field, value) all in `(0, hi]`.
fn all_positive(values: &[(&str, f64)], hi: f64) -> Result<(), ConfigError> {
    values.iter().try_for_each(|&(f, v)| positive(f, v, hi))
}

/// Largest length, duration or rate a setting may take: far beyond any swarm, and small enough
/// that products of two stay finite.
const HUGE: f64 = 1e6;
/// Longest wall time a deadline or period may be, milliseconds (ten minutes).
const LONGEST_MS: u64 = 600_000;

fn inside_arena(field: &str, x: f64, y: f64, a: &ArenaParams) -> Result<(), ConfigError> {
    for (axis, v, extent) in [("x", x, a.width), ("y", y, a.height)] {
        let f = format!("{field}.{axis}");
        finite(&f, v)?;
        if !(0.0..=extent).contains(&v) {
            return Err(invalid(
                &f,
                v,
                format!("must lie inside the arena, 0..={extent}"),
            ));
        }
    }
    Ok(())
}

fn check_swarm(s: &SwarmSettings) -> Result<(), ConfigError> {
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

fn check_liveness(l: &LivenessParams) -> Result<(), ConfigError> {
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

fn check_plant(p: &PlantParams) -> Result<(), ConfigError> {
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

fn check_gains(g: &GainParams, p: &PlantParams, physics_dt: f64) -> Result<(), ConfigError> {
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

fn check_decision(d: &DecisionParams) -> Result<(), ConfigError> {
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

fn check_senses(n: &SenseParams, e: &EnergyParams) -> Result<(), ConfigError> {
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

fn check_motion(m: &MotionParams, r: &ReflexParams) -> Result<(), ConfigError> {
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

fn check_energy(e: &EnergyParams, c: &CallParams) -> Result<(), ConfigError> {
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

fn check_arena(config: &SwarmConfig) -> Result<(), ConfigError> {
    let (a, p) = (&config.arena, &config.plant);
    all_positive(&[("arena.width", a.width), ("arena.height", a.height)], 1e4)?;
    positive("arena.start_spacing", a.start_spacing, 100.0)?;
    if a.start_spacing < 2.0 * p.radius {
        let rule = format!(
            "must be at least two body radii ({}), else robots start inside each other",
            2.0 * p.radius
        );
        return Err(invalid("arena.start_spacing", a.start_spacing, rule));
    }
    positive("home.radius", config.home.radius, 1e4)?;
    inside_arena("home", config.home.x, config.home.y, a)?;
    if config.lights.is_empty() {
        return Err(invalid(
            "lights",
            "[]",
            "must hold at least one light: light is the robots' food",
        ));
    }
    for (i, l) in config.lights.iter().enumerate() {
        inside_arena(&format!("lights[{i}]"), l.x, l.y, a)?;
        positive(&format!("lights[{i}].intensity"), l.intensity, HUGE)?;
        positive(&format!("lights[{i}].d0"), l.d0, 1e4)?;
    }
    for (i, m) in config.light_moves.iter().enumerate() {
        let at = format!("light_moves[{i}]");
        non_negative(&format!("{at}.at"), m.at, 1e7)?;
        if m.light >= config.lights.len() {
            let rule = format!("names no light: there are {}", config.lights.len());
            return Err(invalid(&format!("{at}.light"), m.light, rule));
        }
        inside_arena(&at, m.x, m.y, a)?;
    }
    config.obstacles.iter().enumerate().try_for_each(|(i, o)| {
        let at = format!("obstacles[{i}]");
        match *o {
            Obstacle::Circle { x, y, radius } => {
                inside_arena(&at, x, y, a)?;
                positive(&format!("{at}.radius"), radius, 1e4)
            }
            Obstacle::Box {
                x,
                y,
                width,
                height,
            } => {
                inside_arena(&at, x, y, a)?;
                positive(&format!("{at}.width"), width, 1e4)?;
                positive(&format!("{at}.height"), height, 1e4)
            }
        }
    })
}

fn check_formation(f: &FormationParams, p: &PlantParams) -> Result<(), ConfigError> {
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

fn check_figures(fig: &FigureParams) -> Result<(), ConfigError> {
    count("figures.trials", u64::from(fig.trials), 1, 1_000_000)?;
    unit_closed("figures.p_find_seeking", fig.p_find_seeking)?;
    unit_closed("figures.p_find_wandering", fig.p_find_wandering)?;
    count("figures.visits", u64::from(fig.visits), 1, 1_000_000)?;
    count(
        "figures.robots",
        u64::from(fig.robots),
        1,
        u64::from(MAX_ROBOTS),
    )?;
    let v = &fig.response_visits;
    if v.is_empty()
        || v.windows(2).any(|w| w[0] >= w[1])
        || v[0] == 0
        || v.iter().any(|&x| x > fig.visits)
    {
        let rule = format!(
            "must be visits in strictly increasing order within 1..={}",
            fig.visits
        );
        return Err(invalid("figures.response_visits", format!("{v:?}"), rule));
    }
    for (field, theta) in [
        ("figures.theta0", fig.theta0),
        ("figures.theta_ref", fig.theta_ref),
    ] {
        finite(field, theta)?;
        if theta.abs() > std::f64::consts::TAU {
            return Err(invalid(
                field,
                theta,
                "must be a heading within one turn, |theta| <= 2 pi",
            ));
        }
    }
    positive("figures.response_duration", fig.response_duration, 1e5)
}

impl SwarmConfig {
    /// Checks every rule of the model, section by section; the first broken one is returned.
    pub fn validate(&self) -> Result<(), ConfigError> {
        check_swarm(&self.swarm)?;
        check_liveness(&self.liveness)?;
        count(
            "memory.compact_every",
            u64::from(self.memory.compact_every),
            1,
            1_000_000,
        )?;
        check_plant(&self.plant)?;
        check_gains(&self.gains, &self.plant, self.swarm.physics_dt)?;
        check_decision(&self.decision)?;
        check_senses(&self.senses, &self.energy)?;
        check_motion(&self.motion, &self.reflex)?;
        check_energy(&self.energy, &self.calls)?;
        check_arena(self)?;
        check_formation(&self.formation, &self.plant)?;
        check_figures(&self.figures)
    }
}
