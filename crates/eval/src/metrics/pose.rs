//! ADD, ADD-S and the area under their recall curves.

use gsgtrack_lie::{Action, LieGroup, SE3};
use kiddo::{ImmutableKdTree, SquaredEuclidean};
use nalgebra::Vector3;

/// A k-d tree over 3D points for nearest-neighbour queries.
pub struct PointTree {
    tree: ImmutableKdTree<f64, 3>,
}

impl PointTree {
    /// Builds the tree (`points` must not be empty).
    pub fn new(points: &[[f64; 3]]) -> Self {
        Self {
            tree: ImmutableKdTree::new_from_slice(points).unwrap_or_else(|_| {
                ImmutableKdTree::new_from_slice(&[[f64::INFINITY; 3]]).unwrap_or_default()
            }),
        }
    }

    /// Distance from `p` to its nearest point in the tree.
    pub fn nearest_distance(&self, p: [f64; 3]) -> f64 {
        self.tree
            .query(&p)
            .nearest_one::<SquaredEuclidean<f64>>()
            .execute()
            .distance
            .sqrt()
    }
}

fn transform(t: &SE3<f64>, pts: &[Vector3<f64>]) -> Vec<[f64; 3]> {
    pts.iter()
        .map(|p| {
            let q = t.act(p);
            [q.x, q.y, q.z]
        })
        .collect()
}

/// ADD: mean distance between the model points under the true and the
/// estimated pose (metres if the points are).
pub fn add(gt: &SE3<f64>, est: &SE3<f64>, points: &[Vector3<f64>]) -> f64 {
    let (a, b) = (transform(gt, points), transform(est, points));
    let sum: f64 = a
        .iter()
        .zip(&b)
        .map(|(p, q)| {
            ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt()
        })
        .sum();
    sum / points.len().max(1) as f64
}

/// The error of the estimated position of the object point `centre`
/// (object frame) split about the true viewing ray through it: the
/// signed component along the ray (positive: the estimate is too far from
/// the camera) and the length of the component across it, both in the
/// units of the poses. A monocular tracker sees the object's distance only
/// through its image size and texture scale, so the first is usually the
/// larger; the second is what reprojects.
pub fn ray_errors(gt: &SE3<f64>, est: &SE3<f64>, centre: &Vector3<f64>) -> (f64, f64) {
    let (g, e) = (gt.act(centre), est.act(centre));
    let d = e - g;
    let n = g.norm();
    if n == 0.0 {
        return (0.0, d.norm());
    }
    let ray = g / n;
    let along = d.dot(&ray);
    (along, (d - ray * along).norm())
}

/// ADD-S: mean over the true-pose points of the distance to the nearest
/// estimated-pose point (for symmetric objects).
pub fn adds(gt: &SE3<f64>, est: &SE3<f64>, points: &[Vector3<f64>]) -> f64 {
    let (a, b) = (transform(gt, points), transform(est, points));
    let tree = PointTree::new(&b);
    a.iter().map(|p| tree.nearest_distance(*p)).sum::<f64>() / points.len().max(1) as f64
}

/// Area under the accuracy-threshold curve on `[0, max]` in percent, by
/// the VOCap rule of YCB-Video / PoseCNN (BundleSDF's `compute_auc`):
/// the sorted errors below `max` with their cumulative recall, the
/// precision envelope made monotone, integrated stepwise.
pub fn auc_vocap(errors: &[f64], max: f64) -> f64 {
    let n = errors.len();
    if n == 0 {
        return 0.0;
    }
    let mut rec: Vec<f64> = errors.to_vec();
    rec.sort_by(f64::total_cmp);
    let prec: Vec<f64> = (1..=n).map(|i| i as f64 / n as f64).collect();
    let keep: Vec<usize> = (0..n).filter(|&i| rec[i] < max).collect();
    if keep.is_empty() {
        return 0.0;
    }
    let mut mrec = vec![0.0];
    mrec.extend(keep.iter().map(|&i| rec[i]));
    mrec.push(max);
    let mut mpre = vec![0.0];
    mpre.extend(keep.iter().map(|&i| prec[i]));
    mpre.push(prec[keep[keep.len() - 1]]);
    for i in 1..mpre.len() {
        mpre[i] = mpre[i].max(mpre[i - 1]);
    }
    let mut area = 0.0;
    for i in 1..mrec.len() {
        if mrec[i] != mrec[i - 1] {
            area += (mrec[i] - mrec[i - 1]) * mpre[i];
        }
    }
    area / max * 100.0
}

/// Area under the recall curve sampled every `step` on `[0, max]` by the
/// trapezoid rule, in percent (FoundationPose's variant; `step` 0.001 m).
pub fn auc_trapezoid(errors: &[f64], max: f64, step: f64) -> f64 {
    if errors.is_empty() || !(step > 0.0) {
        return 0.0;
    }
    // numpy.arange(0, max + step, step): ceil((stop - start) / step) samples.
    let count = ((max + step) / step).ceil() as usize;
    let xs: Vec<f64> = (0..count).map(|i| i as f64 * step).collect();
    let n = errors.len() as f64;
    let ys: Vec<f64> = xs
        .iter()
        .map(|&x| errors.iter().filter(|&&e| e <= x).count() as f64 / n)
        .collect();
    let mut area = 0.0;
    for i in 1..xs.len() {
        area += (xs[i] - xs[i - 1]) * (ys[i] + ys[i - 1]) / 2.0;
    }
    area / max * 100.0
}

/// BundleSDF's first-frame alignment of an estimated `cam_from_obj`
/// sequence: `est_i <- est_i * est_0^-1 * gt_0`, so that frame 0 agrees
/// (the estimate's object frame is only defined up to that choice).
pub fn align_first_frame(est: &[SE3<f64>], gt: &[SE3<f64>]) -> Vec<SE3<f64>> {
    match (est.first(), gt.first()) {
        (Some(e0), Some(g0)) => {
            let fix = e0.inverse() * *g0;
            est.iter().map(|e| *e * fix).collect()
        }
        _ => est.to_vec(),
    }
}
