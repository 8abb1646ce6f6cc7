//! numpy arrays in and out, with `ValueError`s that say what was expected.

use nalgebra::{Matrix3, Matrix4};
use numpy::ndarray::{Array2, Array3};
use numpy::{
    IntoPyArray, PyArray2, PyArray3, PyReadonlyArray2, PyReadonlyArray3, PyReadonlyArrayDyn,
    PyUntypedArray, PyUntypedArrayMethods,
};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

/// What `obj` is, for error messages: a numpy array's shape and dtype, else
/// its type's name.
pub fn describe(obj: &Bound<'_, PyAny>) -> String {
    if let Ok(a) = obj.cast::<PyUntypedArray>() {
        let dtype = a
            .dtype()
            .str()
            .map(|s| s.to_string())
            .unwrap_or_else(|_| "?".into());
        return format!(
            "an array of shape {} and dtype {dtype}",
            shape_str(a.shape())
        );
    }
    match obj.get_type().name() {
        Ok(n) => format!("a {n}"),
        Err(_) => "an object".into(),
    }
}

/// A shape as Python prints it: `(3,)`, `(240, 320, 3)`.
pub fn shape_str(shape: &[usize]) -> String {
    let dims: Vec<String> = shape.iter().map(usize::to_string).collect();
    match dims.as_slice() {
        [one] => format!("({one},)"),
        _ => format!("({})", dims.join(", ")),
    }
}

fn shape_error(name: &str, want: &str, obj: &Bound<'_, PyAny>) -> PyErr {
    PyValueError::new_err(format!("{name}: expected {want}, got {}", describe(obj)))
}

/// `obj` as `f32` values in row-major order when it is a `float32` or
/// `float64` array; a shape error (naming `want`) when it is one of a shape
/// other than `shape`; `None` when it is neither dtype.
fn float_values(
    obj: &Bound<'_, PyAny>,
    shape: &[usize],
    name: &str,
    want: &str,
) -> PyResult<Option<Vec<f32>>> {
    let values = if let Ok(a) = obj.extract::<PyReadonlyArrayDyn<'_, f32>>() {
        let v = a.as_array();
        (v.shape() == shape).then(|| v.iter().copied().collect())
    } else if let Ok(a) = obj.extract::<PyReadonlyArrayDyn<'_, f64>>() {
        let v = a.as_array();
        (v.shape() == shape).then(|| v.iter().map(|&x| x as f32).collect())
    } else {
        return Ok(None);
    };
    values.map(Some).ok_or_else(|| shape_error(name, want, obj))
}

/// [`float_values`] that must be a float array, every value finite.
fn finite_floats(
    obj: &Bound<'_, PyAny>,
    shape: &[usize],
    name: &str,
    want: &str,
) -> PyResult<Vec<f32>> {
    let v = float_values(obj, shape, name, want)?.ok_or_else(|| shape_error(name, want, obj))?;
    if !v.iter().all(|x| x.is_finite()) {
        return Err(PyValueError::new_err(format!(
            "{name} holds NaN or infinite values"
        )));
    }
    Ok(v)
}

/// An `H x W x 3` colour image as interleaved RGB in `[0, 1]`: `uint8`
/// (divided by 255, as the sequence reader does) or `float32` / `float64`
/// already in `[0, 1]`.
pub fn rgb_image(
    obj: &Bound<'_, PyAny>,
    width: usize,
    height: usize,
    name: &str,
) -> PyResult<Vec<f32>> {
    let want =
        format!("an array of shape ({height}, {width}, 3), dtype uint8 (or float32 in [0, 1])");
    let shape = [height, width, 3];
    if let Ok(a) = obj.extract::<PyReadonlyArray3<'_, u8>>() {
        let v = a.as_array();
        if v.shape() != shape {
            return Err(shape_error(name, &want, obj));
        }
        return Ok(v.iter().map(|&x| f32::from(x) / 255.0).collect());
    }
    let floats =
        float_values(obj, &shape, name, &want)?.ok_or_else(|| shape_error(name, &want, obj))?;
    if !floats.iter().all(|x| (0.0..=1.0).contains(x)) {
        return Err(PyValueError::new_err(format!(
            "{name}: float colours must lie in [0, 1] (NaN and infinity refused); pass uint8 for 0-255"
        )));
    }
    Ok(floats)
}

/// An `H x W` mask: `bool`, or any integer type (non-zero is set).
pub fn mask_image(
    obj: &Bound<'_, PyAny>,
    width: usize,
    height: usize,
    name: &str,
) -> PyResult<Vec<bool>> {
    let want =
        format!("an array of shape ({height}, {width}), dtype bool (or uint8, non-zero set)");
    macro_rules! try_as {
        ($t:ty, $set:expr) => {
            if let Ok(a) = obj.extract::<PyReadonlyArray2<'_, $t>>() {
                let v = a.as_array();
                if v.shape() != [height, width] {
                    return Err(shape_error(name, &want, obj));
                }
                return Ok(v.iter().map($set).collect());
            }
        };
    }
    try_as!(bool, |&m| m);
    try_as!(u8, |&m| m != 0);
    try_as!(u16, |&m| m != 0);
    try_as!(i32, |&m| m != 0);
    try_as!(i64, |&m| m != 0);
    Err(shape_error(name, &want, obj))
}

