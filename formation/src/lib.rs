//! Pure group logic of a CIRBA swarm (docs/MODEL.md §4, §6).
//!
//! Who leads, in which order the gains travel, what the group decides and where each follower
//! belongs. Nothing here touches IPC, a clock or the OS: time and measurements come in as
//! arguments, so the same code runs in a robot process, a unit test and the figure generator.

mod election;
mod relay;
mod roster;
mod round;
mod slots;

pub use election::{Challenge, LeadElection, strongest};
pub use relay::{
    Bounds, Contribution, FoldError, GroupDecision, GroupGains, MAX_SLOT_ERROR, PartialSums,
    RelayFold,
};
pub use roster::{
    Chains, Epoch, MemberSet, ONE_CHAIN_UP_TO, RobotId, Roster, RosterError, chain_len,
    runs_one_chain,
};
pub use round::{CallVerdict, RoundInputs, RoundOutcome, close_round};
pub use slots::{
    FollowerCommand, LeadState, Pose2, SlotError, follower_command, slot_error, slot_offset,
    wrap_angle,
};
