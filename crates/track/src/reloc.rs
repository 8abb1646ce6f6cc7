//! Step 4's relocalisation, and the pair prior placed in the object frame
//! that it shares with PnP tracking and the prior's depth targets: the pair
//! prior between a stored keyframe and the current view, the keyframe's
//! pointmap scaled to its depth and placed by its pose, then PnP-RANSAC of
//! the placed points against the current view's pixels.

use gsgtrack_geom::pnp::pnp_ransac;
use gsgtrack_lie::{Action, LieGroup, SE3, Sim3};
use gsgtrack_structure::{pixel_centre, point_f64, source_frame_scale};
use nalgebra::Vector3;

use crate::TrackError;
use crate::frame::View;
use crate::keyframes::{Keyframe, KeyframeStore};
use crate::prior::{PairPrior, infer_timed};
use serde::{Deserialize, Serialize};

/// A pair prediction's target pointmap in the object frame.
#[derive(Clone, Debug)]
pub struct Placed {
    /// Object-frame point per pixel of the target view (`None`: outside
    /// the mask or below the confidence threshold).
    pub points: Vec<Option<Vector3<f64>>>,
    /// The prior's confidence per target pixel.
    pub confidence: Vec<f32>,
}

impl Placed {
    /// Writes the placed geometry into a depth target seen at
    /// `cam_from_obj`: wherever a point lies in front of the camera, its
    /// depth and the prior's confidence replace the entries.
    pub fn write_depth(&self, cam_from_obj: &SE3<f64>, depth: &mut [f32], confidence: &mut [f32]) {
        for (i, q) in self.points.iter().enumerate() {
            if let Some(q) = q {
                let z = cam_from_obj.act(q).z;
                if z > 0.0 {
                    depth[i] = z as f32;
                    confidence[i] = self.confidence[i];
                }
            }
        }
    }
}

/// The pair prior between keyframe `kf` and `view`, placed in the object
/// frame: the edge frame is the keyframe's camera up to scale (as in
/// `align_edge_to_source`), so the scale is fitted to the keyframe's depth
/// (pixels with confidence >= `min_confidence`) and the keyframe's pose
/// places it. `None` when too few pixels qualify for the scale fit. The
/// prior's time is added to `prior_seconds`.
pub fn place_pair(
    prior: &mut dyn PairPrior,
    kf: &Keyframe,
    view: &View,
    min_confidence: f32,
    prior_seconds: &mut f64,
) -> Result<Option<Placed>, TrackError> {
    let pred = infer_timed(prior, &kf.view, view, prior_seconds)?;
    let obj_from_kf = kf.cam_from_obj.inverse();
    let Ok(scale) = source_frame_scale(
        &kf.view.mask,
        &kf.depth,
        &pred.points_u,
        &pred.confidence_u,
        min_confidence,
    ) else {
        return Ok(None);
    };
    let Ok(s) = Sim3::new(*obj_from_kf.rotation(), *obj_from_kf.translation(), scale) else {
        return Ok(None);
    };
    let points = (0..view.pixels())
        .map(|i| {
            (view.mask[i] && pred.confidence_v[i] >= min_confidence)
                .then(|| s.act(&point_f64(&pred.points_v[i])))
        })
        .collect();
    Ok(Some(Placed {
        points,
        confidence: pred.confidence_v,
    }))
}

/// PnP-RANSAC (the `reloc` settings) of placed points against this view's
/// pixels: `(inliers, cam_from_obj)` with at least `cfg.min_inliers`
/// inliers.
pub fn pnp_placed(placed: &Placed, view: &View, cfg: &RelocConfig) -> Option<(usize, SE3<f64>)> {
    let (mut obj, mut pix) = (Vec::new(), Vec::new());
    for (i, p) in placed.points.iter().enumerate() {
        if let Some(p) = p {
            obj.push(*p);
            pix.push(pixel_centre(i, view.width()));
        }
    }
    let min = cfg.min_inliers;
    if obj.len() < min {
        return None;
    }
    pnp_ransac(&obj, &pix, &view.intrinsics, &cfg.pnp)
        .ok()
        .filter(|r| r.num_inliers >= min)
        .map(|r| (r.num_inliers, r.cam_from_obj))
}

/// Relocalisation: the pair prior against the `cfg.max_keyframes` most
/// recent keyframes ([`place_pair`]), PnP-RANSAC on the current pixels;
/// the pose with the most inliers (at least `cfg.min_inliers`).
pub fn relocalise(
    prior: &mut dyn PairPrior,
    keyframes: &KeyframeStore,
    view: &View,
    cfg: &RelocConfig,
    min_confidence: f32,
    prior_seconds: &mut f64,
) -> Result<Option<SE3<f64>>, TrackError> {
    let mut order: Vec<&Keyframe> = keyframes.as_slice().iter().collect();
    order.sort_by_key(|k| std::cmp::Reverse(k.view.frame));
    let mut best: Option<(usize, SE3<f64>)> = None;
    for kf in order.into_iter().take(cfg.max_keyframes) {
        let Some(placed) = place_pair(prior, kf, view, min_confidence, prior_seconds)? else {
            continue;
        };
        if let Some((n, pose)) = pnp_placed(&placed, view, cfg)
            && best.as_ref().is_none_or(|(m, _)| n > *m)
        {
            best = Some((n, pose));
        }
    }
    Ok(best.map(|(_, p)| p))
}

/// Relocalisation (step 4).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RelocConfig {
    /// Keyframes tried (nearest by frame id first).
    pub max_keyframes: usize,
    /// Fewest PnP inliers for an accepted pose.
    pub min_inliers: usize,
    /// PnP-RANSAC settings.
    pub pnp: gsgtrack_geom::pnp::PnpParams,
}

impl Default for RelocConfig {
    fn default() -> Self {
        Self {
            max_keyframes: 4,
            min_inliers: 30,
            pnp: gsgtrack_geom::pnp::PnpParams {
                reprojection_threshold_px: 3.0,
                ..Default::default()
            },
        }
    }
}
