//! Linearisation and assembly of the normal equations, shared by the
//! optimisers.
//!
//! The structure (which variables are free, the block pattern of `H`, the
//! slot of every factor's blocks) is computed once. Each linearisation then
//! evaluates the factors in parallel, each writing its whitened, robustly
//! reweighted `J_a^T J_b` blocks and `J_a^T b` into its own part of one
//! arena, and scatters the arena into `H` and `g` in factor order (so the
//! result does not depend on the thread count).

use rayon::prelude::*;

use crate::factor::{FactorVars, Jacobians};
use crate::graph::with_factor;
use crate::linear::{BlockSparseMatrix, BlockStructure, LinearSolver};
use crate::{FactorGraph, GraphError, Values};

#[inline]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// A factor's pair of free variables and where their block goes.
#[derive(Clone, Copy, Debug)]
struct Pair {
    /// Slot in `H`.
    slot: usize,
    /// Block row and column, `row >= col`.
    row: usize,
    col: usize,
    /// The factor's key indices for the row and the column.
    k_row: usize,
    k_col: usize,
}

struct FactorPlan {
    positions: Vec<usize>,
    jac_offsets: Vec<usize>,
    /// Block index of each key, `None` for fixed keys.
    blocks: Vec<Option<usize>>,
    pairs: Vec<Pair>,
    /// Start of this factor's contributions in the arena.
    arena_start: usize,
}

/// The normal equations at the current linearisation point.
pub(crate) struct Problem {
    plans: Vec<FactorPlan>,
    /// Values position of each block.
    block_positions: Vec<usize>,
    arena: Vec<f64>,
    /// Per-factor `0.5 w |b|^2`, the linear error at a zero step.
    lin_err: Vec<f64>,
    pub h: BlockSparseMatrix,
    pub g: Vec<f64>,
}

