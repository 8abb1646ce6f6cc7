//! The JSON exchanged with the Python oracle: values out, answers in,
//! and the value distances the comparisons use.

use gsgtrack_lie::{LieGroup, SE2, SE3, SO3, Sim3};
use nalgebra::{DMatrix, DVector, Matrix3, Matrix4, SVector};
use serde_json::{Value, json};

use super::{Answer, Case, FactorAnswer, GraphAnswer};
use crate::{Key, Values, VariableSlot};

/// `|local(a, b)|` for two values of the same type.
pub(super) fn local(a: &VariableSlot, b: &VariableSlot) -> Option<f64> {
    Some(match (a, b) {
        (VariableSlot::SE2(x), VariableSlot::SE2(y)) => x.local(y).norm(),
        (VariableSlot::SE3(x), VariableSlot::SE3(y)) => x.local(y).norm(),
        (VariableSlot::Sim3(x), VariableSlot::Sim3(y)) => x.local(y).norm(),
        (VariableSlot::SO3(x), VariableSlot::SO3(y)) => x.local(y).norm(),
        (VariableSlot::Scalar(x), VariableSlot::Scalar(y)) => (x - y).abs(),
        (VariableSlot::Custom(_), VariableSlot::Custom(_)) => {
            let (x, y) = (vector_of(a)?, vector_of(b)?);
            if x.len() != y.len() {
                return None;
            }
            x.iter()
                .zip(&y)
                .map(|(p, q)| (p - q) * (p - q))
                .sum::<f64>()
                .sqrt()
        }
        _ => return None,
    })
}

/// The entries of a vector variable (`SVector<f64, N>`, N up to 9).
pub(super) fn vector_of(slot: &VariableSlot) -> Option<Vec<f64>> {
    let VariableSlot::Custom(b) = slot else {
        return None;
    };
    let any = b.as_any();
    macro_rules! try_dims {
        ($($n:literal),*) => {
            $(if let Some(v) = any.downcast_ref::<SVector<f64, $n>>() {
                return Some(v.as_slice().to_vec());
            })*
        };
    }
    try_dims!(1, 2, 3, 4, 5, 6, 7, 8, 9);
    None
}

pub(super) fn flat4(m: &Matrix4<f64>) -> Vec<f64> {
    (0..4)
        .flat_map(|r| (0..4).map(move |c| m[(r, c)]))
        .collect()
}

pub(super) fn values_json(values: &Values) -> Result<Value, String> {
    let mut out = Vec::new();
    for (key, slot) in values.keys().iter().zip(values.slots()) {
        let (kind, x): (&str, Vec<f64>) = match slot {
            VariableSlot::SE2(p) => (
                "Pose2",
                vec![p.translation().x, p.translation().y, p.angle()],
            ),
            VariableSlot::SE3(p) => ("Pose3", flat4(&p.to_matrix4())),
            VariableSlot::Sim3(p) => ("Similarity3", flat4(&p.to_gtsam_matrix())),
            VariableSlot::SO3(r) => {
                let m = r.matrix();
                (
                    "Rot3",
                    (0..3)
                        .flat_map(|i| (0..3).map(move |j| m[(i, j)]))
                        .collect(),
                )
            }
            VariableSlot::Scalar(_) => {
                return Err(format!("{key}: GTSAM's Python values hold no scalars"));
            }
            VariableSlot::Custom(b) => (
                "Vector",
                vector_of(slot).ok_or_else(|| {
                    format!("{key}: no GTSAM twin for a variable of type {}", b.name())
                })?,
            ),
        };
        out.push(json!([key.0, kind, x]));
    }
    Ok(Value::Array(out))
}

pub(super) fn numbers(v: &Value, what: &str) -> Result<Vec<f64>, String> {
    let arr = v.as_array().ok_or_else(|| format!("{what}: not a list"))?;
    let mut out = Vec::new();
    for x in arr {
        match x {
            Value::Array(row) => {
                for y in row {
                    out.push(y.as_f64().ok_or_else(|| format!("{what}: not a number"))?);
                }
            }
            other => out.push(
                other
                    .as_f64()
                    .ok_or_else(|| format!("{what}: not a number"))?,
            ),
        }
    }
    Ok(out)
}

