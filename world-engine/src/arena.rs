//! The arena: walls, obstacles, the light field, and contact between bodies.

use nalgebra::Vector2;
use swarm_config::{LightSource, Obstacle, SwarmConfig};

use crate::grid::Grid;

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

/// Pushes overlapping bodies apart, every pair in index order (a body that cannot move, not
/// present, pushes without being pushed). Returns, per body, whether it touched another. This
/// looks at every pair, and is the reference [`Contacts::separate`] (the same over the pairs a
/// grid finds) is held to in tests and benchmarks.
pub fn separate_bodies(positions: &mut [Vector2<f64>], movable: &[bool], radius: f64) -> Vec<bool> {
    let mut touched = vec![false; positions.len()];
    push_every_pair_apart(positions, movable, 2.0 * radius, &mut touched);
    touched
}

/// [`push_apart`] over every pair, in index order.
fn push_every_pair_apart(
    positions: &mut [Vector2<f64>],
    movable: &[bool],
    min: f64,
    touched: &mut [bool],
) {
    for i in 0..positions.len() {
        for j in i + 1..positions.len() {
            push_apart(positions, movable, (i, j), min, touched);
        }
    }
}

/// Pushes bodies `i` and `j` apart if they are closer than `min`.
fn push_apart(
    positions: &mut [Vector2<f64>],
    movable: &[bool],
    (i, j): (usize, usize),
    min: f64,
    touched: &mut [bool],
) {
    let d = positions[j] - positions[i];
    let dist = d.norm();
    if dist >= min {
        return;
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

/// Up to this many bodies the pass looks at every pair: fewer pairs than a grid costs to build
/// (`cargo bench -p world-engine --bench world_tick`).
const EVERY_PAIR_UP_TO: usize = 40;

/// The contact pass and the space it works in, kept from tick to tick so that it allocates
/// nothing once the swarm has run a tick.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Contacts {
    grid: Grid,
    points: Vec<(f64, f64)>,
    pairs: Vec<(usize, usize)>,
    touched: Vec<bool>,
}

impl Contacts {
    /// Pushes overlapping bodies apart, pair by pair in index order as a pass over every pair
    /// would, looking only at the pairs a grid finds within a radius of touching when the pass
    /// starts (a substep moves a body far less than that); a small swarm's, at every pair.
    /// Returns, per body, whether it touched another.
    pub fn separate(
        &mut self,
        positions: &mut [Vector2<f64>],
        movable: &[bool],
        radius: f64,
    ) -> &[bool] {
        let min = 2.0 * radius;
        self.touched.clear();
        self.touched.resize(positions.len(), false);
        if positions.len() <= EVERY_PAIR_UP_TO {
            push_every_pair_apart(positions, movable, min, &mut self.touched);
            return &self.touched;
        }
        let reach = min + radius;
        self.points.clear();
        self.points.extend(positions.iter().map(|p| (p.x, p.y)));
        self.grid.rebuild(&self.points, reach);
        self.pairs.clear();
        for (i, &(x, y)) in self.points.iter().enumerate() {
            for j in self.grid.after(i, &self.points) {
                let (xj, yj) = self.points[j];
                // a NaN distance is looked at too, as the pass over every pair does
                let squared = (xj - x).powi(2) + (yj - y).powi(2);
                if squared < reach * reach || squared.is_nan() {
                    self.pairs.push((i, j));
                }
            }
        }
        self.pairs.sort_unstable();
        for &pair in &self.pairs {
            push_apart(positions, movable, pair, min, &mut self.touched);
        }
        &self.touched
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        /// Bodies on a lattice with room between them, each nudged by up to a fifth of a
        /// radius (what a substep moves a body, and more), some packed tight: the grid's pass
        /// pushes exactly as the pass over every pair.
        #[test]
        fn the_grids_contact_pass_is_the_pass_over_every_pair(
            nudges in prop::collection::vec((-1.0f64..1.0, -1.0f64..1.0, any::<bool>()), 2..200),
            pitch in 0.19f64..0.4,
        ) {
            let radius = 0.1;
            let cols = (nudges.len() as f64).sqrt().ceil() as usize;
            let mut positions: Vec<Vector2<f64>> = nudges
                .iter()
                .enumerate()
                .map(|(i, &(dx, dy, _))| Vector2::new(
                    (i % cols) as f64 * pitch + dx * radius / 5.0,
                    (i / cols) as f64 * pitch + dy * radius / 5.0,
                ))
                .collect();
            let movable: Vec<bool> = nudges.iter().map(|n| n.2).collect();
            let mut every_pair = positions.clone();
            let touched_every = separate_bodies(&mut every_pair, &movable, radius);
            let mut contacts = Contacts::default();
            let touched = contacts.separate(&mut positions, &movable, radius).to_vec();
            prop_assert_eq!(touched, touched_every);
            prop_assert_eq!(positions, every_pair);
        }
    }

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
