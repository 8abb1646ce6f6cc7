//! Checks of factors and graphs against GTSAM, through the Python `gtsam`
//! package: the oracle of this crate's cross-check suite, usable on an
//! embedder's own factors.
//!
//! A [`Case`] is a set of [`Values`] and, for each factor, a Python
//! expression that builds GTSAM's twin of it ([`py`] writes the values,
//! noise models and robust losses as such expressions, exactly: every
//! number round-trips). [`Gtsam::run`] sends all cases to one Python process
//! (the program is `gtsam_oracle.py`, shipped inside the crate), which
//! answers for each factor with its error and its linearisation
//! (`JacobianFactor`: `A` whitened and robustly reweighted, `b`), and for a
//! whole graph with its error, its Hessian, the values after one
//! Gauss-Newton iteration and the results of Gauss-Newton and
//! Levenberg-Marquardt with default parameters. [`compare_factor`] and
//! [`compare_graph`] measure how far this crate is from those answers,
//! after the tangent-order conversion ([`Tangent`]).
//!
//! GTSAM is not an oracle everywhere: GTSAM 4.3's Sim(3) prior and between
//! factors carry approximate Jacobians (`Similarity3::Logmap` has no
//! derivative) and its `Pose2::LogmapDerivative` loses digits below about
//! 0.01 rad. The project's suite (`tests/gtsam/` in the repository) checks
//! the Jacobian against central differences there; do the same for factors
//! built on those functions.
//!
//! ```no_run
//! use gsgtrack_graph::factor::{BetweenFactor, Factor};
//! use gsgtrack_graph::testing::gtsam::{Case, Gtsam, Tangent, compare_factor, py};
//! use gsgtrack_graph::{Key, NoiseModel, Values};
//! use gsgtrack_lie::{LieGroup, SE3};
//! use nalgebra::Vector6;
//!
//! let z = SE3::exp(&Vector6::new(0.1, 0.2, 0.3, 0.4, 0.5, 0.6));
//! let noise = NoiseModel::isotropic(6, 0.1).unwrap();
//! let f = BetweenFactor::<SE3<f64>, 6>::new(Key(1), Key(2), z, noise).unwrap();
//! let mut values = Values::new();
//! values.insert(Key(1), SE3::<f64>::identity());
//! values.insert(Key(2), z);
//! let expr = format!(
//!     "gtsam.BetweenFactorPose3(1, 2, {}, {})",
//!     py::pose3(&z),
//!     py::noise(f.noise(), Tangent::Pose3).unwrap()
//! );
//! let oracle = Gtsam::from_env().expect("set GSGTRACK_PYTHON");
//! let answers = oracle.run(&[Case::factors(values.clone(), vec![expr])]).unwrap();
//! let diff = compare_factor(&f, Tangent::Pose3, &values, &answers[0].factors[0]).unwrap();
//! assert!(diff.max() < 1e-9, "{diff:?}");
//! ```

use std::ffi::OsString;
use std::io::Write;
use std::process::{Command, Stdio};

use gsgtrack_lie::{SE2, SE3, SO3, Sim3};
use nalgebra::{DMatrix, DVector, Vector3};
use serde_json::{Value, json};

use crate::factor::{Factor, Noise};
use crate::optimizer::{GaussNewton, LevenbergMarquardt, NonlinearParams, Optimizer};
use crate::{FactorGraph, Key, NoiseModel, Values, VariableSlot};

pub mod py;
mod wire;

use wire::{local, parse_answer, values_json};

/// The Python program: cases as JSON on stdin, answers as JSON on stdout.
const PROGRAM: &str = include_str!("gtsam_oracle.py");

/// The tangent order of a variable or a residual. GTSAM orders `Pose3`
/// `(omega, v)` and `Similarity3` `(omega, v, lambda)`, this crate
/// `(rho, phi)` and `(rho, phi, sigma)`; every other type (Pose2, Rot3,
/// points, vectors) has the same order in both.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Tangent {
    /// The same order in both.
    Same,
    /// SE(3) / `Pose3`.
    Pose3,
    /// Sim(3) / `Similarity3`.
    Similarity3,
}

