//! Schur-complement elimination of a group of variables.
//!
//! With the unknowns split into kept `k` and eliminated `e`,
//! `[[H_kk, H_ke], [H_ek, H_ee]] [x_k; x_e] = [b_k; b_e]` is solved as
//! `S x_k = b_k - H_ke H_ee^-1 b_e` with `S = H_kk - H_ke H_ee^-1 H_ek`,
//! then `x_e = H_ee^-1 (b_e - H_ek x_k)`. The eliminated variables must not
//! share a factor with each other, so that `H_ee` is block diagonal and its
//! inverse is cheap: the per-pixel depths of the structure graph and the
//! points of bundle adjustment have this form.

use nalgebra::DMatrix;

use super::{BlockSparseMatrix, BlockStructure, LinearSolver, SparseCholesky};
use crate::{GraphError, Key};

/// Predicate choosing the eliminated variables by key and dimension.
pub type EliminationPredicate = Box<dyn Fn(Key, usize) -> bool + Send + Sync>;

/// Schur-complement solver over an inner solver for the reduced system.
pub struct SchurComplement<S: LinearSolver = SparseCholesky> {
    eliminate: EliminationPredicate,
    inner: S,
    plan: Option<Plan>,
}

struct Plan {
    /// Reduced index of each block, or `None` if eliminated.
    reduced: Vec<Option<usize>>,
    /// Eliminated blocks with their kept neighbours (original indices).
    eliminated: Vec<(usize, Vec<usize>)>,
    s: BlockSparseMatrix,
}

impl SchurComplement<SparseCholesky> {
    /// Eliminates every variable for which `eliminate(key, dim)` is true;
    /// the reduced system is solved by a single-threaded [`SparseCholesky`].
    pub fn new(eliminate: impl Fn(Key, usize) -> bool + Send + Sync + 'static) -> Self {
        Self::with_inner(eliminate, SparseCholesky::new())
    }
}

impl<S: LinearSolver> SchurComplement<S> {
    /// As [`new`](SchurComplement::new) with a chosen inner solver.
    pub fn with_inner(
        eliminate: impl Fn(Key, usize) -> bool + Send + Sync + 'static,
        inner: S,
    ) -> Self {
        Self {
            eliminate: Box::new(eliminate),
            inner,
            plan: None,
        }
    }
}

/// Reads block `(i, j)` (any order) of the symmetric matrix as a dense
/// `dim_i x dim_j` matrix (zero if not in the pattern).
fn read_block(a: &BlockSparseMatrix, i: usize, j: usize) -> DMatrix<f64> {
    let s = a.structure();
    a.block(i, j)
        .unwrap_or_else(|| DMatrix::zeros(s.dims[i], s.dims[j]))
}

fn not_positive(key: Key) -> GraphError {
    GraphError::LinearSolver(format!(
        "Schur complement: block of eliminated variable {key} is not positive definite"
    ))
}

