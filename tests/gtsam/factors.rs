//! Every factor type of `gsgtrack-graph` that GTSAM has, on fresh random
//! cases: the error, the whitened and robustly reweighted Jacobian and the
//! right-hand side against GTSAM's `linearize`, to 1e-9 (scaled by the
//! largest entry, at least 1), after the tangent-order conversion.
//!
//! | ours | GTSAM's twin |
//! |---|---|
//! | `PriorFactor<SE2/SE3/Sim3>` | `PriorFactorPose2/Pose3/Similarity3` |
//! | `BetweenFactor<SE2/SE3/Sim3>` | `BetweenFactorPose2/Pose3/Similarity3` |
//! | `PointToPointFactor(a, b)`, `r = a - b` | `BetweenFactorPoint3(b, a, 0)` |
//! | `PointToTransformedPointFactor<SE3/Sim3>`, `r = q - T p` | `CustomFactor` on GTSAM's `transformFrom` and its Jacobians |
//!
//! Where GTSAM's own Jacobian is inexact (Sim(3) prior and between, Pose2
//! prior and between at residual angles below 0.01 rad; see
//! [`gsgtrack_tests::gtsam_jacobian_gap`]) the Jacobian is checked against
//! central differences instead, the error and `b` still against GTSAM.
//!
//! Each kind is drawn with every Gaussian model (unit, isotropic,
//! diagonal, full covariance) and every loss (none, Huber, Cauchy, Tukey),
//! with residuals large enough that the robust losses act.

use gsgtrack_graph::factor::{
    BetweenFactor, Factor, PointTarget, PointToPointFactor, PointToTransformedPointFactor,
    PriorFactor,
};
use gsgtrack_graph::testing::gtsam::{Case, Tangent, py};
use gsgtrack_graph::{Key, Values};
use gsgtrack_lie::rng::Rng;
use gsgtrack_lie::{Action, LieGroup, SE2, SE3, Sim3};
use gsgtrack_tests as t;

/// Cases per factor kind and run.
const PER_KIND: usize = 32;
/// Tolerance (scaled absolute).
const TOL: f64 = 1e-9;

/// The factor kinds checked.
#[derive(Clone, Copy, Debug)]
enum Kind {
    PriorPose2,
    PriorPose3,
    PriorSim3,
    BetweenPose2,
    BetweenPose3,
    BetweenSim3,
    PointToPoint,
    PosePointFixed,
    PosePointVariable,
    SimPointFixed,
    SimPointVariable,
}

const KINDS: [Kind; 11] = [
    Kind::PriorPose2,
    Kind::PriorPose3,
    Kind::PriorSim3,
    Kind::BetweenPose2,
    Kind::BetweenPose3,
    Kind::BetweenSim3,
    Kind::PointToPoint,
    Kind::PosePointFixed,
    Kind::PosePointVariable,
    Kind::SimPointFixed,
    Kind::SimPointVariable,
];

/// One drawn case: our factor, its residual's tangent order, the values and
/// GTSAM's twin.
pub struct Drawn {
    pub factor: Box<dyn Factor>,
    pub residual: Tangent,
    pub values: Values,
    pub expr: String,
    pub what: String,
}

