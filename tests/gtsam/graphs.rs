//! Small random graphs against GTSAM: chains with loop closures on Pose2,
//! Pose3 and Similarity3, and poses with landmarks (point-to-transformed-
//! point and point-to-point factors), with mixed noise models and Huber,
//! Cauchy and Tukey losses on the loop closures and the observations.
//!
//! Per graph: every factor as in `factors.rs`; `graph.error(values)` (1e-9
//! relative); the linearised system `J^T J` and `J^T r` against GTSAM's
//! `hessian()` (1e-9 of the largest entry) and one Gauss-Newton iteration
//! (the moved values within 1e-8 of the step's size), unless a factor sits
//! in a GTSAM Jacobian gap ([`gsgtrack_tests::gtsam_jacobian_gap`]) at the
//! initial values; Gauss-Newton and Levenberg-Marquardt to convergence
//! with default parameters (final error 1e-6 relative, the same number of
//! iterations), except on graphs with Sim(3) factors, which GTSAM
//! linearises with approximate Jacobians.

use gsgtrack_graph::factor::{
    BetweenFactor, PointTarget, PointToPointFactor, PointToTransformedPointFactor, PriorFactor,
};
use gsgtrack_graph::testing::gtsam::{Case, Tangent, compare_graph, py};
use gsgtrack_graph::{FactorGraph, Key, Values};
use gsgtrack_lie::rng::Rng;
use gsgtrack_lie::{Action, LieGroup, SE2, SE3, Sim3};
use gsgtrack_tests::{self as t, LossKind, ModelKind};
use nalgebra::Vector3;

/// Graphs per shape and run.
const PER_SHAPE: usize = 4;

#[derive(Clone, Copy, Debug)]
enum Shape {
    Pose2Loops,
    Pose3Loops,
    Sim3Loops,
    PoseLandmarks,
    SimLandmarks,
}

const SHAPES: [Shape; 5] = [
    Shape::Pose2Loops,
    Shape::Pose3Loops,
    Shape::Sim3Loops,
    Shape::PoseLandmarks,
    Shape::SimLandmarks,
];

/// A graph, its initial values and GTSAM's twin, built side by side.
pub struct Built {
    pub graph: FactorGraph,
    pub values: Values,
    pub exprs: Vec<String>,
    /// The tangent order of each factor's residual.
    pub residuals: Vec<Tangent>,
    pub what: String,
}

fn model(rng: &mut Rng) -> ModelKind {
    t::MODELS[rng.below(4)]
}

/// A noise model of `dim` of a random kind.
fn random_model(rng: &mut Rng, dim: usize, sigma: f64) -> gsgtrack_graph::NoiseModel {
    let kind = model(rng);
    t::noise_model(rng, dim, kind, sigma)
}

fn any_loss(rng: &mut Rng) -> LossKind {
    t::LOSSES[rng.below(4)]
}

/// The chain and the first observation of every landmark keep plain or
/// Huber losses, so that no Tukey weight of zero can cut the graph apart.
fn mild_loss(rng: &mut Rng) -> LossKind {
    [LossKind::None, LossKind::Huber][rng.below(2)]
}

/// Adds factor `f` and its twin `expr`.
macro_rules! add {
    ($b:expr, $tangent:expr, $f:expr, $expr:expr) => {{
        $b.graph.add($f.expect("valid factor"));
        $b.exprs.push($expr);
        $b.residuals.push($tangent);
    }};
}

/// A chain of `n` group elements with a prior on the first and `loops`
/// loop closures, built for a group with GTSAM name `name`.
macro_rules! chain {
    ($rng:expr, $b:expr, $G:ty, $N:literal, $tangent:expr, $name:literal, $pyv:path,
     $truth:expr, $loops:expr) => {{
        let rng: &mut Rng = $rng;
        let truth: Vec<$G> = $truth;
        let n = truth.len();
        for (k, x) in truth.iter().enumerate() {
            $b.values.insert(Key(k as u64), t::perturb(rng, x, 0.08));
        }
        let noise = t::with_robust(random_model(rng, $N, 0.05), LossKind::None, 1.0);
        let nz = py::noise(&noise, $tangent).unwrap();
        let p = t::perturb(rng, &truth[0], 0.02);
        add!(
            $b,
            $tangent,
            PriorFactor::<$G, $N>::new(Key(0), p, noise),
            format!(
                concat!("gtsam.PriorFactor", $name, "(0, {}, {})"),
                $pyv(&p),
                nz
            )
        );
        let mut edges: Vec<(usize, usize, bool)> = (0..n - 1).map(|k| (k, k + 1, false)).collect();
        for _ in 0..$loops {
            let a = rng.below(n - 2);
            let b = a + 2 + rng.below(n - a - 2);
            edges.push((a, b, true));
        }
        for (a, b, closure) in edges {
            let z = t::perturb(rng, &truth[a].between(&truth[b]), 0.05);
            let loss = if closure {
                any_loss(rng)
            } else {
                mild_loss(rng)
            };
            let k = 0.5 + 2.0 * rng.uniform();
            let noise = t::with_robust(random_model(rng, $N, 0.05), loss, k);
            let nz = py::noise(&noise, $tangent).unwrap();
            add!(
                $b,
                $tangent,
                BetweenFactor::<$G, $N>::new(Key(a as u64), Key(b as u64), z, noise),
                format!(
                    concat!("gtsam.BetweenFactor", $name, "({}, {}, {}, {})"),
                    a,
                    b,
                    $pyv(&z),
                    nz
                )
            );
        }
    }};
}

