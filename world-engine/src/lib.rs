//! The world of a CIRBA swarm, with no IPC and no clock of its own.
//!
//! The physics is pure: [`World`] owns the true state of every body and advances it by the
//! commands it is given, in RK4 substeps; randomness (sensor noise, home rewards) comes from a
//! generator the caller passes in. It decides nothing for a robot. [`runner::WorldRunner`] is
//! one tick's work (frames out, answers in, physics, the record); `world-proc` drives it over
//! shared memory, the simulators by hand.

pub mod arena;
pub mod attendance;
pub mod grid;
pub mod latency;
pub mod pacing;
pub mod plant;
pub mod recording;
pub mod replay;
pub mod runner;
pub mod stats;
pub mod world;

pub use arena::Arena;
pub use plant::{BodyState, StepSpec, heading_response, overshoot, settling_time, steady_heading};
pub use world::{Body, CallSchedule, Command, Proximity, Reading, World, WorldEvent, start_states};
