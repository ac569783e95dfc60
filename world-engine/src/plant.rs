//! The robot's body: heading dynamics (eq. 5, 7) and unicycle translation, integrated with
//! fourth-order Runge-Kutta; and the closed loop of eq. 8a for the paper's Fig. 4.

use formation::wrap_angle;
use serde::{Deserialize, Serialize};
use swarm_config::PlantParams;

/// The state of one body.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct BodyState {
    /// Position, x.
    pub x: f64,
    /// Position, y.
    pub y: f64,
    /// Heading, kept in `(-pi, pi]`.
    pub theta: f64,
    /// Turn rate.
    pub omega: f64,
}

/// Time derivative of the body under torque `torque` and forward speed `speed`:
/// `m * omega' = F - k * theta - c * omega` (eq. 5), `theta' = omega` (eq. 7),
/// `x' = v cos(theta)`, `y' = v sin(theta)`.
fn derivative(p: &PlantParams, s: &[f64; 4], torque: f64, speed: f64) -> [f64; 4] {
    let [_, _, theta, omega] = *s;
    [
        speed * theta.cos(),
        speed * theta.sin(),
        omega,
        (torque - p.spring * theta - p.damping * omega) / p.mass,
    ]
}

fn add_scaled(a: &[f64; 4], k: &[f64; 4], h: f64) -> [f64; 4] {
    [
        a[0] + h * k[0],
        a[1] + h * k[1],
        a[2] + h * k[2],
        a[3] + h * k[3],
    ]
}

/// One RK4 substep of `dt` seconds, holding `torque` and `speed`.
///
/// The spring acts on the heading wrapped into `(-pi, pi]`, so it pulls toward the nearest
/// heading 0, as a robot that has turned around several times would expect.
pub fn rk4_substep(p: &PlantParams, s: BodyState, torque: f64, speed: f64, dt: f64) -> BodyState {
    let y = [s.x, s.y, s.theta, s.omega];
    let k1 = derivative(p, &y, torque, speed);
    let k2 = derivative(p, &add_scaled(&y, &k1, dt / 2.0), torque, speed);
    let k3 = derivative(p, &add_scaled(&y, &k2, dt / 2.0), torque, speed);
    let k4 = derivative(p, &add_scaled(&y, &k3, dt), torque, speed);
    let next: [f64; 4] =
        std::array::from_fn(|i| y[i] + dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]));
    BodyState {
        x: next[0],
        y: next[1],
        theta: wrap_angle(next[2]),
        omega: next[3],
    }
}

/// A heading step to simulate: from `theta0` at rest toward `theta_ref`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepSpec {
    /// Initial heading (at rest).
    pub theta0: f64,
    /// Reference heading.
    pub theta_ref: f64,
    /// Simulated seconds.
    pub duration: f64,
    /// Integration step.
    pub dt: f64,
    /// Sampling interval of the result.
    pub sample_dt: f64,
}

/// The closed loop of eq. 8a, integrated with RK4:
/// `omega' = (-(kd + c) * omega - (kp + k) * theta + kp * theta_ref) / m`.
///
/// Returns `(t, theta)` from `t = 0` to `duration`. This is the heading response the paper
/// draws in Fig. 4 (the controller acting continuously, as in the paper's state equations).
pub fn heading_response(p: &PlantParams, kp: f64, kd: f64, spec: &StepSpec) -> Vec<(f64, f64)> {
    let StepSpec {
        theta0,
        theta_ref,
        duration,
        dt,
        sample_dt,
    } = *spec;
    let f = |theta: f64, omega: f64| {
        (
            omega,
            (-(kd + p.damping) * omega - (kp + p.spring) * theta + kp * theta_ref) / p.mass,
        )
    };
    let steps = (duration / dt).round() as u64;
    let every = ((sample_dt / dt).round() as u64).max(1);
    let (mut theta, mut omega) = (theta0, 0.0);
    let mut out = Vec::with_capacity((steps / every + 1) as usize);
    out.push((0.0, theta));
    for i in 1..=steps {
        let (a1, b1) = f(theta, omega);
        let (a2, b2) = f(theta + dt / 2.0 * a1, omega + dt / 2.0 * b1);
        let (a3, b3) = f(theta + dt / 2.0 * a2, omega + dt / 2.0 * b2);
        let (a4, b4) = f(theta + dt * a3, omega + dt * b3);
        theta += dt / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4);
        omega += dt / 6.0 * (b1 + 2.0 * b2 + 2.0 * b3 + b4);
        if i % every == 0 {
            out.push((i as f64 * dt, theta));
        }
    }
    out
}

/// The heading the closed loop settles at: `kp * theta_ref / (kp + k)`; the spring leaves a
/// small error, as the paper's model does.
pub fn steady_heading(p: &PlantParams, kp: f64, theta_ref: f64) -> f64 {
    kp * theta_ref / (kp + p.spring)
}

/// The 2% settling time of a response: the first time after which it stays within
/// `band * |final - start|` of `final`. `None` if it has not settled by the last sample.
pub fn settling_time(samples: &[(f64, f64)], final_value: f64, band: f64) -> Option<f64> {
    let start = samples.first()?.1;
    let tolerance = band * (final_value - start).abs();
    let last_outside = samples
        .iter()
        .rposition(|&(_, th)| (th - final_value).abs() > tolerance);
    match last_outside {
        None => Some(samples[0].0),
        Some(i) if i + 1 < samples.len() => Some(samples[i + 1].0),
        Some(_) => None,
    }
}