fn walk<G: LieGroup<N, Scalar = f64>, const N: usize>(
    rng: &mut Rng,
    n: usize,
    first: G,
    step: impl Fn(&mut Rng) -> G,
) -> Vec<G> {
    let mut out = vec![first];
    for _ in 1..n {
        let s = step(rng);
        let last = out[out.len() - 1];
        out.push(last.compose(&s));
    }
    out
}

/// Landmarks `100 + m` seen from the poses of `truth` (already in
/// `b.values`): each seen 2 or 3 times (the first observation with a mild
/// loss), plus one point-to-point factor between the first two.
fn landmarks<
    G: Action<N, 3, Scalar = f64> + LieGroup<N, Scalar = f64> + gsgtrack_graph::Variable,
    const N: usize,
>(
    rng: &mut Rng,
    b: &mut Built,
    truth: &[G],
    group: &str,
) {
    let m = 3 + rng.below(3);
    for l in 0..m {
        let key = Key(100 + l as u64);
        let point: Vector3<f64> = t::point(rng, 2.0);
        b.values.insert(key, point + t::point(rng, 0.1));
        let seen = 2 + rng.below(2);
        for o in 0..seen {
            let pose = rng.below(truth.len());
            let source = truth[pose].inverse().act(&point) + t::point(rng, 0.02);
            let loss = if o == 0 {
                mild_loss(rng)
            } else {
                any_loss(rng)
            };
            let k = 0.5 + 2.0 * rng.uniform();
            let noise = t::with_robust(random_model(rng, 3, 0.05), loss, k);
            let nz = py::noise(&noise, Tangent::Same).unwrap();
            add!(
                b,
                Tangent::Same,
                PointToTransformedPointFactor::<G, N>::new(
                    Key(pose as u64),
                    source,
                    PointTarget::Variable(key),
                    noise
                ),
                format!(
                    "point_to_transformed({pose}, {}, {}, {nz}, '{group}')",
                    py::point3(&source),
                    key.0
                )
            );
        }
    }
    let noise = t::with_robust(random_model(rng, 3, 2.0), LossKind::Huber, 1.0);
    let nz = py::noise(&noise, Tangent::Same).unwrap();
    add!(
        b,
        Tangent::Same,
        PointToPointFactor::new(Key(100), Key(101), noise),
        format!("gtsam.BetweenFactorPoint3(101, 100, np.zeros(3), {nz})")
    );
}