fn draw(rng: &mut Rng, kind: Kind, n: usize) -> Drawn {
    let model_kind = t::MODELS[n % 4];
    let loss = t::LOSSES[(n / 4) % 4];
    let (i, j) = (
        Key(1 + rng.below(50) as u64),
        Key(100 + rng.below(50) as u64),
    );
    let mut values = Values::new();
    // Residuals of whitened size around 1-6: the losses' thresholds (k in
    // [0.5, 3]) fall inside that range, so both branches are drawn.
    let sigma = 0.1;
    let k = 0.5 + 2.5 * rng.uniform();
    let (dim, residual) = match kind {
        Kind::PriorPose2 | Kind::BetweenPose2 => (3, Tangent::Same),
        Kind::PriorPose3 | Kind::BetweenPose3 => (6, Tangent::Pose3),
        Kind::PriorSim3 | Kind::BetweenSim3 => (7, Tangent::Similarity3),
        _ => (3, Tangent::Same),
    };
    let noise = t::with_robust(t::noise_model(rng, dim, model_kind, sigma), loss, k);
    let nz = py::noise(&noise, residual).expect("built-in losses have GTSAM twins");
    let spread = 0.05 + 0.25 * rng.uniform();
    let (factor, expr): (Box<dyn Factor>, String) = match kind {
        Kind::PriorPose2 => {
            let x = t::se2(rng, 3.0, 2.0);
            let p = t::perturb(rng, &x, spread);
            values.insert(i, x);
            let f = PriorFactor::<SE2<f64>, 3>::new(i, p, noise).unwrap();
            (
                Box::new(f),
                format!("gtsam.PriorFactorPose2({}, {}, {nz})", i.0, py::pose2(&p)),
            )
        }
        Kind::PriorPose3 => {
            let x = t::se3(rng, 3.0, 2.0);
            let p = t::perturb(rng, &x, spread);
            values.insert(i, x);
            let f = PriorFactor::<SE3<f64>, 6>::new(i, p, noise).unwrap();
            (
                Box::new(f),
                format!("gtsam.PriorFactorPose3({}, {}, {nz})", i.0, py::pose3(&p)),
            )
        }
        Kind::PriorSim3 => {
            let x = t::sim3(rng, 3.0, 2.0, 0.5);
            let p = t::perturb(rng, &x, spread);
            values.insert(i, x);
            let f = PriorFactor::<Sim3<f64>, 7>::new(i, p, noise).unwrap();
            (
                Box::new(f),
                format!(
                    "gtsam.PriorFactorSimilarity3({}, {}, {nz})",
                    i.0,
                    py::sim3(&p)
                ),
            )
        }
        Kind::BetweenPose2 => {
            let (a, b) = (t::se2(rng, 3.0, 2.0), t::se2(rng, 3.0, 2.0));
            let z = t::perturb(rng, &a.between(&b), spread);
            values.insert(i, a);
            values.insert(j, b);
            let f = BetweenFactor::<SE2<f64>, 3>::new(i, j, z, noise).unwrap();
            (
                Box::new(f),
                format!(
                    "gtsam.BetweenFactorPose2({}, {}, {}, {nz})",
                    i.0,
                    j.0,
                    py::pose2(&z)
                ),
            )
        }
        Kind::BetweenPose3 => {
            let (a, b) = (t::se3(rng, 3.0, 2.0), t::se3(rng, 3.0, 2.0));
            let z = t::perturb(rng, &a.between(&b), spread);
            values.insert(i, a);
            values.insert(j, b);
            let f = BetweenFactor::<SE3<f64>, 6>::new(i, j, z, noise).unwrap();
            (
                Box::new(f),
                format!(
                    "gtsam.BetweenFactorPose3({}, {}, {}, {nz})",
                    i.0,
                    j.0,
                    py::pose3(&z)
                ),
            )
        }
        Kind::BetweenSim3 => {
            let (a, b) = (t::sim3(rng, 3.0, 2.0, 0.5), t::sim3(rng, 3.0, 2.0, 0.5));
            let z = t::perturb(rng, &a.between(&b), spread);
            values.insert(i, a);
            values.insert(j, b);
            let f = BetweenFactor::<Sim3<f64>, 7>::new(i, j, z, noise).unwrap();
            (
                Box::new(f),
                format!(
                    "gtsam.BetweenFactorSimilarity3({}, {}, {}, {nz})",
                    i.0,
                    j.0,
                    py::sim3(&z)
                ),
            )
        }
        Kind::PointToPoint => {
            let a = t::point(rng, 2.0);
            let b = a + t::point(rng, 0.3);
            values.insert(i, a);
            values.insert(j, b);
            let f = PointToPointFactor::new(i, j, noise).unwrap();
            // GTSAM's Between(b, a) of points is a - b: our residual.
            (
                Box::new(f),
                format!(
                    "gtsam.BetweenFactorPoint3({}, {}, np.zeros(3), {nz})",
                    j.0, i.0
                ),
            )
        }
        Kind::PosePointFixed | Kind::PosePointVariable => {
            let x = t::se3(rng, 3.0, 2.0);
            let p = t::point(rng, 1.0);
            let q = x.act(&p) + t::point(rng, 0.3);
            values.insert(i, x);
            let (target, py_target) = if matches!(kind, Kind::PosePointVariable) {
                values.insert(j, q);
                (PointTarget::Variable(j), j.0.to_string())
            } else {
                (PointTarget::Fixed(q), py::point3(&q))
            };
            let f = PointToTransformedPointFactor::<SE3<f64>, 6>::new(i, p, target, noise).unwrap();
            (
                Box::new(f),
                format!(
                    "point_to_transformed({}, {}, {py_target}, {nz}, 'Pose3')",
                    i.0,
                    py::point3(&p)
                ),
            )
        }
        Kind::SimPointFixed | Kind::SimPointVariable => {
            let x = t::sim3(rng, 3.0, 2.0, 0.5);
            let p = t::point(rng, 1.0);
            let q = x.act(&p) + t::point(rng, 0.3);
            values.insert(i, x);
            let (target, py_target) = if matches!(kind, Kind::SimPointVariable) {
                values.insert(j, q);
                (PointTarget::Variable(j), j.0.to_string())
            } else {
                (PointTarget::Fixed(q), py::point3(&q))
            };
            let f =
                PointToTransformedPointFactor::<Sim3<f64>, 7>::new(i, p, target, noise).unwrap();
            (
                Box::new(f),
                format!(
                    "point_to_transformed({}, {}, {py_target}, {nz}, 'Similarity3')",
                    i.0,
                    py::point3(&p)
                ),
            )
        }
    };
    Drawn {
        factor,
        residual,
        values,
        expr,
        what: format!("{kind:?} #{n} ({model_kind:?}, {loss:?}, k {k:.3})"),
    }
}

