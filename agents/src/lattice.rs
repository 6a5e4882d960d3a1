//! Lattice geometry: true cells, the fictitious frame around them, and leader rings.

use crate::ModelError;
use std::collections::VecDeque;

/// A cell by reference indices `(i, j)`: `i` grows to the right (x), `j` upwards (y).
pub type Cell = (u32, u32);

/// The square lattice of `size x size` true cells, stored padded with `depth` layers of
/// fictitious cells on every side so that every true cell has a full neighbourhood.
///
/// Padded storage is row-major by `j`: the cell `(i, j)`, with `-depth <= i, j < size + depth`,
/// sits at `(j + depth) * stride + (i + depth)`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Grid {
    size: usize,
    depth: usize,
}

impl Grid {
    /// A grid of `size` cells per side (at least 2) with a fictitious frame of `depth` (1 or 2).
    pub fn new(size: usize, depth: usize) -> Result<Grid, ModelError> {
        if size < 2 {
            return Err(ModelError::TooSmall { size });
        }
        if !(1..=2).contains(&depth) {
            return Err(ModelError::BadDepth { depth });
        }
        // Padded indices are u32 in the ring plans.
        let padded = (size + 2 * depth) as u128;
        if padded * padded > u32::MAX as u128 {
            return Err(ModelError::TooLarge { size });
        }
        Ok(Grid { size, depth })
    }

    /// Cells per side.
    pub fn size(&self) -> usize {
        self.size
    }

    /// Layers of fictitious cells.
    pub fn depth(&self) -> usize {
        self.depth
    }

    /// Row length of the padded storage.
    pub fn stride(&self) -> usize {
        self.size + 2 * self.depth
    }

    /// Number of true cells.
    pub fn cells(&self) -> usize {
        self.size * self.size
    }

    /// Number of padded cells (true and fictitious).
    pub fn padded_cells(&self) -> usize {
        self.stride() * self.stride()
    }

    /// Padded index of a cell given by signed reference indices.
    #[inline]
    pub fn index(&self, i: isize, j: isize) -> usize {
        let d = self.depth as isize;
        ((j + d) * self.stride() as isize + (i + d)) as usize
    }

    /// Signed reference indices of a padded index.
    #[inline]
    pub fn coords(&self, index: usize) -> (isize, isize) {
        let s = self.stride();
        let d = self.depth as isize;
        ((index % s) as isize - d, (index / s) as isize - d)
    }

    /// Whether `(i, j)` is a true cell.
    #[inline]
    pub fn is_true(&self, i: isize, j: isize) -> bool {
        let n = self.size as isize;
        (0..n).contains(&i) && (0..n).contains(&j)
    }

    /// Padded index deltas of the given neighbour offsets.
    pub fn deltas<const K: usize>(&self, offsets: &[(isize, isize); K]) -> [isize; K] {
        let s = self.stride() as isize;
        offsets.map(|(di, dj)| dj * s + di)
    }

    /// Every fictitious cell with its source: the true cell at `(clamp(i), clamp(j))`.
    pub fn ghosts(&self) -> Vec<(u32, u32)> {
        let d = self.depth as isize;
        let n = self.size as isize;
        let mut out = Vec::with_capacity(self.padded_cells() - self.cells());
        for j in -d..n + d {
            for i in -d..n + d {
                if !self.is_true(i, j) {
                    let src = self.index(i.clamp(0, n - 1), j.clamp(0, n - 1));
                    out.push((self.index(i, j) as u32, src as u32));
                }
            }
        }
        out
    }
}

/// The rings around one leader set: ring `r` is every true cell at Chebyshev distance `r` from
/// the nearest cell of the set; ring 0 is the set itself.
#[derive(Debug, Clone)]
pub struct Rings {
    /// Padded indices of the cells, ring by ring, row-major within a ring.
    order: Vec<u32>,
    /// Ring `r` is `order[starts[r]..starts[r + 1]]`.
    starts: Vec<usize>,
    /// Ring of each true cell, row-major by `j` (index `j * size + i`).
    ring_of: Vec<u32>,
}

