//! The process shell of one CIRBA robot: its ports on the swarm's shared memory, its identity
//! lock, the liveness listing, and the loop that feeds [`robot_mind`] what arrives and
//! publishes what it answers.

pub mod liveness;
pub mod process;
