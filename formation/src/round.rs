//! What the pivot makes of a round: the group's gains and decision, who leads next, and in
//! which order the others take over should it fail.

use serde::{Deserialize, Serialize};
use swarm_config::{DecisionParams, FormationParams};

use crate::{GroupGains, LeadElection, MemberSet, RelayFold, RobotId, Roster};

/// The group's answer to one home call (eq. 13).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CallVerdict {
    /// The call.
    pub call: u32,
    /// The group's `P_rsp`.
    pub p_rsp: f64,
    /// Whether the formation goes home.
    pub respond: bool,
}

/// What the pivot knows when it closes a round.
#[derive(Debug, Clone, Copy)]
pub struct RoundInputs<'a> {
    /// The roster the round ran over.
    pub roster: &'a Roster,
    /// Every contribution that reached the pivot, its own included.
    pub fold: &'a RelayFold,
    /// Who belongs to the next roster (the caller decides who joins and who has gone).
    pub members: MemberSet,
    /// Simulated time, seconds (the lead election's dwell is measured in it).
    pub now: f64,
    /// The home call open now, if any.
    pub open_call: Option<u32>,
    /// The last call the group has already decided on (0: none).
    pub decided_call: u32,
    /// The highest epoch number the pivot has heard of: a new epoch is numbered above it.
    pub highest_epoch: u32,
}

/// The result of a round, as the pivot broadcasts it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RoundOutcome {
    /// The group's gains, eq. 14, over the contributors.
    pub gains: GroupGains,
    /// The call decided in this round, if one was.
    pub verdict: Option<CallVerdict>,
    /// The last call the group has decided on, this round's included.
    pub decided_call: u32,
    /// The roster from now on: a new epoch when the lead or the membership changed.
    pub next: Roster,
    /// Who takes the pivot's place if it fails, in order: most light first (ties: lowest id).
    pub succession: Vec<RobotId>,
    /// The worst slot error a follower reported: the lead slows down for it.
    pub worst_slot_error: f64,
}

/// Closes a round at the pivot; `None` when nobody contributed (not even the pivot).
///
/// The lead election sees every contributor's light. A home call is decided once, in the first
/// round in which it is open and a contributor is hungry (a sated formation ignores calls, as a
/// sated robot does).
pub fn close_round(
    formation: &FormationParams,
    decision: &DecisionParams,
    election: &mut LeadElection,
    inputs: &RoundInputs<'_>,
) -> Option<RoundOutcome> {
    let gains = inputs.fold.group_gains()?;
    let sums = inputs.fold.sums();
    let lights: Vec<(RobotId, f64)> = inputs
        .fold
        .contributions()
        .iter()
        .filter(|c| inputs.members.contains(c.robot))
        .map(|c| (c.robot, c.light))
        .collect();
    let current = inputs.roster.pivot();
    let lead = match election.observe(formation, inputs.now, &lights) {
        Some(new_lead) if inputs.members.contains(new_lead) => new_lead,
        _ if inputs.members.contains(current) => current,
        // the pivot leaves the roster: the strongest remaining member takes over
        _ => crate::strongest(lights.iter().copied()).map_or(current, |(id, _)| id),
    };
    if lead != election.lead() {
        *election = LeadElection::new(lead);
    }
    let next = if lead == current && inputs.members == inputs.roster.members() {
        inputs.roster.clone()
    } else {
        let members = {
            let mut m = inputs.members;
            m.insert(lead);
            m
        };
        let epoch = inputs.roster.epoch().next_above(inputs.highest_epoch, lead);
        Roster::new(epoch, members).ok()?
    };

    let mut succession: Vec<(RobotId, f64)> = lights
        .iter()
        .copied()
        .filter(|(id, _)| *id != lead)
        .collect();
    succession.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));

    let mut decided_call = inputs.decided_call;
    let verdict = match inputs.open_call {
        Some(call) if call > inputs.decided_call && sums.any_hungry => {
            let d = inputs
                .fold
                .group_decision(decision.mood_weight, decision.act_threshold)?;
            decided_call = call;
            Some(CallVerdict {
                call,
                p_rsp: d.p_rsp,
                respond: d.respond,
            })
        }
        _ => None,
    };
    Some(RoundOutcome {
        gains,
        verdict,
        decided_call,
        next,
        succession: succession.into_iter().map(|(id, _)| id).collect(),
        worst_slot_error: sums.worst_slot_error,
    })
}

#[cfg(test)]
mod tests {
    use swarm_config::SwarmConfig;

    use super::*;
    use crate::{Contribution, Epoch};

    fn id(n: u16) -> RobotId {
        RobotId::new(n).unwrap()
    }

    fn fold(lights: &[(u16, f64)], hungry: bool) -> RelayFold {
        let mut f = RelayFold::new();
        for &(n, light) in lights {
            f.add(Contribution {
                robot: id(n),
                kp: 2.0 + f64::from(n),
                kd: 1.0,
                mood: 0.9,
                p_exp_call_dl: 0.2,
                light,
                hungry,
                slot_error: 0.1 * f64::from(n),
                stamp_ns: 0,
            })
            .unwrap();
        }
        f
    }

