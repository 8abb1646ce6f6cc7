//! The checks can fail: a factor with a deliberately wrong Jacobian entry
//! (1e-6 off), a wrong residual, or the tangent order left unconverted is
//! caught by the same comparisons the suite runs, alone and inside a graph.

use gsgtrack_graph::factor::{
    Between, BetweenFactor, FactorVars, Jacobians, NoiseModelFactor, PriorFactor, Residual,
};
use gsgtrack_graph::testing::gtsam::{Case, Tangent, check_factor, compare_graph, py};
use gsgtrack_graph::{FactorGraph, GraphError, Key, NoiseModel, Values};
use gsgtrack_lie::rng::Rng;
use gsgtrack_lie::{LieGroup, SE3};
use gsgtrack_tests as t;

/// `Between<SE3>` with one Jacobian entry and one residual entry moved.
#[derive(Clone, Debug)]
struct Skewed {
    inner: Between<SE3<f64>, 6>,
    jacobian_error: f64,
    residual_error: f64,
}

impl Residual for Skewed {
    fn dim(&self) -> usize {
        6
    }
    fn evaluate(
        &self,
        vars: &FactorVars<'_>,
        residual: &mut [f64],
        jacobians: Option<&mut Jacobians<'_>>,
    ) -> Result<(), GraphError> {
        match jacobians {
            Some(j) => {
                self.inner.evaluate(vars, residual, Some(&mut *j))?;
                j.block_mut(1)[(2, 4)] += self.jacobian_error;
            }
            None => self.inner.evaluate(vars, residual, None)?,
        }
        residual[0] += self.residual_error;
        Ok(())
    }
}

struct Setup {
    values: Values,
    z: SE3<f64>,
    noise: NoiseModel,
}

fn setup() -> Setup {
    let mut rng = Rng::new(11);
    let (a, b) = (t::se3(&mut rng, 2.0, 1.0), t::se3(&mut rng, 2.0, 1.0));
    let z = t::perturb(&mut rng, &a.between(&b), 0.2);
    let mut values = Values::new();
    values.insert(Key(1), a);
    values.insert(Key(2), b);
    Setup {
        values,
        z,
        noise: NoiseModel::diagonal_sigmas(&[0.1, 0.2, 0.3, 0.05, 0.06, 0.07]).unwrap(),
    }
}

fn skewed(s: &Setup, jacobian_error: f64, residual_error: f64) -> NoiseModelFactor<Skewed> {
    let inner = BetweenFactor::<SE3<f64>, 6>::new(Key(1), Key(2), s.z, s.noise.clone())
        .unwrap()
        .residual_fn()
        .clone();
    NoiseModelFactor::from_residual(
        [Key(1), Key(2)],
        Skewed {
            inner,
            jacobian_error,
            residual_error,
        },
        s.noise.clone(),
    )
    .unwrap()
}

fn twin(s: &Setup) -> String {
    format!(
        "gtsam.BetweenFactorPose3(1, 2, {}, {})",
        py::pose3(&s.z),
        py::noise(&s.noise.clone().into(), Tangent::Pose3).unwrap()
    )
}

#[test]
fn a_wrong_jacobian_a_wrong_residual_and_an_unconverted_order_are_caught() {
    let Some(oracle) = t::gtsam() else { return };
    let s = setup();
    let answers = oracle
        .run(&[Case::factors(s.values.clone(), vec![twin(&s)])])
        .unwrap();
    let g = &answers[0].factors[0];
    let right = skewed(&s, 0.0, 0.0);
    let d = check_factor(&right, Tangent::Pose3, &s.values, g, 1e-9).unwrap();
    assert!(d.max() < 1e-9, "{d:?}");

    let wrong_j = skewed(&s, 1e-6, 0.0);
    let err = check_factor(&wrong_j, Tangent::Pose3, &s.values, g, 1e-9).unwrap_err();
    assert!(err.contains("differs from GTSAM"), "{err}");
    let d = gsgtrack_graph::testing::gtsam::compare_factor(&wrong_j, Tangent::Pose3, &s.values, g)
        .unwrap();
    assert!(d.jacobian > 1e-7 && d.error < 1e-12, "{d:?}");

    let wrong_r = skewed(&s, 0.0, 1e-6);
    let d = gsgtrack_graph::testing::gtsam::compare_factor(&wrong_r, Tangent::Pose3, &s.values, g)
        .unwrap();
    assert!(d.rhs > 1e-7 && d.error > 1e-9, "{d:?}");

    // Forgetting GTSAM's rotation-first order is caught too.
    assert!(check_factor(&right, Tangent::Same, &s.values, g, 1e-9).is_err());
}

#[test]
fn a_wrong_jacobian_inside_a_graph_is_caught() {
    let Some(oracle) = t::gtsam() else { return };
    let s = setup();
    let prior_noise = NoiseModel::isotropic(6, 0.1).unwrap();
    let x0: SE3<f64> = *s.values.get(Key(1)).unwrap();
    let prior = format!(
        "gtsam.PriorFactorPose3(1, {}, {})",
        py::pose3(&x0),
        py::noise(&prior_noise.clone().into(), Tangent::Pose3).unwrap()
    );
    let answers = oracle
        .run(&[Case::graph(s.values.clone(), vec![prior, twin(&s)])])
        .unwrap();
    let g = answers[0].graph.as_ref().unwrap();
    for (jacobian_error, caught) in [(0.0, false), (1e-6, true)] {
        let mut graph = FactorGraph::new();
        graph.add(PriorFactor::<SE3<f64>, 6>::new(Key(1), x0, prior_noise.clone()).unwrap());
        graph.add(skewed(&s, jacobian_error, 0.0));
        let d = compare_graph(&graph, &s.values, g).unwrap();
        assert!(d.error < 1e-12, "{d:?}");
        assert_eq!(d.hessian > 1e-9, caught, "{d:?}");
        assert_eq!(d.gn_step > 1e-8, caught, "{d:?}");
    }
}
