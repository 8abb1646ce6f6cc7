//! Step 9's mask-based pruning: a Gaussian whose centre projects onto the
//! background of several keyframes is not the object.

use gsgtrack_lie::Action;
use gsgtrack_structure::point_f64;

use crate::frame::Surround;
use crate::keyframes::KeyframeStore;
use crate::map::GaussianMap;
use crate::occlusion::{OcclusionConfig, PixelClass, classify, classify_masks, dilate};

/// When mask-based pruning removes a Gaussian.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PruneRule {
    /// On the background of at least this many keyframes (0: no pruning).
    pub need: usize,
    /// Background means outside the mask dilated by this many pixels.
    pub margin_px: usize,
    /// And on the background of more than half of the keyframes whose crop
    /// it falls in.
    pub majority: bool,
    /// Also remove Gaussians seen by at least `need` keyframes that fall on
    /// none of their (dilated) masks.
    pub unsupported: bool,
    /// Beyond a crop is background unless the crop-border pixel nearest to
    /// the projection is unknown; otherwise beyond a crop is background
    /// only when no unknown pixel reaches the crop's border.
    pub beyond_crop_by_border: bool,
    /// With `majority`, the keyframes that judge it are only those where
    /// it falls on background or on the (dilated) mask: one that sees it
    /// on an unknown pixel (under the hand) says nothing about it either
    /// way. Without, every keyframe whose crop it falls in counts, so a
    /// Gaussian that hides behind the hand in most views is never removed.
    pub majority_of_judged: bool,
}

