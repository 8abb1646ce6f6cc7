//! Entropy-guided Gaussian insertion (step 3, and new surface in step 9).
//!
//! A `K x K x K` voxel grid over the points and the image split into
//! `K x K` blocks: block `ij` receives a share of the budget proportional
//! to the grey-level entropy of its object pixels (plus a floor, ours, so
//! that a uniform region of the object still gets some Gaussians), and its
//! samples are spread over the voxels of its column (at most `K / 2` per
//! voxel), each chosen with probability proportional to its confidence.
//! Every sample may get companions behind it along the negative surface
//! normal, so the model has some thickness.

use gsgtrack_lie::rng::Rng;
use gsgtrack_lie::{Action, LieGroup, SE3};
use gsgtrack_splat::GaussianModel;
use nalgebra::Vector3;

use crate::frame::View;

/// Initial radius of an inserted Gaussian in units of the spacing between
/// samples: above 1 so that neighbours overlap and a slightly different
/// view sees no gaps (ours, tuned on the synthetic presets).
pub const RADIUS_FACTOR: f64 = 1.2;

/// One candidate pixel: its object-frame point, camera-frame normal
/// direction towards the camera, colour, confidence and footprint (the
/// metric size of one crop pixel at its depth).
#[derive(Clone, Copy, Debug)]
pub struct Candidate {
    /// Pixel index in the crop.
    pub pixel: usize,
    /// Point in the object frame.
    pub point: Vector3<f64>,
    /// Unit surface normal in the object frame, facing the camera.
    pub normal: Vector3<f64>,
    /// RGB.
    pub color: [f32; 3],
    /// Confidence (>= 1).
    pub confidence: f32,
    /// Metric size of a crop pixel at this depth.
    pub footprint: f64,
}

/// Grey-level entropy (bits, 16 bins) of `values` in `[0, 1]`.
pub fn entropy(values: &[f32]) -> f64 {
    if values.is_empty() {
        return 0.0;
    }
    let mut hist = [0usize; 16];
    for v in values {
        hist[((v.clamp(0.0, 1.0) * 16.0) as usize).min(15)] += 1;
    }
    let n = values.len() as f64;
    hist.iter()
        .filter(|&&c| c > 0)
        .map(|&c| {
            let p = c as f64 / n;
            -p * p.log2()
        })
        .sum()
}

/// Inserts up to `budget` Gaussians (plus their inward companions) chosen
/// from `candidates` of a `width x height` crop with grey levels `grey`;
/// returns how many were added. `k` is the grid size, `inward` the
/// companions per sample.
#[allow(clippy::too_many_arguments)]
pub fn insert_entropy_guided(
    model: &mut GaussianModel,
    candidates: &[Candidate],
    grey: &[f32],
    width: usize,
    height: usize,
    k: usize,
    budget: usize,
    inward: usize,
    rng: &mut Rng,
) -> usize {
    if candidates.is_empty() || budget == 0 {
        return 0;
    }
    let k = k.max(2);
    let block_of = |pixel: usize| -> usize {
        let (x, y) = (pixel % width, pixel / width);
        ((y * k / height).min(k - 1)) * k + (x * k / width).min(k - 1)
    };
    let (zmin, zmax) = candidates
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), c| {
            (a.min(c.point.z), b.max(c.point.z))
        });
    let zspan = (zmax - zmin).max(1e-9);
    let voxel_of =
        |c: &Candidate| -> usize { (((c.point.z - zmin) / zspan * k as f64) as usize).min(k - 1) };
    let mut blocks: Vec<Vec<usize>> = vec![Vec::new(); k * k];
    for (ci, c) in candidates.iter().enumerate() {
        blocks[block_of(c.pixel)].push(ci);
    }
    // Budget per block, proportional to entropy + a floor.
    let weights: Vec<f64> = blocks
        .iter()
        .map(|b| {
            if b.is_empty() {
                0.0
            } else {
                let g: Vec<f32> = b.iter().map(|&ci| grey[candidates[ci].pixel]).collect();
                (entropy(&g) + 0.5) * (b.len() as f64).sqrt()
            }
        })
        .collect();
    let total: f64 = weights.iter().sum();
    let mut added = 0;
    for (bi, block) in blocks.iter().enumerate() {
        if block.is_empty() || total <= 0.0 {
            continue;
        }
        let share = ((budget as f64 * weights[bi] / total).round() as usize).max(1);
        // Group by voxel; order each voxel by a confidence-weighted random
        // key (weighted sampling without replacement).
        let mut voxels: Vec<Vec<(f64, usize)>> = vec![Vec::new(); k];
        for &ci in block {
            let c = &candidates[ci];
            let key = rng.uniform().max(1e-300).ln() / f64::from(c.confidence.max(1e-3));
            voxels[voxel_of(c)].push((key, ci));
        }
        for v in &mut voxels {
            v.sort_by(|a, b| b.0.total_cmp(&a.0));
            v.truncate((k / 2).max(1));
        }
        let mut taken = 0;
        let mut round = 0;
        while taken < share {
            let mut any = false;
            for v in &voxels {
                if taken >= share {
                    break;
                }
                if let Some(&(_, ci)) = v.get(round) {
                    any = true;
                    taken += 1;
                    let c = &candidates[ci];
                    let pixels_per = (block.len() as f64 / share as f64).max(1.0);
                    let radius = (c.footprint * pixels_per.sqrt() * RADIUS_FACTOR).max(1e-5) as f32;
                    let p = c.point;
                    // The surface point (j = 0), then its companions along
                    // the negative normal.
                    for j in 0..=inward {
                        let q = p - c.normal * (f64::from(radius) * 1.5 * j as f64);
                        model.push(
                            [q.x as f32, q.y as f32, q.z as f32],
                            [1.0, 0.0, 0.0, 0.0],
                            [radius; 3],
                            0.7,
                            c.color,
                        );
                        added += 1;
                    }
                }
            }
            if !any {
                break;
            }
            round += 1;
        }
    }
    added
}

