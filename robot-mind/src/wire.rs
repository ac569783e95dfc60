//! Between the brain's messages and their shared-memory layouts. Messages coming in are checked
//! on the way: an unknown robot id, a value that is not finite or a code that means nothing is
//! refused with its reason, never taken.

use formation::{
    CallVerdict, Contribution, Epoch, FoldError, GroupGains, Pose2, RelayFold, RobotId, Roster,
    RoundOutcome,
};
use ipc_types::messages::{
    ActuationFrame, CallDecision, ContributionEntry, GroupBroadcast, MAX_NEIGHBOURS,
    PROTOCOL_VERSION, ROBOT_SLOTS, RelayFrame, Role, RoundReport, SensorFrame, flag, is_set,
};

use crate::brain::{Answer, BroadcastKind, BroadcastMsg, MemberRole, Rejected, RelayMsg};
use crate::mind::{HomeOutcome, Neighbour, Sensation};

/// Why a message was refused before it reached the brain.
pub type WireResult<T> = Result<T, Rejected>;

/// What the robot perceives of a sensor frame.
pub fn sensation_of(frame: &SensorFrame) -> Sensation {
    let count = usize::from(frame.neighbour_count).min(MAX_NEIGHBOURS);
    Sensation {
        time: frame.sim_time,
        pose: Pose2 {
            x: frame.x,
            y: frame.y,
            theta: frame.theta,
        },
        omega: frame.omega,
        light_left: frame.light_left,
        light_right: frame.light_right,
        energy: frame.energy,
        bump: is_set(frame.bump),
        call: (frame.call != 0).then_some(frame.call),
        outcome: (frame.outcome_call != 0).then_some(HomeOutcome {
            call: frame.outcome_call,
            fed: is_set(frame.outcome_fed),
        }),
        neighbours: frame.neighbours[..count]
            .iter()
            .filter_map(|n| {
                Some(Neighbour {
                    robot: RobotId::new(n.robot_id).ok()?,
                    dx: n.dx,
                    dy: n.dy,
                    theta: n.theta,
                })
            })
            .collect(),
    }
}

/// The wire role of a member role.
pub fn role_code(role: MemberRole) -> Role {
    match role {
        MemberRole::Solo => Role::Solo,
        MemberRole::Follower => Role::Follower,
        MemberRole::Pivot => Role::Pivot,
    }
}

/// The actuation frame of robot `id`'s answer.
pub fn actuation_frame(id: RobotId, a: &Answer) -> ActuationFrame {
    let r = &a.report;
    ActuationFrame {
        protocol: PROTOCOL_VERSION,
        robot_id: id.get(),
        activity: r.activity as u8,
        role: role_code(a.role) as u8,
        hungry: flag(r.hungry),
        has_p_sl: flag(r.p_sl.is_some()),
        has_p_rsp: flag(r.p_rsp.is_some()),
        group_respond: flag(a.verdict.is_some_and(|v| v.respond)),
        _reserved: [0; 6],
        answering_call: a.actuation.answering_call.unwrap_or(0),
        place_ix: r.place.ix,
        place_iy: r.place.iy,
        place_visits: a.place_visits,
        learned: a.learned.len() as u32,
        group_call: a.verdict.map_or(0, |v| v.call),
        tick: a.tick,
        epoch: if a.role == MemberRole::Solo {
            0
        } else {
            a.epoch.to_wire()
        },
        round: a.round,
        torque: a.actuation.torque,
        speed: a.actuation.speed,
        kp: r.gains.kp,
        kd: r.gains.kd,
        own_kp: a.own_gains.kp,
        own_kd: a.own_gains.kd,
        p_exp_light: a.p_exp_light,
        p_exp_call: a.p_exp_call,
        p_sl: r.p_sl.unwrap_or(0.0),
        p_rsp: r.p_rsp.unwrap_or(0.0),
        group_p_rsp: a.verdict.map_or(0.0, |v| v.p_rsp),
        sent_ns: 0,
    }
}

fn entry(c: &Contribution) -> ContributionEntry {
    ContributionEntry {
        robot_id: c.robot.get(),
        hungry: flag(c.hungry),
        _reserved: [0; 5],
        kp: c.kp,
        kd: c.kd,
        mood: c.mood,
        p_exp_call_dl: c.p_exp_call_dl,
        light: c.light,
        slot_error: c.slot_error,
        stamp_ns: c.stamp_ns,
    }
}

fn entries(fold: &RelayFold) -> ([ContributionEntry; ROBOT_SLOTS], u16) {
    let mut out = [ContributionEntry::default(); ROBOT_SLOTS];
    for (slot, c) in out.iter_mut().zip(fold.contributions()) {
        *slot = entry(c);
    }
    (out, fold.len().min(ROBOT_SLOTS) as u16)
}

