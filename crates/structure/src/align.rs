//! Placing an edge's pointmaps: the Sim(3) `world_from_edge` that puts
//! them on the nodes' current geometry (weighted Umeyama with outlier
//! refits), the scale of a pointmap in its source frame, and the weighted
//! median they share with relocalisation.

use gsgtrack_lie::{Action, LieGroup, Sim3};

use crate::{StructureError, StructureGraph};

/// The `world_from_edge` that best places edge `u -> v`'s pointmaps on the
/// nodes' current geometry: weighted Umeyama Sim(3) from the edge points to
/// the unprojected node points (weights: the confidences; pixels inside the
/// masks with a depth and confidence >= `min_confidence`), refitted twice
/// without the points beyond three robust sigmas. With
/// `exclude`, that node's side is left out: a new frame's pose and depth
/// are only guesses, so its edges are placed by the reference node alone.
pub fn align_edge(
    graph: &StructureGraph,
    u: usize,
    v: usize,
    min_confidence: f32,
    exclude: Option<usize>,
) -> Result<Sim3<f64>, StructureError> {
    let e = graph
        .edge(u, v)
        .ok_or_else(|| StructureError::Invalid(format!("no edge {u} -> {v}")))?;
    let (mut src, mut dst, mut w) = (Vec::new(), Vec::new(), Vec::new());
    for (f, points, conf) in [
        (u, &e.maps.points_u, &e.maps.confidence_u),
        (v, &e.maps.points_v, &e.maps.confidence_v),
    ] {
        if Some(f) == exclude {
            continue;
        }
        let n = graph.node(f).ok_or(StructureError::UnknownFrame(f))?;
        for i in 0..n.mask.len() {
            if n.mask[i] && conf[i] >= min_confidence && n.depth[i] > 0.0 {
                src.push(crate::point_f64(&points[i]));
                dst.push(n.point_obj(i));
                w.push(f64::from(conf[i]));
            }
        }
    }
    let fit = |w: &[f64]| {
        gsgtrack_geom::align::umeyama(&src, &dst, Some(w), true)
            .map_err(|err| StructureError::Invalid(format!("edge {u} -> {v}: {err}")))
    };
    let mut s = fit(&w)?;
    // Two rounds of trimming: a pair prior's confident outliers would
    // otherwise bias the scale. Points beyond 3 robust sigmas (1.4826 x the
    // median residual) get no weight.
    for _ in 0..2 {
        let res: Vec<f64> = src
            .iter()
            .zip(&dst)
            .map(|(a, b)| (s.act(a) - b).norm())
            .collect();
        let mut sorted = res.clone();
        sorted.sort_by(f64::total_cmp);
        let cut = 3.0 * 1.4826 * sorted[sorted.len() / 2];
        let trimmed: Vec<f64> = w
            .iter()
            .zip(&res)
            .map(|(w, r)| if *r <= cut { *w } else { 0.0 })
            .collect();
        if trimmed.iter().filter(|w| **w > 0.0).count() < 3 {
            break;
        }
        s = fit(&trimmed)?;
    }
    Ok(s)
}

/// The `world_from_edge` of edge `u -> v` when, as for DUSt3R, the edge
/// frame is camera `u`'s frame up to scale: `obj_from_cam_u` composed with
/// a scale, the confidence-weighted median of `depth_u / X_u.z` over `u`'s
/// mask pixels with a depth and confidence >= `min_confidence`. Only one
/// number is fitted, so the placement does not inherit the rotation error
/// a free Sim(3) picks up from a distorted pointmap.
pub fn align_edge_to_source(
    graph: &StructureGraph,
    u: usize,
    v: usize,
    min_confidence: f32,
) -> Result<Sim3<f64>, StructureError> {
    let e = graph
        .edge(u, v)
        .ok_or_else(|| StructureError::Invalid(format!("no edge {u} -> {v}")))?;
    let n = graph.node(u).ok_or(StructureError::UnknownFrame(u))?;
    let scale = source_frame_scale(
        &n.mask,
        &n.depth,
        &e.maps.points_u,
        &e.maps.confidence_u,
        min_confidence,
    )
    .map_err(|count| {
        StructureError::Invalid(format!(
            "edge {u} -> {v}: only {count} confident pixels with a depth on frame {u}"
        ))
    })?;
    let obj_from_cam = n.cam_from_obj.inverse();
    Sim3::new(*obj_from_cam.rotation(), *obj_from_cam.translation(), scale)
        .map_err(|err| StructureError::Invalid(format!("edge {u} -> {v}: {err}")))
}

/// The scale of a pointmap given in its camera's frame up to scale (as
/// DUSt3R's source pointmap): the confidence-weighted median of
/// `depth / X.z` over the pixels inside `mask` with a depth, confidence >=
/// `min_confidence` and `X.z > 0`. `Err(count)` when fewer than 3 pixels
/// qualify.
pub fn source_frame_scale(
    mask: &[bool],
    depth: &[f32],
    points: &[[f32; 3]],
    confidence: &[f32],
    min_confidence: f32,
) -> Result<f64, usize> {
    let mut ratios: Vec<(f64, f64)> = (0..mask
        .len()
        .min(depth.len())
        .min(points.len())
        .min(confidence.len()))
        .filter(|&i| {
            mask[i] && depth[i] > 0.0 && confidence[i] >= min_confidence && points[i][2] > 0.0
        })
        .map(|i| {
            (
                f64::from(depth[i]) / f64::from(points[i][2]),
                f64::from(confidence[i]),
            )
        })
        .collect();
    if ratios.len() < 3 {
        return Err(ratios.len());
    }
    weighted_median(&mut ratios).ok_or(0)
}

/// The weighted median of `(value, weight)` pairs: the smallest value at
/// which the cumulative weight reaches half the total (sorts the slice by
/// value; `None` if empty; the plain median if every weight is 0).
pub fn weighted_median(pairs: &mut [(f64, f64)]) -> Option<f64> {
    if pairs.is_empty() {
        return None;
    }
    pairs.sort_by(|a, b| a.0.total_cmp(&b.0));
    let half = 0.5 * pairs.iter().map(|p| p.1).sum::<f64>();
    let mut acc = 0.0;
    for (v, w) in pairs.iter() {
        acc += w;
        if half > 0.0 && acc >= half {
            return Some(*v);
        }
    }
    Some(pairs[pairs.len() / 2].0)
}
