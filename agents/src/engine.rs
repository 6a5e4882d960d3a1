//! The single-process engine: every leader set's history swept ring by ring, then superposed.
//!
//! This is the reference path of the law (MODEL.md, "One time step"). Each history is held in
//! one padded displacement array per component; the fictitious frame lives inside it. Ring `r` is
//! computed from the array as it stands (rings `< r` already at step `m`, rings `>= r` and every
//! ghost still at step `m - 1`), written to a scratch buffer, then stored: that is exactly the
//! dependency rule, without any per-neighbour test. Ghosts are refreshed after the last ring.

use crate::kernel::Kernel;
use crate::lattice::{Cell, Grid, Rings};
use crate::law::Law;
use crate::motion::Motion;
use crate::{ModelError, Scenario};

/// One leader set's history `u_a`: its rings, its motion and its displacement field.
#[derive(Debug, Clone)]
struct History {
    rings: Rings,
    motion: Motion,
    /// The set's displacement at the current step.
    d: [f64; 2],
    ux: Vec<f64>,
    uy: Vec<f64>,
}

/// A virtual configuration `V_r` of one history, handed to an observer during a step.
#[derive(Debug)]
pub struct VirtualView<'a> {
    /// Index of the leader set whose history this is.
    pub set: usize,
    /// The ring just completed (`0` is `V0`, leaders moved).
    pub ring: usize,
    grid: &'a Grid,
    ux: &'a [f64],
    uy: &'a [f64],
}

impl VirtualView<'_> {
    /// Positions `X + u_a` of the true cells, interleaved `x, y`, row-major by `j`.
    pub fn positions_into(&self, out: &mut Vec<f64>) {
        let n = self.grid.size();
        out.clear();
        for j in 0..n {
            for i in 0..n {
                let k = self.grid.index(i as isize, j as isize);
                out.push(i as f64 + self.ux[k]);
                out.push(j as f64 + self.uy[k]);
            }
        }
    }
}

/// The saved state of an engine: enough to continue a run bit for bit.
#[derive(Debug, Clone, PartialEq)]
pub struct EngineState {
    /// The step the state is at.
    pub step: u64,
    /// Each history's padded `(ux, uy)`, ghosts included, in set order.
    pub fields: Vec<(Vec<f64>, Vec<f64>)>,
    /// Each set's displacement at `step`.
    pub leader_displacements: Vec<[f64; 2]>,
}

/// The swarm evolving under one law with one or more superposed leader sets.
#[derive(Debug, Clone)]
pub struct Engine {
    grid: Grid,
    law: Law,
    kernel: Kernel,
    ghosts: Vec<(u32, u32)>,
    histories: Vec<History>,
    /// Leader cells as (row-major true index, set).
    leader_cells: Vec<(usize, usize)>,
    step: u64,
    scratch: Vec<f64>,
}

impl Engine {
    /// Builds the engine at `C(0)`, the reference configuration.
    pub fn new(scenario: &Scenario) -> Result<Engine, ModelError> {
        let grid = Grid::new(scenario.size, scenario.law.depth())?;
        if scenario.leaders.is_empty() {
            return Err(ModelError::NoLeaders);
        }
        let n = grid.size();
        let mut owner = vec![usize::MAX; n * n];
        let mut leader_cells = Vec::new();
        let mut histories = Vec::with_capacity(scenario.leaders.len());
        for (set, spec) in scenario.leaders.iter().enumerate() {
            let rings = Rings::new(&grid, &spec.cells)?;
            for &(i, j) in &spec.cells {
                let k = j as usize * n + i as usize;
                if owner[k] != usize::MAX {
                    return Err(ModelError::OverlappingSets {
                        i: i as u64,
                        j: j as u64,
                        a: owner[k],
                        b: set,
                    });
                }
                owner[k] = set;
                leader_cells.push((k, set));
            }
            histories.push(History {
                rings,
                motion: spec.motion.clone(),
                d: [0.0, 0.0],
                ux: vec![0.0; grid.padded_cells()],
                uy: vec![0.0; grid.padded_cells()],
            });
        }
        leader_cells.sort_unstable();
        let widest = histories
            .iter()
            .map(|h| h.rings.widest())
            .max()
            .unwrap_or(0);
        Ok(Engine {
            grid,
            law: scenario.law,
            kernel: Kernel::new(&grid, scenario.law),
            ghosts: grid.ghosts(),
            histories,
            leader_cells,
            step: 0,
            scratch: Kernel::scratch(widest),
        })
    }