impl Tangent {
    /// The order of a stored variable.
    pub fn of_slot(slot: &VariableSlot) -> Self {
        match slot {
            VariableSlot::SE3(_) => Self::Pose3,
            VariableSlot::Sim3(_) => Self::Similarity3,
            _ => Self::Same,
        }
    }

    /// `perm` with `gtsam[i] = ours[perm[i]]` for a vector of `dim`.
    pub fn permutation(self, dim: usize) -> Vec<usize> {
        match (self, dim) {
            (Self::Pose3, 6) => vec![3, 4, 5, 0, 1, 2],
            (Self::Similarity3, 7) => vec![3, 4, 5, 0, 1, 2, 6],
            _ => (0..dim).collect(),
        }
    }
}

/// One batch item for the oracle: values and the Python expressions of the
/// factors (GTSAM keys are this crate's key numbers).
#[derive(Clone, Debug)]
pub struct Case {
    /// The linearisation point (and the initial values of a graph case).
    pub values: Values,
    /// One Python expression per factor, with `gtsam`, `np` and
    /// `point_to_transformed(transform, source, target, noise, group)` in
    /// scope (the twin of
    /// [`PointToTransformedPointFactor`](crate::factor::PointToTransformedPointFactor),
    /// a `CustomFactor` on GTSAM's `transformFrom` and its Jacobians).
    pub factors: Vec<String>,
    /// Whether to answer for the whole graph too ([`GraphAnswer`]); then
    /// every value must be a variable of some factor.
    pub graph: bool,
}

impl Case {
    /// Factors to linearise one by one.
    pub fn factors(values: Values, factors: Vec<String>) -> Self {
        Self {
            values,
            factors,
            graph: false,
        }
    }

    /// A graph: the factors one by one and the graph as a whole.
    pub fn graph(values: Values, factors: Vec<String>) -> Self {
        Self {
            values,
            factors,
            graph: true,
        }
    }
}

/// GTSAM's linearisation of one factor (a `JacobianFactor`).
#[derive(Clone, Debug)]
pub struct FactorAnswer {
    /// The factor's keys, in its order.
    pub keys: Vec<Key>,
    /// `factor.error(values)`.
    pub error: f64,
    /// Whitened, robustly reweighted Jacobian, the keys' blocks side by
    /// side, each in GTSAM's tangent order (and its rows in the residual's).
    pub a: DMatrix<f64>,
    /// Right-hand side `b = -sqrt(w) R r`.
    pub b: DVector<f64>,
}

/// GTSAM's answers for a whole graph.
#[derive(Clone, Debug)]
pub struct GraphAnswer {
    /// `graph.error(values)`.
    pub error: f64,
    /// `H` of `linearize(values).hessian(ordering)`, in values order and
    /// GTSAM's tangent order.
    pub hessian: DMatrix<f64>,
    /// `eta` of the same (`= -J^T r`).
    pub eta: DVector<f64>,
    /// The values after one `GaussNewtonOptimizer.iterate()`.
    pub gn_step: Values,
    /// Gauss-Newton to convergence (default parameters): final error.
    pub gn_error: f64,
    /// ... and its iterations.
    pub gn_iterations: usize,
    /// Levenberg-Marquardt to convergence (default parameters): final error.
    pub lm_error: f64,
    /// ... and its iterations.
    pub lm_iterations: usize,
}

/// GTSAM's answers for one [`Case`].
#[derive(Clone, Debug)]
pub struct Answer {
    /// One per factor, in order.
    pub factors: Vec<FactorAnswer>,
    /// For graph cases.
    pub graph: Option<GraphAnswer>,
}

/// A Python interpreter with the `gtsam` and `numpy` packages.
#[derive(Clone, Debug)]
pub struct Gtsam {
    python: OsString,
}

impl Gtsam {
    /// The interpreter at `python`.
    pub fn new(python: impl Into<OsString>) -> Self {
        Self {
            python: python.into(),
        }
    }

    /// The interpreter named by `GSGTRACK_PYTHON`, if set.
    pub fn from_env() -> Option<Self> {
        std::env::var_os("GSGTRACK_PYTHON").map(Self::new)
    }

