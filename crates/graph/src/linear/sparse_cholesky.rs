//! Sparse Cholesky with faer.

use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::linalg::cholesky::llt::factor::LltRegularization;
use faer::perm::PermRef;
use faer::sparse::linalg::SupernodalThreshold;
use faer::sparse::linalg::cholesky::{
    CholeskySymbolicParams, LltRef, SymbolicCholesky, SymmetricOrdering,
    factorize_symbolic_cholesky,
};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMatRef};
use faer::{Conj, MatMut, Par, Side};

use super::{BlockSparseMatrix, LinearSolver};
use crate::GraphError;

/// faer's sparse Cholesky `L L^T` with an approximate-minimum-degree
/// ordering. [`analyze`](LinearSolver::analyze) computes the ordering and
/// the symbolic factorisation once; each [`solve`](LinearSolver::solve)
/// reuses them, the factor storage and the workspace.
///
/// The ordering is computed on the *block* graph (one node per variable)
/// and expanded to scalars, so that every variable's columns stay
/// contiguous: AMD runs on a graph 36x smaller for SE(3) poses, with the
/// same fill as scalar AMD on the shared g2o sets. (A breadth-first nested
/// dissection was tried and gave 20-70% more fill than AMD there.)
pub struct SparseCholesky {
    threads: usize,
    /// The caller assembles the matrix in the order `block_ordering` gave.
    preordered: bool,
    state: Option<State>,
}

struct State {
    symbolic: SymbolicCholesky<usize>,
    l_values: Vec<f64>,
    work: MemBuffer,
    n: usize,
    nnz: usize,
}

impl Default for SparseCholesky {
    fn default() -> Self {
        Self::new()
    }
}

impl SparseCholesky {
    /// Single-threaded factorisation.
    pub fn new() -> Self {
        Self {
            threads: 1,
            preordered: false,
            state: None,
        }
    }

    /// Factorisation with `threads` rayon threads (0: rayon's pool size).
    pub fn with_threads(threads: usize) -> Self {
        Self {
            threads,
            preordered: false,
            state: None,
        }
    }

    fn par(&self) -> Par {
        if self.threads == 1 {
            Par::Seq
        } else {
            Par::rayon(self.threads)
        }
    }

    /// Number of non-zeros of the Cholesky factor (after analysis).
    pub fn factor_nnz(&self) -> Option<usize> {
        self.state.as_ref().map(|s| s.symbolic.len_val())
    }
}

/// AMD on the block pattern, expanded to a scalar
/// permutation `(forward, inverse)`.
fn block_ordering(a: &BlockSparseMatrix) -> Result<(Vec<usize>, Vec<usize>), GraphError> {
    let st = a.structure();
    let bfwd = super::ordering::amd_blocks(&st.rows)?;
    let mut fwd = Vec::with_capacity(a.n());
    for &b in &bfwd {
        fwd.extend(st.offsets[b]..st.offsets[b + 1]);
    }
    let mut inv = vec![0usize; a.n()];
    for (k, &i) in fwd.iter().enumerate() {
        inv[i] = k;
    }
    Ok((fwd, inv))
}

/// The upper-triangle pattern `(col_ptr, row_idx)` of the symmetric matrix
/// whose lower triangle `a` stores.
fn upper_pattern(a: &BlockSparseMatrix) -> (Vec<usize>, Vec<usize>) {
    let n = a.n();
    let mut count = vec![0usize; n + 1];
    for &r in a.row_idx() {
        count[r + 1] += 1;
    }
    for i in 0..n {
        count[i + 1] += count[i];
    }
    let col_ptr = count.clone();
    let mut next = count;
    let mut row_idx = vec![0usize; a.row_idx().len()];
    for c in 0..n {
        for &r in &a.row_idx()[a.col_ptr()[c]..a.col_ptr()[c + 1]] {
            row_idx[next[r]] = c;
            next[r] += 1;
        }
    }
    (col_ptr, row_idx)
}

