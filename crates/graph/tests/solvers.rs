//! Linear solvers agree: Schur-complement elimination of the points of a
//! bundle-adjustment-like problem, sparse Cholesky and dense Cholesky give
//! the same steps and the same optimum; plus optimiser behaviour (callback,
//! report, fixed variables, singular systems).

#![allow(clippy::unwrap_used)] // test code: a panic is the failure report

use std::ops::ControlFlow;
use std::sync::{Arc, Mutex};

use gsgtrack_graph::factor::{PointTarget, PointToTransformedPointFactor, PriorFactor};
use gsgtrack_graph::linear::{DenseCholesky, LinearSolver, SchurComplement, SparseCholesky};
use gsgtrack_graph::optimizer::{
    GaussNewton, LevenbergMarquardt, LevenbergMarquardtParams, NonlinearParams, Optimizer,
    Termination,
};
use gsgtrack_graph::{FactorGraph, Key, NoiseModel, Values};
use gsgtrack_lie::{Action, LieGroup, SE3};
use nalgebra::{Vector3, Vector6};

/// A small deterministic generator (xorshift) so the scene is fixed.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    }
}

/// 6 camera poses (`x`) looking at 60 points (`l`); each camera measures
/// each point in its own frame with noise, and the first pose has a prior.
/// Returns the graph, perturbed initial values and the truth.
fn ba_problem() -> (FactorGraph, Values, Values) {
    let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
    let mut graph = FactorGraph::new();
    let mut init = Values::new();
    let mut truth = Values::new();
    let poses: Vec<SE3<f64>> = (0..6)
        .map(|i| {
            SE3::exp(&Vector6::new(
                0.3 * i as f64,
                0.1,
                -2.0,
                0.05,
                0.2 * i as f64 - 0.5,
                0.1,
            ))
        })
        .collect();
    for (i, p) in poses.iter().enumerate() {
        let k = Key::symbol('x', i as u64);
        truth.insert(k, *p);
        let d = Vector6::from_fn(|_, _| 0.05 * rng.next());
        init.insert(k, *p * SE3::exp(&d));
    }
    graph.add(
        PriorFactor::<SE3<f64>, 6>::new(
            Key::symbol('x', 0),
            poses[0],
            NoiseModel::isotropic(6, 1e-3).unwrap(),
        )
        .unwrap(),
    );
    for j in 0..60 {
        let k = Key::symbol('l', j);
        let p = Vector3::new(rng.next(), rng.next(), rng.next() * 0.5);
        truth.insert(k, p);
        init.insert(
            k,
            p + Vector3::new(rng.next(), rng.next(), rng.next()) * 0.1,
        );
        for (i, pose) in poses.iter().enumerate() {
            // The camera frame observation of point p: cam_from_world * p.
            let obs =
                pose.inverse().act(&p) + Vector3::new(rng.next(), rng.next(), rng.next()) * 0.01;
            graph.add(
                PointToTransformedPointFactor::<SE3<f64>, 6>::new(
                    Key::symbol('x', i as u64),
                    obs,
                    PointTarget::Variable(k),
                    NoiseModel::isotropic(3, 0.01).unwrap(),
                )
                .unwrap(),
            );
        }
    }
    (graph, init, truth)
}

fn max_pose_diff(a: &Values, b: &Values) -> f64 {
    (0..6)
        .map(|i| {
            let k = Key::symbol('x', i);
            a.get::<SE3<f64>>(k)
                .unwrap()
                .local(b.get::<SE3<f64>>(k).unwrap())
                .amax()
        })
        .fold(0.0, f64::max)
}

#[test]
fn schur_sparse_and_dense_give_the_same_optimum() {
    let (graph, init, truth) = ba_problem();
    let params = NonlinearParams {
        relative_error_tol: 1e-12,
        absolute_error_tol: 1e-12,
        ..Default::default()
    };
    let (sparse, rs) = GaussNewton::with_solver(params.clone(), SparseCholesky::new())
        .optimize(&graph, init.clone())
        .unwrap();
    let (dense, rd) = GaussNewton::with_solver(params.clone(), DenseCholesky)
        .optimize(&graph, init.clone())
        .unwrap();
    let schur = SchurComplement::new(|k: Key, _| k.chr() == Some('l'));
    let (sch, rc) = GaussNewton::with_solver(params, schur)
        .optimize(&graph, init)
        .unwrap();
    assert_eq!(rc.linear_solver, "schur-complement");
    assert!((rs.final_error - rd.final_error).abs() < 1e-9 * rs.final_error);
    assert!((rs.final_error - rc.final_error).abs() < 1e-9 * rs.final_error);
    assert!(max_pose_diff(&sparse, &dense) < 1e-9);
    assert!(max_pose_diff(&sparse, &sch) < 1e-9);
    for j in 0..60 {
        let k = Key::symbol('l', j);
        let (a, b) = (
            sparse.get::<Vector3<f64>>(k).unwrap(),
            sch.get::<Vector3<f64>>(k).unwrap(),
        );
        assert!((a - b).amax() < 1e-9, "point {j}");
    }
    // And the optimum is near the truth (noise 1 cm).
    assert!(
        max_pose_diff(&sparse, &truth) < 0.02,
        "{}",
        max_pose_diff(&sparse, &truth)
    );
    // Noise uniform in +-0.01 per component, whitened by 1/0.01: chi2 of 1
    // per 3D measurement at the truth, times (1080 - 210) / 1080 residual
    // degrees of freedom at the optimum, so about 0.8.
    let per_measurement = 2.0 * rs.final_error / (6.0 * 60.0);
    assert!(
        per_measurement > 0.6 && per_measurement < 1.0,
        "{per_measurement}"
    );
}

