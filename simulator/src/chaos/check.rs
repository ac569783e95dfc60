//! What a simulated run must hold, checked as it runs.
//!
//! Safety, after every step: a round is closed only by the pivot its epoch names, and so no
//! two robots close rounds in one epoch; a member applies only a round its epoch's pivot
//! closed, with the gains it closed; every gain a robot drives with lies within its
//! saturation; no sequence number of a journal is used twice; and every restart restores every
//! record written but those all of whose copies were damaged.
//!
//! Liveness, at the end: within the bound after the last fault, every live robot is in one
//! epoch whose roster is them all, and from then on every round due is decided by all of them.

use std::collections::{BTreeMap, BTreeSet};

use formation::{Bounds, Epoch, GroupGains, RobotId};
use ipc_types::messages::{ActuationFrame, GroupBroadcast, RoundReport};
use robot_mind::memory::{ConceptualMemory, Learned};
use robot_mind::persist::{
    JOURNAL, MemStore, PREVIOUS_SNAPSHOT, Restored, SNAPSHOT, journal_records, scan,
    snapshot_contents,
};

/// Something a run must never do, or failed to do.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Violation {
    /// When (ns from the run's start).
    pub at_ns: u64,
    /// What.
    pub what: String,
}

/// What is true of one robot's journal: every record durably written, and what of its files
/// was damaged since it last restored.
#[derive(Debug, Clone, Default)]
struct JournalTruth {
    written: BTreeMap<u64, Learned>,
    /// The highest sequence number ever handed out, torn records included.
    max_assigned: u64,
    /// The files as they were before their first damage since the robot last restored: what
    /// is damaged is what differs from them now (two flips of one bit undo each other).
    before_damage: BTreeMap<&'static str, Vec<u8>>,
}

impl JournalTruth {
    /// The records the journal held before it was damaged (`None`: not damaged).
    fn journal_before(&self) -> Option<BTreeSet<u64>> {
        let bytes = self.before_damage.get(JOURNAL)?;
        Some(
            journal_records(bytes)
                .0
                .iter()
                .map(|(_, e)| e.seq)
                .collect(),
        )
    }

    /// Records whose journal copy differs now from what was written.
    fn damaged(&self, store: &MemStore) -> BTreeSet<u64> {
        let Some(before) = self.before_damage.get(JOURNAL) else {
            return BTreeSet::new();
        };
        let now = store.file(JOURNAL).unwrap_or_default();
        journal_records(before)
            .0
            .iter()
            .filter(|(span, _)| now.get(span.clone()) != before.get(span.clone()))
            .map(|(_, e)| e.seq)
            .collect()
    }

    /// Snapshot files that differ now from what was written.
    fn damaged_snapshots(&self, store: &MemStore) -> BTreeSet<&'static str> {
        self.before_damage
            .iter()
            .filter(|(name, bytes)| **name != JOURNAL && store.file(name) != Some(bytes.as_slice()))
            .map(|(name, _)| *name)
            .collect()
    }
}

/// A round a robot applied.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct AppliedRound {
    /// Its epoch (packed).
    pub epoch: u64,
    /// Members of the roster it ran over.
    pub members: u16,
    /// When the robot applied it.
    pub at_ns: u64,
}

/// The checker of one run.
#[derive(Debug)]
pub struct Checker {
    bounds: Bounds,
    /// Every round closed in the name of its epoch's pivot, with the gains it was closed with
    /// and whether the pivot itself closed it (an impostor in the pivot's name may close one
    /// too: while it lives, it is the pivot's word).
    closed: BTreeMap<(u64, u64), Vec<(GroupGains, bool)>>,
    journals: Vec<JournalTruth>,
    /// Per robot, the rounds it applied, by round number.
    applied: Vec<BTreeMap<u64, AppliedRound>>,
    violations: Vec<Violation>,
}

impl Checker {
    /// The checker of a swarm of `robots` whose gains are bounded by `bounds`.
    pub fn new(robots: u16, bounds: Bounds) -> Self {
        Self {
            bounds,
            closed: BTreeMap::new(),
            journals: vec![JournalTruth::default(); usize::from(robots)],
            applied: vec![BTreeMap::new(); usize::from(robots)],
            violations: Vec::new(),
        }
    }

    /// Every violation so far.
    pub fn violations(&self) -> &[Violation] {
        &self.violations
    }

    fn fail(&mut self, at_ns: u64, what: String) {
        if self.violations.len() < 20 {
            self.violations.push(Violation { at_ns, what });
        }
    }

