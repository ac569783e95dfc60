//! The rules of a configuration, section by section. Every number has a range: within it the
//! model and its integration stay meaningful; outside it a value is refused with the field,
//! the value and the rule, before any process starts.

use crate::{ArenaParams, ConfigError, Obstacle, SwarmConfig};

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

pub(crate) fn finite(field: &str, v: f64) -> Result<(), ConfigError> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(invalid(field, v, "is not a finite number"))
    }
}

pub(crate) fn at_most(field: &str, v: f64, hi: f64) -> Result<(), ConfigError> {
    if v <= hi {
        Ok(())
    } else {
        Err(invalid(field, v, format!("may not exceed {hi}")))
    }
}

/// `v` in `(0, hi]`.
pub(crate) fn positive(field: &str, v: f64, hi: f64) -> Result<(), ConfigError> {
    finite(field, v)?;
    if v <= 0.0 {
        return Err(invalid(field, v, "must be positive"));
    }
    at_most(field, v, hi)
}

/// `v` in `[0, hi]`.
pub(crate) fn non_negative(field: &str, v: f64, hi: f64) -> Result<(), ConfigError> {
    finite(field, v)?;
    if v < 0.0 {
        return Err(invalid(field, v, "may not be negative"));
    }
    at_most(field, v, hi)
}

pub(crate) fn unit_closed(field: &str, v: f64) -> Result<(), ConfigError> {
    finite(field, v)?;
    if (0.0..=1.0).contains(&v) {
        Ok(())
    } else {
        Err(invalid(field, v, "is a probability and must lie in [0, 1]"))
    }
}

pub(crate) fn count(field: &str, v: u64, lo: u64, hi: u64) -> Result<(), ConfigError> {
    if (lo..=hi).contains(&v) {
        Ok(())
    } else {
        Err(invalid(field, v, format!("must be between {lo} and {hi}")))
    }
}

/// A sequence of (field, value) all in `(0, hi]`.
pub(crate) fn all_positive(values: &[(&str, f64)], hi: f64) -> Result<(), ConfigError> {
    values.iter().try_for_each(|&(f, v)| positive(f, v, hi))
}

/// Largest length, duration or rate a setting may take: far beyond any swarm, and small enough
/// that products of two stay finite.
pub(crate) const HUGE: f64 = 1e6;
/// Longest wall time a deadline or period may be, milliseconds (ten minutes).
pub(crate) const LONGEST_MS: u64 = 600_000;

pub(crate) fn inside_arena(
    field: &str,
    x: f64,
    y: f64,
    a: &ArenaParams,
) -> Result<(), ConfigError> {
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

impl SwarmConfig {
    /// Checks every rule of the model, section by section; the first broken one is returned.
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.swarm.check()?;
        self.liveness.check()?;
        count(
            "memory.compact_every",
            u64::from(self.memory.compact_every),
            1,
            1_000_000,
        )?;
        self.plant.check()?;
        self.gains.check(&self.plant, self.swarm.physics_dt)?;
        self.decision.check()?;
        self.senses.check(&self.energy)?;
        self.motion.check(&self.reflex)?;
        self.energy.check(&self.calls)?;
        check_arena(self)?;
        self.formation.check(&self.plant)?;
        self.figures.check()
    }
}