    /// Answers every case in one Python process.
    pub fn run(&self, cases: &[Case]) -> Result<Vec<Answer>, String> {
        let doc = json!({
            "cases": cases
                .iter()
                .map(|c| {
                    Ok(json!({
                        "values": values_json(&c.values)?,
                        "factors": c.factors,
                        "graph": c.graph,
                        "ordering": c.values.keys().iter().map(|k| k.0).collect::<Vec<_>>(),
                    }))
                })
                .collect::<Result<Vec<_>, String>>()?,
        });
        let mut child = Command::new(&self.python)
            .args(["-c", PROGRAM])
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(|e| format!("cannot run {:?}: {e}", self.python))?;
        let input = doc.to_string();
        let mut stdin = child.stdin.take().ok_or("no stdin")?;
        // Write from a thread: the child may fill its stdout pipe first.
        let writer = std::thread::spawn(move || stdin.write_all(input.as_bytes()));
        let out = child
            .wait_with_output()
            .map_err(|e| format!("{:?}: {e}", self.python))?;
        writer
            .join()
            .map_err(|_| "writer thread panicked".to_string())?
            .map_err(|e| format!("cannot write the cases to {:?}: {e}", self.python))?;
        if !out.status.success() {
            return Err(format!(
                "the GTSAM oracle failed (is gtsam installed for {:?}?):\n{}",
                self.python,
                String::from_utf8_lossy(&out.stderr)
            ));
        }
        let answer: Value = serde_json::from_slice(&out.stdout)
            .map_err(|e| format!("the GTSAM oracle printed no JSON: {e}"))?;
        let list = answer["cases"]
            .as_array()
            .ok_or("the GTSAM oracle's answer has no cases")?;
        if list.len() != cases.len() {
            return Err(format!(
                "{} cases sent, {} answered",
                cases.len(),
                list.len()
            ));
        }
        cases
            .iter()
            .zip(list)
            .enumerate()
            .map(|(i, (c, a))| parse_answer(c, a).map_err(|e| format!("case {i}: {e}")))
            .collect()
    }
}

/// Distances between this crate's and GTSAM's linearisation of a factor:
/// each the largest absolute difference over the largest GTSAM magnitude
/// (at least 1).
#[derive(Clone, Copy, Debug, Default)]
pub struct FactorDiff {
    /// Of the error.
    pub error: f64,
    /// Of the whitened Jacobian `A` (through `A^T A` for a full-covariance
    /// model, whose whitening is unique only up to an orthogonal factor).
    pub jacobian: f64,
    /// Of `b` (through `A^T b` for a full-covariance model).
    pub rhs: f64,
}

impl FactorDiff {
    /// The largest of the three.
    pub fn max(&self) -> f64 {
        self.error.max(self.jacobian).max(self.rhs)
    }
}

fn scaled(ours: &DMatrix<f64>, theirs: &DMatrix<f64>) -> f64 {
    if ours.shape() != theirs.shape() {
        return f64::INFINITY;
    }
    let d = (ours - theirs).amax();
    if d.is_nan() {
        f64::INFINITY
    } else {
        d / theirs.amax().max(1.0)
    }
}

fn scaled_number(ours: f64, theirs: f64) -> f64 {
    let d = (ours - theirs).abs() / theirs.abs().max(1.0);
    if d.is_nan() { f64::INFINITY } else { d }
}

