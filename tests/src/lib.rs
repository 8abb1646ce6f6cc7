//! Shared pieces of the cross-crate suites: where the repository and the
//! oracle are, the run's seed, and random Lie-group values, noise models
//! and robust losses for the GTSAM cross-checks.

use std::path::PathBuf;

use gsgtrack_graph::NoiseModel;
use gsgtrack_graph::factor::Noise;
use gsgtrack_graph::robust::{Cauchy, Huber, Tukey};
use gsgtrack_graph::testing::gtsam::Gtsam;
use gsgtrack_lie::rng::Rng;
use gsgtrack_lie::{LieGroup, SE2, SE3, Sim3};
use nalgebra::{DMatrix, SVector, Vector3, Vector6};

/// The repository's root.
pub fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .map(PathBuf::from)
        .unwrap_or_default()
}

/// A frozen oracle file under `tests/fixtures/`.
pub fn fixture(path: &str) -> PathBuf {
    repo().join("tests/fixtures").join(path)
}

/// The GTSAM oracle (`$GSGTRACK_PYTHON`); `None` with a "skipped" line when
/// unset.
///
/// # Panics
/// When unset under `CI=true`: the cross-checks may not skip in CI.
pub fn gtsam() -> Option<Gtsam> {
    gsgtrack_lie::testing::python_or_skip("gtsam").map(Gtsam::new)
}

/// The run's seed: `$GSGTRACK_CROSSCHECK_SEED`, or the clock (so every run
/// draws fresh cases; a failure prints the seed that reproduces it).
///
/// # Panics
/// When the variable is set but is not an integer.
pub fn seed() -> u64 {
    match std::env::var("GSGTRACK_CROSSCHECK_SEED") {
        Ok(s) => s
            .trim()
            .parse()
            .unwrap_or_else(|_| panic!("GSGTRACK_CROSSCHECK_SEED must be an integer, not {s:?}")),
        Err(_) => std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_nanos() as u64)
            .unwrap_or(0),
    }
}

/// A random unit vector.
pub fn unit(rng: &mut Rng) -> Vector3<f64> {
    loop {
        let v = Vector3::new(rng.normal(), rng.normal(), rng.normal());
        let n = v.norm();
        if n > 1e-3 {
            return v / n;
        }
    }
}

/// A rotation vector of angle uniform in `[0, max_angle)`.
pub fn rotation_vector(rng: &mut Rng, max_angle: f64) -> Vector3<f64> {
    unit(rng) * rng.uniform() * max_angle
}

/// A random pose: any rotation up to `max_angle`, translation of scale
/// `scale` per axis.
pub fn se3(rng: &mut Rng, max_angle: f64, scale: f64) -> SE3<f64> {
    let phi = rotation_vector(rng, max_angle);
    let rho = Vector3::new(rng.normal(), rng.normal(), rng.normal()) * scale;
    SE3::exp(&Vector6::new(rho.x, rho.y, rho.z, phi.x, phi.y, phi.z))
}

/// A random similarity: [`se3`] with a log-scale of deviation `log_scale`.
pub fn sim3(rng: &mut Rng, max_angle: f64, scale: f64, log_scale: f64) -> Sim3<f64> {
    let phi = rotation_vector(rng, max_angle);
    let rho = Vector3::new(rng.normal(), rng.normal(), rng.normal()) * scale;
    let sigma = rng.normal() * log_scale;
    Sim3::exp(&SVector::<f64, 7>::from_column_slice(&[
        rho.x, rho.y, rho.z, phi.x, phi.y, phi.z, sigma,
    ]))
}

/// A random planar pose.
pub fn se2(rng: &mut Rng, max_angle: f64, scale: f64) -> SE2<f64> {
    SE2::new(
        rng.normal() * scale,
        rng.normal() * scale,
        (2.0 * rng.uniform() - 1.0) * max_angle,
    )
}

/// A random point.
pub fn point(rng: &mut Rng, scale: f64) -> Vector3<f64> {
    Vector3::new(rng.normal(), rng.normal(), rng.normal()) * scale
}

/// `x * exp(d)` with `d` a normal tangent of deviation `sigma`.
pub fn perturb<G: LieGroup<N, Scalar = f64>, const N: usize>(
    rng: &mut Rng,
    x: &G,
    sigma: f64,
) -> G {
    let d = SVector::<f64, N>::from_fn(|_, _| rng.normal() * sigma);
    x.compose(&G::exp(&d))
}

/// Which Gaussian model [`noise_model`] draws.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ModelKind {
    /// `Unit`.
    Unit,
    /// `Isotropic`.
    Isotropic,
    /// `Diagonal`.
    Diagonal,
    /// A full covariance (`Gaussian`).
    Full,
}

