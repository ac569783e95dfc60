//! The process shell of a CIRBA swarm's world: its ports on the swarm's shared memory, its
//! clock (lockstep or real time), and the loop that drives [`world_engine`]'s runner.

pub mod process;