impl Rings {
    /// The rings of `set` (non-empty, all cells inside the grid, no repeats).
    pub fn new(grid: &Grid, set: &[Cell]) -> Result<Rings, ModelError> {
        let n = grid.size();
        if set.is_empty() {
            return Err(ModelError::EmptyLeaderSet);
        }
        let mut ring_of = vec![u32::MAX; n * n];
        let mut queue = VecDeque::with_capacity(set.len());
        for &(i, j) in set {
            let (i, j) = (i as usize, j as usize);
            if i >= n || j >= n {
                return Err(ModelError::CellOutside {
                    i: i as u64,
                    j: j as u64,
                    size: n,
                });
            }
            let k = j * n + i;
            if ring_of[k] == 0 {
                return Err(ModelError::RepeatedCell {
                    i: i as u64,
                    j: j as u64,
                });
            }
            ring_of[k] = 0;
            queue.push_back(k);
        }
        // Breadth-first search with king moves: on a square (convex) lattice the number of king
        // moves to the set is exactly the Chebyshev distance to its nearest cell.
        while let Some(k) = queue.pop_front() {
            let (i, j) = ((k % n) as isize, (k / n) as isize);
            let next = ring_of[k] + 1;
            for dj in -1..=1 {
                for di in -1..=1 {
                    let (a, b) = (i + di, j + dj);
                    if (0..n as isize).contains(&a) && (0..n as isize).contains(&b) {
                        let q = b as usize * n + a as usize;
                        if ring_of[q] == u32::MAX {
                            ring_of[q] = next;
                            queue.push_back(q);
                        }
                    }
                }
            }
        }
        let rings = *ring_of.iter().max().expect("non-empty") as usize;
        let mut counts = vec![0usize; rings + 2];
        for &r in &ring_of {
            counts[r as usize + 1] += 1;
        }
        for r in 1..counts.len() {
            counts[r] += counts[r - 1];
        }
        let starts = counts.clone();
        let mut fill = counts;
        let mut order = vec![0u32; n * n];
        for j in 0..n {
            for i in 0..n {
                let r = ring_of[j * n + i] as usize;
                order[fill[r]] = grid.index(i as isize, j as isize) as u32;
                fill[r] += 1;
            }
        }
        Ok(Rings {
            order,
            starts,
            ring_of,
        })
    }

    /// The largest ring `R`.
    pub fn max_ring(&self) -> usize {
        self.starts.len() - 2
    }

    /// Padded indices of the cells of ring `r`, row-major.
    pub fn ring(&self, r: usize) -> &[u32] {
        &self.order[self.starts[r]..self.starts[r + 1]]
    }

    /// Padded indices of the cells of rings `from..to`, ring by ring.
    pub fn rings(&self, from: usize, to: usize) -> &[u32] {
        &self.order[self.starts[from]..self.starts[to]]
    }

    /// Number of cells in rings `from..to`.
    pub fn count(&self, from: usize, to: usize) -> usize {
        self.starts[to] - self.starts[from]
    }

    /// Ring of the true cell `(i, j)`.
    pub fn ring_of(&self, grid: &Grid, i: usize, j: usize) -> usize {
        self.ring_of[j * grid.size() + i] as usize
    }

    /// Size of the largest ring.
    pub fn widest(&self) -> usize {
        self.starts
            .windows(2)
            .map(|w| w[1] - w[0])
            .max()
            .unwrap_or(0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rings_are_chebyshev_distances() {
        let g = Grid::new(7, 2).unwrap();
        let set = [(1, 1), (5, 4)];
        let rings = Rings::new(&g, &set).unwrap();
        for j in 0..7usize {
            for i in 0..7usize {
                let want = set
                    .iter()
                    .map(|&(a, b)| (i as i64 - a as i64).abs().max((j as i64 - b as i64).abs()))
                    .min()
                    .unwrap() as usize;
                assert_eq!(rings.ring_of(&g, i, j), want, "cell ({i},{j})");
            }
        }
        let total: usize = (0..=rings.max_ring()).map(|r| rings.ring(r).len()).sum();
        assert_eq!(total, 49);
    }

    #[test]
    fn ghosts_copy_the_clamped_cell() {
        let g = Grid::new(3, 2).unwrap();
        let ghosts = g.ghosts();
        assert_eq!(ghosts.len(), 49 - 9);
        for (ghost, src) in ghosts {
            let (gi, gj) = g.coords(ghost as usize);
            assert_eq!(g.coords(src as usize), (gi.clamp(0, 2), gj.clamp(0, 2)));
        }
    }
}