/// Normals of a per-pixel point map (camera frame, `None` where unknown)
/// from central differences, oriented towards the camera (`n . p < 0`);
/// the viewing direction where neighbours are missing.
pub fn normals(points: &[Option<Vector3<f64>>], width: usize, height: usize) -> Vec<Vector3<f64>> {
    (0..width * height)
        .map(|i| {
            let Some(p) = points[i] else {
                return Vector3::z() * -1.0;
            };
            let (x, y) = (i % width, i / width);
            let get = |xx: usize, yy: usize| points[yy * width + xx];
            let dx = match (get((x + 1).min(width - 1), y), get(x.saturating_sub(1), y)) {
                (Some(a), Some(b)) if (x + 1 < width) && x > 0 => Some(a - b),
                _ => None,
            };
            let dy = match (get(x, (y + 1).min(height - 1)), get(x, y.saturating_sub(1))) {
                (Some(a), Some(b)) if (y + 1 < height) && y > 0 => Some(a - b),
                _ => None,
            };
            let n = match (dx, dy) {
                (Some(a), Some(b)) => a.cross(&b),
                _ => -p,
            };
            let n = if n.norm() > 1e-12 {
                n.normalize()
            } else {
                -p.normalize()
            };
            if n.dot(&p) > 0.0 { -n } else { n }
        })
        .collect()
}

/// The pixels whose confidence reaches `min`; with `whole_window`, only
/// those whose every neighbour's does too (the 3 x 3 window inside the
/// image): the confident set eroded by one pixel. A network's flying
/// pixels at a depth edge come with low confidence, but independently per
/// pixel a few of them reach any threshold; none has a whole confident
/// neighbourhood, while a confident surface loses only its outermost
/// pixel. `confidence` is `width x height`, row-major (a shorter one
/// counts as unconfident where it ends); the result has `width x height`
/// entries.
pub fn confident_pixels(
    confidence: &[f32],
    width: usize,
    height: usize,
    min: f32,
    whole_window: bool,
) -> Vec<bool> {
    let ok = |i: usize| confidence.get(i).is_some_and(|&c| c >= min);
    (0..width * height)
        .map(|i| {
            let (x, y) = (i % width, i / width);
            ok(i)
                && (!whole_window
                    || (y.saturating_sub(1)..(y + 2).min(height)).all(|yy| {
                        (x.saturating_sub(1)..(x + 2).min(width)).all(|xx| ok(yy * width + xx))
                    }))
        })
        .collect()
}

/// Insertion candidates from per-pixel camera-frame `points` of `view`
/// seen at `cam_from_obj`: every pixel with a point (and, if given, where
/// `uncovered` is true), moved to the object frame, with its normal, colour,
/// confidence (at least 1) and footprint.
pub fn candidates(
    view: &View,
    cam_from_obj: &SE3<f64>,
    points: &[Option<Vector3<f64>>],
    confidence: &[f32],
    uncovered: Option<&[bool]>,
) -> Vec<Candidate> {
    let (w, h) = (view.width(), view.height());
    let nrm = normals(points, w, h);
    let obj_from_cam = cam_from_obj.inverse();
    let rot = obj_from_cam.rotation().to_matrix();
    (0..w * h)
        .filter(|&i| points[i].is_some() && uncovered.is_none_or(|u| u[i]))
        .filter_map(|i| {
            let p = points[i]?;
            Some(Candidate {
                pixel: i,
                point: obj_from_cam.act(&p),
                normal: rot * nrm[i],
                color: [view.rgb[3 * i], view.rgb[3 * i + 1], view.rgb[3 * i + 2]],
                confidence: confidence[i].max(1.0),
                footprint: p.z / view.intrinsics.fx,
            })
        })
        .collect()
}
