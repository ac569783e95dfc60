//! The deterministic simulators of a CIRBA swarm: the robots' and the world's own code, in one
//! process, with every message moved by hand.
//!
//! - [`sim`]: the whole swarm in lockstep, faultless, recording what the processes would;
//! - [`chaos`]: `swarm chaos`, the same code under seeded faults, checked for safety and
//!   liveness after every step; a failing seed replays exactly.

pub mod chaos;
pub mod sim;
