//! The occlusion rule shared by tracking and mapping: which pixels a
//! photometric loss compares, and the target image it compares with.
//!
//! A crop pixel is object (inside the mask), background, or a likely
//! occluder: outside the mask but inside the mask's convex hull, where a
//! hand across the object most likely hides it (see [`hull_gaps`]). Where
//! `ignore_occluded` is on, those gaps carry no photometric loss and no
//! silhouette penalty.

use crate::frame::View;

/// The view's RGB inside its mask, black outside: the target of a render
/// over a black background, so that alpha outside the mask costs too.
pub fn masked_target(view: &View) -> Vec<f32> {
    view.rgb
        .chunks_exact(3)
        .zip(&view.mask)
        .flat_map(|(c, &m)| if m { [c[0], c[1], c[2]] } else { [0.0; 3] })
        .collect()
}

/// Pixels outside the mask but inside its convex hull: where an occluder
/// (a hand across the object) most likely hides the object, rather than
/// background. Convex hull of the mask pixels' corners (monotone chain),
/// tested at pixel centres.
pub fn hull_gaps(mask: &[bool], width: usize, height: usize) -> Vec<bool> {
    let mut pts: Vec<(f64, f64)> = Vec::new();
    for y in 0..height {
        // The row's extreme mask pixels suffice for the hull.
        let row = &mask[y * width..(y + 1) * width];
        if let (Some(x0), Some(x1)) = (row.iter().position(|&m| m), row.iter().rposition(|&m| m)) {
            for x in [x0, x1 + 1] {
                pts.push((x as f64, y as f64));
                pts.push((x as f64, (y + 1) as f64));
            }
        }
    }
    pts.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
    pts.dedup();
    if pts.len() < 3 {
        return vec![false; mask.len()];
    }
    let cross = |o: (f64, f64), a: (f64, f64), b: (f64, f64)| {
        (a.0 - o.0) * (b.1 - o.1) - (a.1 - o.1) * (b.0 - o.0)
    };
    // Andrew's monotone chain: lower hull left to right, upper right to left.
    let mut hull: Vec<(f64, f64)> = Vec::with_capacity(2 * pts.len());
    for pass in 0..2 {
        let start = hull.len();
        let ordered: Vec<(f64, f64)> = if pass == 0 {
            pts.clone()
        } else {
            pts.iter().rev().copied().collect()
        };
        for p in ordered {
            while hull.len() >= start + 2
                && cross(hull[hull.len() - 2], hull[hull.len() - 1], p) <= 0.0
            {
                hull.pop();
            }
            hull.push(p);
        }
        hull.pop();
    }
    let n = hull.len();
    (0..mask.len())
        .map(|i| {
            if mask[i] || n < 3 {
                return false;
            }
            let c = ((i % width) as f64 + 0.5, (i / width) as f64 + 0.5);
            (0..n).all(|k| cross(hull[k], hull[(k + 1) % n], c) >= 0.0)
        })
        .collect()
}

/// Per-pixel weights of the photometric loss: the mask when `in_mask`;
/// otherwise 1 everywhere except 0 in the mask's hull `gaps` when given
/// (see [`hull_gaps`]); `None`: uniform.
pub fn photometric_weights(view: &View, in_mask: bool, gaps: Option<&[bool]>) -> Option<Vec<f32>> {
    if in_mask {
        return Some(view.mask_weights());
    }
    gaps.map(|g| g.iter().map(|&g| if g { 0.0 } else { 1.0 }).collect())
}

/// The hull gaps of `view`'s mask if `ignore_occluded`.
pub(crate) fn gaps_if(view: &View, ignore_occluded: bool) -> Option<Vec<bool>> {
    ignore_occluded.then(|| hull_gaps(&view.mask, view.width(), view.height()))
}
