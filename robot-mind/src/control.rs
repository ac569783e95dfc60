//! The executive's lowest level: the PD heading controller, eq. 6.

use formation::wrap_angle;

use crate::memory::PlaceGains;

/// The reference nearest the current heading: `theta_ref` shifted by whole turns so the robot
/// never turns the long way round.
pub fn unwrap_reference(theta_ref: f64, theta: f64) -> f64 {
    theta + wrap_angle(theta_ref - theta)
}

/// Eq. 6 with the sign eq. 8a needs: `F = kp * (theta_ref - theta) - kd * omega`.
///
/// `theta_ref` is first unwrapped to the angle nearest `theta`.
pub fn pd_torque(gains: PlaceGains, theta_ref: f64, theta: f64, omega: f64) -> f64 {
    gains.kp * (unwrap_reference(theta_ref, theta) - theta) - gains.kd * omega
}

#[cfg(test)]
mod tests {
    use std::f64::consts::PI;

    use super::*;

    #[test]
    fn eq6_by_hand() {
        let g = PlaceGains { kp: 2.5, kd: 0.5 };
        // 2.5 * (0.9 - 0.04) - 0.5 * 0.2 = 2.15 - 0.1 = 2.05
        assert!((pd_torque(g, 0.9, 0.04, 0.2) - 2.05).abs() < 1e-12);
        assert_eq!(pd_torque(g, 1.0, 1.0, 0.0), 0.0);
    }

    #[test]
    fn the_reference_is_taken_the_short_way_round() {
        // heading just below +pi, reference just above -pi: a small left turn, not a full one
        let r = unwrap_reference(-PI + 0.1, PI - 0.1);
        assert!((r - (PI + 0.1)).abs() < 1e-12);
        let g = PlaceGains { kp: 1.0, kd: 0.0 };
        assert!((pd_torque(g, -PI + 0.1, PI - 0.1, 0.0) - 0.2).abs() < 1e-12);
        // several turns of accumulated heading
        assert!((unwrap_reference(0.5, 4.0 * PI + 0.4) - (4.0 * PI + 0.5)).abs() < 1e-12);
    }
}
