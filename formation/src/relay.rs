//! The gain relay: each hop adds its contribution; the pivot turns the sum into the group's
//! gains (eq. 14) and decision (eq. 13).

use serde::{Deserialize, Serialize};

use crate::{MemberSet, RobotId};

/// What one robot adds to a decision round.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Contribution {
    /// Who contributes.
    pub robot: RobotId,
    /// Its proportional gain at its current place (eq. 9a).
    pub kp: f64,
    /// Its derivative gain at its current place (eq. 9b).
    pub kd: f64,
    /// A fresh mood, `U(0,1)`.
    pub mood: f64,
    /// `p_exp_call_i * dL`.
    pub p_exp_call_dl: f64,
    /// Its light reading (the lead election's input).
    pub light: f64,
    /// Whether it is hungry (a hungry member lets a home call reach the group's decision).
    pub hungry: bool,
    /// A follower's distance from its slot (0 for the pivot): the lead slows down for it.
    pub slot_error: f64,
    /// When it added its contribution, CLOCK_MONOTONIC nanoseconds.
    pub stamp_ns: u64,
}

/// Why a contribution was not taken into the fold.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FoldError {
    /// The robot has already contributed to this round.
    #[error("{0} has already contributed to this round")]
    Duplicate(RobotId),
    /// A value is NaN or infinite.
    #[error("{robot} contributed a non-finite {field} ({value})")]
    NonFinite {
        /// Who sent it.
        robot: RobotId,
        /// Which value.
        field: &'static str,
        /// The value.
        value: f64,
    },
    /// A value outside the bounds the robots' innate gains set.
    #[error("{robot} sent {field} = {value}, outside [{lo}, {hi}]")]
    OutOfBounds {
        /// Who sent it.
        robot: RobotId,
        /// Which value.
        field: &'static str,
        /// The value.
        value: f64,
        /// The least it may be.
        lo: f64,
        /// The most it may be.
        hi: f64,
    },
    /// A value outside the range it can have.
    #[error("{robot} contributed {field} = {value}, outside {range}")]
    OutOfRange {
        /// Who sent it.
        robot: RobotId,
        /// Which value.
        field: &'static str,
        /// The value.
        value: f64,
        /// The range it must lie in.
        range: &'static str,
    },
}

impl Contribution {
    /// Checks that every value is one a robot can have.
    pub fn check(&self) -> Result<(), FoldError> {
        for (field, value) in [
            ("kp", self.kp),
            ("kd", self.kd),
            ("mood", self.mood),
            ("p_exp_call_dl", self.p_exp_call_dl),
            ("light", self.light),
            ("slot_error", self.slot_error),
        ] {
            if !value.is_finite() {
                return Err(FoldError::NonFinite {
                    robot: self.robot,
                    field,
                    value,
                });
            }
        }
        if !(0.0..=1.0).contains(&self.mood) {
            return Err(FoldError::OutOfRange {
                robot: self.robot,
                field: "mood",
                value: self.mood,
                range: "[0, 1]",
            });
        }
        for (field, value) in [
            ("kp", self.kp),
            ("kd", self.kd),
            ("slot_error", self.slot_error),
        ] {
            if value < 0.0 {
                return Err(FoldError::OutOfRange {
                    robot: self.robot,
                    field,
                    value,
                    range: "[0, inf)",
                });
            }
        }
        Ok(())
    }
}

/// What a robot's contribution and the group's gains may hold: the saturation of the innate
/// gains bounds every learned gain, and so every mean of them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bounds {
    /// `kp0 ..= kps`.
    pub kp: (f64, f64),
    /// `kd0 ..= kds`.
    pub kd: (f64, f64),
}

/// Largest distance from its slot a follower can report, metres: far beyond any arena.
pub const MAX_SLOT_ERROR: f64 = 1e4;

impl Bounds {
    /// The bounds of robots with innate gains `gains`.
    pub fn of(gains: &swarm_config::GainParams) -> Self {
        Self {
            kp: (gains.kp0, gains.kps),
            kd: (gains.kd0, gains.kds),
        }
    }

    fn within(
        robot: RobotId,
        field: &'static str,
        value: f64,
        (lo, hi): (f64, f64),
    ) -> Result<(), FoldError> {
        if (lo..=hi).contains(&value) {
            Ok(())
        } else {
            Err(FoldError::OutOfBounds {
                robot,
                field,
                value,
                lo,
                hi,
            })
        }
    }

