//! Step 9 (and step 3's optimisation): joint refinement of the 3DGS model
//! and the keyframe's pose over several views with L1 photometric plus
//! confidence-weighted depth loss and density control, insertion where the
//! render leaves the mask uncovered, and mask-based pruning of the new
//! Gaussians.

use gsgtrack_lie::SE3;
use gsgtrack_lie::rng::Rng;
use gsgtrack_splat::density::{DensityParams, DensityStats, camera_extent};
use gsgtrack_splat::loss::{self, SsimWindow};
use gsgtrack_splat::{LearningRates, OutputGrads, RenderSettings, Renderer};

use crate::TrackError;
use crate::config::TrackerConfig;
use crate::frame::View;
use crate::insert::candidates;
use crate::keyframes::{Keyframe, KeyframeStore};
use crate::map::GaussianMap;
use crate::occlusion::{
    OcclusionConfig, PixelClass, alpha_loss, classify, gaps_if, masked_target, object_weights,
    photometric_weights,
};
use crate::tracking::{PoseAdam, TrackingMethod};
use serde::{Deserialize, Serialize};

mod prune;
pub use prune::{PruneRule, prune_outside_masks};

/// One view of a refinement: the crop, its masked target, a depth target
/// with confidences (0 depth: none), and its pose.
pub struct MapView<'a> {
    /// The crop.
    pub view: &'a View,
    /// Depth target (crop pixels, metres; 0 = none).
    pub depth: &'a [f32],
    /// Confidence of the depth target.
    pub confidence: &'a [f32],
    /// Pose.
    pub pose: SE3<f64>,
    /// Refine this view's pose with the model.
    pub refine_pose: bool,
}

impl<'a> MapView<'a> {
    /// A stored keyframe as a view of a refinement: its crop, depth
    /// target and pose, the pose refined when `refine_pose`.
    pub fn of_keyframe(k: &'a Keyframe, refine_pose: bool) -> Self {
        Self {
            view: &k.view,
            depth: &k.depth,
            confidence: &k.confidence,
            pose: k.cam_from_obj,
            refine_pose,
        }
    }
}

/// What a refinement needs besides the views.
pub struct RefineSettings<'a> {
    /// Iterations.
    pub iterations: usize,
    /// Density control every this many iterations (0: none).
    pub densify_every: usize,
    /// Density thresholds.
    pub density: &'a DensityParams,
    /// Scene extent for density control: 3DGS's camera extent, about the
    /// camera-object distance (see
    /// [`gsgtrack_splat::density::camera_extent`]).
    pub extent: f32,
    /// Weight of the depth loss.
    pub depth_weight: f64,
    /// Weight `lambda` of the D-SSIM term: the photometric loss is
    /// `(1 - lambda) L1 + lambda (1 - SSIM)` (3DGS: 0.2; 0: L1 alone).
    pub ssim_weight: f64,
    /// The means' learning rate falls log-linearly from the map's own to
    /// this fraction of it over the iterations (3DGS's position schedule,
    /// which ends at 0.01); 1: constant. The map's stored rate is not
    /// changed.
    pub means_lr_final_fraction: f32,
    /// Pose learning rates `(translation, rotation)`.
    pub pose_lr: (f64, f64),
    /// L1 photometric loss inside the masks only (else over the whole crop
    /// against the masked image, black outside).
    pub photometric_in_mask: bool,
    /// Leave the masks' hull gaps (likely occluders) out of the whole-crop
    /// loss (see [`crate::occlusion::hull_gaps`]).
    pub ignore_occluded: bool,
    /// The occlusion rule; when enabled it replaces the two flags above.
    pub occlusion: &'a OcclusionConfig,
    /// Every view takes its turn in a shuffled order, one epoch after the
    /// other (the final refinement), instead of view 0 at every other
    /// iteration (a new keyframe's).
    pub round_robin: bool,
}