/// This crate's whitened, reweighted Jacobian and `b` of `f` at `values`,
/// converted to GTSAM's order (rows by `residual`, columns by each key's
/// variable type), the keys' blocks in the order of `keys`.
fn our_linearization(
    f: &dyn Factor,
    residual: Tangent,
    values: &Values,
    keys: &[Key],
) -> Result<(f64, DMatrix<f64>, DVector<f64>), String> {
    let (mut r, blocks) = super::analytic_jacobians(f, values).map_err(|e| e.to_string())?;
    let noise = f.noise();
    let error = noise.error(&r);
    noise.model.whiten(&mut r);
    let e = r.iter().map(|v| v * v).sum::<f64>().sqrt();
    let s = noise.robust.as_ref().map_or(1.0, |l| l.weight(e).sqrt());
    let rows = f.residual_dim();
    let rp = residual.permutation(rows);
    let mut cols = Vec::new();
    for key in keys {
        let k = f
            .keys()
            .iter()
            .position(|x| x == key)
            .ok_or_else(|| format!("GTSAM's factor has key {key}, ours has not"))?;
        let mut j = blocks[k].clone();
        let ncols = j.ncols();
        noise.model.whiten_columns(j.as_mut_slice(), ncols);
        let slot = values
            .slot(*key)
            .ok_or_else(|| format!("no value for {key}"))?;
        let cp = Tangent::of_slot(slot).permutation(j.ncols());
        cols.push(DMatrix::from_fn(rows, j.ncols(), |a, b| {
            s * j[(rp[a], cp[b])]
        }));
    }
    if keys.len() != f.keys().len() {
        return Err(format!(
            "GTSAM's factor has {} keys, ours {}",
            keys.len(),
            f.keys().len()
        ));
    }
    let width: usize = cols.iter().map(|c| c.ncols()).sum();
    let mut a = DMatrix::zeros(rows, width);
    let mut at = 0;
    for c in &cols {
        a.view_mut((0, at), c.shape()).copy_from(c);
        at += c.ncols();
    }
    let b = DVector::from_fn(rows, |i, _| -s * r[rp[i]]);
    Ok((error, a, b))
}

/// How far this crate's `f` is from GTSAM's linearisation `g` of its twin
/// at `values` (`residual`: the tangent order of `f`'s residual). Keys are
/// matched by number, so the twin may list them in another order.
pub fn compare_factor(
    f: &dyn Factor,
    residual: Tangent,
    values: &Values,
    g: &FactorAnswer,
) -> Result<FactorDiff, String> {
    let (error, a, b) = our_linearization(f, residual, values, &g.keys)?;
    let full = matches!(f.noise().model, NoiseModel::Gaussian(_));
    let (jacobian, rhs) = if full {
        let (ata, atb) = (a.transpose() * &a, a.transpose() * &b);
        let (gtg, gtb) = (g.a.transpose() * &g.a, g.a.transpose() * &g.b);
        (
            scaled(&ata, &gtg),
            scaled(
                &DMatrix::from_column_slice(atb.len(), 1, atb.as_slice()),
                &{ DMatrix::from_column_slice(gtb.len(), 1, gtb.as_slice()) },
            ),
        )
    } else {
        (
            scaled(&a, &g.a),
            scaled(
                &DMatrix::from_column_slice(b.len(), 1, b.as_slice()),
                &DMatrix::from_column_slice(g.b.len(), 1, g.b.as_slice()),
            ),
        )
    };
    Ok(FactorDiff {
        error: scaled_number(error, g.error),
        jacobian,
        rhs,
    })
}

/// [`compare_factor`] against a tolerance, with both linearisations in the
/// message when it fails.
pub fn check_factor(
    f: &dyn Factor,
    residual: Tangent,
    values: &Values,
    g: &FactorAnswer,
    tol: f64,
) -> Result<FactorDiff, String> {
    let d = compare_factor(f, residual, values, g)?;
    if d.max() > tol || d.max().is_nan() {
        let (e, a, b) = our_linearization(f, residual, values, &g.keys)?;
        return Err(format!(
            "{f:?} differs from GTSAM by {d:?} (> {tol:.1e})\n\
             ours:  error {e:.12e}\nA {a:.9}b {b:.9}\n\
             GTSAM: error {:.12e}\nA {:.9}b {:.9}",
            g.error, g.a, g.b
        ));
    }
    Ok(d)
}