fn symbolic_of(a: &BlockSparseMatrix) -> SymbolicSparseColMatRef<'_, usize> {
    SymbolicSparseColMatRef::new_checked(a.n(), a.n(), a.col_ptr(), None, a.row_idx())
}

impl LinearSolver for SparseCholesky {
    fn name(&self) -> &'static str {
        "sparse-cholesky"
    }

    fn block_ordering(&mut self, rows: &[Vec<usize>]) -> Result<Option<Vec<usize>>, GraphError> {
        self.preordered = true;
        Ok(Some(super::ordering::amd_blocks(rows)?))
    }

    fn analyze(&mut self, a: &BlockSparseMatrix) -> Result<(), GraphError> {
        let par = self.par();
        let (fwd, inv);
        let upper;
        let (pattern, side, ordering) = if self.preordered {
            // Already in AMD order: analyse as is. The symbolic analysis
            // reads an upper pattern when it does not permute.
            upper = upper_pattern(a);
            (
                SymbolicSparseColMatRef::new_checked(a.n(), a.n(), &upper.0, None, &upper.1),
                Side::Upper,
                SymmetricOrdering::Identity,
            )
        } else {
            (fwd, inv) = block_ordering(a)?;
            (
                symbolic_of(a),
                Side::Lower,
                SymmetricOrdering::Custom(PermRef::new_checked(&fwd, &inv, a.n())),
            )
        };
        let symbolic = factorize_symbolic_cholesky(
            pattern,
            side,
            ordering,
            CholeskySymbolicParams {
                // Large block-structured matrices factor faster
                // supernodally even where faer's flop heuristic picks the
                // simplicial code (measured 2x on parking-garage and M3500,
                // ~10k unknowns); small ones (intel, 5k; the test grids) are
                // faster simplicial, so below 8000 unknowns faer decides.
                supernodal_flop_ratio_threshold: if a.n() >= 8000 {
                    SupernodalThreshold::FORCE_SUPERNODAL
                } else {
                    SupernodalThreshold::AUTO
                },
                ..Default::default()
            },
        )
        .map_err(|e| GraphError::LinearSolver(format!("symbolic analysis failed: {e:?}")))?;
        let req = StackReq::any_of(&[
            symbolic.factorize_numeric_llt_scratch::<f64>(par, Default::default()),
            symbolic.solve_in_place_scratch::<f64>(1, par),
        ]);
        let work = MemBuffer::try_new(req)
            .map_err(|_| GraphError::LinearSolver("out of memory for the workspace".into()))?;
        self.state = Some(State {
            l_values: vec![0.0; symbolic.len_val()],
            symbolic,
            work,
            n: a.n(),
            nnz: a.values().len(),
        });
        Ok(())
    }

    fn solve(&mut self, a: &BlockSparseMatrix, b: &[f64]) -> Result<Vec<f64>, GraphError> {
        let par = self.par();
        let st = self
            .state
            .as_mut()
            .ok_or_else(|| GraphError::LinearSolver("solve called before analyze".into()))?;
        if st.n != a.n() || st.nnz != a.values().len() {
            return Err(GraphError::LinearSolver(
                "matrix pattern differs from the analysed one".into(),
            ));
        }
        let mat = SparseColMatRef::new(symbolic_of(a), a.values());
        let llt = st
            .symbolic
            .factorize_numeric_llt::<f64>(
                &mut st.l_values,
                mat,
                Side::Lower,
                LltRegularization::default(),
                par,
                MemStack::new(&mut st.work),
                Default::default(),
            )
            .map_err(|_| GraphError::LinearSolver("matrix is not positive definite".into()))?;
        let mut x = b.to_vec();
        let llt: LltRef<'_, usize, f64> = llt;
        llt.solve_in_place_with_conj(
            Conj::No,
            MatMut::from_column_major_slice_mut(&mut x, st.n, 1),
            par,
            MemStack::new(&mut st.work),
        );
        if x.iter().all(|v| v.is_finite()) {
            Ok(x)
        } else {
            Err(GraphError::LinearSolver("solution is not finite".into()))
        }
    }
}
