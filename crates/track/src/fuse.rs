//! The first keyframe's geometry as a running average over its pairs
//! (ours; `init.fuse_first_view`, off by default).
//!
//! The first frame's model comes from one prediction of the pair prior,
//! the first view paired with itself. A network's pointmap carries a smooth
//! depth error of a few percent (DUSt3R's, and the simulated `dust3r` and
//! `reference` profiles' depth field), so the first model is bent, and
//! everything tracked against it inherits the bend: photometric tracking
//! of a bent model turns and moves by less, or by more, than the object.
//! Every later edge to the first keyframe predicts the first view again
//! with an error of its own. As MASt3R-SLAM keeps a running average of each
//! keyframe's pointmap, each kept edge adds its prediction of the first
//! view to an average: the first keyframe's depth target and its graph
//! node's depth follow it, and the model is warped along the first camera's
//! rays by the change, so the bend falls as the number of predictions
//! grows. Only the shape is averaged: the ratio field is normalised by its
//! median, so the object's scale, which the first frame fixes (the gauge),
//! stays.

use gsgtrack_lie::{Action, LieGroup};
use gsgtrack_structure::StructureGraph;
use gsgtrack_structure::point_f64;

use crate::keyframes::KeyframeStore;
use crate::map::GaussianMap;

/// What one fusion step did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FuseStep {
    /// Predictions in the average after this step (the first one included).
    pub count: usize,
    /// Pixels of the first view the edge predicted with confidence.
    pub pixels: usize,
}

/// Adds edge `(first, current)`'s prediction of the first keyframe's view
/// to the average of `count` predictions so far (the first keyframe's own
/// one included). The prediction's depth (its pointmap of the first view
/// placed by the edge's `world_from_edge`) over a base depth, on the mask
/// pixels predicted with confidence `>= min_confidence`, normalised by its
/// confidence-weighted median (the scale stays), smoothed by a normalised
/// box filter of radius `radius` and divided by `count + 1`, is a gain that
/// moves the base a `(count + 1)`-th of the way to the prediction. Against
/// the depth target it scales the target and the graph node's depth (the
/// running average of the predictions); against `model_depth`, the model's
/// render of the first view, it scales every Gaussian's distance along the
/// first camera's ray through it (mapping has already moved the model
/// part of the way, so the model is pulled from where it is). `None`
/// (nothing changed) without such an edge or with fewer than 30 such
/// pixels against either base.
#[allow(clippy::too_many_arguments)]
pub fn fuse_first_view(
    map: &mut GaussianMap,
    keyframes: &mut KeyframeStore,
    graph: &mut StructureGraph,
    current: usize,
    count: usize,
    min_confidence: f32,
    radius: usize,
    model_depth: &[f32],
) -> Option<FuseStep> {
    let first = keyframes.as_slice().first()?.view.frame;
    let e = graph.edge(first, current)?;
    let kf = keyframes.find(first)?;
    let (w, h) = (kf.view.width(), kf.view.height());
    let (pose, k) = (kf.cam_from_obj, kf.view.intrinsics);
    // The prediction's depth of each confident mask pixel.
    let predicted: Vec<Option<(f64, f64)>> = (0..w * h)
        .map(|i| {
            let c = *e.maps.confidence_u.get(i)?;
            if !kf.view.mask[i] || c < min_confidence {
                return None;
            }
            let p = point_f64(e.maps.points_u.get(i)?);
            Some((pose.act(&e.world_from_edge.act(&p)).z, f64::from(c)))
        })
        .collect();
    let n1 = (count + 1) as f64;
    // The gain that moves `base` a (count + 1)-th of the way to the
    // prediction, its scale normalised away, smoothed.
    let gain_towards = |base: &[f32]| -> Option<(Vec<f32>, usize)> {
        let mut ratio = vec![0.0f64; w * h];
        let mut weight = vec![0.0f64; w * h];
        let mut pairs = Vec::new();
        for (i, p) in predicted.iter().enumerate() {
            let (Some((z, c)), Some(&d)) = (p, base.get(i)) else {
                continue;
            };
            let r = z / f64::from(d);
            if d > 0.0 && r.is_finite() && r > 0.5 && r < 2.0 {
                ratio[i] = r;
                weight[i] = *c;
                pairs.push((r, *c));
            }
        }
        if pairs.len() < 30 {
            return None;
        }
        let median = gsgtrack_structure::weighted_median(&mut pairs)?;
        let num: Vec<f64> = ratio
            .iter()
            .zip(&weight)
            .map(|(r, w)| {
                if *w > 0.0 {
                    (r / median - 1.0) * w
                } else {
                    0.0
                }
            })
            .collect();
        let (num, den) = (
            box_blur(&num, w, h, radius),
            box_blur(&weight, w, h, radius),
        );
        let gain = num
            .iter()
            .zip(&den)
            .map(|(n, d)| {
                if *d > 1e-9 {
                    (1.0 + n / d / n1) as f32
                } else {
                    1.0
                }
            })
            .collect();
        Some((gain, pairs.len()))
    };
    let (gain, pixels) = gain_towards(&kf.depth)?;
    let (model_gain, _) = gain_towards(model_depth)?;
    let scale = |depth: &mut [f32]| {
        for (d, g) in depth.iter_mut().zip(&gain) {
            if *d > 0.0 {
                *d *= g;
            }
        }
    };
    if let Some(k) = keyframes.find_mut(first) {
        scale(&mut k.depth);
    }
    if let Some(n) = graph.node_mut(first) {
        scale(&mut n.depth);
    }
    let inv = pose.inverse();
    map.warp_means(|m| {
        let q = pose.act(&point_f64(&m));
        let Some(px) = k.project(&q) else {
            return m;
        };
        let (u, v) = (px.x, px.y);
        if !(u >= 0.0 && v >= 0.0 && u < w as f64 && v < h as f64) {
            return m;
        }
        let i = v as usize * w + u as usize;
        let g = f64::from(model_gain[i]);
        let p = inv.act(&(q * g));
        [p.x as f32, p.y as f32, p.z as f32]
    });
    Some(FuseStep {
        count: count + 1,
        pixels,
    })
}

/// Sums of `x` over the `(2 r + 1)^2` box around each pixel (clipped at
/// the borders), in two separable passes.
fn box_blur(x: &[f64], w: usize, h: usize, r: usize) -> Vec<f64> {
    let mut rows = vec![0.0; w * h];
    for y in 0..h {
        for cx in 0..w {
            let (a, b) = (cx.saturating_sub(r), (cx + r).min(w - 1));
            rows[y * w + cx] = x[y * w + a..=y * w + b].iter().sum();
        }
    }
    let mut out = vec![0.0; w * h];
    for cx in 0..w {
        for y in 0..h {
            let (a, b) = (y.saturating_sub(r), (y + r).min(h - 1));
            out[y * w + cx] = (a..=b).map(|yy| rows[yy * w + cx]).sum();
        }
    }
    out
}
