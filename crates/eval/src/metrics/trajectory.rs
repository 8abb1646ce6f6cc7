//! Trajectory errors of the translation part, as evo computes them.

use gsgtrack_geom::align::umeyama;
use gsgtrack_lie::{Action, LieGroup, SE3};
use nalgebra::Vector3;

use crate::EvalError;

/// How an estimated trajectory is aligned before APE.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Alignment {
    /// As estimated.
    None,
    /// Umeyama SE(3) of the positions (evo's `align()`).
    Se3,
    /// Umeyama Sim(3) (evo's `align(correct_scale=True)`).
    Sim3,
}

/// RMSE over frames of `|t_est - t_gt|` (evo's APE, translation part),
/// after the chosen alignment of the estimated positions.
pub fn ape_translation_rmse(
    gt: &[SE3<f64>],
    est: &[SE3<f64>],
    alignment: Alignment,
) -> Result<f64, EvalError> {
    if gt.len() != est.len() || gt.is_empty() {
        return Err(EvalError::Invalid(format!(
            "APE of {} estimated and {} true poses",
            est.len(),
            gt.len()
        )));
    }
    let pg: Vec<Vector3<f64>> = gt.iter().map(|t| *t.translation()).collect();
    let pe: Vec<Vector3<f64>> = est.iter().map(|t| *t.translation()).collect();
    let pe: Vec<Vector3<f64>> = match alignment {
        Alignment::None => pe,
        Alignment::Se3 | Alignment::Sim3 => {
            let s = umeyama(&pe, &pg, None, alignment == Alignment::Sim3)
                .map_err(|e| EvalError::Invalid(e.to_string()))?;
            pe.iter().map(|p| s.act(p)).collect()
        }
    };
    let se: f64 = pg
        .iter()
        .zip(&pe)
        .map(|(a, b)| (a - b).norm_squared())
        .sum();
    Ok((se / gt.len() as f64).sqrt())
}

/// RMSE of the translation of `(gt_i^-1 gt_j)^-1 (est_i^-1 est_j)` over
/// the pairs `j = i + delta` (evo's RPE, translation part, frames).
pub fn rpe_translation_rmse(
    gt: &[SE3<f64>],
    est: &[SE3<f64>],
    delta: usize,
) -> Result<f64, EvalError> {
    if gt.len() != est.len() || delta == 0 || gt.len() <= delta {
        return Err(EvalError::Invalid(format!(
            "RPE of {} poses with delta {delta}",
            gt.len()
        )));
    }
    let mut se = 0.0;
    let n = gt.len() - delta;
    for i in 0..n {
        let rg = gt[i].inverse() * gt[i + delta];
        let re = est[i].inverse() * est[i + delta];
        se += (rg.inverse() * re).translation().norm_squared();
    }
    Ok((se / n as f64).sqrt())
}
