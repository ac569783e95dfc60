//! A uniform grid over the bodies: who is near a point is found in the cells around it, so
//! that sensing and contacts cost what a neighbourhood holds, not what the swarm holds.
//!
//! The grid is rebuilt from the positions whenever they change (a counting sort into cells),
//! and keeps its vectors between rebuilds: after the first tick it allocates nothing.

/// The most cells a grid makes per body: positions spread far apart (a body flung away, or a
/// NaN) widen the cells instead of growing the grid.
const CELLS_PER_BODY: usize = 4;

/// Bodies by the cell they are in.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Grid {
    shape: Shape,
    /// Where each cell's bodies start in `members`; one more entry than there are cells.
    starts: Vec<usize>,
    /// Body indices, cell by cell, each cell's in ascending order.
    members: Vec<usize>,
    /// The cell of each body.
    cell_of: Vec<usize>,
}

/// Where the cells are.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct Shape {
    /// The side of a cell, metres.
    cell: f64,
    /// The corner of cell (0, 0).
    min_x: f64,
    min_y: f64,
    cols: usize,
    rows: usize,
}

impl Shape {
    /// The column and row of the cell a point is in (a point off the grid, in the nearest).
    fn cell_at(&self, x: f64, y: f64) -> (usize, usize) {
        let index = |v: f64, min: f64, n: usize| {
            let k = ((v - min) / self.cell).floor();
            if k.is_nan() || k < 0.0 {
                0
            } else {
                (k as usize).min(n.saturating_sub(1))
            }
        };
        (
            index(x, self.min_x, self.cols),
            index(y, self.min_y, self.rows),
        )
    }
}

impl Grid {
    /// Sorts `points` into cells of at least `cell` metres: any two points at most `cell`
    /// apart are in the same cell or in neighbouring ones.
    pub fn rebuild(&mut self, points: &[(f64, f64)], cell: f64) {
        let finite = |v: f64| if v.is_finite() { v } else { 0.0 };
        let (mut min_x, mut min_y, mut max_x, mut max_y) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
        for (i, &(x, y)) in points.iter().enumerate() {
            let (x, y) = (finite(x), finite(y));
            if i == 0 {
                (min_x, min_y, max_x, max_y) = (x, y, x, y);
            }
            (min_x, max_x) = (min_x.min(x), max_x.max(x));
            (min_y, max_y) = (min_y.min(y), max_y.max(y));
        }
        let most = CELLS_PER_BODY * points.len().max(1);
        // a hair wider than asked: two points exactly `cell` apart never fall two cells apart
        // by rounding
        let mut side = if cell.is_finite() && cell > 0.0 {
            cell * (1.0 + 1e-9)
        } else {
            f64::MAX
        };
        let count = |side: f64, span: f64| (span / side).floor().min(most as f64) as usize + 1;
        while count(side, max_x - min_x) * count(side, max_y - min_y) > most {
            side *= 2.0;
        }
        self.shape = Shape {
            cell: side,
            min_x,
            min_y,
            cols: count(side, max_x - min_x),
            rows: count(side, max_y - min_y),
        };
        self.sort_into_cells(points);
    }

    fn sort_into_cells(&mut self, points: &[(f64, f64)]) {
        let shape = self.shape;
        let cells = shape.cols * shape.rows;
        self.cell_of.clear();
        self.cell_of.extend(points.iter().map(|&(x, y)| {
            let (c, r) = shape.cell_at(x, y);
            r * shape.cols + c
        }));
        self.starts.clear();
        self.starts.resize(cells + 1, 0);
        for &c in &self.cell_of {
            self.starts[c + 1] += 1;
        }
        for c in 0..cells {
            self.starts[c + 1] += self.starts[c];
        }
        self.members.clear();
        self.members.resize(points.len(), 0);
        // `starts[c]` walks through cell c's slots as its bodies are placed, in index order
        for (i, &c) in self.cell_of.iter().enumerate() {
            self.members[self.starts[c]] = i;
            self.starts[c] += 1;
        }
        for c in (0..cells).rev() {
            self.starts[c + 1] = self.starts[c];
        }
        self.starts[0] = 0;
    }

