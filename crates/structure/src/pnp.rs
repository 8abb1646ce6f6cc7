//! PnP-RANSAC of a node's pointmap against its own pixels: the one match
//! rule that the pose-consistency pruner (an edge's implied pose of a
//! frame) and the rotation averaging (an edge's relative rotation) share.

use gsgtrack_geom::GeomError;
use gsgtrack_geom::pnp::{PnpParams, PnpResult, pnp_ransac};
use nalgebra::Vector3;

use crate::{Node, pixel_centre, point_f64};

/// PnP-RANSAC of node `n`'s pointmap (`points`, confidences `conf`, one
/// per pixel of the node's crop) against its pixel centres under the
/// node's intrinsics.
///
/// The matches are the pixels inside the node's mask with confidence >=
/// `min_confidence`, an even subsample of at most `max_matches` of them;
/// `place` moves each point into the frame whose pose is solved for, or
/// leaves it out (`None`). Gives the result and the number of matches, or
/// why there is none (fewer than 6 matches, or no solution); other PnP
/// failures (invalid parameters) are errors. Only the node's mask, width,
/// intrinsics and frame are read.
pub fn pnp_pointmap(
    points: &[[f32; 3]],
    conf: &[f32],
    n: &Node,
    min_confidence: f32,
    max_matches: usize,
    pnp: &PnpParams,
    place: impl Fn(Vector3<f64>) -> Option<Vector3<f64>>,
) -> Result<Result<(PnpResult, usize), String>, GeomError> {
    let candidates: Vec<usize> = (0..n.mask.len().min(points.len()).min(conf.len()))
        .filter(|&i| n.mask[i] && conf[i] >= min_confidence)
        .collect();
    let step = candidates.len().div_ceil(max_matches.max(1)).max(1);
    let (mut obj, mut pix) = (Vec::new(), Vec::new());
    for &i in candidates.iter().step_by(step) {
        if let Some(p) = place(point_f64(&points[i])) {
            obj.push(p);
            pix.push(pixel_centre(i, n.width));
        }
    }
    if obj.len() < 6 {
        return Ok(Err(format!(
            "only {} confident pixels on frame {}",
            obj.len(),
            n.frame
        )));
    }
    match pnp_ransac(&obj, &pix, &n.intrinsics, pnp) {
        Ok(r) => Ok(Ok((r, obj.len()))),
        Err(GeomError::NoSolution(m)) => {
            Ok(Err(format!("PnP-RANSAC on {} matches: {m}", obj.len())))
        }
        Err(err) => Err(err),
    }
}
