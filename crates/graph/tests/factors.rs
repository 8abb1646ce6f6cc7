//! Every built-in factor's analytic Jacobians against central differences
//! (through the shared `testing::check_factor_jacobians`), on random
//! values; and the error of robust and plain noise models.

#![allow(clippy::unwrap_used)] // test code: a panic is the failure report

use gsgtrack_graph::factor::{
    BetweenFactor, Factor, LinearFactor, Noise, PointTarget, PointToPointFactor,
    PointToTransformedPointFactor, PriorFactor,
};
use gsgtrack_graph::robust::{Cauchy, Huber, RobustLoss, Tukey};
use gsgtrack_graph::testing::{analytic_jacobians, check_factor_jacobians};
use gsgtrack_graph::{FactorGraph, Key, NoiseModel, Values};
use gsgtrack_lie::{LieGroup, SE2, SE3, SO3, Sim3};
use nalgebra::{DMatrix, Matrix3, SVector, Vector3};
use proptest::prelude::*;

const TOL: f64 = 1e-6;

fn vec_n<const N: usize>(scale: f64) -> impl Strategy<Value = SVector<f64, N>> {
    proptest::collection::vec(-scale..scale, N)
        .prop_map(|v| SVector::<f64, N>::from_column_slice(&v))
}

fn full_noise(n: usize, seed: f64) -> NoiseModel {
    let a = DMatrix::from_fn(n, n, |i, j| ((i * 7 + j * 3) as f64 + seed).sin());
    NoiseModel::from_information(&(&a * a.transpose() + DMatrix::identity(n, n) * 0.5)).unwrap()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn se3_prior_and_between(a in vec_n::<6>(1.5), b in vec_n::<6>(1.5), z in vec_n::<6>(1.0)) {
        let mut v = Values::new();
        v.insert(Key(1), SE3::exp(&a));
        v.insert(Key(2), SE3::exp(&b));
        let prior = PriorFactor::<SE3<f64>, 6>::new(Key(1), SE3::exp(&z), full_noise(6, 0.3)).unwrap();
        check_factor_jacobians(&prior, &v, TOL).map_err(TestCaseError::fail)?;
        let between = BetweenFactor::<SE3<f64>, 6>::new(Key(1), Key(2), SE3::exp(&z), NoiseModel::unit(6)).unwrap();
        check_factor_jacobians(&between, &v, TOL).map_err(TestCaseError::fail)?;
    }

    #[test]
    fn se2_and_so3_factors(a in vec_n::<3>(2.0), b in vec_n::<3>(2.0), z in vec_n::<3>(1.0)) {
        let mut v = Values::new();
        v.insert(Key(1), SE2::exp(&a));
        v.insert(Key(2), SE2::exp(&b));
        v.insert(Key(3), SO3::exp(&a));
        v.insert(Key(4), SO3::exp(&b));
        let f = BetweenFactor::<SE2<f64>, 3>::new(Key(1), Key(2), SE2::exp(&z), NoiseModel::unit(3)).unwrap();
        check_factor_jacobians(&f, &v, TOL).map_err(TestCaseError::fail)?;
        let f = PriorFactor::<SE2<f64>, 3>::new(Key(2), SE2::exp(&z), NoiseModel::unit(3)).unwrap();
        check_factor_jacobians(&f, &v, TOL).map_err(TestCaseError::fail)?;
        let f = BetweenFactor::<SO3<f64>, 3>::new(Key(3), Key(4), SO3::exp(&z), NoiseModel::unit(3)).unwrap();
        check_factor_jacobians(&f, &v, TOL).map_err(TestCaseError::fail)?;
    }

    #[test]
    fn sim3_factors(a in vec_n::<7>(1.0), b in vec_n::<7>(1.0), z in vec_n::<7>(0.8), p in vec_n::<3>(2.0), q in vec_n::<3>(2.0)) {
        let mut v = Values::new();
        v.insert(Key(1), Sim3::exp(&a));
        v.insert(Key(2), Sim3::exp(&b));
        v.insert(Key(3), q);
        let f = BetweenFactor::<Sim3<f64>, 7>::new(Key(1), Key(2), Sim3::exp(&z), NoiseModel::unit(7)).unwrap();
        check_factor_jacobians(&f, &v, TOL).map_err(TestCaseError::fail)?;
        let f = PriorFactor::<Sim3<f64>, 7>::new(Key(1), Sim3::exp(&z), NoiseModel::unit(7)).unwrap();
        check_factor_jacobians(&f, &v, TOL).map_err(TestCaseError::fail)?;
        let f = PointToTransformedPointFactor::<Sim3<f64>, 7>::new(Key(1), p, PointTarget::Variable(Key(3)), NoiseModel::unit(3)).unwrap();
        check_factor_jacobians(&f, &v, TOL).map_err(TestCaseError::fail)?;
        let f = PointToTransformedPointFactor::<Sim3<f64>, 7>::new(Key(2), p, PointTarget::Fixed(q), NoiseModel::unit(3)).unwrap();
        check_factor_jacobians(&f, &v, TOL).map_err(TestCaseError::fail)?;
    }

    #[test]
    fn point_and_linear_factors(t in vec_n::<6>(1.5), p in vec_n::<3>(2.0), q in vec_n::<3>(2.0)) {
        let mut v = Values::new();
        v.insert(Key(1), SE3::exp(&t));
        v.insert(Key(2), p);
        v.insert(Key(3), q);
        let f = PointToTransformedPointFactor::<SE3<f64>, 6>::new(Key(1), q, PointTarget::Variable(Key(2)), NoiseModel::unit(3)).unwrap();
        check_factor_jacobians(&f, &v, TOL).map_err(TestCaseError::fail)?;
        let f = PointToPointFactor::new(Key(2), Key(3), NoiseModel::unit(3)).unwrap();
        check_factor_jacobians(&f, &v, TOL).map_err(TestCaseError::fail)?;
        let a = Matrix3::new(1.0, 2.0, 0.0, -1.0, 0.5, 3.0, 0.0, 0.0, 2.0);
        let f = LinearFactor::<3>::new(vec![(Key(2), a), (Key(3), -a.transpose())], p, NoiseModel::unit(3)).unwrap();
        check_factor_jacobians(&f, &v, TOL).map_err(TestCaseError::fail)?;
    }
}

