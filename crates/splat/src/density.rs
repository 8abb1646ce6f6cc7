//! 3DGS adaptive density control: clone small and split large Gaussians
//! with a large view-space positional gradient, prune transparent or
//! oversized ones, and reset opacities.

use crate::model::{logit, sigmoid};
use crate::rng::Rng;
use crate::{Adam, GaussianModel, Gradients, RenderOutput};

/// Thresholds (3DGS's defaults).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DensityParams {
    /// Clone and split (3DGS: yes); off, a density-control step only
    /// prunes.
    pub densify: bool,
    /// Average NDC-space mean gradient above which a Gaussian is densified
    /// (2e-4).
    pub grad_threshold: f32,
    /// Gaussians whose largest scale is at most this fraction of the scene
    /// extent are cloned, larger ones split (0.01).
    pub percent_dense: f32,
    /// Prune below this opacity (0.005).
    pub min_opacity: f32,
    /// Prune Gaussians whose screen radius exceeded this many pixels;
    /// `None` (the default) disables it. 3DGS's paper and code set 20, but
    /// in its reference implementation the test never fires (clone and
    /// split zero the radii just before it; graphdeco-inria/gaussian-splatting
    /// issues 544 and 643), so `None` is what 3DGS does. Enabled at a
    /// 128-pixel crop it starved the tracker's model: mapping alone with
    /// true poses scored 21.8 dB with 20 and 24.2 without (docs/RESULTS.md
    /// "The final refinement and no screen-radius cull").
    pub max_screen_radius: Option<f32>,
    /// Prune Gaussians larger than this fraction of the extent (0.1).
    pub max_world_fraction: f32,
    /// Children per split (2), whose scales are divided by
    /// `0.8 * split_children` (1.6).
    pub split_children: usize,
    /// Largest model size densification may reach (ours; 3DGS has no cap,
    /// `None`). At the cap the Gaussians with the largest gradients are
    /// densified first and the rest wait; an online tracker needs the cap
    /// to keep its per-frame cost bounded.
    pub max_gaussians: Option<usize>,
}

impl Default for DensityParams {
    fn default() -> Self {
        Self {
            densify: true,
            grad_threshold: 2e-4,
            percent_dense: 0.01,
            min_opacity: 0.005,
            max_screen_radius: None,
            max_world_fraction: 0.1,
            split_children: 2,
            max_gaussians: None,
        }
    }
}

/// Statistics gathered between density-control steps.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DensityStats {
    grad_accum: Vec<f32>,
    visible_count: Vec<u32>,
    max_radius: Vec<f32>,
}

impl DensityStats {
    /// Accumulates one backward pass (its view-space gradients) and the
    /// screen radii of its render.
    pub fn update(&mut self, grads: &Gradients, render: &RenderOutput) {
        let n = grads.mean2d_norm.len();
        self.grad_accum.resize(n, 0.0);
        self.visible_count.resize(n, 0);
        self.max_radius.resize(n, 0.0);
        for i in 0..n {
            let r = render.radii.get(i).copied().unwrap_or(0.0);
            if r > 0.0 {
                self.grad_accum[i] += grads.mean2d_norm[i];
                self.visible_count[i] += 1;
                self.max_radius[i] = self.max_radius[i].max(r);
            }
        }
    }

    fn average(&self, i: usize) -> f32 {
        match self.visible_count.get(i) {
            Some(&c) if c > 0 => self.grad_accum[i] / c as f32,
            _ => 0.0,
        }
    }

    fn reset(&mut self, n: usize) {
        self.grad_accum = vec![0.0; n];
        self.visible_count = vec![0; n];
        self.max_radius = vec![0.0; n];
    }
}

/// What one density-control step did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct DensityReport {
    /// Gaussians cloned.
    pub cloned: usize,
    /// Gaussians split (each replaced by `split_children`).
    pub split: usize,
    /// Gaussians pruned.
    pub pruned: usize,
}