    /// Robot `by` (or a process in its name) sent broadcast `b`; `genuine`: its own member
    /// sent it, not an impostor.
    pub fn broadcast_sent(&mut self, at_ns: u64, by: RobotId, b: &GroupBroadcast, genuine: bool) {
        if b.kind != 0 {
            return;
        }
        let pivot = (b.epoch & 0xffff) as u16;
        if pivot != by.get() {
            if genuine {
                let e = Epoch::from_wire(b.epoch);
                self.fail(
                    at_ns,
                    format!(
                        "robot-{by} closed round {} of {e:?}, which it does not lead",
                        b.round
                    ),
                );
            }
            return;
        }
        let gains = GroupGains {
            kp: b.kp_g,
            kd: b.kd_g,
        };
        let closed = self.closed.entry((b.epoch, b.round)).or_default();
        // an impostor holding the pivot's identity may close its rounds too (members cannot
        // tell it apart while it lives); the pivot itself closes each round once
        let by_the_pivot = |(g, real): &(GroupGains, bool)| *real && *g != gains;
        if genuine && closed.iter().any(by_the_pivot) {
            let what = format!(
                "robot-{by} closed round {} of epoch {:#x} twice with different gains",
                b.round, b.epoch
            );
            self.fail(at_ns, what);
        }
        self.closed
            .entry((b.epoch, b.round))
            .or_default()
            .push((gains, genuine));
    }

    /// Robot `robot` applied the round of `report`, and now drives with group gains `gains`.
    pub fn applied(
        &mut self,
        at_ns: u64,
        robot: RobotId,
        report: &RoundReport,
        gains: Option<GroupGains>,
    ) {
        let key = (report.epoch, report.round);
        match self.closed.get(&key) {
            None => {
                let what = format!(
                    "{robot} applied round {} of epoch {:#x}, which its pivot never closed",
                    report.round, report.epoch
                );
                self.fail(at_ns, what);
            }
            Some(closed) if !gains.is_some_and(|g| closed.iter().any(|(c, _)| *c == g)) => {
                let what = format!(
                    "{robot} applied round {} of epoch {:#x} with gains {gains:?}, not the {closed:?} its pivot closed",
                    report.round, report.epoch
                );
                self.fail(at_ns, what);
            }
            Some(_) => {}
        }
        if let Some(a) = self.applied.get_mut(robot.index()) {
            a.insert(
                report.round,
                AppliedRound {
                    epoch: report.epoch,
                    members: report.members,
                    at_ns,
                },
            );
        }
    }

    /// Robot `robot` answered the world with `a`.
    pub fn actuation(&mut self, at_ns: u64, robot: RobotId, a: &ActuationFrame) {
        let (kp, kd) = self.bounds.clamp(a.kp, a.kd);
        if kp != a.kp || kd != a.kd {
            self.fail(
                at_ns,
                format!(
                    "{robot} drove with kp {}, kd {}: outside their saturation",
                    a.kp, a.kd
                ),
            );
        }
        if !a.torque.is_finite() || !a.speed.is_finite() {
            self.fail(
                at_ns,
                format!(
                    "{robot} commanded torque {} and speed {}",
                    a.torque, a.speed
                ),
            );
        }
    }

    fn truth(&mut self, robot: RobotId) -> &mut JournalTruth {
        &mut self.journals[robot.index()]
    }

    /// Robot `robot`'s journal took the whole appends `appended`.
    pub fn appended(&mut self, at_ns: u64, robot: RobotId, appended: Vec<Vec<u8>>) {
        let mut reused = Vec::new();
        let t = self.truth(robot);
        for bytes in appended {
            let found = scan(&bytes, robot_mind::persist::MAX_ENTRY, |_| true);
            for f in found.records {
                let Ok(e) =
                    postcard::from_bytes::<robot_mind::persist::JournalEntry>(&bytes[f.payload])
                else {
                    continue;
                };
                if e.seq <= t.max_assigned {
                    reused.push(e.seq);
                }
                t.max_assigned = t.max_assigned.max(e.seq);
                t.written.insert(e.seq, e.change);
            }
        }
        for seq in reused {
            self.fail(
                at_ns,
                format!("{robot} used journal sequence number {seq} twice"),
            );
        }
    }

    /// Robot `robot` was killed in the middle of an append: numbers below `next_seq` were
    /// handed out, though their records never reached the file whole.
    pub fn torn(&mut self, robot: RobotId, next_seq: u64) {
        let t = self.truth(robot);
        t.max_assigned = t.max_assigned.max(next_seq.saturating_sub(1));
    }

