//! What a robot knows of the others: when it last heard each, whether its node is alive, which
//! epoch it says it is in, and whether it was restarted. Every fact comes from a heartbeat its
//! caller verified as the peer's own, or from a listing of the swarm's nodes.

use formation::{Epoch, MemberSet, RobotId};

/// What a heartbeat says of the robot that sent it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PeerBeat {
    /// The sender.
    pub robot: RobotId,
    /// Whether it waits to be taken into a roster.
    pub joining: bool,
    /// When its process started: a new value means it was restarted.
    pub incarnation: u64,
    /// Counts its heartbeats: one older than the latest of its incarnation says nothing new.
    pub seq: u64,
    /// Its epoch; while it waits to join, the highest epoch it has heard of.
    pub epoch: Option<Epoch>,
}

/// What a robot knows of another's liveness.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub(super) struct Peer {
    /// When its last heartbeat arrived (CLOCK_MONOTONIC ns).
    pub heard_ns: Option<u64>,
    /// Whether it says it waits to join a roster.
    pub joining: bool,
    /// Whether its node is alive, as last listed; `None` before the first listing.
    pub alive: Option<bool>,
    /// It has been listed alive: only then does a listing without it mean that it died, and
    /// not that it has yet to make its node.
    pub listed: bool,
    /// When the latest listing without it came in (ns).
    pub missing_since: Option<u64>,
    /// Its process's start, from its heartbeats.
    pub incarnation: Option<u64>,
    /// The latest heartbeat's count, of that incarnation.
    pub seq: u64,
    /// It was restarted since this robot's epoch began: its place in the roster is lost.
    pub restarted: bool,
    /// The epoch its latest heartbeat named.
    pub epoch: Option<Epoch>,
    /// Since when its heartbeats have named an epoch other than this robot's (ns).
    pub differs_since: Option<u64>,
}

/// The others, by id.
#[derive(Debug, Clone)]
pub(super) struct Peers {
    me: RobotId,
    peers: Vec<Peer>,
    /// How long silence, or a listing without a peer never listed, is tolerated (ns).
    deadline_ns: u64,
    /// The robot's first look at its peers (CLOCK_MONOTONIC ns).
    first_look_ns: Option<u64>,
}

impl Peers {
    /// The peers of robot `me` in a swarm of `robots`.
    pub fn new(me: RobotId, robots: u16, deadline_ns: u64) -> Self {
        Self {
            me,
            peers: vec![Peer::default(); usize::from(robots)],
            deadline_ns,
            first_look_ns: None,
        }
    }

    /// How long silence is tolerated (ns).
    pub fn deadline_ns(&self) -> u64 {
        self.deadline_ns
    }

    /// Every robot of the swarm.
    pub fn robots(&self) -> u16 {
        self.peers.len() as u16
    }

    /// What is known of `robot`.
    pub fn get(&self, robot: RobotId) -> Option<&Peer> {
        self.peers.get(robot.index())
    }

    /// The others, with what is known of each, by ascending id.
    pub fn others(&self) -> impl Iterator<Item = (RobotId, &Peer)> {
        let me = self.me;
        RobotId::all(self.robots())
            .filter(move |&id| id != me)
            .map(|id| (id, &self.peers[id.index()]))
    }

    /// The robot looks at its peers at `now_ns`: deadlines run from its first look.
    pub fn look(&mut self, now_ns: u64) {
        self.first_look_ns.get_or_insert(now_ns);
    }

    /// A heartbeat of `beat.robot` arrived at `now_ns`, while this robot is in `mine`.
    pub fn heard(&mut self, beat: PeerBeat, now_ns: u64, mine: Epoch) {
        let Some(p) = self.peers.get_mut(beat.robot.index()) else {
            return;
        };
        if p.incarnation == Some(beat.incarnation) && beat.seq <= p.seq {
            // overtaken by a later one on the way: stale
            return;
        }
        p.seq = beat.seq;
        p.heard_ns = Some(now_ns);
        // heartbeats are taken before each listing, so one taken after a listing without a
        // robot never listed was sent after that listing: the listing came before its node
        // (robots start one by one), and the next one is the word on it. A robot listed before
        // and restarted waits for the next listing, as it must
        if p.alive == Some(false) && !p.listed {
            p.alive = None;
        }
        p.joining = beat.joining;
        if p.incarnation.is_some_and(|i| i != beat.incarnation) {
            p.restarted = true;
        }
        p.incarnation = Some(beat.incarnation);
        p.epoch = beat.epoch;
        if beat.epoch == Some(mine) {
            p.differs_since = None;
        } else {
            p.differs_since.get_or_insert(now_ns);
        }
    }

    /// The robots whose nodes are alive, as iceoryx2 lists them, in a listing taken in at
    /// `now_ns`.
    pub fn listed(&mut self, alive: MemberSet, now_ns: u64) {
        for (i, p) in self.peers.iter_mut().enumerate() {
            let listed = RobotId::new(i as u16 + 1).is_ok_and(|id| alive.contains(id));
            p.alive = Some(listed);
            p.listed |= listed;
            p.missing_since = (!listed).then_some(now_ns);
        }
    }

    /// This robot entered a new epoch: every peer is placed afresh, and what they said of
    /// their epochs is weighed against the new one from their next heartbeat on.
    pub fn new_epoch(&mut self) {
        for p in &mut self.peers {
            p.restarted = false;
            p.differs_since = None;
        }
    }

    /// Whether `robot` is gone: its process died, or it has been silent past the deadline.
    pub fn gone(&self, robot: RobotId, now_ns: u64) -> bool {
        let Some(p) = self.peers.get(robot.index()) else {
            return true;
        };
        // robots start one by one: a peer missing from the first listings may still be making
        // its node (under load, one of sixteen robots took its living pivot for dead this way)
        let patient = !p.listed
            && self
                .first_look_ns
                .is_none_or(|t| now_ns.saturating_sub(t) <= self.deadline_ns);
        // a heartbeat sent since the listing without it speaks for a process that lives (a
        // restarted one, whose node the next listing will show)
        let heard_since = p
            .heard_ns
            .zip(p.missing_since)
            .is_some_and(|(heard, missing)| heard > missing);
        let dead = p.alive == Some(false) && !patient && !heard_since;
        let silent = p
            .heard_ns
            .is_some_and(|t| now_ns.saturating_sub(t) > self.deadline_ns);
        dead || silent
    }

    /// Whether `robot` has lost its place in a roster: gone, or restarted since the epoch
    /// began.
    pub fn lost(&self, robot: RobotId, now_ns: u64) -> bool {
        self.gone(robot, now_ns) || self.get(robot).is_some_and(|p| p.restarted)
    }

    /// Whether `robot` has heartbeaten another epoch than this robot's for `grace_ns` or more.
    pub fn disagrees(&self, robot: RobotId, now_ns: u64, grace_ns: u64) -> bool {
        self.get(robot)
            .and_then(|p| p.differs_since)
            .is_some_and(|since| now_ns.saturating_sub(since) >= grace_ns)
    }
}
