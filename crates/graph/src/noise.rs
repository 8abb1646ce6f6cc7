//! Gaussian noise models: whitening with a square-root information matrix.
//!
//! A factor's whitened residual is `R r` with `R^T R = Sigma^-1` (the
//! information matrix); its error without a robust loss is
//! `0.5 |R r|^2 = 0.5 r^T Sigma^-1 r`, exactly GTSAM's
//! `NoiseModelFactor::error` for `Isotropic`, `Diagonal` and `Gaussian`
//! models.

use nalgebra::DMatrix;

use crate::GraphError;

/// A Gaussian noise model on a residual of dimension `dim()`.
#[derive(Clone, Debug, PartialEq)]
pub enum NoiseModel {
    /// Identity covariance.
    Unit {
        /// Residual dimension.
        dim: usize,
    },
    /// `sigma^2 I`.
    Isotropic {
        /// Residual dimension.
        dim: usize,
        /// `1 / sigma`.
        inv_sigma: f64,
    },
    /// `diag(sigma_i^2)`.
    Diagonal {
        /// `1 / sigma_i`.
        inv_sigmas: Vec<f64>,
    },
    /// A full covariance, stored as the upper-triangular square-root
    /// information `R` (`R^T R = Sigma^-1`).
    Gaussian(SqrtInformation),
}

/// An upper-triangular square-root information matrix `R`, kept both as a
/// matrix and packed by rows for fast whitening.
#[derive(Clone, Debug, PartialEq)]
pub struct SqrtInformation {
    r: DMatrix<f64>,
    /// Row `i` holds `R[i, i..n]`.
    packed: Vec<f64>,
}

impl SqrtInformation {
    fn new(r: DMatrix<f64>) -> Self {
        let n = r.nrows();
        let mut packed = Vec::with_capacity(n * (n + 1) / 2);
        for i in 0..n {
            for j in i..n {
                packed.push(r[(i, j)]);
            }
        }
        Self { r, packed }
    }

    /// The matrix `R`.
    pub fn matrix(&self) -> &DMatrix<f64> {
        &self.r
    }
}

fn positive_finite(v: f64, what: &str) -> Result<f64, GraphError> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(GraphError::InvalidNoise(format!(
            "{what} must be positive and finite, got {v}"
        )))
    }
}

impl NoiseModel {
    /// Identity covariance of dimension `dim`.
    pub fn unit(dim: usize) -> Self {
        Self::Unit { dim }
    }

    /// `sigma^2 I` of dimension `dim`.
    pub fn isotropic(dim: usize, sigma: f64) -> Result<Self, GraphError> {
        Ok(Self::Isotropic {
            dim,
            inv_sigma: 1.0 / positive_finite(sigma, "sigma")?,
        })
    }

    /// Diagonal from standard deviations.
    pub fn diagonal_sigmas(sigmas: &[f64]) -> Result<Self, GraphError> {
        let inv_sigmas = sigmas
            .iter()
            .map(|&s| positive_finite(s, "sigma").map(|s| 1.0 / s))
            .collect::<Result<_, _>>()?;
        Ok(Self::Diagonal { inv_sigmas })
    }

    /// Diagonal from variances.
    pub fn diagonal_variances(variances: &[f64]) -> Result<Self, GraphError> {
        let sigmas: Vec<f64> = variances
            .iter()
            .map(|&v| positive_finite(v, "variance").map(f64::sqrt))
            .collect::<Result<_, _>>()?;
        Self::diagonal_sigmas(&sigmas)
    }