/// Distances between this crate's and GTSAM's answers for a graph.
#[derive(Clone, Debug, Default)]
pub struct GraphDiff {
    /// `graph.error`, relative (absolute below 1).
    pub error: f64,
    /// The Hessian, over its largest entry (at least 1).
    pub hessian: f64,
    /// The gradient `J^T r` against `-eta`, over the largest entry.
    pub gradient: f64,
    /// One Gauss-Newton iteration: the largest `|local(ours, GTSAM's)|`
    /// over the variables, over the step's own size (at least 1).
    pub gn_step: f64,
    /// Gauss-Newton's final error, relative (absolute below 1).
    pub gn_error: f64,
    /// Levenberg-Marquardt's final error, relative (absolute below 1).
    pub lm_error: f64,
    /// Gauss-Newton's iterations: ours, GTSAM's.
    pub gn_iterations: (usize, usize),
    /// Levenberg-Marquardt's iterations: ours, GTSAM's.
    pub lm_iterations: (usize, usize),
}

/// Runs this crate's linearisation, one Gauss-Newton iteration and both
/// optimisers (default parameters, as GTSAM's) on `graph` from `values`
/// and measures the distance to GTSAM's answers. `graph` must fix no key
/// (GTSAM's graphs have no fixed keys; use priors).
pub fn compare_graph(
    graph: &FactorGraph,
    values: &Values,
    g: &GraphAnswer,
) -> Result<GraphDiff, String> {
    if !graph.fixed_keys().is_empty() {
        return Err("compare_graph needs a graph without fixed keys".into());
    }
    let err = |e: crate::GraphError| e.to_string();
    let error = graph.error(values).map_err(err)?;
    let sys = graph.linearize(values).map_err(err)?;
    if sys.keys != values.keys() {
        return Err("every value must be a free variable of the graph".into());
    }
    // GTSAM's order -> ours, one permutation over the whole vector.
    let mut perm = Vec::with_capacity(sys.hessian.nrows());
    for (b, key) in sys.keys.iter().enumerate() {
        let slot = values.slot(*key).ok_or("missing value")?;
        let o = sys.offsets[b];
        let d = sys.offsets[b + 1] - o;
        perm.extend(Tangent::of_slot(slot).permutation(d).iter().map(|i| o + i));
    }
    let n = perm.len();
    if g.hessian.shape() != (n, n) || g.eta.len() != n {
        return Err(format!(
            "GTSAM's Hessian is {:?}, ours {n}x{n}",
            g.hessian.shape()
        ));
    }
    let mut h = DMatrix::zeros(n, n);
    let mut grad = DMatrix::zeros(n, 1);
    for i in 0..n {
        grad[(perm[i], 0)] = -g.eta[i];
        for j in 0..n {
            h[(perm[i], perm[j])] = g.hessian[(i, j)];
        }
    }
    let ours_grad = DMatrix::from_column_slice(n, 1, sys.gradient.as_slice());
    let one = NonlinearParams {
        max_iterations: 1,
        ..NonlinearParams::default()
    };
    let (step, _) = GaussNewton::with_solver(one, crate::linear::DenseCholesky)
        .optimize(graph, values.clone())
        .map_err(err)?;
    let mut gn_step: f64 = 0.0;
    let mut step_size: f64 = 1.0;
    for ((key, a), b) in step.keys().iter().zip(step.slots()).zip(g.gn_step.slots()) {
        let d = local(a, b).ok_or_else(|| format!("{key}: value types differ"))?;
        gn_step = gn_step.max(d);
        let x0 = values.slot(*key).ok_or("missing value")?;
        step_size = step_size.max(local(x0, a).unwrap_or(0.0));
    }
    let (_, gn) = GaussNewton::new()
        .optimize(graph, values.clone())
        .map_err(err)?;
    let (_, lm) = LevenbergMarquardt::new()
        .optimize(graph, values.clone())
        .map_err(err)?;
    Ok(GraphDiff {
        error: scaled_number(error, g.error),
        hessian: scaled(&sys.hessian, &h),
        gradient: scaled(&ours_grad, &grad),
        gn_step: gn_step / step_size,
        gn_error: scaled_number(gn.final_error, g.gn_error),
        lm_error: scaled_number(lm.final_error, g.lm_error),
        gn_iterations: (gn.iterations, g.gn_iterations),
        lm_iterations: (lm.iterations, g.lm_iterations),
    })
}
