//! Lead election: the most light leads, with hysteresis so the lead does not flap.

use serde::{Deserialize, Serialize};
use swarm_config::FormationParams;

use crate::RobotId;

/// The robot with the most light; ties go to the lowest id. Non-finite readings never win.
pub fn strongest(readings: impl IntoIterator<Item = (RobotId, f64)>) -> Option<(RobotId, f64)> {
    readings
        .into_iter()
        .filter(|(_, light)| light.is_finite())
        .fold(None, |best, (id, light)| match best {
            Some((bid, bl)) if bl > light || (bl == light && bid < id) => Some((bid, bl)),
            _ => Some((id, light)),
        })
}

/// A robot that has out-shone the lead, and since when.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Challenge {
    /// The challenger.
    pub robot: RobotId,
    /// Time it first exceeded the lead by the margin, seconds.
    pub since: f64,
}

/// Who leads, and who is challenging (docs/MODEL.md §6).
///
/// A challenger takes the lead only after its light has exceeded the lead's by `lead_margin`
/// for `lead_dwell` seconds without a break. The lead that is absent from the readings
/// (gone from the roster) is replaced at once by the strongest present robot.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LeadElection {
    lead: RobotId,
    challenge: Option<Challenge>,
}

impl LeadElection {
    /// An election in which `lead` leads.
    pub fn new(lead: RobotId) -> Self {
        Self {
            lead,
            challenge: None,
        }
    }

    /// The current lead.
    pub fn lead(&self) -> RobotId {
        self.lead
    }

    /// The running challenge, if any.
    pub fn challenge(&self) -> Option<Challenge> {
        self.challenge
    }

    /// Takes the readings of `now` (seconds); returns the new lead when the lead changes.
    pub fn observe(
        &mut self,
        params: &FormationParams,
        now: f64,
        readings: &[(RobotId, f64)],
    ) -> Option<RobotId> {
        let lead_light = readings
            .iter()
            .find(|(id, _)| *id == self.lead)
            .map(|&(_, l)| l)
            .filter(|l| l.is_finite());
        let Some(lead_light) = lead_light else {
            let (next, _) = strongest(readings.iter().copied())?;
            return self.hand_over(next);
        };
        let challenger = strongest(readings.iter().copied().filter(|(id, _)| *id != self.lead));
        match challenger {
            Some((id, light)) if light > lead_light + params.lead_margin => {
                let since = match self.challenge {
                    Some(c) if c.robot == id => c.since,
                    _ => now,
                };
                self.challenge = Some(Challenge { robot: id, since });
                if now - since >= params.lead_dwell {
                    return self.hand_over(id);
                }
                None
            }
            _ => {
                self.challenge = None;
                None
            }
        }
    }

    fn hand_over(&mut self, next: RobotId) -> Option<RobotId> {
        self.challenge = None;
        if next == self.lead {
            return None;
        }
        self.lead = next;
        Some(next)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn id(n: u16) -> RobotId {
        RobotId::new(n).unwrap()
    }

    fn params(margin: f64, dwell: f64) -> FormationParams {
        FormationParams {
            lead_margin: margin,
            lead_dwell: dwell,
            ..swarm_config::SwarmConfig::default().formation
        }
    }

    #[test]
    fn the_most_light_wins_and_ties_go_to_the_lowest_id() {
        assert_eq!(
            strongest([(id(1), 0.2), (id(2), 0.5), (id(3), 0.4)]),
            Some((id(2), 0.5))
        );
        assert_eq!(
            strongest([(id(3), 0.5), (id(2), 0.5), (id(4), 0.1)]),
            Some((id(2), 0.5))
        );
        assert_eq!(
            strongest([(id(1), f64::NAN), (id(2), 0.0)]),
            Some((id(2), 0.0))
        );
        assert_eq!(strongest([]), None);
    }

    #[test]
    fn a_challenger_must_exceed_by_the_margin_for_the_dwell() {
        let p = params(0.05, 2.0);
        let mut e = LeadElection::new(id(3));
        // within the margin: nothing happens
        assert_eq!(e.observe(&p, 0.0, &[(id(1), 0.54), (id(3), 0.5)]), None);
        assert_eq!(e.challenge(), None);
        // beyond the margin: a challenge starts but the dwell has not passed
        assert_eq!(e.observe(&p, 1.0, &[(id(1), 0.6), (id(3), 0.5)]), None);
        assert_eq!(e.observe(&p, 2.9, &[(id(1), 0.6), (id(3), 0.5)]), None);
        assert_eq!(e.lead(), id(3));
        assert_eq!(
            e.observe(&p, 3.0, &[(id(1), 0.6), (id(3), 0.5)]),
            Some(id(1))
        );
        assert_eq!(e.lead(), id(1));
        assert_eq!(e.challenge(), None);
    }

    #[test]
    fn a_break_in_the_challenge_restarts_the_dwell() {
        let p = params(0.05, 2.0);
        let mut e = LeadElection::new(id(3));
        e.observe(&p, 0.0, &[(id(1), 0.6), (id(3), 0.5)]);
        e.observe(&p, 1.5, &[(id(1), 0.5), (id(3), 0.5)]);
        assert_eq!(e.observe(&p, 2.0, &[(id(1), 0.6), (id(3), 0.5)]), None);
        assert_eq!(e.observe(&p, 3.9, &[(id(1), 0.6), (id(3), 0.5)]), None);
        assert_eq!(
            e.observe(&p, 4.0, &[(id(1), 0.6), (id(3), 0.5)]),
            Some(id(1))
        );
    }

    #[test]
    fn an_absent_lead_is_replaced_at_once_by_the_strongest() {
        let p = params(0.05, 2.0);
        let mut e = LeadElection::new(id(3));
        assert_eq!(
            e.observe(&p, 0.0, &[(id(1), 0.1), (id(2), 0.3)]),
            Some(id(2))
        );
    }

    #[test]
    fn no_dwell_hands_over_as_soon_as_the_margin_is_exceeded() {
        let p = params(0.0, 0.0);
        let mut e = LeadElection::new(id(1));
        assert_eq!(
            e.observe(&p, 0.0, &[(id(1), 0.1), (id(2), 0.2)]),
            Some(id(2))
        );
    }
}
