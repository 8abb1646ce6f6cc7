//! Block-sparse symmetric matrices stored as the lower triangle in CSC.

use crate::Key;

/// The block structure of a symmetric system: one block per variable.
#[derive(Clone, Debug)]
pub struct BlockStructure {
    /// Key of each block.
    pub keys: Vec<Key>,
    /// Dimension of each block.
    pub dims: Vec<usize>,
    /// First scalar index of each block, plus the total at the end.
    pub offsets: Vec<usize>,
    /// For each block column `j`, the sorted block rows `i >= j` (the
    /// diagonal first) that hold non-zeros.
    pub rows: Vec<Vec<usize>>,
}

impl BlockStructure {
    /// Number of blocks.
    pub fn len(&self) -> usize {
        self.dims.len()
    }

    /// Whether there are no blocks.
    pub fn is_empty(&self) -> bool {
        self.dims.is_empty()
    }

    /// Scalar dimension.
    pub fn n(&self) -> usize {
        self.offsets[self.dims.len()]
    }
}

/// A symmetric matrix with a fixed block-sparse pattern, lower triangle in
/// compressed sparse columns with sorted row indices. Entries of block
/// `(i, j)`, `i >= j`, are addressed through slots so that assembly is a
/// plain indexed add.
#[derive(Clone, Debug)]
pub struct BlockSparseMatrix {
    structure: BlockStructure,
    col_ptr: Vec<usize>,
    row_idx: Vec<usize>,
    values: Vec<f64>,
    /// First slot of each block column.
    slot_start: Vec<usize>,
    /// For each slot (block column j, k-th block row i): offset of block
    /// i's rows inside each column of block j, past the diagonal part.
    slot_prefix: Vec<usize>,
    /// Position in `values` of each scalar diagonal entry.
    diag_pos: Vec<usize>,
}

impl BlockSparseMatrix {
    /// Builds the pattern (all values zero).
    pub fn new(structure: BlockStructure) -> Self {
        let n = structure.n();
        let nb = structure.len();
        let mut col_ptr = Vec::with_capacity(n + 1);
        let mut row_idx = Vec::new();
        let mut slot_start = Vec::with_capacity(nb + 1);
        let mut slot_prefix = Vec::new();
        let mut diag_pos = Vec::with_capacity(n);
        col_ptr.push(0);
        for j in 0..nb {
            slot_start.push(slot_prefix.len());
            let (dj, oj) = (structure.dims[j], structure.offsets[j]);
            let mut prefix = 0;
            for &i in &structure.rows[j] {
                slot_prefix.push(prefix);
                if i != j {
                    prefix += structure.dims[i];
                }
            }
            for cl in 0..dj {
                diag_pos.push(row_idx.len());
                row_idx.extend(oj + cl..oj + dj);
                for &i in &structure.rows[j] {
                    if i != j {
                        let oi = structure.offsets[i];
                        row_idx.extend(oi..oi + structure.dims[i]);
                    }
                }
                col_ptr.push(row_idx.len());
            }
        }
        slot_start.push(slot_prefix.len());
        let nnz = row_idx.len();
        Self {
            structure,
            col_ptr,
            row_idx,
            values: vec![0.0; nnz],
            slot_start,
            slot_prefix,
            diag_pos,
        }
    }

    /// The block structure.
    pub fn structure(&self) -> &BlockStructure {
        &self.structure
    }

    /// Scalar dimension.
    pub fn n(&self) -> usize {
        self.structure.n()
    }

    /// Column pointers (length `n + 1`).
    pub fn col_ptr(&self) -> &[usize] {
        &self.col_ptr
    }

    /// Row indices, sorted within each column.
    pub fn row_idx(&self) -> &[usize] {
        &self.row_idx
    }

    /// Values of the lower triangle.
    pub fn values(&self) -> &[f64] {
        &self.values
    }

    /// Mutable values of the lower triangle.
    pub fn values_mut(&mut self) -> &mut [f64] {
        &mut self.values
    }

    /// Sets every value to zero.
    pub fn clear(&mut self) {
        self.values.iter_mut().for_each(|v| *v = 0.0);
    }

    /// The slot of block `(i, j)` with `i >= j`, if it is in the pattern.
    pub fn slot(&self, i: usize, j: usize) -> Option<usize> {
        debug_assert!(i >= j);
        let rows = &self.structure.rows[j];
        rows.binary_search(&i).ok().map(|k| self.slot_start[j] + k)
    }

    /// Adds a column-major `dim_i x dim_j` block `m` to block `(i, j)`,
    /// `i >= j`, through its slot; on the diagonal only the lower
    /// triangle of `m` is read.
    #[inline]
    pub fn add_block(&mut self, slot: usize, i: usize, j: usize, m: &[f64]) {
        let s = &self.structure;
        let (di, dj, oj) = (s.dims[i], s.dims[j], s.offsets[j]);
        debug_assert_eq!(m.len(), di * dj);
        if i == j {
            for cl in 0..dj {
                let base = self.col_ptr[oj + cl];
                let col = &m[cl * dj + cl..(cl + 1) * dj];
                for (v, x) in self.values[base..base + dj - cl].iter_mut().zip(col) {
                    *v += x;
                }
            }
        } else {
            let prefix = self.slot_prefix[slot];
            for cl in 0..dj {
                let base = self.col_ptr[oj + cl] + (dj - cl) + prefix;
                let col = &m[cl * di..(cl + 1) * di];
                for (v, x) in self.values[base..base + di].iter_mut().zip(col) {
                    *v += x;
                }
            }
        }
    }