/// Draws `PER_KIND` cases of every kind from `seed`.
pub fn draw_all(seed: u64) -> Vec<Drawn> {
    let mut rng = Rng::new(seed);
    KINDS
        .iter()
        .flat_map(|&kind| (0..PER_KIND).map(move |n| (kind, n)))
        .map(|(kind, n)| draw(&mut rng, kind, n))
        .collect()
}

#[test]
fn every_factor_type_matches_gtsam_linearize() {
    let Some(oracle) = t::gtsam() else { return };
    let seed = t::seed();
    let start = std::time::Instant::now();
    let drawn = draw_all(seed);
    let cases: Vec<Case> = drawn
        .iter()
        .map(|d| Case::factors(d.values.clone(), vec![d.expr.clone()]))
        .collect();
    let answers = oracle
        .run(&cases)
        .unwrap_or_else(|e| panic!("{e}\n(seed {seed})"));
    let mut worst: f64 = 0.0;
    let mut robust_active = 0;
    let mut failures = Vec::new();
    let mut numeric = 0;
    for (d, a) in drawn.iter().zip(&answers) {
        let g = &a.factors[0];
        match t::check_against_gtsam(d.factor.as_ref(), d.residual, &d.values, g, TOL) {
            Ok((diff, exact)) => {
                worst = worst.max(diff.max());
                if !exact {
                    numeric += 1;
                }
            }
            Err(e) => failures.push(format!("{}: {e}", d.what)),
        }
        // The robust branch is reached when GTSAM's error is below the
        // plain quadratic's.
        if d.factor.noise().robust.is_some() {
            let (mut r, _) =
                gsgtrack_graph::testing::analytic_jacobians(d.factor.as_ref(), &d.values).unwrap();
            let quad = 0.5 * d.factor.noise().model.whiten_squared_norm(&mut r);
            if g.error < quad * (1.0 - 1e-6) {
                robust_active += 1;
            }
        }
    }
    assert!(
        failures.is_empty(),
        "{} of {} factor cases differ from GTSAM (reproduce with \
         GSGTRACK_CROSSCHECK_SEED={seed}); the first:\n{}",
        failures.len(),
        drawn.len(),
        failures[..failures.len().min(3)].join("\n\n")
    );
    assert!(
        robust_active >= drawn.len() / 4,
        "only {robust_active} of {} cases reach a robust loss's outer branch (seed {seed})",
        drawn.len()
    );
    eprintln!(
        "{} factor cases ({} kinds x {PER_KIND}, {robust_active} beyond the loss threshold) match \
         GTSAM's linearize: worst scaled difference {worst:.2e}; {numeric} in a GTSAM Jacobian \
         gap checked by central differences (seed {seed}, {:.1} s)",
        drawn.len(),
        KINDS.len(),
        start.elapsed().as_secs_f64()
    );
}
