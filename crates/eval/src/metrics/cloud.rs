//! Point-cloud distances.

use std::collections::HashMap;

use super::PointTree;

/// Symmetric Chamfer distance: `0.5 mean_a d(a, B) + 0.5 mean_b d(b, A)`
/// with nearest-neighbour distances (scipy cKDTree's). Empty clouds give
/// infinity.
pub fn chamfer(a: &[[f64; 3]], b: &[[f64; 3]]) -> f64 {
    if a.is_empty() || b.is_empty() {
        return f64::INFINITY;
    }
    let (ta, tb) = (PointTree::new(a), PointTree::new(b));
    let d_ab: f64 = a.iter().map(|p| tb.nearest_distance(*p)).sum::<f64>() / a.len() as f64;
    let d_ba: f64 = b.iter().map(|p| ta.nearest_distance(*p)).sum::<f64>() / b.len() as f64;
    0.5 * d_ab + 0.5 * d_ba
}

/// Voxel-grid downsampling: the centroid of the points in each occupied
/// cube of edge `voxel` (the paper's Chamfer uses 5 mm), in order of first
/// occurrence (deterministic).
pub fn voxel_downsample(points: &[[f64; 3]], voxel: f64) -> Vec<[f64; 3]> {
    if !(voxel > 0.0) {
        return points.to_vec();
    }
    let mut index: HashMap<[i64; 3], usize> = HashMap::new();
    let mut sums: Vec<([f64; 3], usize)> = Vec::new();
    for p in points {
        if !p.iter().all(|v| v.is_finite()) {
            continue;
        }
        let key = [
            (p[0] / voxel).floor() as i64,
            (p[1] / voxel).floor() as i64,
            (p[2] / voxel).floor() as i64,
        ];
        let i = *index.entry(key).or_insert_with(|| {
            sums.push(([0.0; 3], 0));
            sums.len() - 1
        });
        for (acc, v) in sums[i].0.iter_mut().zip(p) {
            *acc += v;
        }
        sums[i].1 += 1;
    }
    sums.into_iter()
        .map(|(s, n)| [s[0] / n as f64, s[1] / n as f64, s[2] / n as f64])
        .collect()
}
