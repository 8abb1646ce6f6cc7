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
/// `dim_i x dim_j` matrix.
fn read_block(a: &BlockSparseMatrix, i: usize, j: usize) -> DMatrix<f64> {
    let s = a.structure();
    let (di, dj) = (s.dims[i], s.dims[j]);
    let (oi, oj) = (s.offsets[i], s.offsets[j]);
    let mut m = DMatrix::zeros(di, dj);
    // Walk the stored columns of the lower block and place entries.
    let (lo, hi, transpose) = if i >= j { (i, j, false) } else { (j, i, true) };
    let (olo, ohi, dhi) = (s.offsets[lo], s.offsets[hi], s.dims[hi]);
    for c in ohi..ohi + dhi {
        for p in a.col_ptr()[c]..a.col_ptr()[c + 1] {
            let r = a.row_idx()[p];
            if r < olo || r >= olo + s.dims[lo] {
                continue;
            }
            let v = a.values()[p];
            let (gr, gc) = if transpose { (c, r) } else { (r, c) };
            m[(gr - oi, gc - oj)] = v;
            if lo == hi {
                m[(gc - oj, gr - oi)] = v;
            }
        }
    }
    m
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
        // Subtract H_ke H_ee^-1 H_ek and H_ke H_ee^-1 b_e.
        let mut d_inv = Vec::with_capacity(plan.eliminated.len());
        let mut coupling = Vec::with_capacity(plan.eliminated.len());
        for (e, kn) in &plan.eliminated {
            let d = read_block(a, *e, *e);
            let de = nalgebra::Cholesky::new(d).ok_or_else(|| {
                GraphError::LinearSolver(format!(
                    "Schur complement: block of eliminated variable {} is not positive definite",
                    st.keys[*e]
                ))
            })?;
            let di = de.inverse();
            let be = nalgebra::DVector::from_column_slice(
                &b[st.offsets[*e]..st.offsets[*e] + st.dims[*e]],
            );
            let bs: Vec<DMatrix<f64>> = kn.iter().map(|&p| read_block(a, p, *e)).collect();
            for (x, &p) in kn.iter().enumerate() {
                let rp = plan.reduced[p].unwrap_or(0);
                let bp_di = &bs[x] * &di;
                let r = &bp_di * &be;
                for (t, v) in rhs[sst.offsets[rp]..sst.offsets[rp] + st.dims[p]]
                    .iter_mut()
                    .zip(r.iter())
                {
                    *t -= v;
                }
                for (y, &q) in kn[..=x].iter().enumerate() {
                    let rq = plan.reduced[q].unwrap_or(0);
                    // Block (p, q) with p >= q in original order (kn sorted).
                    let m = -(&bp_di * bs[y].transpose());
                    let (hi, lo, m) = if rp >= rq {
                        (rp, rq, m)
                    } else {
                        (rq, rp, m.transpose())
                    };
                    let slot = s.slot(hi, lo).ok_or_else(|| {
                        GraphError::LinearSolver("Schur pattern is missing a block".into())
                    })?;
                    s.add_block(slot, hi, lo, m.as_slice());
                }
            }
            d_inv.push(di);
            coupling.push(bs);
        }
        let xk = self.inner.solve(s, &rhs)?;
        let mut x = vec![0.0; st.n()];
        for j in 0..nb {
            if let Some(rj) = plan.reduced[j] {
                x[st.offsets[j]..st.offsets[j] + st.dims[j]]
                    .copy_from_slice(&xk[sst.offsets[rj]..sst.offsets[rj] + st.dims[j]]);
            }
        }
        for (((e, kn), di), bs) in plan.eliminated.iter().zip(&d_inv).zip(&coupling) {
            let oe = st.offsets[*e];
            let mut r = nalgebra::DVector::from_column_slice(&b[oe..oe + st.dims[*e]]);
            for (&p, bp) in kn.iter().zip(bs) {
                let xp = nalgebra::DVector::from_column_slice(
                    &x[st.offsets[p]..st.offsets[p] + st.dims[p]],
                );
                r -= bp.transpose() * xp;
            }
            let xe = di * r;
            x[oe..oe + st.dims[*e]].copy_from_slice(xe.as_slice());
        }
        Ok(x)
    }
}
