//! Robot ids, epochs and the roster that orders the relay.

use serde::{Deserialize, Serialize};
use swarm_config::MAX_ROBOTS;

/// A robot's id, `1..=MAX_ROBOTS`; robot 1 is the paper's Robot1.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub struct RobotId(u16);

impl RobotId {
    /// Robot 1, the paper's Robot1: the first member of every swarm.
    pub const FIRST: RobotId = RobotId(1);

    /// The id `n`, if it is one a swarm can have.
    pub fn new(n: u16) -> Result<Self, RosterError> {
        if (1..=MAX_ROBOTS).contains(&n) {
            Ok(Self(n))
        } else {
            Err(RosterError::IdOutOfRange(n))
        }
    }

    /// The number.
    pub fn get(self) -> u16 {
        self.0
    }

    /// Zero-based index, for arrays and bit sets.
    pub fn index(self) -> usize {
        usize::from(self.0 - 1)
    }

    /// Every id of a swarm of `n` robots, ascending.
    pub fn all(n: u16) -> impl Iterator<Item = RobotId> {
        (1..=n.min(MAX_ROBOTS)).map(RobotId)
    }
}

impl std::fmt::Display for RobotId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "robot-{}", self.0)
    }
}

/// Words of a [`MemberSet`]: one bit for every id a swarm can have.
const SET_WORDS: usize = (MAX_ROBOTS as usize).div_ceil(64);
// every bit of every word is an id, so no set read from outside holds one that is not
const _: () = assert!((MAX_ROBOTS as usize).is_multiple_of(64));

/// A set of robots, one bit per id.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Hash, Serialize, Deserialize)]
pub struct MemberSet([u64; SET_WORDS]);

impl MemberSet {
    /// Words of the set, for those that store it ([`MemberSet::words`]).
    pub const WORDS: usize = SET_WORDS;

    /// No robot.
    pub const EMPTY: MemberSet = MemberSet([0; SET_WORDS]);

    /// The set whose words are `words` (bit 0 of word 0 is robot 1).
    pub fn from_words(words: [u64; SET_WORDS]) -> Self {
        Self(words)
    }

    /// The words (bit 0 of word 0 is robot 1).
    pub fn words(self) -> [u64; SET_WORDS] {
        self.0
    }

    fn word_and_bit(id: RobotId) -> (usize, u64) {
        (id.index() / 64, 1u64 << (id.index() % 64))
    }

    /// Adds `id`; returns whether it was new.
    pub fn insert(&mut self, id: RobotId) -> bool {
        let (word, bit) = Self::word_and_bit(id);
        let new = self.0[word] & bit == 0;
        self.0[word] |= bit;
        new
    }

    /// Removes `id`.
    pub fn remove(&mut self, id: RobotId) {
        let (word, bit) = Self::word_and_bit(id);
        self.0[word] &= !bit;
    }

    /// Whether `id` is in the set.
    pub fn contains(self, id: RobotId) -> bool {
        let (word, bit) = Self::word_and_bit(id);
        self.0[word] & bit != 0
    }

    /// Number of members.
    pub fn len(self) -> usize {
        self.0.iter().map(|w| w.count_ones() as usize).sum()
    }

    /// Whether the set is empty.
    pub fn is_empty(self) -> bool {
        self.0.iter().all(|&w| w == 0)
    }

    /// The robots of `ids` (as numbers, from outside); numbers that are no robot's are left out.
    pub fn of_numbers(ids: impl IntoIterator<Item = u16>) -> Self {
        ids.into_iter()
            .filter_map(|n| RobotId::new(n).ok())
            .collect()
    }

    /// Members in ascending id order.
    pub fn iter(self) -> impl Iterator<Item = RobotId> {
        self.0.into_iter().enumerate().flat_map(|(word, mut bits)| {
            std::iter::from_fn(move || {
                if bits == 0 {
                    return None;
                }
                let bit = bits.trailing_zeros() as usize;
                bits &= bits - 1;
                u16::try_from(word * 64 + bit + 1).ok().map(RobotId)
            })
        })
    }
}