/// A robot id of a swarm of `robots`.
fn robot(id: u16, robots: u16) -> WireResult<RobotId> {
    if id > robots {
        return Err(Rejected::UnknownRobot(id));
    }
    RobotId::new(id).map_err(|_| Rejected::UnknownRobot(id))
}

fn epoch(wire: u64, robots: u16) -> WireResult<Epoch> {
    let e = Epoch::from_wire(wire).ok_or(Rejected::BadEpoch(wire))?;
    robot(e.pivot.get(), robots)?;
    Ok(e)
}

fn fold_of(entries: &[ContributionEntry], count: u16, robots: u16) -> WireResult<RelayFold> {
    let mut fold = RelayFold::new();
    for e in entries.iter().take(usize::from(count).min(ROBOT_SLOTS)) {
        fold.add(Contribution {
            robot: robot(e.robot_id, robots)?,
            kp: e.kp,
            kd: e.kd,
            mood: e.mood,
            p_exp_call_dl: e.p_exp_call_dl,
            light: e.light,
            hungry: is_set(e.hungry),
            slot_error: e.slot_error,
            stamp_ns: e.stamp_ns,
        })?;
    }
    Ok(fold)
}

/// The shared-memory layout of a relay.
pub fn relay_frame(m: &RelayMsg) -> RelayFrame {
    let (contributions, count) = entries(&m.fold);
    RelayFrame {
        protocol: PROTOCOL_VERSION,
        from: m.from.get(),
        to: m.to.get(),
        count,
        epoch: m.epoch.to_wire(),
        round: m.round,
        tick: m.tick,
        contributions,
    }
}

/// A relay as the brain takes it, checked, in a swarm of `robots`.
pub fn relay_msg(f: &RelayFrame, robots: u16) -> WireResult<RelayMsg> {
    if f.protocol != PROTOCOL_VERSION {
        return Err(Rejected::Protocol(f.protocol));
    }
    Ok(RelayMsg {
        epoch: epoch(f.epoch, robots)?,
        round: f.round,
        tick: f.tick,
        from: robot(f.from, robots)?,
        to: robot(f.to, robots)?,
        fold: fold_of(&f.contributions, f.count, robots)?,
    })
}

/// The shared-memory layout of a broadcast.
pub fn broadcast_frame(m: &BroadcastMsg) -> GroupBroadcast {
    let (contributions, count) = entries(&m.fold);
    let mut roster = [0u16; ROBOT_SLOTS];
    for (slot, id) in roster.iter_mut().zip(m.outcome.next.order()) {
        *slot = id.get();
    }
    let mut succession = [0u16; ROBOT_SLOTS];
    for (slot, id) in succession.iter_mut().zip(&m.outcome.succession) {
        *slot = id.get();
    }
    let (decision, call, p_rsp) = match m.outcome.verdict {
        Some(v) if v.respond => (CallDecision::Respond, v.call, v.p_rsp),
        Some(v) => (CallDecision::Decline, v.call, v.p_rsp),
        None => (CallDecision::None, 0, 0.0),
    };
    GroupBroadcast {
        protocol: PROTOCOL_VERSION,
        pivot: m.pivot.get(),
        lead: m.outcome.next.pivot().get(),
        roster_len: m.outcome.next.len().min(ROBOT_SLOTS) as u16,
        count,
        succession_len: m.outcome.succession.len().min(ROBOT_SLOTS) as u16,
        _reserved: [0; 2],
        kind: match m.kind {
            BroadcastKind::Round => 0,
            BroadcastKind::Roster => 1,
        },
        decision: decision as u8,
        call,
        decided_call: m.outcome.decided_call,
        epoch: m.epoch.to_wire(),
        next_epoch: m.outcome.next.epoch().to_wire(),
        round: m.round,
        tick: m.tick,
        kp_g: m.outcome.gains.kp,
        kd_g: m.outcome.gains.kd,
        p_rsp,
        lead_x: m.lead_pose.x,
        lead_y: m.lead_pose.y,
        lead_theta: m.lead_pose.theta,
        lead_speed: m.lead_speed,
        lead_omega: m.lead_omega,
        worst_slot_error: m.outcome.worst_slot_error,
        sent_ns: m.sent_ns,
        roster,
        succession,
        contributions,
    }
}

fn finite(pivot: RobotId, field: &'static str, value: f64) -> WireResult<f64> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(Rejected::Malformed(FoldError::NonFinite {
            robot: pivot,
            field,
            value,
        }))
    }
}

