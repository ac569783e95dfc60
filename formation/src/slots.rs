//! Where each follower belongs behind the lead, and how it steers there.

use nalgebra::{Rotation2, Vector2};
use serde::{Deserialize, Serialize};
use swarm_config::FormationParams;

/// Wraps an angle into `(-pi, pi]`.
pub fn wrap_angle(a: f64) -> f64 {
    let two_pi = std::f64::consts::TAU;
    let w = a.rem_euclid(two_pi);
    if w > std::f64::consts::PI {
        w - two_pi
    } else {
        w
    }
}

/// A planar pose: position and heading (radians, counter-clockwise from +x).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Pose2 {
    /// Position, x.
    pub x: f64,
    /// Position, y.
    pub y: f64,
    /// Heading.
    pub theta: f64,
}

impl Pose2 {
    /// The position as a vector.
    pub fn position(&self) -> Vector2<f64> {
        Vector2::new(self.x, self.y)
    }
}

/// Half-angle of the formation's wedge: 30 degrees makes three robots an equilateral triangle.
const WEDGE_HALF_ANGLE: f64 = std::f64::consts::FRAC_PI_6;

/// The slot of follower `index` in the lead's frame (x ahead, y to the left).
///
/// Followers fill rows behind the lead, left then right, each row `spacing` further back along
/// a 30-degree wedge. Two followers and the lead make the paper's triangle with side `spacing`;
/// more followers make a wedge.
pub fn slot_offset(index: usize, spacing: f64) -> Vector2<f64> {
    let row = (index / 2 + 1) as f64;
    let side = if index.is_multiple_of(2) { 1.0 } else { -1.0 };
    Vector2::new(
        -row * spacing * WEDGE_HALF_ANGLE.cos(),
        side * row * spacing * WEDGE_HALF_ANGLE.sin(),
    )
}

/// How far a follower is from its slot, in the lead's frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SlotError {
    /// Positive when the slot is ahead of the follower (along the lead's heading).
    pub along: f64,
    /// Positive when the slot is to the follower's left (seen along the lead's heading).
    pub across: f64,
}

impl SlotError {
    /// Straight-line distance to the slot.
    pub fn distance(&self) -> f64 {
        self.along.hypot(self.across)
    }
}

/// The error of a follower at `position` against slot `offset` of `lead`.
pub fn slot_error(lead: &Pose2, position: Vector2<f64>, offset: Vector2<f64>) -> SlotError {
    let to_lead_frame = Rotation2::new(-lead.theta);
    let slot = lead.position() + Rotation2::new(lead.theta) * offset;
    let e = to_lead_frame * (slot - position);
    SlotError {
        along: e.x,
        across: e.y,
    }
}

/// What a follower knows of its lead.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct LeadState {
    /// Where it is and where it heads.
    pub pose: Pose2,
    /// Its forward speed.
    pub speed: f64,
    /// Its turn rate.
    pub omega: f64,
}

/// What a follower steers by.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FollowerCommand {
    /// Heading reference: the lead's heading plus the bounded slot correction.
    pub theta_ref: f64,
    /// Speed, within `[-max_speed, max_speed]`: negative backs into a slot left behind.
    pub speed: f64,
    /// The error it was computed from.
    pub error: SlotError,
}

/// The follower's rule (docs/MODEL.md §6).
///
/// `theta_ref` is the lead's heading as sensed (the paper's rule), plus a correction, bounded by
/// `max_slot_correction`, toward the velocity that carries the follower to its slot: the slot's
/// own velocity (the lead's speed, and its turn rate swinging the slot round) plus `slot_gain`
/// per metre of cross-track and `speed_gain` per metre of along-track error. The speed is that
/// velocity along the follower's own heading, so a slot left behind is backed into and the
/// heading never flips. With `slot_gain = 0` the heading is the paper's rule alone and only
/// the speed corrects the distance.
pub fn follower_command(
    params: &FormationParams,
    lead: &LeadState,
    own: &Pose2,
    offset: Vector2<f64>,
    max_speed: f64,
) -> FollowerCommand {
    let error = slot_error(&lead.pose, own.position(), offset);
    // the slot's velocity in the lead's frame: v along the heading, and omega x offset
    let along = lead.speed - lead.omega * offset.y + params.speed_gain * error.along;
    let across = if params.slot_gain > 0.0 {
        lead.omega * offset.x + params.slot_gain * error.across
    } else {
        0.0
    };
    let bound = params.max_slot_correction;
    // the heading faces forward even when the slot is behind: the speed does the reversing
    let correction = across.atan2(along.max(FORWARD_FLOOR)).clamp(-bound, bound);
    let facing = wrap_angle(own.theta - lead.pose.theta);
    let speed = along * facing.cos() + across * facing.sin();
    FollowerCommand {
        theta_ref: lead.pose.theta + correction,
        speed: speed.clamp(-max_speed, max_speed),
        error,
    }
}