/// Rotation matrix of a quaternion `[w, x, y, z]` (normalised here).
fn rotation(q: [f32; 4]) -> [[f32; 3]; 3] {
    let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    let [w, x, y, z] = q.map(|v| v / n);
    [
        [
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y - w * z),
            2.0 * (x * z + w * y),
        ],
        [
            2.0 * (x * y + w * z),
            1.0 - 2.0 * (x * x + z * z),
            2.0 * (y * z - w * x),
        ],
        [
            2.0 * (x * z - w * y),
            2.0 * (y * z + w * x),
            1.0 - 2.0 * (x * x + y * y),
        ],
    ]
}

/// Clone, split and prune as 3DGS's `densify_and_prune`; `extent` is the
/// scene size, 3DGS's `cameras_extent`: the radius of the camera centres
/// about their mean, which for cameras around an object is about the
/// camera-object distance (see [`camera_extent`]). Adam's moments
/// follow the model; the statistics are reset.
pub fn densify_and_prune(
    model: &mut GaussianModel,
    adam: &mut Adam,
    stats: &mut DensityStats,
    params: &DensityParams,
    extent: f32,
    rng: &mut Rng,
) -> DensityReport {
    let mut tags = Vec::new();
    densify_and_prune_tagged(model, adam, stats, params, extent, rng, &mut tags)
}

/// [`densify_and_prune`] keeping a caller's per-Gaussian tag (e.g. the
/// frame that inserted it) in step with the model: clones and split
/// children inherit their parent's tag, pruned Gaussians drop theirs.
/// `tags` is padded with 0 if shorter than the model.
pub fn densify_and_prune_tagged(
    model: &mut GaussianModel,
    adam: &mut Adam,
    stats: &mut DensityStats,
    params: &DensityParams,
    extent: f32,
    rng: &mut Rng,
    tags: &mut Vec<u32>,
) -> DensityReport {
    let n = model.len();
    tags.resize(n, 0);
    let mut report = DensityReport::default();
    let big = params.percent_dense * extent;
    let mut split_source = vec![false; n];
    let mut candidates: Vec<usize> = (0..n)
        .filter(|&i| params.densify && stats.average(i) >= params.grad_threshold)
        .collect();
    if params.max_gaussians.is_some() {
        // Largest gradient first, so that a cap keeps the most needed.
        candidates.sort_by(|&a, &b| {
            stats
                .average(b)
                .total_cmp(&stats.average(a))
                .then(a.cmp(&b))
        });
    }
    let mut room = params
        .max_gaussians
        .map_or(usize::MAX, |m| m.saturating_sub(n));
    for i in candidates {
        let s = model.scale(i);
        let smax = s[0].max(s[1]).max(s[2]);
        // Net growth: a clone adds one, a split replaces one by its children.
        let growth = if smax <= big {
            1
        } else {
            params.split_children.saturating_sub(1)
        };
        if growth > room {
            continue;
        }
        room -= growth;
        if smax <= big {
            // Clone: an identical copy (it moves apart under optimisation).
            push_copy(model, tags, i, model.means[i], model.log_scales[i]);
            report.cloned += 1;
        } else {
            split_source[i] = true;
        }
    }
    // Split: children sampled from the parent's Gaussian, scales shrunk.
    let shrink = (0.8 * params.split_children as f32).ln();
    for i in 0..n {
        if !split_source[i] {
            continue;
        }
        let r = rotation(model.rotations[i]);
        let s = model.scale(i);
        for _ in 0..params.split_children {
            let z = [
                rng.normal() as f32 * s[0],
                rng.normal() as f32 * s[1],
                rng.normal() as f32 * s[2],
            ];
            let m = model.means[i];
            let off = [
                r[0][0] * z[0] + r[0][1] * z[1] + r[0][2] * z[2],
                r[1][0] * z[0] + r[1][1] * z[1] + r[1][2] * z[2],
                r[2][0] * z[0] + r[2][1] * z[1] + r[2][2] * z[2],
            ];
            let mean = [m[0] + off[0], m[1] + off[1], m[2] + off[2]];
            push_copy(
                model,
                tags,
                i,
                mean,
                model.log_scales[i].map(|l| l - shrink),
            );
        }
        report.split += 1;
    }
    // Prune: split parents, transparent, too large on screen or in the world.
    let total = model.len();
    let mut keep = vec![true; total];
    for (i, kp) in keep.iter_mut().enumerate() {
        let s = model.scale(i);
        let smax = s[0].max(s[1]).max(s[2]);
        let too_big_screen = params
            .max_screen_radius
            .is_some_and(|m| i < n && stats.max_radius.get(i).is_some_and(|&r| r > m));
        if (i < n && split_source[i])
            || model.opacity(i) < params.min_opacity
            || too_big_screen
            || smax > params.max_world_fraction * extent
        {
            *kp = false;
        }
    }
    // Moments: new Gaussians start at zero (appended), then the prune.
    let pruned_total = keep.iter().filter(|k| !**k).count();
    report.pruned = pruned_total - report.split;
    retain_tagged(model, adam, tags, &keep);
    stats.reset(model.len());
    report
}

