//! The extension points used from outside the crate: a user-defined
//! variable (a positive scale parameterised by its logarithm) and a
//! user-defined factor (a range measurement between a pose and a point,
//! written as a `Residual` and wrapped with its keys and noise in a
//! `NoiseModelFactor`), checked by the shared Jacobian test and optimised.

#![allow(clippy::unwrap_used)] // test code: a panic is the failure report

use gsgtrack_graph::factor::{FactorVars, Jacobians, NoiseModelFactor, PriorFactor, Residual};
use gsgtrack_graph::optimizer::{LevenbergMarquardt, Optimizer};
use gsgtrack_graph::testing::check_factor_jacobians;
use gsgtrack_graph::{FactorGraph, GraphError, Key, NoiseModel, Values, Variable};
use gsgtrack_lie::{Action, SE2};
use nalgebra::{Matrix1x3, Vector2};

/// A positive scale `s`, retracted multiplicatively: `s (+) d = s e^d`.
#[derive(Clone, Debug, PartialEq)]
struct Scale(f64);

impl Variable for Scale {
    const DIM: usize = 1;
    fn oplus(&self, delta: &[f64]) -> Self {
        Scale(self.0 * delta[0].exp())
    }
    fn ominus(&self, other: &Self, out: &mut [f64]) {
        out[0] = (other.0 / self.0).ln();
    }
}

/// Range from a pose's origin to a 2D landmark, scaled by an unknown
/// scale: `r = s |t - l| - measured`.
#[derive(Debug)]
struct ScaledRange {
    measured: f64,
}

impl Residual for ScaledRange {
    fn dim(&self) -> usize {
        1
    }
    fn evaluate(
        &self,
        vars: &FactorVars<'_>,
        r: &mut [f64],
        jac: Option<&mut Jacobians<'_>>,
    ) -> Result<(), GraphError> {
        let pose: &SE2<f64> = vars.get(0)?;
        let l: &Vector2<f64> = vars.get(1)?;
        let s: &Scale = vars.get(2)?;
        let d = pose.translation() - l;
        let n = d.norm();
        r[0] = s.0 * n - self.measured;
        if let Some(j) = jac {
            let u = d / n;
            // Right perturbation of the pose moves t by R d_rho.
            let dt = pose.act_jacobian_right(&Vector2::zeros());
            let jp = (u.transpose() * dt) * s.0;
            j.set(0, &Matrix1x3::new(jp[0], jp[1], jp[2]));
            j.set(1, &(-u.transpose() * s.0));
            j.set(2, &nalgebra::Matrix1::new(s.0 * n));
        }
        Ok(())
    }
}

#[test]
fn user_variable_and_factor_work_end_to_end() {
    let truth_scale = 2.0;
    let landmarks = [
        Vector2::new(3.0, 0.0),
        Vector2::new(0.0, 4.0),
        Vector2::new(-2.0, -2.0),
    ];
    let poses = [SE2::new(0.0, 0.0, 0.0), SE2::new(1.0, 1.0, 0.5)];
    let mut graph = FactorGraph::new();
    let mut values = Values::new();
    for (i, p) in poses.iter().enumerate() {
        let k = Key::symbol('x', i as u64);
        graph.add(
            PriorFactor::<SE2<f64>, 3>::new(k, *p, NoiseModel::isotropic(3, 1e-3).unwrap())
                .unwrap(),
        );
        values.insert(
            k,
            SE2::new(
                p.translation().x + 0.1,
                p.translation().y - 0.1,
                p.angle() + 0.05,
            ),
        );
    }
    for (j, l) in landmarks.iter().enumerate() {
        let k = Key::symbol('l', j as u64);
        values.insert(k, l + Vector2::new(0.2, -0.1));
        for (i, p) in poses.iter().enumerate() {
            graph.add(
                NoiseModelFactor::from_residual(
                    [Key::symbol('x', i as u64), k, Key::symbol('s', 0)],
                    ScaledRange {
                        measured: truth_scale * (p.translation() - l).norm(),
                    },
                    NoiseModel::isotropic(1, 0.01).unwrap(),
                )
                .unwrap(),
            );
        }
    }
    // Anchor one landmark fully and the scale weakly to make it observable.
    graph.fix(Key::symbol('l', 0));
    values.insert(Key::symbol('l', 0), landmarks[0]);
    values.insert(Key::symbol('s', 0), Scale(1.5));
    for f in graph.factors() {
        check_factor_jacobians(f.as_ref(), &values, 1e-6).unwrap();
    }
    let (out, report) = LevenbergMarquardt::new().optimize(&graph, values).unwrap();
    let s = out.get::<Scale>(Key::symbol('s', 0)).unwrap();
    assert!(
        (s.0 - truth_scale).abs() < 1e-4,
        "scale {} after {report:?}",
        s.0
    );
    assert!(report.final_error < 1e-6);
    // The custom type is named in errors.
    let e = out
        .get::<SE2<f64>>(Key::symbol('s', 0))
        .unwrap_err()
        .to_string();
    assert!(e.contains("Scale"), "{e}");
}