/// Along-track speed, m/s, below which the heading correction is taken as if moving forward
/// at this speed: it keeps the correction continuous as the slot passes from ahead to behind.
const FORWARD_FLOOR: f64 = 0.05;

#[cfg(test)]
mod tests {
    use super::*;

    fn params() -> FormationParams {
        swarm_config::SwarmConfig::default().formation
    }

    #[test]
    fn wrap_stays_in_the_half_open_interval() {
        use std::f64::consts::PI;
        assert_eq!(wrap_angle(PI), PI);
        assert!((wrap_angle(-PI) - PI).abs() < 1e-12);
        assert!((wrap_angle(3.0 * PI / 2.0) + PI / 2.0).abs() < 1e-12);
        assert_eq!(wrap_angle(0.3), 0.3);
    }

    #[test]
    fn three_robots_make_an_equilateral_triangle() {
        let s = 0.5;
        let left = slot_offset(0, s);
        let right = slot_offset(1, s);
        assert!((left.norm() - s).abs() < 1e-12);
        assert!((right.norm() - s).abs() < 1e-12);
        assert!(((left - right).norm() - s).abs() < 1e-12);
        assert!(left.x < 0.0 && left.y > 0.0 && right.y < 0.0);
    }

    #[test]
    fn a_wedge_adds_rows_behind() {
        let s = 0.5;
        let third = slot_offset(2, s);
        let fourth = slot_offset(3, s);
        assert!((third.norm() - 2.0 * s).abs() < 1e-12);
        assert_eq!(third.x, fourth.x);
        assert_eq!(third.y, -fourth.y);
        // no two of 15 followers share a slot
        let slots: Vec<_> = (0..15).map(|i| slot_offset(i, s)).collect();
        for (i, a) in slots.iter().enumerate() {
            for b in &slots[i + 1..] {
                assert!((a - b).norm() > 0.2);
            }
        }
    }

    #[test]
    fn slot_error_in_the_leads_frame() {
        // lead at the origin facing +y; slot 0 is behind-left = (+0.25, -0.433) in world
        let lead = Pose2 {
            x: 0.0,
            y: 0.0,
            theta: std::f64::consts::FRAC_PI_2,
        };
        let offset = slot_offset(0, 0.5);
        let at_slot = lead.position() + Rotation2::new(lead.theta) * offset;
        let e = slot_error(&lead, at_slot, offset);
        assert!(e.distance() < 1e-12);
        // a follower 0.1 m further back (world -y) must move ahead
        let e = slot_error(&lead, at_slot - Vector2::new(0.0, 0.1), offset);
        assert!((e.along - 0.1).abs() < 1e-12 && e.across.abs() < 1e-12);
        // a follower 0.1 m to the lead's right (world +x) must move left
        let e = slot_error(&lead, at_slot + Vector2::new(0.1, 0.0), offset);
        assert!((e.across - 0.1).abs() < 1e-12 && e.along.abs() < 1e-12);
    }

    #[test]
    fn gain_zero_is_the_papers_rule_alone() {
        let p = FormationParams {
            slot_gain: 0.0,
            ..params()
        };
        let lead = Pose2 {
            x: 3.0,
            y: 2.0,
            theta: 0.7,
        };
        let own = Pose2 {
            x: 0.0,
            y: 5.0,
            theta: -1.0,
        };
        let lead = LeadState {
            pose: lead,
            speed: 0.2,
            omega: 0.3,
        };
        let c = follower_command(&p, &lead, &own, slot_offset(0, 0.5), 0.3);
        assert_eq!(c.theta_ref, 0.7);
    }