/// 3DGS's scene extent for cameras looking at an object: the mean distance
/// of the camera centres from the object's origin, given each camera's
/// `cam_from_obj` translation (the origin in the camera's frame). 3DGS
/// takes 1.1 times the radius of the camera centres about their mean,
/// which for a capture around an object is about this distance; an online
/// tracker's first cameras are all close together, so that radius would
/// start near zero. The object's own radius is not the extent: it is 4-5
/// times smaller at arm's length, and `max_world_fraction` and
/// `percent_dense` of it then prune and split Gaussians of a pixel or two.
pub fn camera_extent(translations: &[[f64; 3]]) -> f32 {
    if translations.is_empty() {
        return 0.0;
    }
    let sum: f64 = translations
        .iter()
        .map(|t| (t[0] * t[0] + t[1] * t[1] + t[2] * t[2]).sqrt())
        .sum();
    (sum / translations.len() as f64) as f32
}

/// Appends a copy of Gaussian `i` (rotation, opacity, colour, SH, tag) at
/// `mean` with `log_scales`: a clone or a split child.
fn push_copy(
    model: &mut GaussianModel,
    tags: &mut Vec<u32>,
    i: usize,
    mean: [f32; 3],
    log_scales: [f32; 3],
) {
    let k = model.sh_rest_len();
    model.means.push(mean);
    model.rotations.push(model.rotations[i]);
    model.log_scales.push(log_scales);
    model.opacity_logits.push(model.opacity_logits[i]);
    model.colors.push(model.colors[i]);
    let rest: Vec<f32> = model.sh_rest[i * k..(i + 1) * k].to_vec();
    model.sh_rest.extend(rest);
    tags.push(tags[i]);
}

/// Keeps the Gaussians where `keep` is true, with their Adam moments and
/// their entries of `tags` (tags beyond the model are dropped).
pub fn retain_tagged(
    model: &mut GaussianModel,
    adam: &mut Adam,
    tags: &mut Vec<u32>,
    keep: &[bool],
) {
    adam.retain(keep, model.sh_rest_len());
    model.retain(keep);
    let mut it = keep.iter();
    tags.retain(|_| it.next().copied().unwrap_or(false));
}

/// Caps every opacity at `max` (3DGS: 0.01) and zeroes the opacity moments.
pub fn reset_opacity(model: &mut GaussianModel, adam: &mut Adam, max: f32) {
    let cap = logit(max);
    for l in &mut model.opacity_logits {
        if sigmoid(*l) > max {
            *l = cap;
        }
    }
    adam.reset_opacity_moments();
}