    /// Checks a contribution against the bounds, beyond [`Contribution::check`].
    pub fn check(&self, c: &Contribution) -> Result<(), FoldError> {
        c.check()?;
        Self::within(c.robot, "kp", c.kp, self.kp)?;
        Self::within(c.robot, "kd", c.kd, self.kd)?;
        Self::within(c.robot, "p_exp_call_dl", c.p_exp_call_dl, (0.0, f64::MAX))?;
        Self::within(c.robot, "slot_error", c.slot_error, (0.0, MAX_SLOT_ERROR))
    }

    /// Checks group gains said to come from robot `pivot`.
    pub fn check_gains(&self, pivot: RobotId, g: GroupGains) -> Result<(), FoldError> {
        Self::within(pivot, "kp_g", g.kp, self.kp)?;
        Self::within(pivot, "kd_g", g.kd, self.kd)
    }

    /// The gains `g` held within the bounds (a memory learned under other bounds).
    pub fn clamp(&self, kp: f64, kd: f64) -> (f64, f64) {
        (
            kp.max(self.kp.0).min(self.kp.1),
            kd.max(self.kd.0).min(self.kd.1),
        )
    }
}

/// Sums over the contributors of a round.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct PartialSums {
    /// Number of contributors.
    pub count: usize,
    /// Sum of `kp_i`.
    pub kp: f64,
    /// Sum of `kd_i`.
    pub kd: f64,
    /// Sum of `m_i`.
    pub mood: f64,
    /// Sum of `p_exp_call_i * dL`.
    pub p_exp_call_dl: f64,
    /// Whether any contributor is hungry.
    pub any_hungry: bool,
    /// The largest slot error of any contributor.
    pub worst_slot_error: f64,
}

/// The group's gains, eq. 14.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GroupGains {
    /// `kp_g`.
    pub kp: f64,
    /// `kd_g`.
    pub kd: f64,
}

/// The group's answer to a home call, eq. 13.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GroupDecision {
    /// `P_rsp` of the group, clamped to `[0, 1]`.
    pub p_rsp: f64,
    /// Whether the whole formation returns home (`p_rsp > threshold`).
    pub respond: bool,
}

/// The state a relay carries from hop to hop: the contributions so far.
///
/// The paper's Robot2 "sends both the gains" on: the fold keeps each contribution, not only a
/// running sum. Sums are formed in ascending id order, so the group's result is the same to the
/// last bit whatever order the chain took (floating-point addition is not associative).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct RelayFold {
    contributions: Vec<Contribution>,
}

impl RelayFold {
    /// A fold nobody has contributed to yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds one hop's contribution.
    pub fn add(&mut self, contribution: Contribution) -> Result<(), FoldError> {
        contribution.check()?;
        match self
            .contributions
            .binary_search_by_key(&contribution.robot, |c| c.robot)
        {
            Ok(_) => Err(FoldError::Duplicate(contribution.robot)),
            Err(at) => {
                self.contributions.insert(at, contribution);
                Ok(())
            }
        }
    }

    /// The contributions in ascending id order.
    pub fn contributions(&self) -> &[Contribution] {
        &self.contributions
    }

    /// Who has contributed.
    pub fn contributors(&self) -> MemberSet {
        self.contributions.iter().map(|c| c.robot).collect()
    }

    /// Number of contributors.
    pub fn len(&self) -> usize {
        self.contributions.len()
    }

    /// Whether nobody has contributed.
    pub fn is_empty(&self) -> bool {
        self.contributions.is_empty()
    }

    /// The sums over the contributors, formed in id order.
    pub fn sums(&self) -> PartialSums {
        self.contributions
            .iter()
            .fold(PartialSums::default(), |s, c| PartialSums {
                count: s.count + 1,
                kp: s.kp + c.kp,
                kd: s.kd + c.kd,
                mood: s.mood + c.mood,
                p_exp_call_dl: s.p_exp_call_dl + c.p_exp_call_dl,
                any_hungry: s.any_hungry || c.hungry,
                worst_slot_error: s.worst_slot_error.max(c.slot_error),
            })
    }

    /// Eq. 14 over whoever contributed: `kp_g = mean(kp_i)`, `kd_g = mean(kd_i)`.
    pub fn group_gains(&self) -> Option<GroupGains> {
        let s = self.sums();
        (s.count > 0).then(|| {
            let n = s.count as f64;
            GroupGains {
                kp: s.kp / n,
                kd: s.kd / n,
            }
        })
    }

