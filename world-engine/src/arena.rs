//! The arena: walls, obstacles, the light field, and contact between bodies.

use nalgebra::Vector2;
use swarm_config::{LightSource, Obstacle, SwarmConfig};

/// Walls, obstacles and lights.
#[derive(Debug, Clone, PartialEq)]
pub struct Arena {
    /// Extent in x, from 0.
    pub width: f64,
    /// Extent in y, from 0.
    pub height: f64,
    /// Obstacles.
    pub obstacles: Vec<Obstacle>,
    /// Light sources.
    pub lights: Vec<LightSource>,
}

impl Arena {
    /// The arena of `config`.
    pub fn from_config(config: &SwarmConfig) -> Self {
        Self {
            width: config.arena.width,
            height: config.arena.height,
            obstacles: config.obstacles.clone(),
            lights: config.lights.clone(),
        }
    }

    /// Light at a point: `sum_j I_j / (1 + (d_j / d0_j)^2)` (docs/MODEL.md §5).
    pub fn light_at(&self, p: Vector2<f64>) -> f64 {
        self.lights
            .iter()
            .map(|l| {
                let d2 = (p - Vector2::new(l.x, l.y)).norm_squared();
                l.intensity / (1.0 + d2 / (l.d0 * l.d0))
            })
            .sum()
    }

    /// Pushes a disc of `radius` at `p` out of the walls and obstacles; returns whether it
    /// touched any.
    pub fn push_out(&self, p: &mut Vector2<f64>, radius: f64) -> bool {
        let mut touched = false;
        for o in &self.obstacles {
            touched |= push_out_of_obstacle(o, p, radius);
        }
        // walls last, so that nothing pushes a body through them
        let clamped = Vector2::new(
            p.x.clamp(radius, self.width - radius),
            p.y.clamp(radius, self.height - radius),
        );
        if clamped != *p {
            *p = clamped;
            touched = true;
        }
        touched
    }
}

fn push_out_of_obstacle(o: &Obstacle, p: &mut Vector2<f64>, radius: f64) -> bool {
    match *o {
        Obstacle::Circle { x, y, radius: r } => {
            let c = Vector2::new(x, y);
            let d = *p - c;
            let dist = d.norm();
            let min = r + radius;
            if dist >= min {
                return false;
            }
            let normal = if dist > 1e-12 {
                d / dist
            } else {
                Vector2::new(1.0, 0.0)
            };
            *p = c + normal * min;
            true
        }
        Obstacle::Box {
            x,
            y,
            width,
            height,
        } => {
            let (hx, hy) = (width / 2.0, height / 2.0);
            let q = Vector2::new(p.x.clamp(x - hx, x + hx), p.y.clamp(y - hy, y + hy));
            let d = *p - q;
            let dist = d.norm();
            if dist > 1e-12 {
                if dist >= radius {
                    return false;
                }
                *p = q + d / dist * radius;
                return true;
            }
            // centre inside the box: leave by the nearest face
            let exits = [
                (x + hx - p.x, Vector2::new(1.0, 0.0)),
                (p.x - (x - hx), Vector2::new(-1.0, 0.0)),
                (y + hy - p.y, Vector2::new(0.0, 1.0)),
                (p.y - (y - hy), Vector2::new(0.0, -1.0)),
            ];
            let (depth, normal) =
                exits
                    .into_iter()
                    .fold((f64::INFINITY, Vector2::zeros()), |best, e| {
                        if e.0 < best.0 { e } else { best }
                    });
            *p += normal * (depth + radius);
            true
        }
    }
}

/// Separates overlapping discs of equal `radius`. Bodies with `movable[i] == false` hold still
/// (a robot that has gone keeps its place); returns, per body, whether it touched another.
pub fn separate_bodies(positions: &mut [Vector2<f64>], movable: &[bool], radius: f64) -> Vec<bool> {
    let n = positions.len();
    let mut touched = vec![false; n];
    let min = 2.0 * radius;
    for i in 0..n {
        for j in i + 1..n {
            let d = positions[j] - positions[i];
            let dist = d.norm();
            if dist >= min {
                continue;
            }
            touched[i] = true;
            touched[j] = true;
            let normal = if dist > 1e-12 {
                d / dist
            } else {
                // coincident bodies: separate along x, lower index to the left
                Vector2::new(1.0, 0.0)
            };
            let overlap = min - dist;
            match (movable[i], movable[j]) {
                (true, true) => {
                    positions[i] -= normal * (overlap / 2.0);
                    positions[j] += normal * (overlap / 2.0);
                }
                (true, false) => positions[i] -= normal * overlap,
                (false, true) => positions[j] += normal * overlap,
                (false, false) => {}
            }
        }
    }
    touched
}

