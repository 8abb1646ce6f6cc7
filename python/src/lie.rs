//! `gsgtrack.lie`: SO(3), SE(3) and Sim(3) from `gsgtrack-lie`, in `float64`.
//!
//! Tangent order is the Rust crate's, translation first: SE(3) `(rho, phi)`,
//! Sim(3) `(rho, phi, sigma)` with scale `exp(sigma)`; GTSAM orders rotation
//! first (`Pose3.Expmap([phi, rho]) == SE3.exp([rho, phi])`).

use gsgtrack_lie::{Action, LieGroup};
use nalgebra::{SVector, Vector3};
use numpy::PyArray2;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

use crate::arrays::{matrix_out, matrix3, matrix4, points, rows_out, vector, vector_out};

fn lie_err(e: gsgtrack_lie::LieError) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// `g` applied to a point `(3,)` or to points `(N, 3)`, the same shape back.
fn act_on<'py, G: Action<N, 3, Scalar = f64>, const N: usize>(
    g: &G,
    p: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyAny>> {
    let py = p.py();
    let (pts, single) = points(p, "points")?;
    let out: Vec<[f64; 3]> = pts
        .iter()
        .map(|q| {
            let r = g.act(&Vector3::from(*q));
            [r.x, r.y, r.z]
        })
        .collect();
    match (single, out.first()) {
        (true, Some(q)) => Ok(vector_out(py, q)),
        _ => Ok(rows_out(py, &out)?.into_any()),
    }
}

/// The methods every group shares: `identity`, `exp`, `log`, `compose`
/// (`@`), `inverse`, `act`, `matrix`, `from_matrix`, `__repr__`.
macro_rules! group_methods {
    ($py:ident, $dim:literal, $name:literal, $to_matrix:expr, $from_matrix:expr, $read_matrix:path, { $($extra:tt)* }) => {
        #[pymethods]
        impl $py {
            /// The identity.
            #[staticmethod]
            fn identity() -> Self {
                Self(LieGroup::identity())
            }

            /// The group exponential of a tangent vector (this module's
            /// order: translation first).
            #[staticmethod]
            fn exp(xi: &Bound<'_, PyAny>) -> PyResult<Self> {
                let v = vector::<$dim>(xi, "xi")?;
                Ok(Self(LieGroup::exp(&SVector::<f64, $dim>::from(v))))
            }

            /// The group logarithm (rotation angle in [0, pi]), a vector.
            fn log<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
                vector_out(py, self.0.log().as_slice())
            }

            /// The product `self * other` (also `self @ other`).
            fn compose(&self, other: PyRef<'_, Self>) -> Self {
                Self(self.0.compose(&other.0))
            }

            fn __matmul__(&self, other: PyRef<'_, Self>) -> Self {
                self.compose(other)
            }

            /// The inverse.
            fn inverse(&self) -> Self {
                Self(self.0.inverse())
            }

            /// The transformation applied to a point `(3,)` or points
            /// `(N, 3)`; the same shape comes back.
            fn act<'py>(&self, points: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
                act_on(&self.0, points)
            }

            /// The homogeneous matrix, `float64`.
            fn matrix<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
                let to: fn(&Self) -> _ = $to_matrix;
                matrix_out(py, &to(self))
            }

            /// From a homogeneous matrix (the rotation checked orthonormal
            /// to 1e-6, then projected onto the group).
            #[staticmethod]
            fn from_matrix(m: &Bound<'_, PyAny>) -> PyResult<Self> {
                let m = $read_matrix(m, "matrix")?;
                let from: fn(&_) -> Result<Self, gsgtrack_lie::LieError> = $from_matrix;
                from(&m).map_err(lie_err)
            }

            fn __repr__(&self) -> String {
                let v = self.0.log();
                let parts: Vec<String> = v.iter().map(|x| format!("{x:.6}")).collect();
                format!("{}.exp([{}])", $name, parts.join(", "))
            }

            $($extra)*
        }
    };
}

/// [`group_methods`] plus the `rotation` and `translation` getters of the
/// groups that have both (SE(3), Sim(3)).
macro_rules! group_methods_with_parts {
    ($py:ident, $dim:literal, $name:literal, $to_matrix:expr, $from_matrix:expr, $read_matrix:path, { $($extra:tt)* }) => {
        group_methods!($py, $dim, $name, $to_matrix, $from_matrix, $read_matrix, {
            /// The rotation part.
            #[getter]
            fn rotation(&self) -> SO3 {
                SO3(*self.0.rotation())
            }

            /// The translation `t` (3,).
            #[getter]
            fn translation<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
                vector_out(py, self.0.translation().as_slice())
            }

            $($extra)*
        });
    };
}

/// A rotation, SO(3). Tangent: the rotation vector `phi` (3,).
#[pyclass(module = "gsgtrack.lie", frozen, from_py_object)]
#[derive(Clone, Copy)]
pub struct SO3(pub gsgtrack_lie::SO3<f64>);

group_methods!(
    SO3,
    3,
    "SO3",
    |g| g.0.matrix(),
    |m| gsgtrack_lie::SO3::from_matrix(m).map(SO3),
    matrix3,
    {
        /// From a unit quaternion `(w, x, y, z)` (normalised; must not be zero).
        #[staticmethod]
        fn from_quat_wxyz(q: &Bound<'_, PyAny>) -> PyResult<Self> {
            let q = vector::<4>(q, "q")?;
            gsgtrack_lie::SO3::from_quat_wxyz(q)
                .map(Self)
                .map_err(lie_err)
        }

        /// The unit quaternion `(w, x, y, z)`.
        fn quat_wxyz<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
            vector_out(py, &self.0.to_quat_wxyz())
        }

        /// The rotation angle, radians, in [0, pi].
        fn angle(&self) -> f64 {
            self.0.angle()
        }
    }
);

/// A rigid transformation, SE(3): `p -> R p + t`. Tangent `(rho, phi)` (6,),
/// translation first.
#[pyclass(module = "gsgtrack.lie", frozen, from_py_object)]
#[derive(Clone, Copy)]
pub struct SE3(pub gsgtrack_lie::SE3<f64>);

group_methods_with_parts!(
    SE3,
    6,
    "SE3",
    |g| g.0.to_matrix4(),
    |m| gsgtrack_lie::SE3::from_matrix4(m).map(SE3),
    matrix4,
    {
        /// The adjoint `Ad` (6 x 6): `X * exp(d) = exp(Ad d) * X`.
        fn adjoint<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
            matrix_out(py, &self.0.adjoint())
        }
    }
);

/// A similarity, Sim(3): `p -> s R p + t`. Tangent `(rho, phi, sigma)` (7,)
/// with `s = exp(sigma)`; the matrix is `[[s R, t], [0, 1]]` (GTSAM's
/// `Similarity3.matrix()` differs: `[[R, t / s], [0, 1 / s]]`).
#[pyclass(module = "gsgtrack.lie", frozen, from_py_object)]
#[derive(Clone, Copy)]
pub struct Sim3(pub gsgtrack_lie::Sim3<f64>);

group_methods_with_parts!(
    Sim3,
    7,
    "Sim3",
    |g| g.0.to_matrix4(),
    |m| gsgtrack_lie::Sim3::from_matrix4(m).map(Sim3),
    matrix4,
    {
        /// The scale `s`.
        #[getter]
        fn scale(&self) -> f64 {
            self.0.scale()
        }
    }
);
