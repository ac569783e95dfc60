//! A robot's flight record and its replay.
//!
//! The robot process hands every sample and every clock reading to its member through a
//! [`RecordedMember`], which writes each call and what came back into the robot's flight
//! file. [`replay()`] builds the same member from the file's header (configuration, seed,
//! incarnation, and the state directory's files as they were) and makes every call again:
//! the run was the member's own doing exactly when every answer matches.

pub mod log;
pub mod recorder;
pub mod replay;
pub mod run;
mod squeeze;

pub use log::{
    Call, Ending, Entry, FlightError, FlightLog, FlightWriter, Header, Outcome, StateFiles,
    read_flight, state_files, write_flight,
};
pub use recorder::RecordedMember;
pub use replay::{Divergence, ReplayError, Verdict, replay};

#[cfg(test)]
mod tests;
