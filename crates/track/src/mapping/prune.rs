//! Step 9's mask-based pruning: a Gaussian whose centre projects onto the
//! background of several keyframes is not the object.

use gsgtrack_lie::Action;
use gsgtrack_structure::point_f64;

use crate::frame::Surround;
use crate::keyframes::{Keyframe, KeyframeStore};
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
    /// A keyframe that sees a Gaussian on background farther than this
    /// many pixels from its mask (in the crop's pixels) decides alone: on
    /// such background in `need` keyframes, the Gaussian goes whatever the
    /// majority says (0: off, only the majority decides). A pose error
    /// moves the object's edge by a few pixels, so the edge's Gaussians
    /// land just beyond the mask in some views; a floater in front of the
    /// object lands on the mask from nearby views and far from it from
    /// views across, and the majority of the nearby views kept it.
    pub far_px: usize,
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
/// up). With `rule.far_px`, `rule.need` keyframes that see a centre on
/// background farther than that from their mask remove it whatever the
/// majority says. With `rule.unsupported`, Gaussians seen by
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
    let background: Vec<Judged<'_>> = keyframes
        .as_slice()
        .iter()
        .map(|k| Judged::of(k, rule, occlusion))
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
        let mut far = 0usize;
        for (k, kj) in keyframes.as_slice().iter().zip(&background) {
            let q = k.cam_from_obj.act(&p);
            let Some(uv) = k.view.intrinsics.project(&q) else {
                continue;
            };
            let (w, h) = (k.view.width() as isize, k.view.height() as isize);
            let (x, y) = (uv.x.floor() as isize, uv.y.floor() as isize);
            // In the surround: (on background, near the mask, far from it).
            let in_surround = || {
                let s = kj.surround.as_ref()?;
                let j = s.surround.crop.pixel_from(&k.view.crop, uv.x, uv.y)?;
                Some((s.bg[j], s.near[j], s.bg[j] && !s.within_far[j]))
            };
            if x < 0 || y < 0 || x >= w || y >= h {
                // Beyond the crop, inside the surround: as in the crop.
                if let Some((b, near, f)) = (q.z > 0.0).then(in_surround).flatten() {
                    seen += 1;
                    outside += usize::from(b);
                    judged += usize::from(b || near);
                    far += usize::from(f);
                    continue;
                }
                // Beyond the crop: background unless the border pixel
                // nearest to it is unknown (an occluder leaving the crop).
                let (bx, by) = (x.clamp(0, w - 1), y.clamp(0, h - 1));
                let beyond = usize::from(q.z > 0.0 && !kj.open[(by * w + bx) as usize]);
                (outside, seen, judged) = (outside + beyond, seen + beyond, judged + beyond);
                // Beyond the crop is at least the crop's margin from the
                // mask: far, when the rule's distance is within it.
                far += beyond * usize::from(rule.far_px > 0 && kj.margin_px >= rule.far_px);
                continue;
            }
            seen += 1;
            let i = (y * w + x) as usize;
            if kj.bg[i] {
                outside += 1;
                far += usize::from(!kj.within_far[i]);
            }
            if kj.near[i] {
                on_object += 1;
            }
            judged += usize::from(kj.bg[i] || kj.near[i]);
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
        let by_far = rule.far_px > 0 && far >= need;
        if outside >= need && (by_far || !rule.majority || 2 * outside > voters) {
            *kp = false;
        }
    }
    if keep.iter().any(|k| !k) {
        map.retain(&keep);
    }
}

/// One keyframe's pixels as mask-based pruning reads them.
struct Judged<'a> {
    /// Background: beyond the mask's margin and not unknown.
    bg: Vec<bool>,
    /// Crop-border pixels beyond which the object may go on.
    open: Vec<bool>,
    /// Within the margin of the mask: where a Gaussian has support.
    near: Vec<bool>,
    /// Within `rule.far_px` of the mask (all true when the rule is off).
    within_far: Vec<bool>,
    /// The fewest pixels between the mask and the crop's border.
    margin_px: usize,
    surround: Option<JudgedSurround<'a>>,
}

/// [`Judged`] over a keyframe's [`Surround`], in its coarser pixels.
struct JudgedSurround<'a> {
    surround: &'a Surround,
    bg: Vec<bool>,
    near: Vec<bool>,
    within_far: Vec<bool>,
}

impl<'a> Judged<'a> {
    /// Classifies keyframe `k`'s crop (and its surround, under the
    /// occlusion rule) for `rule`.
    fn of(k: &'a Keyframe, rule: &PruneRule, occlusion: &OcclusionConfig) -> Self {
        let (w, h) = (k.view.width(), k.view.height());
        let near = dilate(&k.view.mask, w, h, rule.margin_px);
        let within = |m: &[bool], w: usize, h: usize, px: usize| {
            if rule.far_px == 0 {
                vec![true; w * h]
            } else {
                dilate(m, w, h, px)
            }
        };
        let within_far = within(&k.view.mask, w, h, rule.far_px);
        let classes = occlusion.enabled.then(|| classify(&k.view, occlusion));
        let bg: Vec<bool> = (0..k.view.pixels())
            .map(|i| {
                !near[i]
                    && classes
                        .as_ref()
                        .is_none_or(|c| c[i] == PixelClass::Background)
            })
            .collect();
        // Which border pixels may go on beyond the crop as object (the
        // crop holds the whole visible mask with a margin, so beyond it is
        // not the object unless an unknown region reaching the border, an
        // occluder, goes on there): without the rule all of them; with
        // `beyond_crop_by_border` the unknown ones; else all when any
        // unknown pixel reaches the border, none otherwise.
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
        let margin_px = mask_margin(&k.view.mask, w, h);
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
            let within_far = within(&s.mask, sw, sh, coarse(rule.far_px));
            JudgedSurround {
                surround: s,
                bg,
                near,
                within_far,
            }
        });
        Judged {
            bg,
            open,
            near,
            within_far,
            margin_px,
            surround,
        }
    }
}

/// The fewest pixels between a set mask pixel and the image's border
/// (the whole width for an empty mask).
fn mask_margin(mask: &[bool], w: usize, h: usize) -> usize {
    mask.iter()
        .enumerate()
        .filter(|&(_, &m)| m)
        .map(|(i, _)| {
            let (x, y) = (i % w, i / w);
            x.min(y).min(w - 1 - x).min(h - 1 - y)
        })
        .min()
        .unwrap_or(w.max(h))
}
