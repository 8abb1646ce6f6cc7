//! Test helpers: numerical Jacobians of any factor, the check that a
//! factor's analytic Jacobians match them, the check against GTSAM
//! ([`gtsam`]).

pub mod gtsam;

use nalgebra::DMatrix;

use crate::factor::{Factor, FactorVars, Jacobians};
use crate::{GraphError, Values};

/// The factor's analytic Jacobians (one `residual_dim x dim_k` matrix per
/// key) and residual at `values`.
pub fn analytic_jacobians(
    f: &dyn Factor,
    values: &Values,
) -> Result<(Vec<f64>, Vec<DMatrix<f64>>), GraphError> {
    let pos = positions(f, values)?;
    let rows = f.residual_dim();
    let mut offsets = vec![0];
    for &p in &pos {
        offsets.push(offsets[offsets.len() - 1] + values.slots()[p].dim());
    }
    let mut r = vec![0.0; rows];
    let mut buf = vec![0.0; rows * offsets[offsets.len() - 1]];
    let vars = FactorVars::new(f.keys(), values.slots(), &pos);
    f.evaluate(
        &vars,
        &mut r,
        Some(&mut Jacobians::new(&mut buf, rows, &offsets)),
    )?;
    let blocks = (0..pos.len())
        .map(|k| {
            DMatrix::from_column_slice(
                rows,
                offsets[k + 1] - offsets[k],
                &buf[rows * offsets[k]..rows * offsets[k + 1]],
            )
        })
        .collect();
    Ok((r, blocks))
}

fn positions(f: &dyn Factor, values: &Values) -> Result<Vec<usize>, GraphError> {
    f.keys()
        .iter()
        .map(|&key| {
            values
                .position(key)
                .ok_or(GraphError::MissingVariable { factor: 0, key })
        })
        .collect()
}

fn residual(f: &dyn Factor, values: &Values, pos: &[usize]) -> Result<Vec<f64>, GraphError> {
    let mut r = vec![0.0; f.residual_dim()];
    f.evaluate(
        &FactorVars::new(f.keys(), values.slots(), pos),
        &mut r,
        None,
    )?;
    Ok(r)
}

/// Central-difference Jacobians of the residual with respect to each key's
/// retraction, step `h`.
pub fn numerical_jacobians(
    f: &dyn Factor,
    values: &Values,
    h: f64,
) -> Result<Vec<DMatrix<f64>>, GraphError> {
    let pos = positions(f, values)?;
    let rows = f.residual_dim();
    let mut out = Vec::new();
    for &p in &pos {
        let dim = values.slots()[p].dim();
        let mut j = DMatrix::zeros(rows, dim);
        for c in 0..dim {
            let mut d = vec![0.0; dim];
            let mut plus = values.clone();
            d[c] = h;
            plus.slots_mut()[p].retract_in_place(&d);
            let mut minus = values.clone();
            d[c] = -h;
            minus.slots_mut()[p].retract_in_place(&d);
            let (rp, rm) = (residual(f, &plus, &pos)?, residual(f, &minus, &pos)?);
            for r in 0..rows {
                j[(r, c)] = (rp[r] - rm[r]) / (2.0 * h);
            }
        }
        out.push(j);
    }
    Ok(out)
}

/// Fails with a description when an analytic Jacobian differs from central
/// differences (step 1e-6) by more than `tol` (scaled by
/// `max(1, max |J|)`).
pub fn check_factor_jacobians(f: &dyn Factor, values: &Values, tol: f64) -> Result<(), String> {
    let (_, analytic) = analytic_jacobians(f, values).map_err(|e| e.to_string())?;
    let numeric = numerical_jacobians(f, values, 1e-6).map_err(|e| e.to_string())?;
    for (k, (a, n)) in analytic.iter().zip(&numeric).enumerate() {
        let err = (a - n).amax() / n.amax().max(1.0);
        if err.is_nan() || err > tol {
            return Err(format!(
                "Jacobian {k} (key {}) of {f:?}: error {err:.3e} > {tol:.1e}\nanalytic {a:.9}\nnumeric {n:.9}",
                f.keys()[k]
            ));
        }
    }
    Ok(())
}