#[test]
fn jacobian_check_catches_a_wrong_jacobian() {
    // A factor whose Jacobian is off by a sign must fail the shared check.
    #[derive(Debug)]
    struct Wrong(Noise, [Key; 1]);
    impl Factor for Wrong {
        fn keys(&self) -> &[Key] {
            &self.1
        }
        fn residual_dim(&self) -> usize {
            3
        }
        fn noise(&self) -> &Noise {
            &self.0
        }
        fn evaluate(
            &self,
            vars: &gsgtrack_graph::factor::FactorVars<'_>,
            r: &mut [f64],
            j: Option<&mut gsgtrack_graph::factor::Jacobians<'_>>,
        ) -> Result<(), gsgtrack_graph::GraphError> {
            let x: &Vector3<f64> = vars.get(0)?;
            r.copy_from_slice((x * 2.0).as_slice());
            if let Some(j) = j {
                j.set(0, &(-Matrix3::<f64>::identity() * 2.0));
            }
            Ok(())
        }
    }
    let mut v = Values::new();
    v.insert(Key(0), Vector3::new(1.0, 2.0, 3.0));
    let err =
        check_factor_jacobians(&Wrong(NoiseModel::unit(3).into(), [Key(0)]), &v, TOL).unwrap_err();
    assert!(err.contains("Jacobian 0"), "{err}");
}

