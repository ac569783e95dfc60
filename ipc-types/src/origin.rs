//! The identity a message's sender holds, as the receiving process established it.

/// Who published a sample, as the locks of the swarm's identities tell.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Origin {
    /// The process that holds the world's identity.
    World,
    /// The process that holds robot `n`'s identity.
    Robot(u16),
    /// A process that holds none of the swarm's identities: an observer, a tool, a stranger.
    Unknown,
}

impl std::fmt::Display for Origin {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Origin::World => write!(f, "the world"),
            Origin::Robot(n) => write!(f, "robot-{n}"),
            Origin::Unknown => write!(f, "a process that holds no identity of the swarm"),
        }
    }
}

/// Who a message claims to come from: the identity its sender must hold for the message to
/// count. Said once here for every message, and checked against the locks by every process
/// that takes one in.
pub trait Claimed {
    /// The identity it names as its sender; `None` for a message anyone may send (a note).
    fn claimed(&self) -> Option<Origin>;
}

mod claims {
    use super::{Claimed, Origin};
    use crate::messages::{
        ActuationFrame, GroupBroadcast, Heartbeat, Note, RelayFrame, RoundReport, SensorFrame,
        WorldStatus,
    };

    macro_rules! claims {
        ($($message:ty => |$m:ident| $claim:expr;)*) => {
            $(impl Claimed for $message {
                fn claimed(&self) -> Option<Origin> {
                    let $m = self;
                    $claim
                }
            })*
        };
    }

    claims! {
        SensorFrame => |_m| Some(Origin::World);
        WorldStatus => |_m| Some(Origin::World);
        ActuationFrame => |m| Some(Origin::Robot(m.robot_id));
        RelayFrame => |m| Some(Origin::Robot(m.from));
        GroupBroadcast => |m| Some(Origin::Robot(m.pivot));
        Heartbeat => |m| Some(Origin::Robot(m.robot_id));
        RoundReport => |m| Some(Origin::Robot(m.robot_id));
        Note => |_m| None;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::messages::{GroupBroadcast, Note, RelayFrame, SensorFrame, WireBytes};

    fn zeroed<T: WireBytes>() -> T {
        T::from_wire_bytes(&vec![0u8; std::mem::size_of::<T>()]).unwrap()
    }

    #[test]
    fn each_message_claims_the_identity_it_names() {
        let mut relay: RelayFrame = zeroed();
        relay.from = 2;
        let mut broadcast: GroupBroadcast = zeroed();
        broadcast.pivot = 3;
        assert_eq!(relay.claimed(), Some(Origin::Robot(2)));
        assert_eq!(broadcast.claimed(), Some(Origin::Robot(3)));
        assert_eq!(zeroed::<SensorFrame>().claimed(), Some(Origin::World));
        assert_eq!(Note::new("anyone", 0).claimed(), None);
    }
}
