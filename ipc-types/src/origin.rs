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
