//! The world the robots live in: its arena, lights, obstacles, home and calls.

use serde::{Deserialize, Serialize};

/// The home-call schedule.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CallParams {
    /// Time of the first call.
    pub first: f64,
    /// Time between calls.
    pub period: f64,
    /// How long a call is open.
    pub window: f64,
    /// `p_home_reward`: chance a robot that came home is fed.
    pub reward_probability: f64,
}

/// The home base.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HomeBase {
    /// Centre, x.
    pub x: f64,
    /// Centre, y.
    pub y: f64,
    /// Inside this radius a robot is home.
    pub radius: f64,
}

/// The rectangle the robots live in.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArenaParams {
    /// Extent in x, from 0.
    pub width: f64,
    /// Extent in y, from 0.
    pub height: f64,
    /// Pitch of the grid of start positions around home.
    pub start_spacing: f64,
}

/// A light source.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LightSource {
    /// Position, x.
    pub x: f64,
    /// Position, y.
    pub y: f64,
    /// `I0`.
    pub intensity: f64,
    /// `d0`, the distance at which the reading halves.
    pub d0: f64,
}

/// A light the world moves during a run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LightMove {
    /// Simulated time of the move, seconds.
    pub at: f64,
    /// Index of the light in `lights`.
    pub light: usize,
    /// New position, x.
    pub x: f64,
    /// New position, y.
    pub y: f64,
}

/// An obstacle in the arena.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "shape", rename_all = "lowercase", deny_unknown_fields)]
pub enum Obstacle {
    /// A disc.
    Circle {
        /// Centre, x.
        x: f64,
        /// Centre, y.
        y: f64,
        /// Radius.
        radius: f64,
    },
    /// An axis-aligned box.
    Box {
        /// Centre, x.
        x: f64,
        /// Centre, y.
        y: f64,
        /// Extent in x.
        width: f64,
        /// Extent in y.
        height: f64,
    },
}