/// The overshoot of a response beyond `final`, as a fraction of the step.
pub fn overshoot(samples: &[(f64, f64)], final_value: f64) -> f64 {
    let Some(&(_, start)) = samples.first() else {
        return 0.0;
    };
    let step = final_value - start;
    if step == 0.0 {
        return 0.0;
    }
    samples
        .iter()
        .map(|&(_, th)| (th - final_value) / step)
        .fold(0.0, f64::max)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plant() -> PlantParams {
        swarm_config::SwarmConfig::default().plant
    }

    /// The solution of `m x'' + b x' + s x = s * x_ss` with `x(0) = x0`, `x'(0) = v0`, for any
    /// damping (the textbook cases).
    fn second_order(m: f64, b: f64, s: f64, x_ss: f64, x0: f64, v0: f64, t: f64) -> f64 {
        let sigma = b / (2.0 * m);
        let wn2 = s / m;
        let a = x0 - x_ss;
        let disc = wn2 - sigma * sigma;
        if disc > 1e-12 {
            let wd = disc.sqrt();
            let c = (v0 + sigma * a) / wd;
            x_ss + (-sigma * t).exp() * (a * (wd * t).cos() + c * (wd * t).sin())
        } else if disc < -1e-12 {
            let r = (-disc).sqrt();
            let (l1, l2) = (-sigma + r, -sigma - r);
            let c2 = (v0 - l1 * a) / (l2 - l1);
            let c1 = a - c2;
            x_ss + c1 * (l1 * t).exp() + c2 * (l2 * t).exp()
        } else {
            x_ss + (a + (v0 + sigma * a) * t) * (-sigma * t).exp()
        }
    }

    #[test]
    fn the_rk4_plant_matches_the_closed_form_under_constant_torque_for_20_s() {
        let p = plant();
        let torque = 0.05; // settles at F / k = 0.5 rad, inside (-pi, pi]
        let mut s = BodyState {
            theta: 0.04,
            ..BodyState::default()
        };
        let dt = 0.001;
        let mut worst: f64 = 0.0;
        for i in 1..=20_000 {
            s = rk4_substep(&p, s, torque, 0.0, dt);
            let t = i as f64 * dt;
            let exact = second_order(p.mass, p.damping, p.spring, torque / p.spring, 0.04, 0.0, t);
            worst = worst.max((s.theta - exact).abs());
        }
        assert!(worst < 1e-6, "worst error {worst} rad");
    }

    #[test]
    fn eq8a_closed_loop_matches_the_closed_form_for_20_s_at_each_damping() {
        let p = plant();
        // under-, nearly critically and over-damped gains
        for (kp, kd) in [(2.6, 0.6), (7.0, 4.5), (2.5, 5.0)] {
            let spec = StepSpec {
                theta0: 0.04,
                theta_ref: 0.9,
                duration: 20.0,
                dt: 0.001,
                sample_dt: 0.001,
            };
            let samples = heading_response(&p, kp, kd, &spec);
            assert_eq!(samples.len(), 20_001);
            let x_ss = steady_heading(&p, kp, 0.9);
            let worst = samples
                .iter()
                .map(|&(t, th)| {
                    (th - second_order(p.mass, kd + p.damping, kp + p.spring, x_ss, 0.04, 0.0, t))
                        .abs()
                })
                .fold(0.0, f64::max);
            assert!(worst < 1e-6, "kp {kp} kd {kd}: worst error {worst} rad");
        }
    }

    #[test]
    fn straight_travel_follows_the_unicycle() {
        let p = plant();
        let mut s = BodyState {
            theta: 0.0,
            ..BodyState::default()
        };
        // torque that exactly holds heading 0 is 0; speed 0.2 for 1 s moves 0.2 m along x
        for _ in 0..1000 {
            s = rk4_substep(&p, s, 0.0, 0.2, 0.001);
        }
        assert!((s.x - 0.2).abs() < 1e-12 && s.y.abs() < 1e-12);
        // heading pi/2 moves along y
        let mut s = BodyState {
            theta: std::f64::consts::FRAC_PI_2,
            ..BodyState::default()
        };
        let hold = p.spring * s.theta; // torque balancing the spring
        for _ in 0..1000 {
            s = rk4_substep(&p, s, hold, 0.2, 0.001);
        }
        assert!(s.x.abs() < 1e-9 && (s.y - 0.2).abs() < 1e-9);
    }

    #[test]
    fn the_heading_stays_wrapped() {
        let p = plant();
        let mut s = BodyState {
            theta: 3.1,
            omega: 2.0,
            ..BodyState::default()
        };
        for _ in 0..100 {
            s = rk4_substep(&p, s, 0.0, 0.0, 0.001);
            assert!(s.theta > -std::f64::consts::PI && s.theta <= std::f64::consts::PI);
        }
        assert!(
            s.theta < 0.0,
            "crossed pi to the negative side: {}",
            s.theta
        );
    }

    #[test]
    fn steady_state_by_hand() {
        // kp = 2.5, k = 0.1: 2.5 * 0.9 / 2.6
        assert!((steady_heading(&plant(), 2.5, 0.9) - 2.25 / 2.6).abs() < 1e-15);
    }

    #[test]
    fn settling_time_and_overshoot_of_a_known_curve() {
        let samples: Vec<(f64, f64)> =
            vec![(0.0, 0.0), (1.0, 1.2), (2.0, 0.97), (3.0, 1.01), (4.0, 1.0)];
        assert_eq!(settling_time(&samples, 1.0, 0.02), Some(3.0));
        assert!((overshoot(&samples, 1.0) - 0.2).abs() < 1e-12);
        let unsettled = vec![(0.0, 0.0), (1.0, 0.5)];
        assert_eq!(settling_time(&unsettled, 1.0, 0.02), None);
    }
}
