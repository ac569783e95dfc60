//! Tools over a CIRBA swarm: launching it as real processes, supervising them, and drawing
//! the paper's figures from the model.

pub mod analysis;
pub mod figures;
pub mod launch;
pub mod paper;
pub mod plot;
pub mod sim;
pub mod supervise;