    /// Eq. 13 over whoever contributed: `P_rsp = w_m * mean(m_i) + mean(p_exp_call_i * dL)`.
    pub fn group_decision(&self, mood_weight: f64, act_threshold: f64) -> Option<GroupDecision> {
        let s = self.sums();
        (s.count > 0).then(|| {
            let n = s.count as f64;
            let p_rsp = (mood_weight * (s.mood / n) + s.p_exp_call_dl / n).clamp(0.0, 1.0);
            GroupDecision {
                p_rsp,
                respond: p_rsp > act_threshold,
            }
        })
    }
}

#[cfg(test)]
mod tests {
    use proptest::prelude::*;

    use super::*;

    fn id(n: u16) -> RobotId {
        RobotId::new(n).unwrap()
    }

    fn contribution(n: u16, kp: f64, kd: f64, mood: f64, pexp: f64) -> Contribution {
        Contribution {
            robot: id(n),
            kp,
            kd,
            mood,
            p_exp_call_dl: pexp,
            light: 0.0,
            hungry: true,
            slot_error: 0.0,
            stamp_ns: 0,
        }
    }

    #[test]
    fn eq14_by_hand() {
        let mut f = RelayFold::new();
        f.add(contribution(1, 2.5, 0.5, 0.2, 0.0)).unwrap();
        f.add(contribution(2, 3.1, 1.1, 0.4, 0.05)).unwrap();
        f.add(contribution(3, 4.0, 2.0, 0.9, 0.25)).unwrap();
        let g = f.group_gains().unwrap();
        assert!((g.kp - 9.6 / 3.0).abs() < 1e-15);
        assert!((g.kd - 3.6 / 3.0).abs() < 1e-15);
        assert_eq!(f.contributors().len(), 3);
    }

    #[test]
    fn eq13_by_hand() {
        // w_m = 0.6: 0.6 * (0.2 + 0.4 + 0.9) / 3 + (0 + 0.05 + 0.25) / 3 = 0.3 + 0.1 = 0.4
        let mut f = RelayFold::new();
        f.add(contribution(1, 2.5, 0.5, 0.2, 0.0)).unwrap();
        f.add(contribution(2, 2.5, 0.5, 0.4, 0.05)).unwrap();
        f.add(contribution(3, 2.5, 0.5, 0.9, 0.25)).unwrap();
        let d = f.group_decision(0.6, 0.5).unwrap();
        assert!((d.p_rsp - 0.4).abs() < 1e-12);
        assert!(!d.respond);
        // with the paper's literal w_m = 1: 0.5 + 0.1 = 0.6 -> respond
        let d = f.group_decision(1.0, 0.5).unwrap();
        assert!((d.p_rsp - 0.6).abs() < 1e-12);
        assert!(d.respond);
    }

    #[test]
    fn eq13_is_clamped_to_one() {
        let mut f = RelayFold::new();
        f.add(contribution(1, 2.5, 0.5, 1.0, 2.0)).unwrap();
        assert_eq!(f.group_decision(0.6, 0.5).unwrap().p_rsp, 1.0);
    }

    #[test]
    fn a_second_contribution_from_one_robot_is_refused() {
        let mut f = RelayFold::new();
        f.add(contribution(2, 2.5, 0.5, 0.5, 0.0)).unwrap();
        assert_eq!(
            f.add(contribution(2, 9.0, 0.5, 0.5, 0.0)),
            Err(FoldError::Duplicate(id(2)))
        );
        assert_eq!(f.len(), 1);
        assert_eq!(f.contributions()[0].kp, 2.5);
    }

    #[test]
    fn non_finite_or_out_of_range_contributions_are_refused() {
        let mut f = RelayFold::new();
        assert!(matches!(
            f.add(contribution(1, f64::NAN, 0.5, 0.5, 0.0)),
            Err(FoldError::NonFinite { field: "kp", .. })
        ));
        assert!(matches!(
            f.add(contribution(1, 2.5, f64::INFINITY, 0.5, 0.0)),
            Err(FoldError::NonFinite { field: "kd", .. })
        ));
        assert!(matches!(
            f.add(contribution(1, 2.5, 0.5, 1.5, 0.0)),
            Err(FoldError::OutOfRange { field: "mood", .. })
        ));
        assert!(matches!(
            f.add(contribution(1, -2.5, 0.5, 0.5, 0.0)),
            Err(FoldError::OutOfRange { field: "kp", .. })
        ));
        assert!(f.is_empty());
        assert_eq!(f.group_gains(), None);
    }

