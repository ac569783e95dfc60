//! What a recording says about the formation: who led, who followed, how far each follower
//! was from its slot, and the gains of the paper's Figures 3 and 4 as the robots learned them.

use std::collections::BTreeMap;

use formation::{Epoch, Pose2, slot_error, slot_offset};
use world_engine::recording::{ActuationRecord, Record, TickRecord};

/// Role codes in actuation records (ipc-types' `Role`).
const ROLE_FOLLOWER: u8 = 1;
const ROLE_PIVOT: u8 = 2;
/// Activity code of a follower holding its slot (robot-proc's `Activity::Follow`).
const FOLLOWING: u8 = 4;

/// The ticks of a recording.
pub fn ticks(records: &[Record]) -> impl Iterator<Item = &TickRecord> {
    records.iter().filter_map(|r| match r {
        Record::Tick(t) => Some(t),
        _ => None,
    })
}

/// A follower's distance from its slot on one tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SlotSample {
    /// The tick.
    pub tick: u64,
    /// Simulated time.
    pub time: f64,
    /// The follower.
    pub robot: u16,
    /// The pivot it followed.
    pub pivot: u16,
    /// Its distance from its slot, metres.
    pub error: f64,
}

/// Every follower's slot error on every tick it was holding its slot (not answering a call,
/// not escaping), for a formation of `spacing`.
///
/// The roster of a tick is read from its actuations: the members that share the pivot's
/// epoch, followers in ascending id (the slot order).
pub fn slot_errors(records: &[Record], spacing: f64) -> Vec<SlotSample> {
    let mut out = Vec::new();
    for t in ticks(records) {
        let Some(pivot) = t.actuations.iter().find(|a| a.role == ROLE_PIVOT) else {
            continue;
        };
        let Some(lead) = t.frames.iter().find(|f| f.robot == pivot.robot) else {
            continue;
        };
        let lead_pose = Pose2 {
            x: lead.x,
            y: lead.y,
            theta: lead.theta,
        };
        let mut followers: Vec<&ActuationRecord> = t
            .actuations
            .iter()
            .filter(|a| a.role == ROLE_FOLLOWER && a.epoch == pivot.epoch)
            .collect();
        followers.sort_by_key(|a| a.robot);
        for (slot, a) in followers.iter().enumerate() {
            if a.activity != FOLLOWING {
                continue;
            }
            let Some(f) = t.frames.iter().find(|f| f.robot == a.robot) else {
                continue;
            };
            let e = slot_error(
                &lead_pose,
                nalgebra::Vector2::new(f.x, f.y),
                slot_offset(slot, spacing),
            );
            out.push(SlotSample {
                tick: t.tick,
                time: t.time,
                robot: a.robot,
                pivot: pivot.robot,
                error: e.distance(),
            });
        }
    }
    out
}

/// Each epoch of a recording, in order, with the tick it was first seen at.
pub fn epochs(records: &[Record]) -> Vec<(u64, Epoch)> {
    let mut out: Vec<(u64, Epoch)> = Vec::new();
    for t in ticks(records) {
        for a in &t.actuations {
            let Some(e) = Epoch::from_wire(a.epoch) else {
                continue;
            };
            if out.iter().all(|(_, known)| *known != e) {
                out.push((t.tick, e));
            }
        }
    }
    out.sort_by_key(|&(tick, e)| (tick, e));
    out
}

/// The robot that led for the most ticks.
pub fn main_lead(records: &[Record]) -> Option<u16> {
    let mut ticks_led: BTreeMap<u16, u64> = BTreeMap::new();
    for t in ticks(records) {
        for a in t.actuations.iter().filter(|a| a.role == ROLE_PIVOT) {
            *ticks_led.entry(a.robot).or_default() += 1;
        }
    }
    ticks_led
        .into_iter()
        .max_by_key(|&(id, n)| (n, std::cmp::Reverse(id)))
        .map(|(id, _)| id)
}
