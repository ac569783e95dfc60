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

/// What a follower steers by.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FollowerCommand {
    /// Heading reference: the lead's heading plus the bounded slot correction.
    pub theta_ref: f64,
    /// Speed: the lead's, corrected by the along-track error, within `[0, max_speed]`.
    pub speed: f64,
    /// The error it was computed from.
    pub error: SlotError,
}

/// The follower's rule (MODEL section 6).
///
/// `theta_ref` is the lead's heading as sensed (the paper's rule), plus a correction toward the
/// slot of `slot_gain` per metre of cross-track error, bounded by `max_slot_correction`; with
/// `slot_gain = 0` it is the paper's rule alone. The speed closes the along-track error.
pub fn follower_command(
    params: &FormationParams,
    lead: &Pose2,
    lead_speed: f64,
    own: &Pose2,
    offset: Vector2<f64>,
    max_speed: f64,
) -> FollowerCommand {
    let error = slot_error(lead, own.position(), offset);
    let bound = params.max_slot_correction;
    let correction = (params.slot_gain * error.across).clamp(-bound, bound);
    let speed = (lead_speed + params.speed_gain * error.along).clamp(0.0, max_speed);
    FollowerCommand {
        theta_ref: lead.theta + correction,
        speed,
        error,
    }
}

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
        let c = follower_command(&p, &lead, 0.2, &own, slot_offset(0, 0.5), 0.3);
        assert_eq!(c.theta_ref, 0.7);
    }

    #[test]
    fn the_correction_is_bounded_and_steers_toward_the_slot() {
        let p = params();
        let lead = Pose2::default();
        // far to the right of its slot: correction saturates to the left (positive)
        let own = Pose2 {
            x: -0.433,
            y: -5.0,
            theta: 0.0,
        };
        let c = follower_command(&p, &lead, 0.2, &own, slot_offset(0, 0.5), 0.3);
        assert_eq!(c.theta_ref, p.max_slot_correction);
        // slightly left of it: a small correction to the right
        let own = Pose2 {
            x: -0.433,
            y: 0.35,
            theta: 0.0,
        };
        let c = follower_command(&p, &lead, 0.2, &own, slot_offset(0, 0.5), 0.3);
        assert!(c.theta_ref < 0.0 && c.theta_ref > -p.max_slot_correction);
    }

    #[test]
    fn speed_closes_the_along_track_error_within_bounds() {
        let p = params();
        let lead = Pose2::default();
        let offset = slot_offset(0, 0.5);
        let behind = Pose2 {
            x: -2.0,
            y: 0.25,
            theta: 0.0,
        };
        let ahead = Pose2 {
            x: 1.0,
            y: 0.25,
            theta: 0.0,
        };
        assert_eq!(
            follower_command(&p, &lead, 0.2, &behind, offset, 0.3).speed,
            0.3
        );
        assert_eq!(
            follower_command(&p, &lead, 0.2, &ahead, offset, 0.3).speed,
            0.0
        );
        let at = Pose2 {
            x: offset.x,
            y: offset.y,
            theta: 0.0,
        };
        assert!((follower_command(&p, &lead, 0.2, &at, offset, 0.3).speed - 0.2).abs() < 1e-12);
    }
}