/// A broadcast as the brain takes it, checked, in a swarm of `robots`.
pub fn broadcast_msg(f: &GroupBroadcast, robots: u16) -> WireResult<BroadcastMsg> {
    if f.protocol != PROTOCOL_VERSION {
        return Err(Rejected::Protocol(f.protocol));
    }
    let pivot = robot(f.pivot, robots)?;
    let next_epoch = epoch(f.next_epoch, robots)?;
    let mut members = formation::MemberSet::EMPTY;
    for &id in f
        .roster
        .iter()
        .take(usize::from(f.roster_len).min(ROBOT_SLOTS))
    {
        members.insert(robot(id, robots)?);
    }
    let next = Roster::new(next_epoch, members)
        .map_err(|_| Rejected::UnknownRobot(next_epoch.pivot.get()))?;
    let succession = f
        .succession
        .iter()
        .take(usize::from(f.succession_len).min(ROBOT_SLOTS))
        .map(|&id| robot(id, robots))
        .collect::<WireResult<Vec<_>>>()?;
    let verdict = match CallDecision::from_u8(f.decision) {
        Some(CallDecision::Respond) | Some(CallDecision::Decline) => Some(CallVerdict {
            call: f.call,
            p_rsp: finite(pivot, "p_rsp", f.p_rsp)?,
            respond: f.decision == CallDecision::Respond as u8,
        }),
        Some(CallDecision::None) => None,
        None => {
            return Err(Rejected::BadCode {
                field: "decision",
                value: f.decision,
            });
        }
    };
    let gains = GroupGains {
        kp: finite(pivot, "kp_g", f.kp_g)?,
        kd: finite(pivot, "kd_g", f.kd_g)?,
    };
    let kind = match f.kind {
        0 => BroadcastKind::Round,
        1 => BroadcastKind::Roster,
        value => {
            return Err(Rejected::BadCode {
                field: "kind",
                value,
            });
        }
    };
    Ok(BroadcastMsg {
        kind,
        epoch: epoch(f.epoch, robots)?,
        round: f.round,
        tick: f.tick,
        pivot,
        outcome: RoundOutcome {
            gains,
            verdict,
            decided_call: f.decided_call,
            next,
            succession,
            worst_slot_error: finite(pivot, "worst_slot_error", f.worst_slot_error)?,
        },
        fold: fold_of(&f.contributions, f.count, robots)?,
        lead_pose: Pose2 {
            x: finite(pivot, "lead_x", f.lead_x)?,
            y: finite(pivot, "lead_y", f.lead_y)?,
            theta: finite(pivot, "lead_theta", f.lead_theta)?,
        },
        lead_speed: finite(pivot, "lead_speed", f.lead_speed)?,
        lead_omega: finite(pivot, "lead_omega", f.lead_omega)?,
        sent_ns: f.sent_ns,
    })
}

/// Stamps the sender's own hop in `frame` with the moment of its send, `sent_ns`: the brain
/// stamped it when it began the round. The sender's contribution is the last one; a frame
/// whose last contribution is another robot's is left as it is.
pub fn stamp_own_hop(frame: &mut RelayFrame, sender: RobotId, sent_ns: u64) {
    let last = usize::from(frame.count).checked_sub(1);
    if let Some(c) = last.and_then(|i| frame.contributions.get_mut(i))
        && c.robot_id == sender.get()
    {
        c.stamp_ns = sent_ns;
    }
}

/// Member `id`'s report of a round it applied at `received_ns`, in a roster of `members`.
pub fn round_report(
    id: RobotId,
    role: MemberRole,
    m: &BroadcastMsg,
    received_ns: u64,
    members: u16,
) -> RoundReport {
    let contributions = m.fold.contributions();
    let own = contributions.iter().position(|c| c.robot == id);
    RoundReport {
        protocol: PROTOCOL_VERSION,
        robot_id: id.get(),
        role: role_code(role) as u8,
        hops: m.fold.len() as u16,
        members,
        _reserved: [0; 5],
        epoch: m.epoch.to_wire(),
        round: m.round,
        tick: m.tick,
        first_ns: m
            .fold
            .contributions()
            .iter()
            .map(|c| c.stamp_ns)
            .min()
            .unwrap_or(0),
        broadcast_ns: m.sent_ns,
        received_ns,
        position: own.map_or(u16::MAX, |i| i as u16),
        sent_ns: own.map_or(0, |i| contributions[i].stamp_ns),
        frame_ns: 0,
    }
}

#[cfg(test)]
mod tests {
    use formation::{LeadElection, RoundInputs, close_round};
    use swarm_config::SwarmConfig;

    use super::*;

    fn id(n: u16) -> RobotId {
        RobotId::new(n).unwrap()
    }