/// An `H x W` float image (depth in metres, confidences): `float32` or
/// `float64`, every value finite.
pub fn float_image(
    obj: &Bound<'_, PyAny>,
    width: usize,
    height: usize,
    name: &str,
) -> PyResult<Vec<f32>> {
    let want = format!("an array of shape ({height}, {width}), dtype float32");
    finite_floats(obj, &[height, width], name, &want)
}

/// An `H x W x 3` float pointmap as one point per pixel.
pub fn points_image(
    obj: &Bound<'_, PyAny>,
    width: usize,
    height: usize,
    name: &str,
) -> PyResult<Vec<[f32; 3]>> {
    let want = format!("an array of shape ({height}, {width}, 3), dtype float32");
    let flat = finite_floats(obj, &[height, width, 3], name, &want)?;
    Ok(flat.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect())
}

/// Any array-like of numbers (a numpy array of any numeric dtype, nested
/// lists) as `float64` values in row-major order, with its shape.
pub fn float64s(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<(Vec<f64>, Vec<usize>)> {
    let py = obj.py();
    let asarray = py.import("numpy")?.getattr("asarray")?;
    let arr = asarray
        .call1((obj, "float64"))
        .map_err(|e| PyValueError::new_err(format!("{name}: not an array of numbers ({e})")))?;
    let a = arr.extract::<PyReadonlyArrayDyn<'_, f64>>()?;
    let v = a.as_array();
    Ok((v.iter().copied().collect(), v.shape().to_vec()))
}

/// [`float64s`] of exactly `shape` (`what` names it in the error), every
/// value finite.
fn finite_float64s(
    obj: &Bound<'_, PyAny>,
    shape: &[usize],
    name: &str,
    what: &str,
) -> PyResult<Vec<f64>> {
    let (v, got) = float64s(obj, name)?;
    if got != shape {
        return Err(PyValueError::new_err(format!(
            "{name}: expected {what}, got shape {}",
            shape_str(&got)
        )));
    }
    if !v.iter().all(|x| x.is_finite()) {
        return Err(PyValueError::new_err(format!(
            "{name} holds NaN or infinite values"
        )));
    }
    Ok(v)
}

/// A fixed-size vector of `N` finite numbers.
pub fn vector<const N: usize>(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<[f64; N]> {
    let v = finite_float64s(obj, &[N], name, &format!("a vector of {N} numbers"))?;
    let mut out = [0.0; N];
    out.copy_from_slice(&v);
    Ok(out)
}

/// A finite 3 x 3 matrix.
pub fn matrix3(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<Matrix3<f64>> {
    let v = finite_float64s(obj, &[3, 3], name, "a 3 x 3 matrix")?;
    Ok(Matrix3::from_row_slice(&v))
}

/// A finite 4 x 4 matrix.
pub fn matrix4(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<Matrix4<f64>> {
    let v = finite_float64s(obj, &[4, 4], name, "a 4 x 4 matrix")?;
    Ok(Matrix4::from_row_slice(&v))
}

/// Points as an `N x 3` (or one `3`-vector): the rows and whether it was a
/// single point.
pub fn points(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<(Vec<[f64; 3]>, bool)> {
    let (v, shape) = float64s(obj, name)?;
    let single = match shape.as_slice() {
        [3] => true,
        [_, 3] => false,
        _ => {
            return Err(PyValueError::new_err(format!(
                "{name}: expected a point (3,) or points (N, 3), got shape {}",
                shape_str(&shape)
            )));
        }
    };
    Ok((
        v.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect(),
        single,
    ))
}

/// A row-major matrix of any size as a new `float64` array.
pub fn matrix_out<'py, const R: usize, const C: usize>(
    py: Python<'py>,
    m: &nalgebra::SMatrix<f64, R, C>,
) -> Bound<'py, PyArray2<f64>> {
    Array2::from_shape_fn((R, C), |(r, c)| m[(r, c)]).into_pyarray(py)
}

/// A vector as a new 1-D `float64` array.
pub fn vector_out<'py>(py: Python<'py>, v: &[f64]) -> Bound<'py, PyAny> {
    v.to_vec().into_pyarray(py).into_any()
}

/// `N x 3` rows as a new array (moved, not copied).
pub fn rows_out<'py, T: numpy::Element + Copy>(
    py: Python<'py>,
    rows: &[[T; 3]],
) -> PyResult<Bound<'py, PyArray2<T>>> {
    let flat: Vec<T> = rows.iter().flatten().copied().collect();
    let a = Array2::from_shape_vec((rows.len(), 3), flat)
        .map_err(|e| PyValueError::new_err(format!("internal: {e}")))?;
    Ok(a.into_pyarray(py))
}

/// An `H x W x C` image from interleaved values (moved, not copied).
pub fn image3_out<'py, T: numpy::Element>(
    py: Python<'py>,
    values: Vec<T>,
    (height, width, channels): (usize, usize, usize),
) -> PyResult<Bound<'py, PyArray3<T>>> {
    Array3::from_shape_vec((height, width, channels), values)
        .map(|a| a.into_pyarray(py))
        .map_err(|e| PyValueError::new_err(format!("internal: {e}")))
}

/// An `H x W` image (moved, not copied).
pub fn image2_out<'py, T: numpy::Element>(
    py: Python<'py>,
    values: Vec<T>,
    (height, width): (usize, usize),
) -> PyResult<Bound<'py, PyArray2<T>>> {
    Array2::from_shape_vec((height, width), values)
        .map(|a| a.into_pyarray(py))
        .map_err(|e| PyValueError::new_err(format!("internal: {e}")))
}