    /// Bytes an engine for this lattice and number of sets holds, for checking before building.
    pub fn estimated_bytes(size: usize, depth: usize, sets: usize) -> u128 {
        let padded = (size as u128 + 2 * depth as u128).pow(2);
        let cells = (size as u128).pow(2);
        // Per history: two f64 fields (padded), the ring order (u32) and ring map (u32).
        let per_history = padded * 16 + cells * 8;
        per_history * sets as u128 + cells * 16
    }

    /// The lattice.
    pub fn grid(&self) -> &Grid {
        &self.grid
    }

    /// The law.
    pub fn law(&self) -> Law {
        self.law
    }

    /// The current step `m` (0 before the first step).
    pub fn step(&self) -> u64 {
        self.step
    }

    /// Number of leader sets (histories).
    pub fn sets(&self) -> usize {
        self.histories.len()
    }

    /// The rings of set `set`.
    pub fn rings(&self, set: usize) -> &Rings {
        &self.histories[set].rings
    }

    /// Each set's displacement at the current step.
    pub fn leader_displacements(&self) -> Vec<[f64; 2]> {
        self.histories.iter().map(|h| h.d).collect()
    }

    /// The prescribed displacements of every set for step `m` (live sets give zero).
    pub fn prescribed(&self, m: u64) -> Vec<[f64; 2]> {
        self.histories
            .iter()
            .map(|h| h.motion.displacement(m))
            .collect()
    }

    /// Advances one step with the prescribed motions.
    pub fn advance(&mut self) {
        let ds = self.prescribed(self.step + 1);
        self.advance_with(&ds, None);
    }