#[test]
fn schur_refuses_coupled_eliminated_variables() {
    let (graph, init, _) = ba_problem();
    // Eliminating the poses too: they share factors with each other? No, but
    // with the points, so eliminating both is invalid.
    let schur = SchurComplement::new(|_k: Key, _| true);
    let err = GaussNewton::with_solver(NonlinearParams::default(), schur)
        .optimize(&graph, init)
        .unwrap_err();
    assert!(err.to_string().contains("share a factor"), "{err}");
}

#[test]
fn one_linear_step_matches_between_solvers() {
    // The first GN step alone (max_iterations 1), compared directly.
    let (graph, init, _) = ba_problem();
    let params = NonlinearParams {
        max_iterations: 1,
        ..Default::default()
    };
    let solvers: Vec<Box<dyn Fn() -> Values>> = vec![
        Box::new(|| {
            GaussNewton::with_solver(params.clone(), SparseCholesky::new())
                .optimize(&graph, init.clone())
                .unwrap()
                .0
        }),
        Box::new(|| {
            GaussNewton::with_solver(params.clone(), DenseCholesky)
                .optimize(&graph, init.clone())
                .unwrap()
                .0
        }),
        Box::new(|| {
            GaussNewton::with_solver(
                params.clone(),
                SchurComplement::new(|k: Key, _| k.chr() == Some('l')),
            )
            .optimize(&graph, init.clone())
            .unwrap()
            .0
        }),
        Box::new(|| {
            let multi = SparseCholesky::with_threads(2);
            GaussNewton::with_solver(params.clone(), multi)
                .optimize(&graph, init.clone())
                .unwrap()
                .0
        }),
    ];
    let results: Vec<Values> = solvers.iter().map(|f| f()).collect();
    for r in &results[1..] {
        assert!(max_pose_diff(&results[0], r) < 1e-10);
    }
}

#[test]
fn callback_report_and_fixed_variables() {
    let (mut graph, init, _) = ba_problem();
    graph.fix(Key::symbol('x', 3));
    let fixed_before = *init.get::<SE3<f64>>(Key::symbol('x', 3)).unwrap();
    let seen = Arc::new(Mutex::new(Vec::new()));
    let s2 = seen.clone();
    let mut lm = LevenbergMarquardt::new().with_callback(move |info| {
        s2.lock().unwrap().push(info.error);
        ControlFlow::Continue(())
    });
    let (out, report) = lm.optimize(&graph, init.clone()).unwrap();
    assert_eq!(
        *out.get::<SE3<f64>>(Key::symbol('x', 3)).unwrap(),
        fixed_before
    );
    let errors = seen.lock().unwrap().clone();
    assert_eq!(errors.len(), report.iterations);
    assert!(
        errors.windows(2).all(|w| w[1] <= w[0]),
        "LM errors decrease: {errors:?}"
    );
    assert_eq!(report.history.len(), report.iterations);
    assert!(report.final_error < report.initial_error);
    assert_eq!(report.unknowns, 5 * 6 + 60 * 3);
    assert!(report.timings.total >= report.timings.solve);
    // A callback can stop the optimisation.
    let mut lm = LevenbergMarquardt::new().with_callback(|_| ControlFlow::Break(()));
    let (_, r) = lm.optimize(&graph, init).unwrap();
    assert_eq!((r.iterations, r.termination), (1, Termination::Callback));
}

#[test]
fn singular_system_fails_gauss_newton_but_not_lm() {
    // Two poses related by a between factor and no prior: a free gauge.
    let mut graph = FactorGraph::new();
    graph.add(
        gsgtrack_graph::factor::BetweenFactor::<SE3<f64>, 6>::new(
            Key(0),
            Key(1),
            SE3::identity(),
            NoiseModel::unit(6),
        )
        .unwrap(),
    );
    let mut v = Values::new();
    v.insert(Key(0), SE3::<f64>::identity());
    v.insert(
        Key(1),
        SE3::exp(&Vector6::new(0.1, 0.0, 0.0, 0.0, 0.1, 0.0)),
    );
    let err = GaussNewton::new().optimize(&graph, v.clone()).unwrap_err();
    assert!(err.to_string().contains("not positive definite"), "{err}");
    let (_, r) = LevenbergMarquardt::new()
        .optimize(&graph, v.clone())
        .unwrap();
    assert!(r.final_error < 1e-8, "{}", r.final_error);
    // Diagonal damping works too.
    let params = LevenbergMarquardtParams {
        diagonal_damping: true,
        ..Default::default()
    };
    let (_, r) = LevenbergMarquardt::with_solver(params, SparseCholesky::new())
        .optimize(&graph, v)
        .unwrap();
    assert!(r.final_error < 1e-8);
}

#[test]
fn solvers_reject_use_before_analysis() {
    let (graph, init, _) = ba_problem();
    let _ = (graph, init);
    let mut s = SparseCholesky::new();
    let m =
        gsgtrack_graph::linear::BlockSparseMatrix::new(gsgtrack_graph::linear::BlockStructure {
            keys: vec![Key(0)],
            dims: vec![1],
            offsets: vec![0, 1],
            rows: vec![vec![0]],
        });
    assert!(
        s.solve(&m, &[1.0])
            .unwrap_err()
            .to_string()
            .contains("before analyze")
    );
}