#[test]
fn errors_follow_gtsam_definitions() {
    let mut v = Values::new();
    v.insert(Key(0), Vector3::new(0.0, 0.0, 0.0));
    v.insert(Key(1), Vector3::new(3.0, 4.0, 0.0));
    let sigma = 0.5;
    let plain =
        PointToPointFactor::new(Key(0), Key(1), NoiseModel::isotropic(3, sigma).unwrap()).unwrap();
    // |R r| = 5 / 0.5 = 10.
    let mut g = FactorGraph::new();
    g.add(plain);
    assert!((g.error(&v).unwrap() - 50.0).abs() < 1e-12);
    let losses: [(Noise, f64); 3] = [
        (
            Noise::from(NoiseModel::isotropic(3, sigma).unwrap()).with_robust(Huber(1.345)),
            Huber(1.345).loss(10.0),
        ),
        (
            Noise::from(NoiseModel::isotropic(3, sigma).unwrap()).with_robust(Cauchy(2.0)),
            0.5 * 4.0 * (1.0f64 + 100.0 / 4.0).ln(),
        ),
        (
            Noise::from(NoiseModel::isotropic(3, sigma).unwrap()).with_robust(Tukey(4.685)),
            4.685 * 4.685 / 6.0,
        ),
    ];
    for (noise, want) in losses {
        let mut g = FactorGraph::new();
        g.add(PointToPointFactor::new(Key(0), Key(1), noise).unwrap());
        let e = g.error(&v).unwrap();
        assert!((e - want).abs() < 1e-12, "{e} vs {want}");
    }
    assert!((Huber(1.345).loss(10.0) - (1.345 * 10.0 - 0.5 * 1.345 * 1.345)).abs() < 1e-12);
}

#[test]
fn wrong_variable_type_is_an_error_naming_the_key() {
    let mut v = Values::new();
    v.insert(Key(1), SE2::new(0.0, 0.0, 0.0));
    v.insert(Key(2), SE3::<f64>::identity());
    let mut g = FactorGraph::new();
    g.add(
        BetweenFactor::<SE2<f64>, 3>::new(
            Key(1),
            Key(2),
            SE2::new(1.0, 0.0, 0.0),
            NoiseModel::unit(3),
        )
        .unwrap(),
    );
    let e = g.error(&v).unwrap_err().to_string();
    assert!(
        e.contains("factor 0") && e.contains("variable 2") && e.contains("SE3"),
        "{e}"
    );
    let mut g = FactorGraph::new();
    g.add(
        BetweenFactor::<SE2<f64>, 3>::new(
            Key(1),
            Key(9),
            SE2::new(1.0, 0.0, 0.0),
            NoiseModel::unit(3),
        )
        .unwrap(),
    );
    let e = g.error(&v).unwrap_err().to_string();
    assert!(e.contains("variable 9") && e.contains("no value"), "{e}");
    assert!(
        BetweenFactor::<SE2<f64>, 3>::new(
            Key(1),
            Key(2),
            SE2::new(1.0, 0.0, 0.0),
            NoiseModel::unit(6)
        )
        .is_err()
    );
}

#[test]
fn analytic_jacobians_of_between_match_known_values_at_identity() {
    // At x_i = x_j = z = identity: dr/dx_i = -I, dr/dx_j = I.
    let mut v = Values::new();
    v.insert(Key(1), SE3::<f64>::identity());
    v.insert(Key(2), SE3::<f64>::identity());
    let f = BetweenFactor::<SE3<f64>, 6>::new(Key(1), Key(2), SE3::identity(), NoiseModel::unit(6))
        .unwrap();
    let (r, j) = analytic_jacobians(&f, &v).unwrap();
    assert!(r.iter().all(|x| x.abs() < 1e-15));
    assert!((&j[0] + DMatrix::<f64>::identity(6, 6)).amax() < 1e-15);
    assert!((&j[1] - DMatrix::<f64>::identity(6, 6)).amax() < 1e-15);
}
