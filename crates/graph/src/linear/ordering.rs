//! Fill-reducing ordering of the block graph: faer's approximate minimum
//! degree on one node per variable. Returns a block permutation
//! (new position -> block).

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::sparse::SymbolicSparseColMatRef;
use faer::sparse::linalg::amd;

use crate::GraphError;

/// AMD order of the blocks, from the lower block pattern (`rows[j]`: the
/// sorted block rows `i >= j` of block column `j`).
pub(crate) fn amd_blocks(rows: &[Vec<usize>]) -> Result<Vec<usize>, GraphError> {
    let n = rows.len();
    if n <= 2 {
        return Ok((0..n).collect());
    }
    let mut col_ptr = Vec::with_capacity(n + 1);
    let mut row_idx = Vec::new();
    col_ptr.push(0);
    for col in rows {
        row_idx.extend_from_slice(col);
        col_ptr.push(row_idx.len());
    }
    let pattern = SymbolicSparseColMatRef::new_checked(n, n, &col_ptr, None, &row_idx);
    let (mut fwd, mut inv) = (vec![0usize; n], vec![0usize; n]);
    let mut mem = MemBuffer::try_new(amd::order_maybe_unsorted_scratch::<usize>(n, row_idx.len()))
        .map_err(|_| GraphError::LinearSolver("out of memory for the ordering".into()))?;
    amd::order_maybe_unsorted(
        &mut fwd,
        &mut inv,
        pattern,
        Default::default(),
        MemStack::new(&mut mem),
    )
    .map_err(|e| GraphError::LinearSolver(format!("ordering failed: {e:?}")))?;
    Ok(fwd)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(w: usize, h: usize) -> Vec<Vec<usize>> {
        let mut rows = vec![Vec::new(); w * h];
        for y in 0..h {
            for x in 0..w {
                let v = y * w + x;
                rows[v].push(v);
                if x + 1 < w {
                    rows[v].push(v + 1);
                }
                if y + 1 < h {
                    rows[v].push(v + w);
                }
            }
        }
        rows
    }

    #[test]
    fn ordering_is_a_permutation() {
        let rows = grid(30, 20);
        let perm = amd_blocks(&rows).unwrap();
        let mut seen = vec![false; rows.len()];
        for &v in &perm {
            assert!(!seen[v], "block {v} twice");
            seen[v] = true;
        }
        assert!(seen.iter().all(|&s| s));
    }
}