    /// Robot `robot`'s file `file` is about to be damaged; `store` holds the files before the
    /// damage.
    pub fn damaging(&mut self, robot: RobotId, store: &MemStore, file: &'static str) {
        let t = self.truth(robot);
        if let Some(bytes) = store.file(file) {
            t.before_damage
                .entry(file)
                .or_insert_with(|| bytes.to_vec());
        }
    }

    /// What robot `robot` must restore from `store` (its files as they are, damage included):
    /// every record written that has an intact copy, a snapshot's or the journal's.
    fn expected(&mut self, robot: RobotId, store: &MemStore) -> (ConceptualMemory, BTreeSet<u64>) {
        let t = self.truth(robot).clone();
        let damaged_snapshots = t.damaged_snapshots(store);
        let damaged = t.damaged(store);
        let intact = |name: &'static str| {
            if damaged_snapshots.contains(name) {
                return None;
            }
            store.file(name).and_then(snapshot_contents)
        };
        let base = intact(SNAPSHOT).or_else(|| intact(PREVIOUS_SNAPSHOT));
        let base_seq = base.as_ref().map_or(0, |(s, _)| *s);
        let in_journal: BTreeSet<u64> = match t.journal_before() {
            Some(before) => before,
            None => journal_records(store.file(JOURNAL).unwrap_or_default())
                .0
                .iter()
                .map(|(_, e)| e.seq)
                .collect(),
        };
        let recovered: BTreeSet<u64> = t
            .written
            .keys()
            .copied()
            .filter(|s| *s <= base_seq || (in_journal.contains(s) && !damaged.contains(s)))
            .collect();
        let mut memory = ConceptualMemory::void();
        for s in &recovered {
            if let Some(change) = t.written.get(s) {
                memory.apply(change);
            }
        }
        (memory, recovered)
    }

    /// Whether the journal of `store` holds every record written after the previous snapshot,
    /// as it must for a damaged newest snapshot to cost nothing.
    fn journal_keeps_enough(&mut self, at_ns: u64, robot: RobotId, store: &MemStore) {
        let t = self.truth(robot).clone();
        if !t.before_damage.is_empty() {
            return;
        }
        let prev = store
            .file(PREVIOUS_SNAPSHOT)
            .and_then(snapshot_contents)
            .map_or(0, |(s, _)| s);
        let held: BTreeSet<u64> = journal_records(store.file(JOURNAL).unwrap_or_default())
            .0
            .iter()
            .map(|(_, e)| e.seq)
            .collect();
        if let Some(missing) = t.written.keys().find(|s| **s > prev && !held.contains(s)) {
            let current = store
                .file(SNAPSHOT)
                .and_then(snapshot_contents)
                .map(|(s, _)| s);
            let what = format!(
                "{robot}'s journal lacks record {missing}, written after its previous snapshot (at {prev}; newest at {current:?}; journal holds {:?}; written {:?})",
                held.iter().take(8).collect::<Vec<_>>(),
                t.written.keys().take(8).collect::<Vec<_>>()
            );
            self.fail(at_ns, what);
        }
    }

    /// Robot `robot` restored `restored` from `store` (its files before it opened them).
    pub fn restored(&mut self, at_ns: u64, robot: RobotId, store: &MemStore, restored: &Restored) {
        self.journal_keeps_enough(at_ns, robot, store);
        let (memory, recovered) = self.expected(robot, store);
        if restored.memory != memory {
            let t = self.truth(robot);
            let what = format!(
                "{robot} restored a memory other than its intact records give ({} written, {} recoverable, damaged {:?} and {:?})",
                t.written.len(),
                recovered.len(),
                t.damaged(store),
                t.damaged_snapshots(store)
            );
            self.fail(at_ns, what);
        }
        let t = self.truth(robot);
        let max = t.max_assigned;
        if restored.next_seq <= max {
            self.fail(
                at_ns,
                format!(
                    "{robot} would number its next record {} though {max} was used",
                    restored.next_seq
                ),
            );
        }
        let t = self.truth(robot);
        t.written.retain(|s, _| recovered.contains(s));
        t.before_damage.clear();
    }

    /// The rounds robot `robot` applied.
    pub fn applied_rounds(&self, robot: RobotId) -> &BTreeMap<u64, AppliedRound> {
        &self.applied[robot.index()]
    }

    /// Records that a liveness check failed.
    pub fn stuck(&mut self, at_ns: u64, what: String) {
        self.fail(at_ns, what);
    }
}