impl<S: LinearSolver> LinearSolver for SchurComplement<S> {
    fn name(&self) -> &'static str {
        "schur-complement"
    }

    fn analyze(&mut self, a: &BlockSparseMatrix) -> Result<(), GraphError> {
        let st = a.structure();
        let nb = st.len();
        let elim: Vec<bool> = (0..nb)
            .map(|b| (self.eliminate)(st.keys[b], st.dims[b]))
            .collect();
        // Neighbours of each block (both triangles).
        let mut nbrs: Vec<Vec<usize>> = vec![Vec::new(); nb];
        for j in 0..nb {
            for &i in &st.rows[j] {
                if i != j {
                    if elim[i] && elim[j] {
                        return Err(GraphError::LinearSolver(format!(
                            "Schur complement: eliminated variables {} and {} share a factor",
                            st.keys[i], st.keys[j]
                        )));
                    }
                    nbrs[i].push(j);
                    nbrs[j].push(i);
                }
            }
        }
        let mut reduced = vec![None; nb];
        let mut keys = Vec::new();
        let mut dims = Vec::new();
        let mut offsets = vec![0];
        for b in 0..nb {
            if !elim[b] {
                reduced[b] = Some(keys.len());
                keys.push(st.keys[b]);
                dims.push(st.dims[b]);
                offsets.push(offsets[offsets.len() - 1] + st.dims[b]);
            }
        }
        if keys.is_empty() {
            return Err(GraphError::LinearSolver(
                "Schur complement: every variable would be eliminated".into(),
            ));
        }
        let mut rows: Vec<Vec<usize>> = (0..keys.len()).map(|j| vec![j]).collect();
        for j in 0..nb {
            if let Some(rj) = reduced[j] {
                for &i in &st.rows[j] {
                    if let Some(ri) = reduced[i]
                        && ri != rj
                    {
                        rows[rj].push(ri);
                    }
                }
            }
        }
        let mut eliminated = Vec::new();
        for b in 0..nb {
            if elim[b] {
                let mut kn: Vec<usize> = nbrs[b].clone();
                kn.sort_unstable();
                kn.dedup();
                for (x, &p) in kn.iter().enumerate() {
                    for &q in &kn[..=x] {
                        let (rp, rq) = (reduced[p].unwrap_or(0), reduced[q].unwrap_or(0));
                        let (hi, lo) = if rp >= rq { (rp, rq) } else { (rq, rp) };
                        if hi != lo {
                            rows[lo].push(hi);
                        }
                    }
                }
                eliminated.push((b, kn));
            }
        }
        for r in &mut rows {
            r.sort_unstable();
            r.dedup();
        }
        let s = BlockSparseMatrix::new(BlockStructure {
            keys,
            dims,
            offsets,
            rows,
        });
        self.inner.analyze(&s)?;
        self.plan = Some(Plan {
            reduced,
            eliminated,
            s,
        });
        Ok(())
    }

    fn solve(&mut self, a: &BlockSparseMatrix, b: &[f64]) -> Result<Vec<f64>, GraphError> {
        let plan = self
            .plan
            .as_mut()
            .ok_or_else(|| GraphError::LinearSolver("solve called before analyze".into()))?;
        let st = a.structure();
        let nb = st.len();
        let s = &mut plan.s;
        s.clear();
        let sst = s.structure().clone();
        let mut rhs = vec![0.0; sst.n()];
        // S <- H_kk, rhs <- b_k.
        for j in 0..nb {
            let Some(rj) = plan.reduced[j] else { continue };
            rhs[sst.offsets[rj]..sst.offsets[rj] + st.dims[j]]
                .copy_from_slice(&b[st.offsets[j]..st.offsets[j] + st.dims[j]]);
            for &i in &st.rows[j] {
                if let Some(ri) = plan.reduced[i] {
                    let m = read_block(a, i, j);
                    let slot = s.slot(ri, rj).ok_or_else(|| {
                        GraphError::LinearSolver("Schur pattern is missing a block".into())
                    })?;
                    s.add_block(slot, ri, rj, m.as_slice());
                }
            }
        }
        // Subtract H_ke H_ee^-1 H_ek and H_ke H_ee^-1 b_e. Per eliminated
        // block: D^-1 (dim_e x dim_e) and the couplings B_p = H_pe
        // (dim_p x dim_e each, column-major, concatenated), kept for the
        // back-substitution. Flat buffers: no allocation per block beyond
        // these two vectors.
        let mut elim_data: Vec<(Vec<f64>, Vec<f64>)> = Vec::with_capacity(plan.eliminated.len());
        let mut m = Vec::new();
        for (e, kn) in &plan.eliminated {
            let de = st.dims[*e];
            let d = read_block(a, *e, *e);
            let di: Vec<f64> = if de == 1 {
                if !(d[(0, 0)] > 0.0) {
                    return Err(not_positive(st.keys[*e]));
                }
                vec![1.0 / d[(0, 0)]]
            } else {
                let c = nalgebra::Cholesky::new(d).ok_or_else(|| not_positive(st.keys[*e]))?;
                c.inverse().as_slice().to_vec()
            };
            let mut bs = Vec::new();
            for &p in kn {
                let o = bs.len();
                bs.resize(o + st.dims[p] * de, 0.0);
                a.block_into(p, *e, &mut bs[o..]);
            }
            // W_p = B_p D^-1 (dim_p x dim_e), column-major.
            let mut w = vec![0.0; bs.len()];
            let mut o = 0;
            for &p in kn {
                let dp = st.dims[p];
                for c in 0..de {
                    for k in 0..de {
                        let f = di[c * de + k];
                        for r in 0..dp {
                            w[o + c * dp + r] += bs[o + k * dp + r] * f;
                        }
                    }
                }
                o += dp * de;
            }
            let be = &b[st.offsets[*e]..st.offsets[*e] + de];
            let mut op = 0;
            for (x, &p) in kn.iter().enumerate() {
                let (rp, dp) = (plan.reduced[p].unwrap_or(0), st.dims[p]);
                for r in 0..dp {
                    let v: f64 = (0..de).map(|c| w[op + c * dp + r] * be[c]).sum();
                    rhs[sst.offsets[rp] + r] -= v;
                }
                let mut oq = 0;
                for &q in &kn[..=x] {
                    let (rq, dq) = (plan.reduced[q].unwrap_or(0), st.dims[q]);
                    // -(W_p B_q^T): dim_p x dim_q; stored as block (hi, lo).
                    let (hi, lo, dh, dl, swap) = if rp >= rq {
                        (rp, rq, dp, dq, false)
                    } else {
                        (rq, rp, dq, dp, true)
                    };
                    m.clear();
                    m.resize(dh * dl, 0.0);
                    for cq in 0..dq {
                        for r in 0..dp {
                            let v: f64 = (0..de)
                                .map(|c| w[op + c * dp + r] * bs[oq + c * dq + cq])
                                .sum();
                            if swap {
                                m[r * dh + cq] -= v;
                            } else {
                                m[cq * dh + r] -= v;
                            }
                        }
                    }
                    let slot = s.slot(hi, lo).ok_or_else(|| {
                        GraphError::LinearSolver("Schur pattern is missing a block".into())
                    })?;
                    s.add_block(slot, hi, lo, &m);
                    oq += dq * de;
                }
                op += dp * de;
            }
            elim_data.push((di, bs));
        }
        let xk = self.inner.solve(s, &rhs)?;
        let mut x = vec![0.0; st.n()];
        for j in 0..nb {
            if let Some(rj) = plan.reduced[j] {
                x[st.offsets[j]..st.offsets[j] + st.dims[j]]
                    .copy_from_slice(&xk[sst.offsets[rj]..sst.offsets[rj] + st.dims[j]]);
            }
        }
        // x_e = D^-1 (b_e - sum_p B_p^T x_p).
        for ((e, kn), (di, bs)) in plan.eliminated.iter().zip(&elim_data) {
            let (oe, de) = (st.offsets[*e], st.dims[*e]);
            let mut r: Vec<f64> = b[oe..oe + de].to_vec();
            let mut o = 0;
            for &p in kn {
                let (op_, dp) = (st.offsets[p], st.dims[p]);
                for (c, rc) in r.iter_mut().enumerate() {
                    *rc -= (0..dp)
                        .map(|k| bs[o + c * dp + k] * x[op_ + k])
                        .sum::<f64>();
                }
                o += dp * de;
            }
            for c in 0..de {
                x[oe + c] = (0..de).map(|k| di[k * de + c] * r[k]).sum();
            }
        }
        Ok(x)
    }
}