/// Joint refinement: view 0 (the current keyframe) renders at every
/// other iteration and the other views take turns at the rest; each
/// iteration an L1 photometric plus confidence-weighted depth loss (plus,
/// under the occlusion rule, the alpha terms), Adam on the model and on the
/// pose of every view that asks for it; density control every
/// `densify_every` iterations. Returns the mean loss of the last round
/// and every view's (refined) pose.
pub fn refine<R: Renderer>(
    r: &mut R,
    map: &mut GaussianMap,
    views: &[MapView<'_>],
    s: &RefineSettings<'_>,
    rng: &mut Rng,
) -> Result<(f64, Vec<SE3<f64>>), TrackError> {
    let settings = RenderSettings::default();
    if views.is_empty() {
        return Err(TrackError::Input("refinement without views".into()));
    }
    let targets: Vec<Vec<f32>> = views.iter().map(|v| masked_target(v.view)).collect();
    let rule = s.occlusion.enabled;
    let classes: Vec<Vec<PixelClass>> = views
        .iter()
        .map(|v| {
            if rule {
                classify(v.view, s.occlusion)
            } else {
                Vec::new()
            }
        })
        .collect();
    let weights: Vec<Option<Vec<f32>>> = views
        .iter()
        .zip(&classes)
        .map(|(v, c)| {
            if rule {
                Some(object_weights(c))
            } else {
                let gaps = gaps_if(v.view, s.ignore_occluded);
                photometric_weights(v.view, s.photometric_in_mask, gaps.as_deref())
            }
        })
        .collect();
    let masks: Vec<Vec<f32>> = views.iter().map(|v| v.view.mask_weights()).collect();
    let mut poses: Vec<SE3<f64>> = views.iter().map(|v| v.pose).collect();
    let mut pose_adams = vec![PoseAdam::default(); views.len()];
    let mut stats = DensityStats::default();
    let mut recent = Vec::new();
    let others = views.len() - 1;
    let mut order: Vec<usize> = (0..views.len()).collect();
    let base_lr = map.adam().lr;
    let decay = s.means_lr_final_fraction;
    for it in 0..s.iterations {
        if map.is_empty() {
            break;
        }
        let lr = if decay != 1.0 && s.iterations > 1 {
            let t = it as f32 / (s.iterations - 1) as f32;
            LearningRates {
                means: base_lr.means * decay.powf(t),
                ..base_lr
            }
        } else {
            base_lr
        };
        let k = if s.round_robin {
            let e = it % views.len();
            if e == 0 {
                // Fisher-Yates, one new order per epoch.
                for i in (1..order.len()).rev() {
                    let j = ((rng.uniform() * (i + 1) as f64) as usize).min(i);
                    order.swap(i, j);
                }
            }
            order[e]
        } else if others == 0 || it % 2 == 0 {
            0
        } else {
            1 + (it / 2) % others
        };
        let v = &views[k];
        let cam = v.view.camera(&poses[k])?;
        let out = r.render(map.model(), &cam, &settings)?;
        let (l1, mut g_rgb) = loss::l1_rgb(&out.rgb, &targets[k], weights[k].as_deref())?;
        let mut total = l1;
        if s.ssim_weight > 0.0 {
            let lambda = s.ssim_weight;
            let (ls, g_ssim) = ssim_term(&out.rgb, &targets[k], v.view, &classes[k])?;
            total = (1.0 - lambda) * l1 + lambda * ls;
            for (g, gs) in g_rgb.iter_mut().zip(&g_ssim) {
                *g = (1.0 - lambda) as f32 * *g + lambda as f32 * gs;
            }
        }
        let g_alpha = if rule && s.occlusion.alpha_weight > 0.0 {
            let (la, g) = alpha_loss(&out.alpha, &classes[k], s.occlusion.alpha_weight);
            total += la;
            Some(g)
        } else {
            None
        };
        let g_depth = if s.depth_weight > 0.0 && v.depth.iter().any(|&d| d > 0.0) {
            match loss::depth_l1(&out.depth, v.depth, v.confidence, Some(&masks[k])) {
                Ok((ld, g)) => {
                    total += s.depth_weight * ld;
                    Some(
                        g.iter()
                            .map(|x| x * s.depth_weight as f32)
                            .collect::<Vec<f32>>(),
                    )
                }
                Err(_) => None,
            }
        } else {
            None
        };
        let grads = r.backward(
            &out.tape,
            map.model(),
            &OutputGrads {
                rgb: Some(&g_rgb),
                alpha: g_alpha.as_deref(),
                depth: g_depth.as_deref(),
            },
        )?;
        map.adam_step_with(&grads, &lr)?;
        stats.update(&grads, &out);
        if v.refine_pose {
            poses[k] = pose_adams[k].step(&poses[k], &grads.pose, s.pose_lr, 1.0).0;
        }
        recent.push(total);
        if recent.len() > views.len() {
            recent.remove(0);
        }
        if s.densify_every > 0 && (it + 1) % s.densify_every == 0 && it + 1 < s.iterations {
            map.densify(&mut stats, s.density, s.extent, rng);
        }
    }
    let mean = recent.iter().sum::<f64>() / recent.len().max(1) as f64;
    Ok((mean, poses))
}

/// The D-SSIM term of a view's photometric loss: `1 - SSIM` of the render
/// against the masked target (3DGS's 11 x 11 Gaussian window) and its
/// gradient with respect to the render. Under the occlusion rule
/// (`classes` not empty) the SSIM map is averaged over the object pixels
/// only, as the L1 term is, and the render's unknown pixels (which may
/// hide the object) are replaced by the target's before the windows read
/// them, so no gradient reaches them: a hand across the object neither
/// erases what lies under it nor blurs the texture beside it.
fn ssim_term(
    rgb: &[f32],
    target: &[f32],
    view: &View,
    classes: &[PixelClass],
) -> Result<(f64, Vec<f32>), TrackError> {
    let (w, h) = (view.width(), view.height());
    let window = SsimWindow::gaussian_splatting();
    if classes.is_empty() {
        return Ok(loss::ssim_loss(rgb, target, w, h, 3, &window)?);
    }
    let unknown = |i: usize| classes[i / 3] == PixelClass::Unknown;
    let seen: Vec<f32> = (0..rgb.len())
        .map(|i| if unknown(i) { target[i] } else { rgb[i] })
        .collect();
    let weights = object_weights(classes);
    if weights.iter().all(|&x| x == 0.0) {
        return Ok((0.0, vec![0.0; rgb.len()]));
    }
    let (value, mut grad) =
        loss::ssim_loss_masked(&seen, target, w, h, 3, &window, Some(&weights))?;
    for (i, g) in grad.iter_mut().enumerate() {
        if unknown(i) {
            *g = 0.0;
        }
    }
    Ok((value, grad))
}

/// 3DGS's camera extent of the views' poses (density control's scene
/// size).
fn views_extent(views: &[MapView<'_>]) -> f32 {
    let translations: Vec<[f64; 3]> = views
        .iter()
        .map(|v| (*v.pose.translation()).into())
        .collect();
    camera_extent(&translations)
}

/// What step 9 made of a keyframe.
#[derive(Clone, Debug)]
pub struct MappingOutcome {
    /// The refinement's mean loss over its last round.
    pub loss: f64,
    /// The keyframe's refined pose.
    pub pose: SE3<f64>,
    /// Refined poses of the earlier keyframes it rendered
    /// (`mapping.refine_past_poses`), by frame.
    pub past_poses: Vec<(usize, SE3<f64>)>,
    /// Gaussians inserted.
    pub inserted: usize,
}

/// Step 9 on a new keyframe `view` at `cam_from_obj` with its depth target
/// (`depth`, `confidence`): inserts Gaussians where the render leaves the
/// mask uncovered (from the target's geometry), refines the model and the
/// keyframe's pose together with the `cfg.mapping.window` newest stored
/// keyframes and `cfg.mapping.random_keyframes` drawn from the rest of the
/// store (so the model does not forget the views it saw first), then
/// prunes the new Gaussians that fall on the background of several stored
/// keyframes.
#[allow(clippy::too_many_arguments)]
pub fn map_keyframe<R: Renderer>(
    renderer: &mut R,
    map: &mut GaussianMap,
    keyframes: &KeyframeStore,
    view: &View,
    cam_from_obj: SE3<f64>,
    depth: &[f32],
    confidence: &[f32],
    cfg: &TrackerConfig,
    rng: &mut Rng,
) -> Result<MappingOutcome, TrackError> {
    let out = map.render(renderer, view, &cam_from_obj)?;
    let uncovered: Vec<bool> = (0..view.pixels())
        .map(|i| view.mask[i] && out.alpha[i] < 0.5)
        .collect();
    let points: Vec<Option<nalgebra::Vector3<f64>>> = (0..view.pixels())
        .map(|i| {
            (depth[i] > 0.0).then(|| {
                view.intrinsics
                    .unproject_pixel(i, view.width(), f64::from(depth[i]))
            })
        })
        .collect();
    let tag = view.frame as u32;
    let m = &cfg.mapping;
    // 3DGS's schedule: one more SH band every `sh_raise_every` keyframes.
    map.raise_sh_degree(
        m.sh_degree
            .min((keyframes.len() + 1) / m.sh_raise_every.max(1)),
    )?;
    let mut inserted = 0;
    if uncovered.iter().filter(|&&u| u).count() > 4 {
        let cands = candidates(view, &cam_from_obj, &points, confidence, Some(&uncovered));
        let room = m
            .density
            .max_gaussians
            .map_or(usize::MAX, |cap| cap.saturating_sub(map.len()));
        inserted = map.insert(
            view,
            &cands,
            cfg.init.grid,
            m.insert_gaussians.min(room / (1 + cfg.init.inward_samples)),
            cfg.init.inward_samples,
            tag,
            rng,
        );
    }
    // The cap policy: densification may grow the model by
    // `cap_per_keyframe` per stored keyframe beyond the first frame's cap;
    // insertion of newly seen surface may use all of the global cap.
    let global = m.density.max_gaussians.unwrap_or(usize::MAX);
    let grown = crate::init::first_frame_cap(cfg)
        .saturating_add(m.cap_per_keyframe.saturating_mul(keyframes.len()));
    let density = DensityParams {
        max_gaussians: Some(grown.min(global)),
        ..m.density
    };
    // Given poses (`tracking.method = "given"`) are never refined.
    let given = cfg.tracking.method == TrackingMethod::Given;
    let mut views = vec![MapView {
        view,
        depth,
        confidence,
        pose: cam_from_obj,
        refine_pose: m.refine_pose && !given,
    }];
    let stored = keyframes.as_slice();
    let mut chosen: Vec<usize> = (0..stored.len()).rev().take(m.window).collect();
    let mut rest: Vec<usize> = (0..stored.len()).filter(|i| !chosen.contains(i)).collect();
    for _ in 0..m.random_keyframes.min(rest.len()) {
        let j = ((rng.uniform() * rest.len() as f64) as usize).min(rest.len() - 1);
        chosen.push(rest.swap_remove(j));
    }
    // The first keyframe fixes the object frame (the gauge).
    let gauge = stored.first().map(|k| k.view.frame);
    for &i in &chosen {
        let k = &stored[i];
        views.push(MapView::of_keyframe(
            k,
            m.refine_past_poses && !given && Some(k.view.frame) != gauge,
        ));
    }
    let settings = RefineSettings {
        iterations: m.iterations,
        densify_every: m.densify_every,
        density: &density,
        extent: views_extent(&views),
        depth_weight: m.depth_weight,
        ssim_weight: m.ssim_weight,
        pose_lr: (
            cfg.tracking.lr_translation * 0.2,
            cfg.tracking.lr_rotation * 0.2,
        ),
        photometric_in_mask: m.photometric_in_mask,
        ignore_occluded: m.ignore_occluded,
        occlusion: &cfg.occlusion,
        round_robin: false,
        means_lr_final_fraction: 1.0,
    };
    let (loss, poses) = refine(renderer, map, &views, &settings, rng)?;
    let prune_tag = (!m.prune_whole_model).then_some(tag);
    prune_outside_masks(
        map,
        keyframes,
        prune_tag,
        &PruneRule {
            need: m.prune_outside_views,
            margin_px: m.prune_margin_px,
            majority: m.prune_majority,
            unsupported: m.prune_unsupported,
            beyond_crop_by_border: m.prune_beyond_crop_by_border,
            majority_of_judged: m.prune_majority_of_judged,
            far_px: m.prune_far_px,
        },
        &cfg.occlusion,
    );
    let past_poses = refined_poses(&views[1..], &poses[1..]);
    Ok(MappingOutcome {
        loss,
        pose: poses[0],
        past_poses,
        inserted,
    })
}

/// The final refinement (`mapping.final_iterations`, ours, as MonoGS's
/// closing colour refinement): `cfg.mapping.final_iterations` iterations
/// over every stored keyframe in turn, shuffled each epoch, at their poses
/// (refined with the model, the first keyframe's excepted, under
/// `mapping.final_refine_poses`; held fixed otherwise, and always under
/// `tracking.method = "given"`), with the keyframe loss and opacity
/// pruning every `mapping.densify_every` iterations but no new Gaussians.
/// Online, each keyframe's refinement can only revisit a few earlier
/// views, so the model ends fitted best to the last ones; this pass fits
/// it to all of them. Returns the mean loss of the last epoch and the
/// refined poses (`None` without keyframes or iterations).
pub fn refine_final<R: Renderer>(
    renderer: &mut R,
    map: &mut GaussianMap,
    keyframes: &KeyframeStore,
    cfg: &TrackerConfig,
    rng: &mut Rng,
) -> Result<Option<FinalOutcome>, TrackError> {
    let m = &cfg.mapping;
    if m.final_iterations == 0 || keyframes.is_empty() || map.is_empty() {
        return Ok(None);
    }
    map.raise_sh_degree(m.final_sh_degree)?;
    let given = cfg.tracking.method == TrackingMethod::Given;
    let gauge = keyframes.as_slice().first().map(|k| k.view.frame);
    let views: Vec<MapView<'_>> = keyframes
        .as_slice()
        .iter()
        .map(|k| {
            let free = m.final_refine_poses && !given && Some(k.view.frame) != gauge;
            MapView::of_keyframe(k, free)
        })
        .collect();
    // The keyframes' pruning rule, without clone and split.
    let density = DensityParams {
        densify: false,
        ..m.density
    };
    let settings = RefineSettings {
        iterations: m.final_iterations,
        densify_every: m.densify_every,
        density: &density,
        extent: views_extent(&views),
        depth_weight: m.depth_weight,
        ssim_weight: m.ssim_weight,
        pose_lr: (
            cfg.tracking.lr_translation * m.final_pose_lr_scale,
            cfg.tracking.lr_rotation * m.final_pose_lr_scale,
        ),
        photometric_in_mask: m.photometric_in_mask,
        ignore_occluded: m.ignore_occluded,
        occlusion: &cfg.occlusion,
        round_robin: true,
        means_lr_final_fraction: m.final_lr_means_fraction,
    };
    let (loss, poses) = refine(renderer, map, &views, &settings, rng)?;
    let poses = refined_poses(&views, &poses);
    Ok(Some(FinalOutcome { loss, poses }))
}

/// `(frame, pose)` of the views whose pose the refinement refined, from
/// the poses [`refine`] returned for them.
fn refined_poses(views: &[MapView<'_>], poses: &[SE3<f64>]) -> Vec<(usize, SE3<f64>)> {
    views
        .iter()
        .zip(poses)
        .filter(|(v, _)| v.refine_pose)
        .map(|(v, p)| (v.view.frame, *p))
        .collect()
}

/// What the final refinement made of the run.
#[derive(Clone, Debug)]
pub struct FinalOutcome {
    /// Mean loss of the last epoch.
    pub loss: f64,
    /// The refined poses of the keyframes, by frame
    /// (`mapping.final_refine_poses`; empty when off).
    pub poses: Vec<(usize, SE3<f64>)>,
}

/// Joint 3DGS and pose refinement on keyframes (step 9).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MappingConfig {
    /// Iterations per keyframe (paper: 125).
    pub iterations: usize,
    /// Density control every this many iterations (paper: 25).
    pub densify_every: usize,
    /// Learning rate of the Gaussian means, metres per step (ours: 3e-4;
    /// the paper gives 3.2e-5 in its own scene units, not metres). The first
    /// Gaussians sit at the pair prior's depth, a centimetre or two off on
    /// a real network's (and the simulated prior's) pointmaps; at 3.2e-5 a
    /// keyframe's 125 steps move a mean 4 mm at most, so a view that
    /// disagrees fades the Gaussians instead of moving them. On the
    /// 60-frame meat can with ground-truth poses the model scored 15.8 dB
    /// (IoU 0.63) at 3.2e-5, 17.8 at 1e-4 and 19.7 (IoU 0.82) at 3e-4.
    pub lr_means: f32,
    /// Weight of the confidence-weighted depth loss in keyframe mapping
    /// (ours: 0.1; the first frame's is `init.depth_weight`). The depth
    /// targets are the pair prior's, a centimetre or two off; once several
    /// views see a surface their photometric agreement places it better.
    /// On the 60-frame mustard bottle with true poses
    /// (`tracking.method = "given"`) the model scored 21.7 dB at 0.5,
    /// 23.1 at 0.1 and 23.4 at 0 (the can 19.2 at 0.5, 18.9 at 0).
    pub depth_weight: f64,
    /// Weight `lambda` of the D-SSIM term in keyframe mapping and the
    /// final refinement: `(1 - lambda) L1 + lambda (1 - SSIM)` (3DGS and
    /// the paper's 3DGS mapping: 0.2; 0: L1 alone), over the object pixels
    /// under the occlusion rule (see `ssim_term`).
    pub ssim_weight: f64,
    /// Earlier keyframes rendered alongside the current one at each
    /// iteration, round robin (ours), so the model does not forget them.
    pub window: usize,
    /// Earlier keyframes drawn at random from the rest of the store for
    /// each new keyframe's refinement, besides the `window` newest (ours,
    /// as MonoGS adds random past keyframes): without them the model
    /// forgets the views it saw first.
    pub random_keyframes: usize,
    /// Refine the keyframe's pose jointly (paper: yes).
    pub refine_pose: bool,
    /// Also refine the poses of the earlier keyframes it renders (the
    /// paper optimises poses and model jointly); the first keyframe stays
    /// fixed as the gauge.
    pub refine_past_poses: bool,
    /// Gaussians added per new keyframe where the render leaves the mask
    /// uncovered (ours).
    pub insert_gaussians: usize,
    /// Mask-based pruning tests every Gaussian, not only the keyframe's new
    /// ones (ours): floaters left in an occluder's region by one view are
    /// removed once other views see background there.
    pub prune_whole_model: bool,
    /// How much the densification cap grows per stored keyframe (ours;
    /// see `init.max_gaussians`).
    pub cap_per_keyframe: usize,
    /// New Gaussians projecting outside the mask of at least this many
    /// reference frames are pruned after the refinement (ours: 2).
    pub prune_outside_views: usize,
    /// Mask-based pruning's tolerance: a Gaussian is on a keyframe's
    /// background only beyond this many pixels from its mask (ours), so
    /// that a keyframe's pose error does not erase the object's edge.
    pub prune_margin_px: usize,
    /// Mask-based pruning also needs the background of more than half of
    /// the keyframes that see the Gaussian (ours).
    pub prune_majority: bool,
    /// Mask-based pruning also removes the Gaussians that no keyframe sees
    /// on its mask (ours): grown into an occluder's volume, which every
    /// view sees as unknown, they would stay for ever.
    pub prune_unsupported: bool,
    /// Mask-based pruning counts a projection beyond a keyframe's crop as
    /// background unless the crop-border pixel nearest to it is unknown
    /// (ours); off, only keyframes whose crop border no unknown region
    /// reaches count it.
    pub prune_beyond_crop_by_border: bool,
    /// Mask-based pruning beyond a keyframe's crop reads the frame's masks
    /// over a window this many times the crop about its centre
    /// ([`crate::Surround`]; ours; 0 or 1: off, beyond the crop is then
    /// judged by `prune_beyond_crop_by_border`'s rule). The crop ends a
    /// margin past the visible mask, so Gaussians that drift further meet
    /// no loss, and with an occluder reaching the crop's border they were
    /// never pruned either: on a held object the hand reaches it in nearly
    /// every frame (docs/RESULTS.md "Floaters beyond the crop").
    pub prune_surround: f64,
    /// With `prune_majority`, only the keyframes that see a Gaussian on
    /// background or near the mask vote (ours); a keyframe that sees it on
    /// an unknown pixel abstains. Off, those keyframes vote to keep it, so
    /// what hides behind a held object's hand in most views stays
    /// (docs/RESULTS.md "Floaters beyond the crop").
    pub prune_majority_of_judged: bool,
    /// Mask-based pruning: a keyframe that sees a Gaussian on background
    /// farther than this many crop pixels from its mask decides without
    /// the majority (ours; 0: off). [`PruneRule::far_px`].
    pub prune_far_px: usize,
    /// Keyframe refinement's L1 photometric loss inside the mask only
    /// (ours; default off). Outside the visible mask is background *or an
    /// occluder*: a black target there teaches the model that the part of
    /// the object under the hand is empty, and every keyframe erases some
    /// more of it (the reason the default model's PSNR at the true views
    /// is low). On alone, the floaters it no longer removes drag the
    /// whole-crop tracking away; with `tracking.photometric_in_mask` it
    /// gives the better model and rotation but worse translation (see
    /// `TrackingConfig::photometric_in_mask`).
    pub photometric_in_mask: bool,
    /// The same hull-gap rule as `tracking.ignore_occluded`, for the
    /// keyframe refinement (ours; default off: on the 100-frame mustard
    /// bottle its first 40 frames' rotation error grew faster with it).
    pub ignore_occluded: bool,
    /// Where the structure graph gives no depth target (graph off, or no
    /// edge survived), take it from the pair prior between the previous
    /// keyframe and this one, scaled to the previous keyframe's depth and
    /// placed by its pose, instead of the model's own render (ours; default
    /// off). New Gaussians then come from the prior's geometry: the
    /// GS-SLAM-like baseline of `configs/ablation/baselines.toml` (graph
    /// off, this on).
    pub insert_from_prior: bool,
    /// Highest spherical-harmonics degree of the model's colour (0 to 3;
    /// 3DGS: 3). Above 0 the colour depends on the viewing direction, so
    /// shading under a light that moves with the camera is not baked into
    /// the colours. Ours: 1 online (PSNR +0.05 to +0.29 dB per benchmark
    /// group over degree 0, docs/RESULTS.md "SH degree 1, again"; higher
    /// degrees forget the views that are not revisited, "SH degree 3"),
    /// raised to `final_sh_degree` for the final refinement.
    pub sh_degree: usize,
    /// The SH degree the final refinement raises the model to (0 to 3; a
    /// value below the online degree leaves that degree): it revisits
    /// every keyframe, so the higher bands cannot forget a view there.
    /// Ours: 3, as 3DGS (docs/RESULTS.md "SH degree 3").
    pub final_sh_degree: usize,
    /// The degree rises by one every this many keyframes, up to
    /// `sh_degree` (3DGS raises it every 1000 iterations, so that the
    /// view-independent colour settles first).
    pub sh_raise_every: usize,
    /// Learning rate of the higher SH coefficients (3DGS: 2.5e-3 / 20).
    pub lr_sh: f32,
    /// Density-control thresholds (3DGS's defaults; the paper's "size
    /// threshold 3" is not specific enough to map onto them; no
    /// screen-radius cull, as in 3DGS's reference code, see
    /// `DensityParams::max_screen_radius`), with a model-size cap of
    /// 12000 (ours) that keeps the per-frame cost bounded, and without
    /// clone and split (`densify = false`, ours): the model grows by the
    /// entropy-guided insertion only. At the working size the first
    /// frame's 3000 Gaussians already hold about one per two object
    /// pixels, and clones and splits then fit each keyframe at the cost of
    /// the views between them: on ground-truth poses (21 frames of the
    /// mustard bottle) the model scored 22.5 dB with them, 24.4 without,
    /// with a third of the Gaussians and 2x the speed.
    pub density: DensityParams,
    /// Iterations of the final refinement over all keyframes at the end of
    /// a run (ours, as MonoGS's closing colour refinement; 0: none; see
    /// [`refine_final`]). The poses change only with
    /// `final_refine_poses`. On four 60-frame
    /// `ho3d` sequences (20 keyframes each) 1000 iterations raised the
    /// final model's PSNR at the estimated poses from 19.7 to 21.4 dB
    /// (SSIM 0.76 to 0.80, IoU 0.83 to 0.86) for 12-19 s per run.
    pub final_iterations: usize,
    /// The means' learning rate in the final refinement falls log-linearly
    /// to this fraction of `lr_means` (ours: 0.01, 3DGS's position
    /// schedule's end; 1: constant). A constant rate keeps every Gaussian
    /// moving by about `lr_means` a step to the end, a fraction of a
    /// working pixel, which blurs fine texture. With the poses fixed it
    /// gained nothing at the estimated poses (the views disagreed by their
    /// pose errors); with `final_refine_poses` it raised the final model's
    /// PSNR by 0.7-1.1 dB in each group of docs/RESULTS.md "Poses refined with the
    /// final model".
    pub final_lr_means_fraction: f32,
    /// The final refinement also refines every keyframe's pose but the
    /// first (the gauge) with the model (ours; default on): a photometric
    /// bundle adjustment over all keyframes, as the paper's joint
    /// optimisation is online over a few. The run then reports the
    /// refined poses: each keyframe its own, every other frame carried
    /// along by its neighbouring keyframes' corrections
    /// ([`crate::carry_keyframe_poses`]), the online pose kept in
    /// `online_cam_from_obj`. On 14 100-frame `ho3d` sequences (README
    /// "Poses refined with the final model") it lowered the mean rotation
    /// error in every group (3.75 to 3.45 degrees under `reference`, seeds
    /// 2 and 3) and raised the final model's PSNR by 1.5-1.9 dB.
    pub final_refine_poses: bool,
    /// The final refinement's pose learning rates, as a multiple of
    /// tracking's (ours: 0.2, as keyframe mapping's; at 1 the keyframes'
    /// rotation came out 0.05-0.4 degrees worse on four sequences).
    pub final_pose_lr_scale: f64,
}

impl Default for MappingConfig {
    fn default() -> Self {
        Self {
            iterations: 125,
            densify_every: 25,
            lr_means: 3e-4,
            depth_weight: 0.1,
            ssim_weight: 0.0,
            window: 2,
            random_keyframes: 2,
            refine_pose: true,
            refine_past_poses: true,
            insert_gaussians: 800,
            cap_per_keyframe: 400,
            prune_whole_model: true,
            prune_outside_views: 2,
            prune_margin_px: 1,
            prune_majority: true,
            prune_unsupported: false,
            prune_beyond_crop_by_border: false,
            prune_surround: 3.0,
            prune_majority_of_judged: true,
            prune_far_px: 4,
            photometric_in_mask: false,
            ignore_occluded: false,
            insert_from_prior: false,
            sh_degree: 1,
            final_sh_degree: 3,
            sh_raise_every: 3,
            lr_sh: 1.25e-4,
            density: DensityParams {
                densify: false,
                max_gaussians: Some(12000),
                ..DensityParams::default()
            },
            final_iterations: 1000,
            final_lr_means_fraction: 0.01,
            final_refine_poses: true,
            final_pose_lr_scale: 0.2,
        }
    }
}