impl Problem {
    /// Plans the system for `graph` at the layout of `values`, with the
    /// blocks in the order the solver asks for (see
    /// [`LinearSolver::block_ordering`]).
    pub fn new(
        graph: &FactorGraph,
        values: &Values,
        solver: &mut dyn LinearSolver,
    ) -> Result<Self, GraphError> {
        let positions = graph.factor_positions(values)?;
        let fixed = graph.fixed_keys();
        // Free blocks in values order.
        let mut used = vec![false; values.len()];
        for (f, pos) in graph.factors().iter().zip(&positions) {
            for (&k, &p) in f.keys().iter().zip(pos) {
                if !fixed.contains(&k) {
                    used[p] = true;
                }
            }
        }
        let mut block_of_position = vec![None; values.len()];
        let mut block_positions = Vec::new();
        let (mut keys, mut dims, mut offsets) = (Vec::new(), Vec::new(), vec![0]);
        for (p, &u) in used.iter().enumerate() {
            if u {
                block_of_position[p] = Some(block_positions.len());
                block_positions.push(p);
                let d = values.slots()[p].dim();
                keys.push(values.keys()[p]);
                dims.push(d);
                offsets.push(offsets[offsets.len() - 1] + d);
            }
        }
        let nb = block_positions.len();
        let mut rows: Vec<Vec<usize>> = (0..nb).map(|j| vec![j]).collect();
        let mut plans = Vec::with_capacity(graph.len());
        for (fi, (f, pos)) in graph.factors().iter().zip(positions).enumerate() {
            let keys = f.keys();
            if let Some(k) = (1..keys.len()).find(|&a| keys[..a].contains(&keys[a])) {
                return Err(GraphError::InvalidFactor {
                    factor: fi,
                    message: format!("key {} appears twice", keys[k]),
                });
            }
            let mut jac_offsets = vec![0];
            for &p in &pos {
                jac_offsets.push(jac_offsets[jac_offsets.len() - 1] + values.slots()[p].dim());
            }
            let blocks: Vec<Option<usize>> = f
                .keys()
                .iter()
                .zip(&pos)
                .map(|(k, &p)| {
                    if fixed.contains(k) {
                        None
                    } else {
                        block_of_position[p]
                    }
                })
                .collect();
            for a in blocks.iter().flatten() {
                for b in blocks.iter().flatten() {
                    if a > b {
                        rows[*b].push(*a);
                    }
                }
            }
            plans.push(FactorPlan {
                positions: pos,
                jac_offsets,
                blocks,
                pairs: Vec::new(),
                arena_start: 0,
            });
        }
        for r in &mut rows {
            r.sort_unstable();
            r.dedup();
        }
        if let Some(perm) = solver.block_ordering(&rows)? {
            // perm[new] = old: relabel the blocks and rebuild the pattern.
            if perm.len() != nb {
                return Err(GraphError::LinearSolver(
                    "block ordering has the wrong length".into(),
                ));
            }
            let mut new_of_old = vec![usize::MAX; nb];
            for (new, &old) in perm.iter().enumerate() {
                new_of_old[old] = new;
            }
            if new_of_old.contains(&usize::MAX) {
                return Err(GraphError::LinearSolver(
                    "block ordering is not a permutation".into(),
                ));
            }
            block_positions = perm.iter().map(|&o| block_positions[o]).collect();
            keys = perm.iter().map(|&o| keys[o]).collect();
            dims = perm.iter().map(|&o| dims[o]).collect();
            offsets = vec![0];
            for d in &dims {
                offsets.push(offsets[offsets.len() - 1] + d);
            }
            rows = (0..nb).map(|j| vec![j]).collect();
            for plan in &mut plans {
                for b in plan.blocks.iter_mut().flatten() {
                    *b = new_of_old[*b];
                }
                for a in plan.blocks.iter().flatten() {
                    for b in plan.blocks.iter().flatten() {
                        if a > b {
                            rows[*b].push(*a);
                        }
                    }
                }
            }
            for r in &mut rows {
                r.sort_unstable();
                r.dedup();
            }
        }
        let h = BlockSparseMatrix::new(BlockStructure {
            keys,
            dims: dims.clone(),
            offsets,
            rows,
        });
        let mut arena_len = 0;
        for plan in &mut plans {
            plan.arena_start = arena_len;
            let free: Vec<(usize, usize)> = plan
                .blocks
                .iter()
                .enumerate()
                .filter_map(|(k, b)| b.map(|b| (k, b)))
                .collect();
            for &(ka, a) in &free {
                for &(kb, b) in &free {
                    if a >= b {
                        let slot = h.slot(a, b).ok_or_else(|| {
                            GraphError::LinearSolver("internal: block missing from pattern".into())
                        })?;
                        plan.pairs.push(Pair {
                            slot,
                            row: a,
                            col: b,
                            k_row: ka,
                            k_col: kb,
                        });
                        arena_len += dims[a] * dims[b];
                    }
                }
            }
            arena_len += free.iter().map(|&(_, b)| dims[b]).sum::<usize>();
        }
        let n = h.n();
        Ok(Self {
            lin_err: vec![0.0; plans.len()],
            plans,
            block_positions,
            arena: vec![0.0; arena_len],
            h,
            g: vec![0.0; n],
        })
    }

    /// Number of scalar unknowns.
    pub fn n(&self) -> usize {
        self.h.n()
    }

    /// Values positions of each factor's keys.
    pub fn positions(&self) -> Vec<Vec<usize>> {
        self.plans.iter().map(|p| p.positions.clone()).collect()
    }