    /// Advances one step with the given set displacements `d_a(m)` (one per set, in order),
    /// calling `observer` with every virtual configuration `V0..VR` of every history.
    pub fn advance_with(
        &mut self,
        ds: &[[f64; 2]],
        mut observer: Option<&mut dyn FnMut(VirtualView<'_>)>,
    ) {
        assert_eq!(
            ds.len(),
            self.histories.len(),
            "one displacement per leader set"
        );
        self.step += 1;
        let kernel = self.kernel;
        for (set, h) in self.histories.iter_mut().enumerate() {
            h.d = ds[set];
            for &k in h.rings.ring(0) {
                h.ux[k as usize] = h.d[0];
                h.uy[k as usize] = h.d[1];
            }
            if let Some(obs) = observer.as_deref_mut() {
                obs(VirtualView {
                    set,
                    ring: 0,
                    grid: &self.grid,
                    ux: &h.ux,
                    uy: &h.uy,
                });
            }
            for r in 1..=h.rings.max_ring() {
                kernel.ring(&mut h.ux, &mut h.uy, h.rings.ring(r), &mut self.scratch);
                if let Some(obs) = observer.as_deref_mut() {
                    obs(VirtualView {
                        set,
                        ring: r,
                        grid: &self.grid,
                        ux: &h.ux,
                        uy: &h.uy,
                    });
                }
            }
            for &(g, s) in &self.ghosts {
                h.ux[g as usize] = h.ux[s as usize];
                h.uy[g as usize] = h.uy[s as usize];
            }
        }
    }

    /// Displacement of the true cell at row-major index `k` in the configuration: its set's
    /// `d_a(m)` for a leader cell, else the sum of every history's displacement in set order.
    #[inline]
    fn displacement(&self, k: usize, leader: Option<usize>) -> [f64; 2] {
        if let Some(set) = leader {
            return self.histories[set].d;
        }
        let n = self.grid.size();
        let p = self.grid.index((k % n) as isize, (k / n) as isize);
        let mut u = [self.histories[0].ux[p], self.histories[0].uy[p]];
        for h in &self.histories[1..] {
            u[0] += h.ux[p];
            u[1] += h.uy[p];
        }
        u
    }

    /// The configuration `C(m)`: positions `X + u` of the true cells, interleaved `x, y`,
    /// row-major by `j` (cell `(i, j)` at `2 * (j * size + i)`).
    pub fn positions_into(&self, out: &mut Vec<f64>) {
        let n = self.grid.size();
        out.clear();
        out.reserve(2 * n * n);
        let mut leaders = self.leader_cells.iter().peekable();
        for k in 0..n * n {
            let leader = match leaders.peek() {
                Some(&&(lk, set)) if lk == k => {
                    leaders.next();
                    Some(set)
                }
                _ => None,
            };
            let u = self.displacement(k, leader);
            out.push((k % n) as f64 + u[0]);
            out.push((k / n) as f64 + u[1]);
        }
    }

    /// The configuration as a fresh vector (see [`Engine::positions_into`]).
    pub fn positions(&self) -> Vec<f64> {
        let mut out = Vec::new();
        self.positions_into(&mut out);
        out
    }

    /// The fictitious cells: `(i, j, x, y)` row-major by `j` over the padded grid, each at its
    /// reference position plus the configuration displacement of its source cell.
    pub fn ghost_positions(&self) -> Vec<(i64, i64, f64, f64)> {
        let n = self.grid.size();
        let leader_of = |k: usize| {
            self.leader_cells
                .binary_search_by_key(&k, |&(lk, _)| lk)
                .ok()
                .map(|at| self.leader_cells[at].1)
        };
        self.ghosts
            .iter()
            .map(|&(g, s)| {
                let (gi, gj) = self.grid.coords(g as usize);
                let (si, sj) = self.grid.coords(s as usize);
                let k = sj as usize * n + si as usize;
                let u = self.displacement(k, leader_of(k));
                (gi as i64, gj as i64, gi as f64 + u[0], gj as f64 + u[1])
            })
            .collect()
    }

    /// The leader cells of every set, as `(cell, set)`.
    pub fn leader_cells(&self) -> Vec<(Cell, usize)> {
        let n = self.grid.size();
        self.leader_cells
            .iter()
            .map(|&(k, set)| (((k % n) as u32, (k / n) as u32), set))
            .collect()
    }

    /// The state needed to continue this run bit for bit.
    pub fn state(&self) -> EngineState {
        EngineState {
            step: self.step,
            fields: self
                .histories
                .iter()
                .map(|h| (h.ux.clone(), h.uy.clone()))
                .collect(),
            leader_displacements: self.leader_displacements(),
        }
    }

    /// Restores a state saved by [`Engine::state`] from an engine of the same scenario.
    pub fn restore(&mut self, state: &EngineState) -> Result<(), ModelError> {
        let padded = self.grid.padded_cells();
        let fits = state.fields.len() == self.histories.len()
            && state.leader_displacements.len() == self.histories.len()
            && state
                .fields
                .iter()
                .all(|(x, y)| x.len() == padded && y.len() == padded);
        if !fits {
            return Err(ModelError::StateMismatch);
        }
        for (h, ((x, y), d)) in self
            .histories
            .iter_mut()
            .zip(state.fields.iter().zip(&state.leader_displacements))
        {
            h.ux.copy_from_slice(x);
            h.uy.copy_from_slice(y);
            h.d = *d;
        }
        self.step = state.step;
        Ok(())
    }
}