    /// From an information matrix (symmetric positive definite), by its
    /// Cholesky factor. A diagonal matrix gives a `Diagonal` model.
    pub fn from_information(information: &DMatrix<f64>) -> Result<Self, GraphError> {
        let n = information.nrows();
        if information.ncols() != n {
            return Err(GraphError::InvalidNoise(format!(
                "information matrix is {}x{}, not square",
                n,
                information.ncols()
            )));
        }
        if !information.iter().all(|v| v.is_finite()) {
            return Err(GraphError::InvalidNoise(
                "information matrix has a non-finite entry".into(),
            ));
        }
        let asym = (information - information.transpose()).amax();
        if asym > 1e-9 * information.amax().max(1.0) {
            return Err(GraphError::InvalidNoise(format!(
                "information matrix is not symmetric (max |I - I^T| = {asym:.3e})"
            )));
        }
        let off_diagonal = (0..n).any(|i| (0..n).any(|j| i != j && information[(i, j)] != 0.0));
        if !off_diagonal {
            let sigmas: Vec<f64> = (0..n)
                .map(|i| {
                    positive_finite(information[(i, i)], "information diagonal")
                        .map(|v| 1.0 / v.sqrt())
                })
                .collect::<Result<_, _>>()?;
            return Self::diagonal_sigmas(&sigmas);
        }
        let chol = nalgebra::Cholesky::new(information.clone()).ok_or_else(|| {
            GraphError::InvalidNoise("information matrix is not positive definite".into())
        })?;
        // information = L L^T, so R = L^T.
        Ok(Self::Gaussian(SqrtInformation::new(chol.l().transpose())))
    }

    /// From a covariance matrix (symmetric positive definite).
    pub fn from_covariance(covariance: &DMatrix<f64>) -> Result<Self, GraphError> {
        let inv = covariance
            .clone()
            .try_inverse()
            .ok_or_else(|| GraphError::InvalidNoise("covariance matrix is singular".into()))?;
        Self::from_information(&((&inv + inv.transpose()) * 0.5))
    }

    /// From an upper-triangular square-root information matrix `R`.
    pub fn from_sqrt_information(r: DMatrix<f64>) -> Result<Self, GraphError> {
        let n = r.nrows();
        if r.ncols() != n {
            return Err(GraphError::InvalidNoise("R is not square".into()));
        }
        for i in 0..n {
            positive_finite(r[(i, i)].abs(), "diagonal of R")?;
            for j in 0..i {
                if r[(i, j)] != 0.0 {
                    return Err(GraphError::InvalidNoise(
                        "R must be upper triangular".into(),
                    ));
                }
            }
        }
        Ok(Self::Gaussian(SqrtInformation::new(r)))
    }

    /// Residual dimension.
    pub fn dim(&self) -> usize {
        match self {
            Self::Unit { dim } | Self::Isotropic { dim, .. } => *dim,
            Self::Diagonal { inv_sigmas } => inv_sigmas.len(),
            Self::Gaussian(r) => r.r.nrows(),
        }
    }

    /// Whitens a column-major `dim() x cols` block in place: `A <- R A`.
    pub fn whiten_columns(&self, data: &mut [f64], cols: usize) {
        let n = self.dim();
        debug_assert_eq!(data.len(), n * cols);
        match self {
            Self::Unit { .. } => {}
            Self::Isotropic { inv_sigma, .. } => data.iter_mut().for_each(|v| *v *= inv_sigma),
            Self::Diagonal { inv_sigmas } => {
                for col in data.chunks_exact_mut(n) {
                    for (v, s) in col.iter_mut().zip(inv_sigmas) {
                        *v *= s;
                    }
                }
            }
            Self::Gaussian(r) => match n {
                // Fixed sizes unroll: the common pose residuals.
                3 => whiten_upper::<3>(&r.packed, data),
                6 => whiten_upper::<6>(&r.packed, data),
                7 => whiten_upper::<7>(&r.packed, data),
                _ => {
                    for col in data.chunks_exact_mut(n) {
                        let mut off = 0;
                        for i in 0..n {
                            let row = &r.packed[off..off + n - i];
                            col[i] = row.iter().zip(&col[i..]).map(|(a, b)| a * b).sum();
                            off += n - i;
                        }
                    }
                }
            },
        }
    }

    /// Whitens `r` in place and returns `|R r|^2`.
    pub fn whiten_squared_norm(&self, r: &mut [f64]) -> f64 {
        self.whiten(r);
        r.iter().map(|v| v * v).sum()
    }

    /// Whitens a residual in place: `r <- R r`.
    pub fn whiten(&self, r: &mut [f64]) {
        self.whiten_columns(r, 1);
    }