pub(super) fn matrix_rows(v: &Value, what: &str) -> Result<DMatrix<f64>, String> {
    let rows = v.as_array().ok_or_else(|| format!("{what}: not a list"))?;
    let r = rows.len();
    let flat = numbers(v, what)?;
    let c = flat.len().checked_div(r).unwrap_or(0);
    if r * c != flat.len() {
        return Err(format!("{what}: ragged rows"));
    }
    Ok(DMatrix::from_row_slice(r, c, &flat))
}

pub(super) fn value_like(template: &VariableSlot, x: &[f64]) -> Result<VariableSlot, String> {
    let m4 = || {
        if x.len() == 16 {
            Ok(Matrix4::from_row_slice(x))
        } else {
            Err(format!("expected 16 numbers, got {}", x.len()))
        }
    };
    Ok(match template {
        VariableSlot::SE2(_) if x.len() == 3 => VariableSlot::SE2(SE2::new(x[0], x[1], x[2])),
        VariableSlot::SE3(_) => VariableSlot::SE3(
            SE3::from_matrix4_with_tolerance(&m4()?, 1e-6).map_err(|e| e.to_string())?,
        ),
        VariableSlot::Sim3(_) => {
            VariableSlot::Sim3(Sim3::from_gtsam_matrix(&m4()?).map_err(|e| e.to_string())?)
        }
        VariableSlot::SO3(_) if x.len() == 9 => VariableSlot::SO3(
            SO3::from_matrix_with_tolerance(&Matrix3::from_row_slice(x), 1e-6)
                .map_err(|e| e.to_string())?,
        ),
        VariableSlot::Custom(_) => {
            let n = vector_of(template).map(|v| v.len());
            macro_rules! make {
                ($($n:literal),*) => {
                    match n {
                        $(Some($n) if x.len() == $n => {
                            crate::Variable::into_slot(SVector::<f64, $n>::from_column_slice(x))
                        })*
                        _ => return Err("vector of another length".into()),
                    }
                };
            }
            make!(1, 2, 3, 4, 5, 6, 7, 8, 9)
        }
        _ => return Err(format!("cannot read a {} back", template.type_name())),
    })
}

pub(super) fn parse_answer(case: &Case, a: &Value) -> Result<Answer, String> {
    let fs = a["factors"].as_array().ok_or("no factors")?;
    let mut factors = Vec::with_capacity(fs.len());
    for (i, f) in fs.iter().enumerate() {
        let what = format!("factor {i}");
        let keys = f["keys"]
            .as_array()
            .ok_or_else(|| format!("{what}: no keys"))?
            .iter()
            .map(|k| {
                k.as_u64()
                    .map(Key)
                    .ok_or_else(|| format!("{what}: bad key"))
            })
            .collect::<Result<Vec<_>, _>>()?;
        let b = numbers(&f["b"], &what)?;
        factors.push(FactorAnswer {
            keys,
            error: f["error"]
                .as_f64()
                .ok_or_else(|| format!("{what}: no error"))?,
            a: matrix_rows(&f["a"], &what)?,
            b: DVector::from_vec(b),
        });
    }
    let graph = if case.graph {
        let num = |k: &str| a[k].as_f64().ok_or_else(|| format!("no {k}"));
        let int = |k: &str| {
            a[k].as_u64()
                .map(|v| v as usize)
                .ok_or_else(|| format!("no {k}"))
        };
        let mut step = Values::new();
        let list = a["gn_step"].as_array().ok_or("no gn_step")?;
        for (item, (key, slot)) in list
            .iter()
            .zip(case.values.keys().iter().zip(case.values.slots()))
        {
            let x = numbers(&item[1], "gn_step")?;
            let v = value_like(slot, &x).map_err(|e| format!("gn_step {key}: {e}"))?;
            step.insert_slot(*key, v);
        }
        Some(GraphAnswer {
            error: num("error")?,
            hessian: matrix_rows(&a["hessian"], "hessian")?,
            eta: DVector::from_vec(numbers(&a["eta"], "eta")?),
            gn_step: step,
            gn_error: num("gn_error")?,
            gn_iterations: int("gn_iterations")?,
            lm_error: num("lm_error")?,
            lm_iterations: int("lm_iterations")?,
        })
    } else {
        None
    };
    Ok(Answer { factors, graph })
}