#[cfg(test)]
mod tests {
    use super::*;

    fn arena() -> Arena {
        Arena::from_config(&SwarmConfig::default())
    }

    #[test]
    fn light_by_hand() {
        let a = arena();
        // at the light: I0 = 1
        assert!((a.light_at(Vector2::new(8.0, 7.0)) - 1.0).abs() < 1e-12);
        // at d = d0 = 1: half
        assert!((a.light_at(Vector2::new(9.0, 7.0)) - 0.5).abs() < 1e-12);
        // at d = 3: 1 / 10
        assert!((a.light_at(Vector2::new(8.0, 4.0)) - 0.1).abs() < 1e-12);
    }

    #[test]
    fn two_lights_add() {
        let mut a = arena();
        a.lights.push(LightSource {
            x: 8.0,
            y: 5.0,
            intensity: 2.0,
            d0: 2.0,
        });
        // (8, 6): 1 / (1 + 1) + 2 / (1 + 1/4) = 0.5 + 1.6
        assert!((a.light_at(Vector2::new(8.0, 6.0)) - 2.1).abs() < 1e-12);
    }

    #[test]
    fn walls_hold_bodies_inside() {
        let a = arena();
        let mut p = Vector2::new(-1.0, 5.0);
        assert!(a.push_out(&mut p, 0.1));
        assert_eq!(p, Vector2::new(0.1, 5.0));
        let mut p = Vector2::new(5.0, 5.0);
        assert!(!a.push_out(&mut p, 0.1));
    }

    #[test]
    fn round_obstacles_push_along_the_normal() {
        let a = arena();
        // obstacle at (3.5, 3.2), radius 0.5; a body 0.3 m right of its centre
        let mut p = Vector2::new(3.8, 3.2);
        assert!(a.push_out(&mut p, 0.1));
        assert!((p - Vector2::new(4.1, 3.2)).norm() < 1e-12);
    }

    #[test]
    fn boxes_push_out_by_the_nearest_face() {
        let mut a = arena();
        a.obstacles = vec![Obstacle::Box {
            x: 5.0,
            y: 5.0,
            width: 2.0,
            height: 1.0,
        }];
        // inside, nearest the top face
        let mut p = Vector2::new(5.2, 5.4);
        assert!(a.push_out(&mut p, 0.1));
        assert!((p - Vector2::new(5.2, 5.6)).norm() < 1e-12);
        // outside, near a corner
        let mut p = Vector2::new(6.05, 5.55);
        assert!(a.push_out(&mut p, 0.1));
        let corner = Vector2::new(6.0, 5.5);
        assert!(((p - corner).norm() - 0.1).abs() < 1e-12);
    }

    #[test]
    fn touching_robots_are_separated_and_the_gone_hold_still() {
        let mut ps = vec![
            Vector2::new(1.0, 1.0),
            Vector2::new(1.1, 1.0),
            Vector2::new(3.0, 3.0),
        ];
        let touched = separate_bodies(&mut ps, &[true, true, true], 0.1);
        assert_eq!(touched, vec![true, true, false]);
        assert!(((ps[1] - ps[0]).norm() - 0.2).abs() < 1e-12);
        assert!((ps[0].x - 0.95).abs() < 1e-12);

        let mut ps = vec![Vector2::new(1.0, 1.0), Vector2::new(1.1, 1.0)];
        separate_bodies(&mut ps, &[false, true], 0.1);
        assert_eq!(ps[0], Vector2::new(1.0, 1.0));
        assert!((ps[1].x - 1.2).abs() < 1e-12);
    }
}