    #[test]
    fn bounds_hold_gains_within_their_saturation() {
        let b = Bounds {
            kp: (2.5, 9.0),
            kd: (0.5, 5.0),
        };
        assert!(b.check(&contribution(1, 9.0, 0.5, 0.5, 0.0)).is_ok());
        assert!(matches!(
            b.check(&contribution(1, 9.5, 0.5, 0.5, 0.0)),
            Err(FoldError::OutOfBounds { field: "kp", .. })
        ));
        assert!(matches!(
            b.check(&contribution(1, 3.0, 0.4, 0.5, 0.0)),
            Err(FoldError::OutOfBounds { field: "kd", .. })
        ));
        let absurd = GroupGains {
            kp: 1e300,
            kd: -1e6,
        };
        assert!(b.check_gains(id(3), absurd).is_err());
        assert!(
            b.check_gains(id(3), GroupGains { kp: 2.5, kd: 5.0 })
                .is_ok()
        );
        assert_eq!(b.clamp(12.0, f64::NAN), (9.0, 0.5));
    }

    #[test]
    fn a_group_of_those_who_contributed() {
        // robot 2 is missing: the means run over robots 1 and 3 only
        let mut f = RelayFold::new();
        f.add(contribution(1, 2.0, 1.0, 0.5, 0.0)).unwrap();
        f.add(contribution(3, 4.0, 3.0, 0.5, 0.0)).unwrap();
        assert_eq!(f.group_gains(), Some(GroupGains { kp: 3.0, kd: 2.0 }));
    }

    fn contributions() -> impl Strategy<Value = Vec<Contribution>> {
        proptest::collection::vec(
            (
                0.1f64..100.0,
                0.1f64..100.0,
                0.0f64..=1.0,
                0.0f64..10.0,
                0.0f64..5.0,
            ),
            1..=64,
        )
        .prop_map(|values| {
            values
                .into_iter()
                .enumerate()
                .map(|(i, (kp, kd, mood, pexp, light))| Contribution {
                    robot: id(i as u16 + 1),
                    kp,
                    kd,
                    mood,
                    p_exp_call_dl: pexp,
                    light,
                    hungry: i % 2 == 0,
                    slot_error: light / 10.0,
                    stamp_ns: i as u64,
                })
                .collect()
        })
    }

    proptest! {
        #[test]
        fn the_fold_gives_the_same_result_in_any_chain_order(
            cs in contributions(),
            shuffle in proptest::collection::vec(any::<u32>(), 64),
        ) {
            let mut forward = RelayFold::new();
            for c in &cs {
                forward.add(*c).unwrap();
            }
            // a chain order drawn from the shuffle keys
            let mut order: Vec<usize> = (0..cs.len()).collect();
            order.sort_by_key(|&i| shuffle[i]);
            let mut permuted = RelayFold::new();
            for &i in &order {
                permuted.add(cs[i]).unwrap();
            }
            prop_assert_eq!(forward.sums(), permuted.sums());
            prop_assert_eq!(forward.group_gains(), permuted.group_gains());
            prop_assert_eq!(forward.group_decision(0.6, 0.5), permuted.group_decision(0.6, 0.5));
        }

        #[test]
        fn group_gains_are_exactly_the_mean_of_the_contributors(cs in contributions()) {
            let mut f = RelayFold::new();
            for c in &cs {
                f.add(*c).unwrap();
            }
            let n = cs.len() as f64;
            let mean_kp = cs.iter().map(|c| c.kp).sum::<f64>() / n;
            let mean_kd = cs.iter().map(|c| c.kd).sum::<f64>() / n;
            let g = f.group_gains().unwrap();
            prop_assert_eq!(g.kp, mean_kp);
            prop_assert_eq!(g.kd, mean_kd);
            let lo = cs.iter().map(|c| c.kp).fold(f64::INFINITY, f64::min);
            let hi = cs.iter().map(|c| c.kp).fold(f64::NEG_INFINITY, f64::max);
            prop_assert!(lo - 1e-9 <= g.kp && g.kp <= hi + 1e-9);
        }

        #[test]
        fn the_group_probability_stays_in_the_unit_interval(
            cs in contributions(), w in 0.01f64..=1.0,
        ) {
            let mut f = RelayFold::new();
            for c in &cs {
                f.add(*c).unwrap();
            }
            let d = f.group_decision(w, 0.5).unwrap();
            prop_assert!((0.0..=1.0).contains(&d.p_rsp));
            prop_assert_eq!(d.respond, d.p_rsp > 0.5);
        }
    }
}