    fn lead(x: f64, y: f64, theta: f64, speed: f64, omega: f64) -> LeadState {
        LeadState {
            pose: Pose2 { x, y, theta },
            speed,
            omega,
        }
    }

    #[test]
    fn the_correction_is_bounded_and_steers_toward_the_slot() {
        let p = params();
        let l = lead(0.0, 0.0, 0.0, 0.2, 0.0);
        // far to the right of its slot: the correction saturates to the left (positive)
        let own = Pose2 {
            x: -0.433,
            y: -5.0,
            theta: 0.0,
        };
        let c = follower_command(&p, &l, &own, slot_offset(0, 0.5), 0.3);
        assert_eq!(c.theta_ref, p.max_slot_correction);
        // slightly left of it: a small correction to the right
        let own = Pose2 {
            x: -0.433,
            y: 0.35,
            theta: 0.0,
        };
        let c = follower_command(&p, &l, &own, slot_offset(0, 0.5), 0.3);
        assert!(c.theta_ref < 0.0 && c.theta_ref > -p.max_slot_correction);
    }

    #[test]
    fn at_its_slot_behind_a_straight_lead_it_matches_the_lead() {
        let p = params();
        let offset = slot_offset(1, 0.5);
        let own = Pose2 {
            x: offset.x,
            y: offset.y,
            theta: 0.0,
        };
        let c = follower_command(&p, &lead(0.0, 0.0, 0.0, 0.2, 0.0), &own, offset, 0.3);
        assert!(c.theta_ref.abs() < 1e-12);
        assert!((c.speed - 0.2).abs() < 1e-12);
    }

    #[test]
    fn behind_it_speeds_up_and_ahead_it_reverses() {
        let p = params();
        let l = lead(0.0, 0.0, 0.0, 0.2, 0.0);
        let offset = slot_offset(0, 0.5);
        let behind = Pose2 {
            x: -2.0,
            y: offset.y,
            theta: 0.0,
        };
        assert_eq!(follower_command(&p, &l, &behind, offset, 0.3).speed, 0.3);
        let ahead = Pose2 {
            x: 1.0,
            y: offset.y,
            theta: 0.0,
        };
        let c = follower_command(&p, &l, &ahead, offset, 0.3);
        assert!(c.speed < 0.0, "{c:?}");
        assert!(
            c.theta_ref.abs() < 1e-12,
            "the heading stays the lead's: {c:?}"
        );
        // the speed changes sign smoothly as the slot passes the follower
        let speeds: Vec<f64> = (0..=20)
            .map(|i| {
                let own = Pose2 {
                    x: offset.x - 0.5 + 0.05 * f64::from(i),
                    y: offset.y,
                    theta: 0.0,
                };
                follower_command(&p, &l, &own, offset, 0.3).speed
            })
            .collect();
        let most = p.speed_gain * 0.05 + 1e-9;
        assert!(
            speeds
                .windows(2)
                .all(|w| w[1] <= w[0] && w[0] - w[1] <= most),
            "{speeds:?}"
        );
        assert!(speeds[0] > 0.0 && speeds[20] < 0.0);
    }

    #[test]
    fn a_turning_lead_swings_the_outer_slot_faster() {
        let p = params();
        // lead turning left: the right slot (outside of the turn) must go faster than the lead
        let l = lead(0.0, 0.0, 0.0, 0.2, 0.4);
        let right = slot_offset(1, 0.5);
        let left = slot_offset(0, 0.5);
        let at = |o: Vector2<f64>| Pose2 {
            x: o.x,
            y: o.y,
            theta: 0.0,
        };
        let outer = follower_command(&p, &l, &at(right), right, 0.3);
        let inner = follower_command(&p, &l, &at(left), left, 0.3);
        assert!(
            outer.speed > 0.2 && inner.speed < 0.2,
            "{outer:?} {inner:?}"
        );
        // the tail swings out: slots behind a lead turning left move to its right
        assert!(
            outer.theta_ref < 0.0 && inner.theta_ref < 0.0,
            "{outer:?} {inner:?}"
        );
    }
}