impl FromIterator<RobotId> for MemberSet {
    fn from_iter<T: IntoIterator<Item = RobotId>>(iter: T) -> Self {
        let mut set = MemberSet::EMPTY;
        for id in iter {
            set.insert(id);
        }
        set
    }
}

/// An epoch: a period with one pivot and one roster.
///
/// An epoch names its pivot, so two robots that both claim the pivot's role after a fault
/// can never share an epoch: ordering is by number, then pivot id, and the higher epoch wins.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub struct Epoch {
    /// Increases with every change of roster.
    pub number: u32,
    /// The lead robot, which computes and broadcasts the group's gains and decisions.
    pub pivot: RobotId,
}

impl Epoch {
    /// Largest epoch number a swarm uses: beyond any run (a thousand epochs a second for twelve
    /// days), and far enough below `u32::MAX` that a number heard from a faulty peer cannot
    /// stop epochs from increasing.
    pub const MAX_NUMBER: u32 = 1 << 30;

    /// The epoch that follows this one, led by `pivot`.
    pub fn next(self, pivot: RobotId) -> Epoch {
        self.next_above(self.number, pivot)
    }

    /// The epoch a pivot forms after this one: numbered above this one and above `highest`,
    /// the highest epoch number it has heard of, so that every robot that has heard of any
    /// epoch takes it as newer.
    pub fn next_above(self, highest: u32, pivot: RobotId) -> Epoch {
        Epoch {
            number: self
                .number
                .max(highest)
                .saturating_add(1)
                .min(Self::MAX_NUMBER),
            pivot,
        }
    }

    /// Packs the epoch into one integer that orders like the epoch (for messages).
    pub fn to_wire(self) -> u64 {
        (u64::from(self.number) << 16) | u64::from(self.pivot.get())
    }

    /// Unpacks [`Epoch::to_wire`]; `None` when the pivot id is not a robot's or the number
    /// exceeds [`Epoch::MAX_NUMBER`].
    pub fn from_wire(wire: u64) -> Option<Epoch> {
        let pivot = RobotId::new((wire & 0xffff) as u16).ok()?;
        let number = u32::try_from(wire >> 16)
            .ok()
            .filter(|&n| n <= Self::MAX_NUMBER)?;
        Some(Epoch { number, pivot })
    }
}

impl std::fmt::Display for Epoch {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "epoch {} (pivot {})", self.number, self.pivot)
    }
}

/// Why a roster or id could not be formed.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum RosterError {
    /// An id outside `1..=MAX_ROBOTS`.
    #[error("robot id {0} is outside 1..={MAX_ROBOTS}")]
    IdOutOfRange(u16),
    /// The pivot named by the epoch is not among the members.
    #[error("the pivot {0} is not a member of its own roster")]
    PivotNotMember(RobotId),
}

/// Followers a roster runs as one chain, the paper's relay: up to this many, every follower
/// relays to the next and the last to the pivot.
pub const ONE_CHAIN_UP_TO: usize = 7;

/// Followers in each relay chain of a roster of `followers`: all of them up to
/// [`ONE_CHAIN_UP_TO`], else the ceiling of their square root, so that a round takes
/// O(√N) hops in sequence, not N.
pub fn chain_len(followers: usize) -> usize {
    if followers <= ONE_CHAIN_UP_TO {
        return followers.max(1);
    }
    let mut c = followers.isqrt();
    if c * c < followers {
        c += 1;
    }
    c
}

/// How a relay's followers, by place from 0, relay into its pivot: in chains of `len`, in
/// order, each chain's last to the pivot. Rosters and the bare relays of the profile share it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Chains {
    followers: usize,
    len: usize,
}

impl Chains {
    /// The chains a roster of `followers` runs ([`chain_len`]).
    pub fn of(followers: usize) -> Self {
        Self::of_len(followers, chain_len(followers))
    }

