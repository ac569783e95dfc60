//! The paper's Figures 2, 3 and 4 of a CIRBA swarm, and the charts every tool draws.
//!
//! - [`figures`]: the data of each figure, from the model with a seed or from a run;
//! - [`paper`]: writing them as PNG, SVG and CSV, with a summary;
//! - [`plot`]: line charts and the trajectory picture, with a font kept in the repository.

pub mod figures;
pub mod paper;
pub mod plot;
