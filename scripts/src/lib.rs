//! Tools over a CIRBA swarm: the paper's figures drawn from the model.

pub mod figures;
pub mod paper;
pub mod plot;