    /// `followers` in one chain, whatever their number.
    pub fn one(followers: usize) -> Self {
        Self::of_len(followers, followers)
    }

    fn of_len(followers: usize, len: usize) -> Self {
        Self {
            followers,
            len: len.max(1),
        }
    }

    /// Followers in each chain.
    pub fn len(self) -> usize {
        self.len
    }

    /// Whether there is no follower at all.
    pub fn is_empty(self) -> bool {
        self.followers == 0
    }

    /// The chains whose relays the pivot gathers.
    pub fn count(self) -> usize {
        self.followers.div_ceil(self.len)
    }

    /// Whether every follower is in the one chain.
    pub fn is_one(self) -> bool {
        self.count() <= 1
    }

    /// Whether the follower at place `at` starts a chain.
    pub fn starts(self, at: usize) -> bool {
        at < self.followers && at.is_multiple_of(self.len)
    }

    /// Where the follower at place `at` relays: the next follower's place, or `None` for the
    /// pivot (from a chain's last).
    pub fn next(self, at: usize) -> Option<usize> {
        let ends_chain = (at + 1).is_multiple_of(self.len) || at + 1 >= self.followers;
        (!ends_chain).then_some(at + 1)
    }
}

/// Whether a relay of `members` (its pivot among them) runs as one chain.
pub fn runs_one_chain(members: usize) -> bool {
    Chains::of(members.saturating_sub(1)).is_one()
}

/// The members of an epoch in relay order: followers by ascending id, the pivot last.
///
/// For three robots with robot 3 leading this is the paper's Robot1 -> Robot2 -> Robot3.
/// Beyond [`ONE_CHAIN_UP_TO`] followers the followers run as chains of [`chain_len`] in
/// that order, each chain's last relaying to the pivot, which closes the round once every
/// chain's fold is in.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Roster {
    epoch: Epoch,
    order: Vec<RobotId>,
}

impl Roster {
    /// The roster of `epoch` over `members` (which must include the epoch's pivot).
    pub fn new(epoch: Epoch, members: MemberSet) -> Result<Self, RosterError> {
        if !members.contains(epoch.pivot) {
            return Err(RosterError::PivotNotMember(epoch.pivot));
        }
        let mut order: Vec<RobotId> = members.iter().filter(|&id| id != epoch.pivot).collect();
        order.push(epoch.pivot);
        Ok(Self { epoch, order })
    }

    /// The epoch.
    pub fn epoch(&self) -> Epoch {
        self.epoch
    }

    /// The pivot (lead).
    pub fn pivot(&self) -> RobotId {
        self.epoch.pivot
    }

    /// Every member in relay order, the pivot last.
    pub fn order(&self) -> &[RobotId] {
        &self.order
    }

    /// The followers in relay order.
    pub fn followers(&self) -> &[RobotId] {
        &self.order[..self.order.len() - 1]
    }

    /// The members as a set.
    pub fn members(&self) -> MemberSet {
        self.order.iter().copied().collect()
    }

    /// Number of members.
    pub fn len(&self) -> usize {
        self.order.len()
    }

    /// Always false: a roster holds at least its pivot.
    pub fn is_empty(&self) -> bool {
        false
    }

    /// Whether `id` is a member.
    pub fn contains(&self, id: RobotId) -> bool {
        self.order.contains(&id)
    }

    /// The robot that starts a round's relay (the pivot when it is alone); with several
    /// chains, the first of the first.
    pub fn first(&self) -> RobotId {
        self.order[0]
    }

    /// How its followers relay into the pivot.
    pub fn chain_shape(&self) -> Chains {
        Chains::of(self.followers().len())
    }

    /// The relay chains, in order; none for a lone pivot.
    pub fn chains(&self) -> impl Iterator<Item = &[RobotId]> {
        self.followers().chunks(self.chain_shape().len())
    }

    /// The chains whose folds the pivot gathers before it closes a round.
    pub fn chain_count(&self) -> usize {
        self.chain_shape().count()
    }