    fn roster(pivot: u16, n: u16) -> Roster {
        Roster::new(
            Epoch {
                number: 1,
                pivot: id(pivot),
            },
            RobotId::all(n).collect(),
        )
        .unwrap()
    }

    fn close(
        election: &mut LeadElection,
        roster: &Roster,
        fold: &RelayFold,
        now: f64,
        open_call: Option<u32>,
        decided_call: u32,
    ) -> RoundOutcome {
        let c = SwarmConfig::default();
        close_round(
            &c.formation,
            &c.decision,
            election,
            &RoundInputs {
                roster,
                fold,
                members: roster.members(),
                now,
                open_call,
                decided_call,
                highest_epoch: 0,
            },
        )
        .unwrap()
    }

    #[test]
    fn a_quiet_round_keeps_the_roster_and_averages_the_gains() {
        let r = roster(3, 3);
        let mut e = LeadElection::new(id(3));
        let f = fold(&[(1, 0.1), (2, 0.1), (3, 0.1)], false);
        let out = close(&mut e, &r, &f, 0.0, None, 0);
        assert_eq!(out.next, r);
        assert_eq!(out.gains, GroupGains { kp: 4.0, kd: 1.0 });
        assert_eq!(out.verdict, None);
        assert!((out.worst_slot_error - 0.3).abs() < 1e-12);
    }

    #[test]
    fn a_brighter_robot_takes_over_after_the_dwell_in_a_new_epoch() {
        let r = roster(3, 3);
        let mut e = LeadElection::new(id(3));
        let f = fold(&[(1, 0.6), (2, 0.1), (3, 0.2)], false);
        let before = close(&mut e, &r, &f, 10.0, None, 0);
        assert_eq!(before.next, r, "the dwell has not passed");
        let after = close(&mut e, &r, &f, 12.0, None, 0);
        assert_eq!(after.next.pivot(), id(1));
        assert_eq!(after.next.epoch().number, 2);
        assert_eq!(after.next.order(), &[id(2), id(3), id(1)]);
        assert_eq!(after.succession, vec![id(3), id(2)]);
        assert_eq!(e.lead(), id(1));
    }

    #[test]
    fn a_call_is_decided_once_and_only_when_someone_is_hungry() {
        let r = roster(3, 3);
        let mut e = LeadElection::new(id(3));
        let sated = fold(&[(1, 0.1), (2, 0.1), (3, 0.1)], false);
        let out = close(&mut e, &r, &sated, 0.0, Some(1), 0);
        assert_eq!((out.verdict, out.decided_call), (None, 0));
        let hungry = fold(&[(1, 0.1), (2, 0.1), (3, 0.1)], true);
        let out = close(&mut e, &r, &hungry, 0.1, Some(1), 0);
        // 0.6 * 0.9 + 0.2 = 0.74
        let v = out.verdict.unwrap();
        assert_eq!(v.call, 1);
        assert!((v.p_rsp - 0.74).abs() < 1e-12 && v.respond);
        assert_eq!(out.decided_call, 1);
        let again = close(&mut e, &r, &hungry, 0.2, Some(1), 1);
        assert_eq!((again.verdict, again.decided_call), (None, 1));
    }

    #[test]
    fn a_departing_pivot_hands_over_to_the_strongest_member() {
        let r = roster(3, 3);
        let mut e = LeadElection::new(id(3));
        let f = fold(&[(1, 0.2), (2, 0.4)], false);
        let members: MemberSet = [id(1), id(2)].into_iter().collect();
        let c = SwarmConfig::default();
        let out = close_round(
            &c.formation,
            &c.decision,
            &mut e,
            &RoundInputs {
                roster: &r,
                fold: &f,
                members,
                now: 0.0,
                open_call: None,
                decided_call: 0,
                highest_epoch: 0,
            },
        )
        .unwrap();
        assert_eq!(out.next.pivot(), id(2));
        assert_eq!(out.next.order(), &[id(1), id(2)]);
        assert_eq!(out.next.epoch().number, 2);
    }

    #[test]
    fn a_new_epoch_comes_after_every_epoch_the_pivot_heard_of() {
        let r = roster(3, 3);
        let f = fold(&[(1, 0.2), (2, 0.4)], false);
        let members: MemberSet = [id(1), id(2)].into_iter().collect();
        let c = SwarmConfig::default();
        let out = close_round(
            &c.formation,
            &c.decision,
            &mut LeadElection::new(id(3)),
            &RoundInputs {
                roster: &r,
                fold: &f,
                members,
                now: 0.0,
                open_call: None,
                decided_call: 0,
                highest_epoch: 41,
            },
        )
        .unwrap();
        assert_eq!(out.next.epoch().number, 42);
    }

    #[test]
    fn nobody_contributing_closes_no_round() {
        let r = roster(3, 3);
        let c = SwarmConfig::default();
        let out = close_round(
            &c.formation,
            &c.decision,
            &mut LeadElection::new(id(3)),
            &RoundInputs {
                roster: &r,
                fold: &RelayFold::new(),
                members: r.members(),
                now: 0.0,
                open_call: None,
                decided_call: 0,
                highest_epoch: 0,
            },
        );
        assert_eq!(out, None);
    }
}