/// A random noise model of `dim` with sigmas around `sigma`.
pub fn noise_model(rng: &mut Rng, dim: usize, kind: ModelKind, sigma: f64) -> NoiseModel {
    let s = |rng: &mut Rng| sigma * (0.5 + rng.uniform());
    match kind {
        ModelKind::Unit => NoiseModel::unit(dim),
        ModelKind::Isotropic => NoiseModel::isotropic(dim, s(rng)).expect("positive sigma"),
        ModelKind::Diagonal => {
            let sig: Vec<f64> = (0..dim).map(|_| s(rng)).collect();
            NoiseModel::diagonal_sigmas(&sig).expect("positive sigmas")
        }
        ModelKind::Full => {
            // A random SPD covariance: L L^T + a floor, on the scale sigma^2.
            let l = DMatrix::from_fn(dim, dim, |_, _| rng.normal() * sigma * 0.5);
            let cov = &l * l.transpose() + DMatrix::identity(dim, dim) * (sigma * sigma * 0.25);
            NoiseModel::from_covariance(&cov).expect("SPD covariance")
        }
    }
}

/// Which robust loss [`with_robust`] adds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LossKind {
    /// None (plain least squares).
    None,
    /// Huber.
    Huber,
    /// Cauchy.
    Cauchy,
    /// Tukey's biweight.
    Tukey,
}

/// `model` with the robust loss `kind` of threshold `k`.
pub fn with_robust(model: NoiseModel, kind: LossKind, k: f64) -> Noise {
    let noise = Noise::from(model);
    match kind {
        LossKind::None => noise,
        LossKind::Huber => noise.with_robust(Huber(k)),
        LossKind::Cauchy => noise.with_robust(Cauchy(k)),
        LossKind::Tukey => noise.with_robust(Tukey(k)),
    }
}

/// All four Gaussian models.
pub const MODELS: [ModelKind; 4] = [
    ModelKind::Unit,
    ModelKind::Isotropic,
    ModelKind::Diagonal,
    ModelKind::Full,
];

/// All four loss kinds.
pub const LOSSES: [LossKind; 4] = [
    LossKind::None,
    LossKind::Huber,
    LossKind::Cauchy,
    LossKind::Tukey,
];

/// Where GTSAM 4.3's own Jacobian of a factor is not exact, so it cannot
/// serve as the oracle of ours (measured with Richardson-extrapolated
/// central differences of GTSAM's error; see the README's cross-check
/// section):
/// - `Similarity3::Logmap` has no derivative and returns the identity: its
///   Sim(3) prior and between factors carry the zero-residual
///   approximation (`I` and `-Ad(x_j^-1 x_i)`, without `Jr^-1(r)`);
/// - `Pose2::LogmapDerivative` loses digits at small angles (4e-8 off at a
///   residual angle of 1e-3 rad, 1e-4 off at 1e-4): Pose2 prior and
///   between factors whose residual angle is below 0.01 rad (there it is
///   within 1e-10).
///
/// Returns the reason when `f` at `values` falls in such a gap.
pub fn gtsam_jacobian_gap(
    f: &dyn gsgtrack_graph::factor::Factor,
    residual: gsgtrack_graph::testing::gtsam::Tangent,
    values: &gsgtrack_graph::Values,
) -> Option<&'static str> {
    use gsgtrack_graph::VariableSlot;
    use gsgtrack_graph::testing::gtsam::Tangent;
    if residual == Tangent::Similarity3 {
        return Some("GTSAM's Similarity3::Logmap has no derivative");
    }
    let se2 = f
        .keys()
        .iter()
        .any(|k| matches!(values.slot(*k), Some(VariableSlot::SE2(_))));
    if se2 && f.residual_dim() == 3 {
        let (r, _) = gsgtrack_graph::testing::analytic_jacobians(f, values).ok()?;
        if r[2].abs() < 0.01 {
            return Some("GTSAM's Pose2::LogmapDerivative is inexact at small angles");
        }
    }
    None
}

/// Compares one factor with GTSAM's linearisation of its twin
/// ([`check_factor`](gsgtrack_graph::testing::gtsam::check_factor), to
/// `tol`). In a [`gtsam_jacobian_gap`] the error and `b` (or, for a full
/// covariance, whose whitening is unique only up to an orthogonal factor,
/// the error alone) are compared with GTSAM, and the Jacobian with central
/// differences of the residual (to 1e-6), which GTSAM's error confirms
/// point by point. Returns the differences and whether GTSAM's Jacobian
/// was the oracle.
pub fn check_against_gtsam(
    f: &dyn gsgtrack_graph::factor::Factor,
    residual: gsgtrack_graph::testing::gtsam::Tangent,
    values: &gsgtrack_graph::Values,
    g: &gsgtrack_graph::testing::gtsam::FactorAnswer,
    tol: f64,
) -> Result<(gsgtrack_graph::testing::gtsam::FactorDiff, bool), String> {
    use gsgtrack_graph::NoiseModel;
    use gsgtrack_graph::testing::gtsam::{check_factor, compare_factor};
    let Some(gap) = gtsam_jacobian_gap(f, residual, values) else {
        return check_factor(f, residual, values, g, tol).map(|d| (d, true));
    };
    let mut d = compare_factor(f, residual, values, g)?;
    if matches!(f.noise().model, NoiseModel::Gaussian(_)) {
        d.rhs = 0.0;
    }
    if d.error.max(d.rhs) > tol || d.error.max(d.rhs).is_nan() {
        return Err(format!(
            "{f:?}: error or b differs from GTSAM ({gap}: Jacobian not compared): {d:?}"
        ));
    }
    gsgtrack_graph::testing::check_factor_jacobians(f, values, 1e-6)?;
    d.jacobian = 0.0;
    Ok((d, false))
}