    /// Linearises at `values`: fills `h` and `g` (`g = J^T b`, so the step
    /// solves `H d = -g`) and returns the linear error at a zero step.
    pub fn linearize(&mut self, graph: &FactorGraph, values: &Values) -> Result<f64, GraphError> {
        let dims = &self.h.structure().dims;
        // Split the arena into per-factor chunks.
        let mut chunks: Vec<&mut [f64]> = Vec::with_capacity(self.plans.len());
        let mut rest: &mut [f64] = &mut self.arena;
        for (i, plan) in self.plans.iter().enumerate() {
            let end = self
                .plans
                .get(i + 1)
                .map_or(plan.arena_start + rest.len(), |p| p.arena_start);
            let (head, tail) = rest.split_at_mut(end - plan.arena_start);
            chunks.push(head);
            rest = tail;
        }
        let slots = values.slots();
        graph
            .factors()
            .par_iter()
            .zip(self.plans.par_iter())
            .zip(chunks.into_par_iter())
            .zip(self.lin_err.par_iter_mut())
            .enumerate()
            .try_for_each_init(
                || (Vec::new(), Vec::new()),
                |(r, jbuf), (fi, (((f, plan), chunk), lin))| {
                    let rows = f.residual_dim();
                    let cols = plan.jac_offsets[plan.jac_offsets.len() - 1];
                    r.clear();
                    r.resize(rows, 0.0);
                    jbuf.clear();
                    jbuf.resize(rows * cols, 0.0);
                    let vars = FactorVars::new(f.keys(), slots, &plan.positions);
                    let mut jac = Jacobians::new(jbuf, rows, &plan.jac_offsets);
                    f.evaluate(&vars, r, Some(&mut jac))
                        .map_err(|e| with_factor(e, fi))?;
                    let noise = f.noise();
                    noise.model.whiten(r);
                    noise.model.whiten_columns(jbuf, cols);
                    let e2: f64 = r.iter().map(|v| v * v).sum();
                    if !e2.is_finite() || !jbuf.iter().all(|v| v.is_finite()) {
                        return Err(GraphError::NonFinite { factor: fi });
                    }
                    let w = noise.robust.as_ref().map_or(1.0, |l| l.weight(e2.sqrt()));
                    *lin = 0.5 * w * e2;
                    // Products with the weight folded in: w J_a^T J_b, w J_a^T b.
                    let mut out = 0;
                    for pair in &plan.pairs {
                        let (dr, dc) = (dims[pair.row], dims[pair.col]);
                        let (or, oc) = (plan.jac_offsets[pair.k_row], plan.jac_offsets[pair.k_col]);
                        let j_row = &jbuf[or * rows..(or + dr) * rows];
                        let j_col = &jbuf[oc * rows..(oc + dc) * rows];
                        let block = &mut chunk[out..out + dr * dc];
                        for (jc, dst) in j_col.chunks_exact(rows).zip(block.chunks_exact_mut(dr)) {
                            for (jr, d) in j_row.chunks_exact(rows).zip(dst.iter_mut()) {
                                *d = w * dot(jr, jc);
                            }
                        }
                        out += dr * dc;
                    }
                    for (k, b) in plan.blocks.iter().enumerate() {
                        if let Some(b) = b {
                            let d = dims[*b];
                            let o = plan.jac_offsets[k];
                            let jk = &jbuf[o * rows..(o + d) * rows];
                            for (jc, g) in jk.chunks_exact(rows).zip(&mut chunk[out..out + d]) {
                                *g = w * dot(jc, r);
                            }
                            out += d;
                        }
                    }
                    Ok(())
                },
            )?;
        // Serial scatter in factor order.
        self.h.clear();
        self.g.iter_mut().for_each(|v| *v = 0.0);
        let offsets = self.h.structure().offsets.clone();
        let dims = self.h.structure().dims.clone();
        for plan in &self.plans {
            let mut at = plan.arena_start;
            for pair in &plan.pairs {
                let len = dims[pair.row] * dims[pair.col];
                self.h
                    .add_block(pair.slot, pair.row, pair.col, &self.arena[at..at + len]);
                at += len;
            }
            for b in plan.blocks.iter().flatten() {
                let d = dims[*b];
                for (gv, a) in self.g[offsets[*b]..offsets[*b] + d]
                    .iter_mut()
                    .zip(&self.arena[at..at + d])
                {
                    *gv += a;
                }
                at += d;
            }
        }
        Ok(self.lin_err.iter().sum())
    }

    /// `values` moved by the step `delta` (one retraction per free block).
    pub fn retract(&self, values: &Values, delta: &[f64]) -> Values {
        let mut out = values.clone();
        let st = self.h.structure();
        let slots = out.slots_mut();
        for (b, &p) in self.block_positions.iter().enumerate() {
            slots[p].retract_in_place(&delta[st.offsets[b]..st.offsets[b + 1]]);
        }
        out
    }
}