fn build(rng: &mut Rng, shape: Shape, n: usize) -> Built {
    let mut b = Built {
        graph: FactorGraph::new(),
        values: Values::new(),
        exprs: Vec::new(),
        residuals: Vec::new(),
        what: format!("{shape:?} #{n}"),
    };
    let len = 4 + rng.below(5);
    match shape {
        Shape::Pose2Loops => {
            let truth = walk(rng, len, SE2::identity(), |r| t::se2(r, 0.6, 1.0));
            chain!(
                rng,
                b,
                SE2<f64>,
                3,
                Tangent::Same,
                "Pose2",
                py::pose2,
                truth,
                2
            );
        }
        Shape::Pose3Loops => {
            let first = t::se3(rng, 3.0, 1.0);
            let truth = walk(rng, len, first, |r| t::se3(r, 0.6, 1.0));
            chain!(
                rng,
                b,
                SE3<f64>,
                6,
                Tangent::Pose3,
                "Pose3",
                py::pose3,
                truth,
                2
            );
        }
        Shape::Sim3Loops => {
            let first = t::sim3(rng, 3.0, 1.0, 0.3);
            let truth = walk(rng, len, first, |r| t::sim3(r, 0.6, 1.0, 0.1));
            chain!(
                rng,
                b,
                Sim3<f64>,
                7,
                Tangent::Similarity3,
                "Similarity3",
                py::sim3,
                truth,
                2
            );
        }
        Shape::PoseLandmarks => {
            let first = t::se3(rng, 3.0, 1.0);
            let truth = walk(rng, len.min(5), first, |r| t::se3(r, 0.4, 0.5));
            chain!(
                rng,
                b,
                SE3<f64>,
                6,
                Tangent::Pose3,
                "Pose3",
                py::pose3,
                truth.clone(),
                1
            );
            landmarks(rng, &mut b, &truth, "Pose3");
        }
        Shape::SimLandmarks => {
            let first = t::sim3(rng, 3.0, 1.0, 0.3);
            let truth = walk(rng, len.min(5), first, |r| t::sim3(r, 0.4, 0.5, 0.1));
            chain!(
                rng,
                b,
                Sim3<f64>,
                7,
                Tangent::Similarity3,
                "Similarity3",
                py::sim3,
                truth.clone(),
                1
            );
            landmarks(rng, &mut b, &truth, "Similarity3");
        }
    }
    b
}

/// Draws `PER_SHAPE` graphs of every shape from `seed`.
pub fn build_all(seed: u64) -> Vec<Built> {
    let mut rng = Rng::new(seed ^ 0x9e37_79b9_7f4a_7c15);
    SHAPES
        .iter()
        .flat_map(|&s| (0..PER_SHAPE).map(move |n| (s, n)))
        .map(|(s, n)| build(&mut rng, s, n))
        .collect()
}

#[test]
fn random_graphs_match_gtsam() {
    let Some(oracle) = t::gtsam() else { return };
    let seed = t::seed();
    let start = std::time::Instant::now();
    let built = build_all(seed);
    let cases: Vec<Case> = built
        .iter()
        .map(|b| Case::graph(b.values.clone(), b.exprs.clone()))
        .collect();
    let answers = oracle
        .run(&cases)
        .unwrap_or_else(|e| panic!("{e}\n(seed {seed})"));
    let (mut factors, mut iterations, mut systems, mut solved) = (0, 0, 0, 0);
    for (b, a) in built.iter().zip(&answers) {
        let g = a.graph.as_ref().expect("graph answers");
        let mut gap = None;
        for (k, ((f, r), fa)) in b
            .graph
            .factors()
            .iter()
            .zip(&b.residuals)
            .zip(&a.factors)
            .enumerate()
        {
            let (_, exact) = t::check_against_gtsam(f.as_ref(), *r, &b.values, fa, 1e-9)
                .unwrap_or_else(|e| panic!("{} factor {k}: {e} (seed {seed})", b.what));
            if !exact {
                gap = t::gtsam_jacobian_gap(f.as_ref(), *r, &b.values);
            }
        }
        // GTSAM's Sim(3) factors linearise with approximate Jacobians, so
        // its solver takes other steps: not an oracle of ours there.
        let sim3 = b.residuals.contains(&Tangent::Similarity3);
        let d = compare_graph(&b.graph, &b.values, g)
            .unwrap_or_else(|e| panic!("{}: {e} (seed {seed})", b.what));
        let fail = |what: &str| {
            panic!(
                "{}: {what}: {d:?}\n(reproduce with GSGTRACK_CROSSCHECK_SEED={seed})",
                b.what
            )
        };
        if d.error > 1e-9 {
            fail("error");
        }
        if gap.is_none() {
            if d.hessian > 1e-9 || d.gradient > 1e-9 {
                fail("linearised system");
            }
            if d.gn_step > 1e-8 {
                fail("one Gauss-Newton step");
            }
            systems += 1;
        }
        if !sim3 {
            if d.gn_error > 1e-6 || d.gn_iterations.0 != d.gn_iterations.1 {
                fail("Gauss-Newton");
            }
            if d.lm_error > 1e-6 || d.lm_iterations.0 != d.lm_iterations.1 {
                fail("Levenberg-Marquardt");
            }
            solved += 1;
            iterations += d.lm_iterations.0;
        }
        factors += b.graph.len();
    }
    eprintln!(
        "{} random graphs ({} shapes x {PER_SHAPE}, {factors} factors) match GTSAM: errors and \
         factors all, linearised system and one GN step {systems}, GN and LM runs {solved} \
         ({iterations} LM iterations in all) (seed {seed}, {:.1} s)",
        built.len(),
        SHAPES.len(),
        start.elapsed().as_secs_f64()
    );
}