    /// Whether `id` starts a round's relay on its sensor frame: the first of a chain, or a
    /// pivot alone.
    pub fn starts_relay(&self, id: RobotId) -> bool {
        match self.followers().iter().position(|&m| m == id) {
            Some(at) => self.chain_shape().starts(at),
            None => self.len() == 1 && id == self.pivot(),
        }
    }

    /// Where `id` sends the relay next: the next of its chain, or the pivot from a chain's
    /// last; `None` for the pivot or a non-member.
    pub fn next_hop(&self, id: RobotId) -> Option<RobotId> {
        let followers = self.followers();
        let at = followers.iter().position(|&m| m == id)?;
        Some(match self.chain_shape().next(at) {
            Some(next) => followers[next],
            None => self.pivot(),
        })
    }

    /// The formation slot of follower `id` (0 for the first follower); `None` for the pivot.
    pub fn slot_index(&self, id: RobotId) -> Option<usize> {
        self.followers().iter().position(|&m| m == id)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn id(n: u16) -> RobotId {
        RobotId::new(n).unwrap()
    }

    #[test]
    fn ids_are_bounded() {
        assert!(RobotId::new(0).is_err());
        assert!(RobotId::new(MAX_ROBOTS + 1).is_err());
        assert_eq!(id(MAX_ROBOTS).index(), usize::from(MAX_ROBOTS) - 1);
    }

    #[test]
    fn three_robots_with_robot3_leading_give_the_papers_chain() {
        let epoch = Epoch {
            number: 1,
            pivot: id(3),
        };
        let r = Roster::new(epoch, RobotId::all(3).collect()).unwrap();
        assert_eq!(r.order(), &[id(1), id(2), id(3)]);
        assert_eq!(r.first(), id(1));
        assert_eq!(r.next_hop(id(1)), Some(id(2)));
        assert_eq!(r.next_hop(id(2)), Some(id(3)));
        assert_eq!(r.next_hop(id(3)), None);
        assert!(r.starts_relay(id(1)) && !r.starts_relay(id(2)) && !r.starts_relay(id(3)));
        assert_eq!(r.chain_count(), 1);
        assert_eq!(r.slot_index(id(2)), Some(1));
        assert_eq!(r.slot_index(id(3)), None);
    }

    #[test]
    fn the_pivot_goes_last_whatever_its_id() {
        let epoch = Epoch {
            number: 4,
            pivot: id(2),
        };
        let r = Roster::new(epoch, [id(5), id(1), id(2), id(3)].into_iter().collect()).unwrap();
        assert_eq!(r.order(), &[id(1), id(3), id(5), id(2)]);
        assert_eq!(r.followers(), &[id(1), id(3), id(5)]);
    }

    #[test]
    fn a_lone_robot_is_its_own_pivot_and_first() {
        let epoch = Epoch {
            number: 1,
            pivot: id(1),
        };
        let r = Roster::new(epoch, [id(1)].into_iter().collect()).unwrap();
        assert_eq!(r.first(), id(1));
        assert!(r.followers().is_empty());
        assert_eq!(r.next_hop(id(1)), None);
        assert!(r.starts_relay(id(1)));
        assert_eq!(r.chain_count(), 0);
    }

    #[test]
    fn up_to_seven_followers_run_one_chain_and_more_run_chains_of_their_square_root() {
        assert_eq!(
            (1..=20).map(chain_len).collect::<Vec<_>>(),
            [1, 2, 3, 4, 5, 6, 7, 3, 3, 4, 4, 4, 4, 4, 4, 4, 5, 5, 5, 5]
        );
        assert_eq!((chain_len(63), chain_len(255)), (8, 16));
        let epoch = Epoch {
            number: 1,
            pivot: id(16),
        };
        let r = Roster::new(epoch, RobotId::all(16).collect()).unwrap();
        let chains: Vec<Vec<u16>> = r
            .chains()
            .map(|c| c.iter().map(|m| m.get()).collect())
            .collect();
        assert_eq!(
            chains,
            [
                vec![1, 2, 3, 4],
                vec![5, 6, 7, 8],
                vec![9, 10, 11, 12],
                vec![13, 14, 15]
            ]
        );
        let starts: Vec<u16> = RobotId::all(16)
            .filter(|&m| r.starts_relay(m))
            .map(RobotId::get)
            .collect();
        assert_eq!(starts, [1, 5, 9, 13]);
        assert_eq!(r.next_hop(id(3)), Some(id(4)));
        assert_eq!(r.next_hop(id(4)), Some(id(16)));
        assert_eq!(r.next_hop(id(15)), Some(id(16)));
        assert_eq!(r.next_hop(id(16)), None);
        // every follower reaches the pivot within a chain's length of hops
        for m in r.followers() {
            let mut at = *m;
            let mut hops = 0;
            while let Some(next) = r.next_hop(at) {
                at = next;
                hops += 1;
            }
            assert!(at == id(16) && hops <= 4, "{m} took {hops} hops");
        }
    }

    #[test]
    fn a_roster_without_its_pivot_is_refused() {
        let epoch = Epoch {
            number: 1,
            pivot: id(4),
        };
        let e = Roster::new(epoch, RobotId::all(3).collect()).unwrap_err();
        assert_eq!(e, RosterError::PivotNotMember(id(4)));
    }

    #[test]
    fn epochs_order_by_number_then_pivot_and_survive_the_wire() {
        let a = Epoch {
            number: 2,
            pivot: id(9),
        };
        let b = a.next(id(1));
        assert!(b > a);
        assert!(a.to_wire() < b.to_wire());
        let c = Epoch {
            number: 3,
            pivot: id(2),
        };
        assert!(c > b && c.to_wire() > b.to_wire());
        assert_eq!(Epoch::from_wire(c.to_wire()), Some(c));
        assert_eq!(Epoch::from_wire(0), None);
        let huge = Epoch {
            number: u32::MAX,
            pivot: id(1),
        };
        assert_eq!(
            Epoch::from_wire(huge.to_wire()),
            None,
            "beyond any swarm's life"
        );
    }

    #[test]
    fn a_new_epoch_is_numbered_above_every_epoch_heard_of() {
        let e = Epoch {
            number: 5,
            pivot: id(3),
        };
        assert_eq!(e.next_above(2, id(1)).number, 6);
        assert_eq!(e.next_above(9, id(1)).number, 10);
        let top = Epoch {
            number: Epoch::MAX_NUMBER,
            pivot: id(1),
        };
        assert_eq!(top.next(id(2)).number, Epoch::MAX_NUMBER);
    }

    #[test]
    fn member_sets_hold_every_id_across_their_words() {
        let edges = [1, 63, 64, 65, 128, 129, 200, MAX_ROBOTS].map(id);
        let mut s: MemberSet = edges.into_iter().collect();
        assert_eq!(s.iter().collect::<Vec<_>>(), edges.to_vec());
        assert_eq!(s.len(), edges.len());
        assert!(!s.insert(id(129)), "already in");
        s.remove(id(64));
        s.remove(id(MAX_ROBOTS));
        assert!(!s.contains(id(64)) && s.contains(id(65)) && s.contains(id(63)));
        assert_eq!(MemberSet::from_words(s.words()), s);
        assert_eq!(s.len(), edges.len() - 2);
        let all: MemberSet = RobotId::all(MAX_ROBOTS).collect();
        assert_eq!(all.len(), usize::from(MAX_ROBOTS));
        assert!(RobotId::all(MAX_ROBOTS).eq(all.iter()));
    }

    #[test]
    fn member_sets_iterate_in_id_order() {
        let s: MemberSet = [id(64), id(3), id(1)].into_iter().collect();
        assert_eq!(s.iter().collect::<Vec<_>>(), vec![id(1), id(3), id(64)]);
        assert_eq!(s.len(), 3);
        let mut t = s;
        assert!(!t.insert(id(3)));
        t.remove(id(3));
        assert!(!t.contains(id(3)));
    }
}