    /// Every body in the cell of `(x, y)` and the eight around it: all those closer than the
    /// cell's side, and some farther. Each cell's bodies come in ascending order.
    pub fn near(&self, x: f64, y: f64) -> impl Iterator<Item = usize> + '_ {
        let shape = self.shape;
        let (c, r) = shape.cell_at(x, y);
        let cols = c.saturating_sub(1)..=(c + 1).min(shape.cols.saturating_sub(1));
        // a grid never built has no cells, and nobody near anything
        let built = !self.starts.is_empty();
        let rows = (r.saturating_sub(1)..=(r + 1).min(shape.rows.saturating_sub(1)))
            .filter(move |_| built);
        rows.flat_map(move |row| {
            let first = row * shape.cols + *cols.start();
            let last = row * shape.cols + *cols.end();
            self.members[self.starts[first]..self.starts[last + 1]]
                .iter()
                .copied()
        })
    }

    /// The bodies near body `i` (as [`Grid::near`] its position) with an index above `i`.
    pub fn after(&self, i: usize, points: &[(f64, f64)]) -> impl Iterator<Item = usize> + '_ {
        let (x, y) = points[i];
        self.near(x, y).filter(move |&j| j > i)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn brute(points: &[(f64, f64)], at: (f64, f64), reach: f64) -> Vec<usize> {
        (0..points.len())
            .filter(|&j| (points[j].0 - at.0).hypot(points[j].1 - at.1) < reach)
            .collect()
    }

    proptest! {
        #[test]
        fn every_point_within_a_cell_of_another_is_near_it(
            points in prop::collection::vec((-5.0f64..25.0, -5.0f64..25.0), 1..120),
            cell in 0.05f64..4.0,
        ) {
            let mut grid = Grid::default();
            grid.rebuild(&points, cell);
            for &p in &points {
                let mut near: Vec<usize> = grid.near(p.0, p.1).collect();
                near.sort_unstable();
                for j in brute(&points, p, cell) {
                    prop_assert!(near.binary_search(&j).is_ok(), "{j} missed near {p:?}");
                }
            }
        }
    }

    #[test]
    fn far_flung_and_nan_positions_widen_the_cells_and_nothing_is_missed() {
        let points = [
            (0.0, 0.0),
            (0.1, 0.0),
            (1e12, -1e12),
            (f64::NAN, 3.0),
            (0.0, 0.15),
        ];
        let mut grid = Grid::default();
        grid.rebuild(&points, 0.2);
        assert!(grid.shape.cols * grid.shape.rows <= CELLS_PER_BODY * points.len());
        let mut near: Vec<usize> = grid.near(0.0, 0.0).collect();
        near.sort_unstable();
        for j in [0, 1, 4] {
            assert!(near.contains(&j), "{j} in {near:?}");
        }
    }

    #[test]
    fn a_grid_never_built_has_nobody_near_and_an_empty_one_too() {
        let mut grid = Grid::default();
        assert_eq!(grid.near(1.0, 2.0).count(), 0);
        grid.rebuild(&[], 0.5);
        assert_eq!(grid.near(1.0, 2.0).count(), 0);
    }

    #[test]
    fn a_rebuild_keeps_its_vectors() {
        let mut grid = Grid::default();
        let points: Vec<(f64, f64)> = (0..64).map(|i| (f64::from(i) * 0.3, 1.0)).collect();
        grid.rebuild(&points, 0.5);
        let before = (grid.members.capacity(), grid.starts.capacity());
        grid.rebuild(&points, 0.5);
        assert_eq!((grid.members.capacity(), grid.starts.capacity()), before);
        assert_eq!(grid.after(0, &points).collect::<Vec<_>>(), vec![1, 2, 3]);
    }
}