    /// Block `(i, j)` (either order) of the full symmetric matrix, dense,
    /// or `None` if it is not in the pattern. Costs the block's size plus a
    /// binary search, whatever the column's length.
    pub fn block(&self, i: usize, j: usize) -> Option<nalgebra::DMatrix<f64>> {
        let s = &self.structure;
        let mut m = nalgebra::DMatrix::zeros(s.dims[i], s.dims[j]);
        self.block_into(i, j, m.as_mut_slice()).then_some(m)
    }

    /// [`block`](Self::block) into `out` (column-major `dim_i x dim_j`),
    /// without allocating; `false` (and `out` untouched) if the block is
    /// not in the pattern.
    pub fn block_into(&self, i: usize, j: usize, out: &mut [f64]) -> bool {
        let (hi, lo) = if i >= j { (i, j) } else { (j, i) };
        let Some(slot) = self.slot(hi, lo) else {
            return false;
        };
        let s = &self.structure;
        let (dh, dl, ol) = (s.dims[hi], s.dims[lo], s.offsets[lo]);
        let di = s.dims[i];
        // Entry (r, c) of block (hi, lo) goes to out[(r, c)] if i >= j,
        // else to out[(c, r)].
        let mut put = |r: usize, c: usize, v: f64| {
            if i >= j {
                out[c * di + r] = v;
            } else {
                out[r * di + c] = v;
            }
        };
        if hi == lo {
            for cl in 0..dl {
                let base = self.col_ptr[ol + cl];
                for r in cl..dl {
                    let v = self.values[base + r - cl];
                    put(r, cl, v);
                    put(cl, r, v);
                }
            }
        } else {
            let prefix = self.slot_prefix[slot];
            for cl in 0..dl {
                let base = self.col_ptr[ol + cl] + (dl - cl) + prefix;
                for r in 0..dh {
                    put(r, cl, self.values[base + r]);
                }
            }
        }
        true
    }

    /// Diagonal entries.
    pub fn diagonal(&self) -> Vec<f64> {
        self.diag_pos.iter().map(|&p| self.values[p]).collect()
    }

    /// Adds `d[c]` to diagonal entry `c`.
    pub fn add_diagonal(&mut self, d: &[f64]) {
        for (&p, x) in self.diag_pos.iter().zip(d) {
            self.values[p] += x;
        }
    }

    /// `y = A x` for the full symmetric matrix.
    pub fn mul_vec(&self, x: &[f64]) -> Vec<f64> {
        let mut y = vec![0.0; self.n()];
        for c in 0..self.n() {
            let xc = x[c];
            let mut acc = 0.0;
            for p in self.col_ptr[c]..self.col_ptr[c + 1] {
                let r = self.row_idx[p];
                let v = self.values[p];
                y[r] += v * xc;
                if r != c {
                    acc += v * x[r];
                }
            }
            y[c] += acc;
        }
        y
    }

    /// The full symmetric matrix, dense (tests and the dense solver).
    pub fn to_dense(&self) -> nalgebra::DMatrix<f64> {
        let n = self.n();
        let mut m = nalgebra::DMatrix::zeros(n, n);
        for c in 0..n {
            for p in self.col_ptr[c]..self.col_ptr[c + 1] {
                let r = self.row_idx[p];
                m[(r, c)] = self.values[p];
                m[(c, r)] = self.values[p];
            }
        }
        m
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn structure() -> BlockStructure {
        // Blocks of dims 2, 1, 3; couplings (1,0), (2,0), (2,1).
        BlockStructure {
            keys: vec![Key(0), Key(1), Key(2)],
            dims: vec![2, 1, 3],
            offsets: vec![0, 2, 3, 6],
            rows: vec![vec![0, 1, 2], vec![1, 2], vec![2]],
        }
    }

    #[test]
    fn blocks_land_where_the_dense_matrix_has_them() {
        let mut a = BlockSparseMatrix::new(structure());
        let mut dense = nalgebra::DMatrix::<f64>::zeros(6, 6);
        let blocks = [(0usize, 0usize), (1, 0), (2, 0), (1, 1), (2, 1), (2, 2)];
        let s = a.structure().clone();
        for (n, &(i, j)) in blocks.iter().enumerate() {
            let (di, dj) = (s.dims[i], s.dims[j]);
            let m: Vec<f64> = (0..di * dj).map(|k| (n * 10 + k) as f64 + 1.0).collect();
            let slot = a.slot(i, j).unwrap();
            a.add_block(slot, i, j, &m);
            for cl in 0..dj {
                for r in 0..di {
                    let (gr, gc) = (s.offsets[i] + r, s.offsets[j] + cl);
                    if i != j || r >= cl {
                        dense[(gr, gc)] += m[cl * di + r];
                        if gr != gc {
                            dense[(gc, gr)] += m[cl * di + r];
                        }
                    }
                }
            }
        }
        assert_eq!(a.to_dense(), dense);
        let x: Vec<f64> = (0..6).map(|i| 0.5 * i as f64 - 1.0).collect();
        let y = a.mul_vec(&x);
        let yd = &dense * nalgebra::DVector::from_column_slice(&x);
        for (u, v) in y.iter().zip(yd.iter()) {
            assert!((u - v).abs() < 1e-12);
        }
        a.add_diagonal(&[1.0; 6]);
        assert_eq!(a.diagonal()[3], dense[(3, 3)] + 1.0);
        for c in 0..6 {
            let rows = &a.row_idx()[a.col_ptr()[c]..a.col_ptr()[c + 1]];
            assert!(rows.windows(2).all(|w| w[0] < w[1]) && rows[0] == c);
        }
    }
}
