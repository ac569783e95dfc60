//! One CIRBA robot's mind: everything a robot does, with no IPC and no clock of its own.
//!
//! The cognition is pure: [`step`] takes the robot's state and a sensor reading and returns the
//! updated state and an actuation, with every random draw taken from a generator the caller
//! passes in. The memory layers are distinct types: [`Phyletic`] is read-only once loaded;
//! [`ConceptualMemory`] starts void and changes only through [`Learned`] records, which
//! [`persist`] journals. [`Brain`] is the robot's member of the group protocol and [`member`]
//! its whole tick, messages in and messages out; `robot-proc` moves them over shared memory,
//! the simulators by hand.

pub mod brain;
pub mod control;
pub mod decision;
pub mod member;
pub mod memory;
pub mod mind;
pub mod persist;
pub mod wire;

pub use brain::{Answer, Applied, Brain, BroadcastMsg, MemberRole, Output, Rejected, RelayMsg};
pub use memory::{
    ConceptualMemory, ExecutiveMemory, Learned, PerceptualMemory, Phyletic, Place, PlaceGains,
};
pub use mind::{
    Activity, Actuation, CallOrder, Directive, Escape, Goal, GroupRole, HomeOutcome, Neighbour,
    RobotState, Sensation, Step, StepReport, WorkingMemory, act, perceive, phototaxis_offset, step,
};