    /// Squared Mahalanobis norm `|R r|^2`.
    pub fn squared_mahalanobis(&self, r: &[f64]) -> f64 {
        let mut w = r.to_vec();
        self.whiten(&mut w);
        w.iter().map(|v| v * v).sum()
    }

    /// The information matrix `R^T R`.
    pub fn information(&self) -> DMatrix<f64> {
        let n = self.dim();
        let mut r = DMatrix::<f64>::identity(n, n);
        self.whiten_columns(r.as_mut_slice(), n);
        r.transpose() * r
    }
}

/// `y = R x` for every `N`-column of `data`, `R` upper triangular packed
/// by rows: `y_i = sum_{j >= i} R_ij x_j` (in place, increasing `i`).
#[inline]
fn whiten_upper<const N: usize>(packed: &[f64], data: &mut [f64]) {
    for col in data.chunks_exact_mut(N) {
        let mut x = [0.0; N];
        x.copy_from_slice(col);
        let mut off = 0;
        for i in 0..N {
            let mut acc = 0.0;
            for j in i..N {
                acc += packed[off + j - i] * x[j];
            }
            col[i] = acc;
            off += N - i;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn whitening_matches_information() {
        let info = DMatrix::from_row_slice(3, 3, &[4.0, 1.0, 0.5, 1.0, 3.0, -0.2, 0.5, -0.2, 2.0]);
        let m = NoiseModel::from_information(&info).unwrap();
        assert!(matches!(m, NoiseModel::Gaussian { .. }));
        assert!((m.information() - &info).amax() < 1e-12);
        let r = [0.3, -1.0, 2.0];
        let rv = nalgebra::DVector::from_column_slice(&r);
        let want = (rv.transpose() * &info * &rv)[(0, 0)];
        assert!((m.squared_mahalanobis(&r) - want).abs() < 1e-12);
        let d = NoiseModel::diagonal_sigmas(&[0.5, 2.0]).unwrap();
        assert!((d.squared_mahalanobis(&[1.0, 1.0]) - (4.0 + 0.25)).abs() < 1e-15);
        let iso = NoiseModel::isotropic(2, 0.1).unwrap();
        assert!((iso.squared_mahalanobis(&[1.0, 0.0]) - 100.0).abs() < 1e-9);
        let cov = NoiseModel::from_covariance(&info.clone().try_inverse().unwrap()).unwrap();
        assert!((cov.information() - &info).amax() < 1e-9);
    }

    #[test]
    fn fixed_size_whitening_matches_the_matrix_product() {
        for n in [2usize, 3, 4, 6, 7] {
            let a = DMatrix::from_fn(n, n, |i, j| ((i * 5 + j * 3) as f64).cos());
            let info = &a * a.transpose() + DMatrix::identity(n, n);
            let m = NoiseModel::from_information(&info).unwrap();
            let NoiseModel::Gaussian(r) = &m else {
                panic!("expected a full model")
            };
            let x = DMatrix::from_fn(n, 4, |i, j| (i as f64) - 0.5 * j as f64);
            let mut y = x.clone();
            m.whiten_columns(y.as_mut_slice(), 4);
            assert!((y - r.matrix() * &x).amax() < 1e-12, "n = {n}");
        }
    }

    #[test]
    fn bad_noise_is_an_error() {
        assert!(NoiseModel::isotropic(3, 0.0).is_err());
        assert!(NoiseModel::diagonal_sigmas(&[1.0, f64::NAN]).is_err());
        let not_pd = DMatrix::from_row_slice(2, 2, &[1.0, 2.0, 2.0, 1.0]);
        let e = NoiseModel::from_information(&not_pd).unwrap_err();
        assert!(e.to_string().contains("not positive definite"), "{e}");
        let asym = DMatrix::from_row_slice(2, 2, &[1.0, 0.5, 0.0, 1.0]);
        assert!(
            NoiseModel::from_information(&asym)
                .unwrap_err()
                .to_string()
                .contains("symmetric")
        );
        assert!(NoiseModel::from_information(&DMatrix::from_row_slice(1, 1, &[-1.0])).is_err());
    }
}