/// Removes the Gaussians (those tagged `tag`, or all with `None`) whose
/// centre projects onto the background of at least `rule.need` stored
/// keyframes: outside the mask dilated by `rule.margin_px` and, under the
/// occlusion rule, not on an unknown pixel (where an occluder may hide
/// it), and (with `rule.majority`) onto the background of more than half
/// of the keyframes whose crop it falls in (with `rule.majority_of_judged`,
/// of those where it falls on background or near the mask). Beyond a crop counts as
/// background when no unknown region (an occluder, under which the object
/// may go on) reaches the crop's border, or with
/// `rule.beyond_crop_by_border` unless the border pixel nearest to the
/// projection is unknown; a keyframe that holds a [`crate::Surround`]
/// (under the occlusion rule) classifies projections beyond its crop but
/// inside the surround by the surround's masks instead, as inside the
/// crop (margin and dilation in the surround's coarser pixels, rounded
/// up). With `rule.unsupported`, Gaussians seen by
/// `rule.need` keyframes and on none of their masks go too. Nothing
/// happens with fewer keyframes than `rule.need`.
pub fn prune_outside_masks(
    map: &mut GaussianMap,
    keyframes: &KeyframeStore,
    tag: Option<u32>,
    rule: &PruneRule,
    occlusion: &OcclusionConfig,
) {
    let need = rule.need;
    if need == 0 || keyframes.len() < need || tag.is_some_and(|t| !map.tags().contains(&t)) {
        return;
    }
    // Per keyframe: background pixels, and which crop-border pixels may
    // continue beyond the crop as object (the crop holds the whole visible
    // mask with a margin, so beyond it is not the object unless an unknown
    // region reaching the border, an occluder, goes on there).
    // The dilated mask is also where a Gaussian has support.
    type Classified<'a> = (
        Vec<bool>,
        Vec<bool>,
        Vec<bool>,
        Option<(&'a Surround, Vec<bool>, Vec<bool>)>,
    );
    let background: Vec<Classified<'_>> = keyframes
        .as_slice()
        .iter()
        .map(|k| {
            let (w, h) = (k.view.width(), k.view.height());
            let near = dilate(&k.view.mask, w, h, rule.margin_px);
            let classes = occlusion.enabled.then(|| classify(&k.view, occlusion));
            let bg: Vec<bool> = (0..k.view.pixels())
                .map(|i| {
                    !near[i]
                        && classes
                            .as_ref()
                            .is_none_or(|c| c[i] == PixelClass::Background)
                })
                .collect();
            // Which border pixels may go on beyond the crop as object:
            // without the rule all of them; with `beyond_crop_by_border`
            // the unknown ones; else all when any unknown pixel reaches
            // the border, none otherwise.
            let open: Vec<bool> = match &classes {
                None => vec![true; k.view.pixels()],
                Some(c) if rule.beyond_crop_by_border => {
                    c.iter().map(|&x| x != PixelClass::Background).collect()
                }
                Some(c) => {
                    let touches = (0..k.view.pixels()).any(|i| {
                        let (x, y) = (i % w, i / w);
                        let border = x == 0 || y == 0 || x + 1 == w || y + 1 == h;
                        border && c[i] != PixelClass::Background
                    });
                    vec![touches; k.view.pixels()]
                }
            };
            // The surround's background, the mask's margin and the unknown
            // region's dilation in its coarser pixels (rounded up).
            let surround = k.surround.as_ref().filter(|_| occlusion.enabled).map(|s| {
                let factor = (k.view.crop.scale / s.crop.scale).max(1.0);
                let coarse = |px: usize| (px as f64 / factor).ceil() as usize;
                let (sw, sh) = (s.crop.width, s.crop.height);
                let near = dilate(&s.mask, sw, sh, coarse(rule.margin_px));
                let classes = classify_masks(
                    &s.mask,
                    s.occluder.as_deref(),
                    (sw, sh),
                    occlusion,
                    coarse(occlusion.dilate_px),
                );
                let bg: Vec<bool> = near
                    .iter()
                    .zip(&classes)
                    .map(|(&n, &c)| !n && c == PixelClass::Background)
                    .collect();
                (s, bg, near)
            });
            (bg, open, near, surround)
        })
        .collect();
    let mut keep = vec![true; map.len()];
    for (g, kp) in keep.iter_mut().enumerate() {
        if tag.is_some_and(|t| map.tags().get(g) != Some(&t)) {
            continue;
        }
        let p = point_f64(&map.model().means[g]);
        // Keyframes with it on background, whose crop it falls in, with it
        // near the mask, and with it on background or near the mask.
        let (mut outside, mut seen, mut on_object, mut judged) = (0usize, 0usize, 0usize, 0usize);
        for (k, (bg, open, obj, surround)) in keyframes.as_slice().iter().zip(&background) {
            let q = k.cam_from_obj.act(&p);
            let Some(uv) = k.view.intrinsics.project(&q) else {
                continue;
            };
            let (w, h) = (k.view.width() as isize, k.view.height() as isize);
            let (x, y) = (uv.x.floor() as isize, uv.y.floor() as isize);
            // In the surround: (on background, near the mask).
            let in_surround = || {
                let (s, sbg, snear) = surround.as_ref()?;
                let j = s.crop.pixel_from(&k.view.crop, uv.x, uv.y)?;
                Some((sbg[j], snear[j]))
            };
            if x < 0 || y < 0 || x >= w || y >= h {
                // Beyond the crop, inside the surround: as in the crop.
                if let Some((b, near)) = (q.z > 0.0).then(in_surround).flatten() {
                    seen += 1;
                    outside += usize::from(b);
                    judged += usize::from(b || near);
                    continue;
                }
                // Beyond the crop: background unless the border pixel
                // nearest to it is unknown (an occluder leaving the crop).
                let (bx, by) = (x.clamp(0, w - 1), y.clamp(0, h - 1));
                let beyond = usize::from(q.z > 0.0 && !open[(by * w + bx) as usize]);
                (outside, seen, judged) = (outside + beyond, seen + beyond, judged + beyond);
                continue;
            }
            seen += 1;
            let i = (y * w + x) as usize;
            if bg[i] {
                outside += 1;
            }
            if obj[i] {
                on_object += 1;
            }
            judged += usize::from(bg[i] || obj[i]);
        }
        // Never on the object in any keyframe that sees it: nothing
        // supports it (a Gaussian grown into an occluder's volume, which
        // every view sees as unknown).
        if rule.unsupported && seen >= need && on_object == 0 {
            *kp = false;
            continue;
        }
        // On the background of `need` keyframes and of most of those that
        // see it: one view's pose error alone does not remove the object's
        // edge.
        let voters = if rule.majority_of_judged {
            judged
        } else {
            seen
        };
        if outside >= need && (!rule.majority || 2 * outside > voters) {
            *kp = false;
        }
    }
    if keep.iter().any(|k| !k) {
        map.retain(&keep);
    }
}