    fn contribution(n: u16) -> Contribution {
        Contribution {
            robot: id(n),
            kp: 2.5 + f64::from(n) * 0.1,
            kd: 0.5,
            mood: 0.25 * f64::from(n),
            p_exp_call_dl: 0.05,
            light: 0.1,
            hungry: n == 2,
            slot_error: 0.01,
            stamp_ns: 1000 + u64::from(n),
        }
    }

    fn relay() -> RelayMsg {
        let mut fold = RelayFold::new();
        fold.add(contribution(1)).unwrap();
        fold.add(contribution(2)).unwrap();
        RelayMsg {
            epoch: Epoch {
                number: 3,
                pivot: id(3),
            },
            round: 7,
            tick: 35,
            from: id(2),
            to: id(3),
            fold,
        }
    }

    fn broadcast() -> BroadcastMsg {
        let config = SwarmConfig::default();
        let m = relay();
        let mut fold = m.fold.clone();
        fold.add(contribution(3)).unwrap();
        let roster = Roster::new(m.epoch, RobotId::all(3).collect()).unwrap();
        let outcome = close_round(
            &config.formation,
            &config.decision,
            &mut LeadElection::new(id(3)),
            &RoundInputs {
                roster: &roster,
                fold: &fold,
                members: roster.members(),
                now: 1.0,
                open_call: Some(2),
                decided_call: 1,
                highest_epoch: 0,
            },
        )
        .unwrap();
        BroadcastMsg {
            kind: BroadcastKind::Round,
            epoch: m.epoch,
            round: 7,
            tick: 35,
            pivot: id(3),
            outcome,
            fold,
            lead_pose: Pose2 {
                x: 1.0,
                y: 2.0,
                theta: 0.5,
            },
            lead_speed: 0.2,
            lead_omega: -0.1,
            sent_ns: 5000,
        }
    }

    #[test]
    fn relays_and_broadcasts_survive_the_wire_exactly() {
        let r = relay();
        assert_eq!(relay_msg(&relay_frame(&r), 3).unwrap(), r);
        let b = broadcast();
        assert!(b.outcome.verdict.is_some(), "a call was decided");
        assert_eq!(broadcast_msg(&broadcast_frame(&b), 3).unwrap(), b);
    }

    #[test]
    fn an_unknown_robot_is_refused() {
        let mut f = relay_frame(&relay());
        f.contributions[1].robot_id = 99;
        assert_eq!(relay_msg(&f, 3), Err(Rejected::UnknownRobot(99)));
        let mut f = relay_frame(&relay());
        f.from = 4;
        assert_eq!(relay_msg(&f, 3), Err(Rejected::UnknownRobot(4)));
        let mut b = broadcast_frame(&broadcast());
        b.roster[0] = 0;
        assert_eq!(broadcast_msg(&b, 3), Err(Rejected::UnknownRobot(0)));
    }

    #[test]
    fn non_finite_values_are_refused() {
        let mut f = relay_frame(&relay());
        f.contributions[0].kp = f64::NAN;
        assert!(matches!(
            relay_msg(&f, 3),
            Err(Rejected::Malformed(FoldError::NonFinite {
                field: "kp",
                ..
            }))
        ));
        let mut b = broadcast_frame(&broadcast());
        b.kd_g = f64::INFINITY;
        assert!(matches!(
            broadcast_msg(&b, 3),
            Err(Rejected::Malformed(FoldError::NonFinite {
                field: "kd_g",
                ..
            }))
        ));
    }

    #[test]
    fn only_the_senders_own_hop_is_restamped() {
        let mut f = relay_frame(&relay());
        stamp_own_hop(&mut f, RobotId::new(2).unwrap(), 7777);
        assert_eq!(
            (f.contributions[0].stamp_ns, f.contributions[1].stamp_ns),
            (1001, 7777)
        );
        stamp_own_hop(&mut f, RobotId::new(1).unwrap(), 8888);
        assert_eq!(
            f.contributions[0].stamp_ns, 1001,
            "robot 1's hop is not the last"
        );
        assert_eq!(f.contributions[1].stamp_ns, 7777);
    }

    #[test]
    fn a_report_spans_first_send_to_receipt() {
        let b = broadcast();
        let r = round_report(RobotId::new(1).unwrap(), MemberRole::Follower, &b, 9000, 3);
        assert_eq!(
            (r.first_ns, r.broadcast_ns, r.received_ns, r.hops),
            (1001, 5000, 9000, 3)
        );
        assert_eq!((r.position, r.sent_ns), (0, 1001));
        let second = round_report(RobotId::new(2).unwrap(), MemberRole::Follower, &b, 9100, 3);
        assert_eq!((second.position, second.sent_ns), (1, 1002));
        let stranger = round_report(RobotId::new(9).unwrap(), MemberRole::Follower, &b, 9100, 3);
        assert_eq!(stranger.position, u16::MAX, "not in the fold");
    }
}
