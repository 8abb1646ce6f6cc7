//! Perspective-n-point: a minimal P3P solver (Grunert's formulation), a
//! seeded adaptive RANSAC around it, and Levenberg-Marquardt refinement of
//! the reprojection error on the inliers.
//!
//! Pixels are continuous coordinates (pixel centres at +0.5), as the rest
//! of the project; see [`Pinhole`].

use crate::Pinhole;
use gsgtrack_lie::rng::Rng;
use gsgtrack_lie::{Action, LieGroup, SE3};
use nalgebra::{Matrix6, Vector2, Vector3, Vector6};
use serde::{Deserialize, Serialize};

use crate::GeomError;

/// Parameters of [`pnp_ransac`] (defaults as OpenCV's `solvePnPRansac`
/// call in the oracles: 8 px, confidence 0.999, at most 2000 iterations).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PnpParams {
    /// A match is an inlier if it reprojects within this many pixels.
    pub reprojection_threshold_px: f64,
    /// Wanted probability that at least one sample was outlier-free: the
    /// iteration count adapts to the inlier ratio found so far.
    pub confidence: f64,
    /// Iteration cap.
    pub max_iterations: usize,
    /// Seed of the sampler (same inputs and seed, same result).
    pub seed: u64,
    /// Refine on the inliers (LM on the reprojection error, re-selecting
    /// the inliers once).
    pub refine: bool,
}

impl Default for PnpParams {
    fn default() -> Self {
        Self {
            reprojection_threshold_px: 8.0,
            confidence: 0.999,
            max_iterations: 2000,
            seed: 0,
            refine: true,
        }
    }
}

/// The outcome of [`pnp_ransac`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PnpResult {
    /// The estimated pose.
    pub cam_from_obj: SE3<f64>,
    /// Inlier flag per match (after refinement).
    pub inliers: Vec<bool>,
    /// Number of inliers.
    pub num_inliers: usize,
    /// RANSAC iterations run.
    pub iterations: usize,
    /// RMS reprojection error of the inliers, pixels.
    pub rms_px: f64,
}

/// Real roots of `c[0] + c[1] x + ... + c[n] x^n` (eigenvalues of the
/// companion matrix, then polished by Newton steps).
fn real_roots(c: &[f64]) -> Vec<f64> {
    let mut c = c.to_vec();
    while c.len() > 1
        && c.last()
            .is_some_and(|&l| l.abs() < 1e-14 * c.iter().fold(0.0f64, |m, v| m.max(v.abs())))
    {
        c.pop();
    }
    let n = c.len() - 1;
    if n == 0 {
        return Vec::new();
    }
    let lead = c[n];
    let mut m = nalgebra::DMatrix::<f64>::zeros(n, n);
    for i in 0..n {
        m[(0, i)] = -c[n - 1 - i] / lead;
        if i + 1 < n {
            m[(i + 1, i)] = 1.0;
        }
    }
    let eval = |x: f64| c.iter().rev().fold(0.0, |acc, &k| acc * x + k);
    let deriv = |x: f64| (1..=n).rev().fold(0.0, |acc, k| acc * x + k as f64 * c[k]);
    m.complex_eigenvalues()
        .iter()
        .filter(|z| z.im.abs() <= 1e-6 * (1.0 + z.re.abs()))
        .map(|z| {
            let mut x = z.re;
            for _ in 0..3 {
                let d = deriv(x);
                if d.abs() > 1e-300 {
                    x -= eval(x) / d;
                }
            }
            x
        })
        .filter(|x| x.is_finite())
        .collect()
}

fn poly_mul(a: &[f64], b: &[f64]) -> Vec<f64> {
    let mut out = vec![0.0; a.len() + b.len() - 1];
    for (i, x) in a.iter().enumerate() {
        for (j, y) in b.iter().enumerate() {
            out[i + j] += x * y;
        }
    }
    out
}

fn poly_add(a: &[f64], b: &[f64], sb: f64) -> Vec<f64> {
    let mut out = vec![0.0; a.len().max(b.len())];
    for (i, x) in a.iter().enumerate() {
        out[i] += x;
    }
    for (i, y) in b.iter().enumerate() {
        out[i] += sb * y;
    }
    out
}

/// P3P: the poses (up to four) under which the object points `points`
/// are seen along the unit bearings `bearings` (camera frame).
///
/// Grunert's formulation: with distances `s_i` along the bearings and
/// `s2 = u s1`, `s3 = v s1`, the law of cosines on the three triangles
/// gives two quadratics in `u`; eliminating `u` leaves a quartic in `v`,
/// whose coefficients are formed here by polynomial arithmetic rather
/// than transcribed. Each root gives the camera-frame points, and the pose
/// is their exact rigid alignment (Umeyama). Degenerate (collinear)
/// configurations give no solution.
pub fn p3p(bearings: &[Vector3<f64>; 3], points: &[Vector3<f64>; 3]) -> Vec<SE3<f64>> {
    let [j1, j2, j3] = bearings;
    let [p1, p2, p3] = points;
    let a2 = (p2 - p3).norm_squared();
    let b2 = (p1 - p3).norm_squared();
    let c2 = (p1 - p2).norm_squared();
    if a2 < 1e-18
        || b2 < 1e-18
        || c2 < 1e-18
        || (p2 - p1).cross(&(p3 - p1)).norm_squared() < 1e-20 * b2 * c2
    {
        return Vec::new();
    }
    let (ca, cb, cg) = (j2.dot(j3), j1.dot(j3), j1.dot(j2));
    // K(v) = 1 + v^2 - 2 v cb; N(v) = b^2 (1 - v^2) + (a^2 - c^2) K(v);
    // D(v) = 2 b^2 (cg - ca v); u = N / D.
    let k = [1.0, -2.0 * cb, 1.0];
    let n = poly_add(&[b2, 0.0, -b2], &k, a2 - c2);
    let d = [2.0 * b2 * cg, -2.0 * b2 * ca];
    // b^2 u^2 - 2 b^2 cg u + b^2 - c^2 K = 0, times D^2.
    let nn = poly_mul(&n, &n);
    let nd = poly_mul(&n, &d);
    let dd = poly_mul(&d, &d);
    let rest = poly_mul(&poly_add(&[b2], &k, -c2), &dd);
    let quartic = poly_add(
        &poly_add(
            &nn.iter().map(|x| x * b2).collect::<Vec<_>>(),
            &nd,
            -2.0 * b2 * cg,
        ),
        &rest,
        1.0,
    );
    let mut out = Vec::new();
    for v in real_roots(&quartic) {
        if v <= 0.0 {
            continue;
        }
        let kv = 1.0 + v * v - 2.0 * v * cb;
        if kv <= 0.0 {
            continue;
        }
        // u from the first quadratic (not N / D, which is 0 / 0 when the two
        // quadratics are proportional); each candidate must satisfy the
        // second one too.
        let (qb, qc) = (-2.0 * cg, 1.0 - c2 / b2 * kv);
        let disc = qb * qb - 4.0 * qc;
        let root = if disc < 0.0 {
            if disc > -1e-9 { 0.0 } else { continue }
        } else {
            disc.sqrt()
        };
        for u in [0.5 * (-qb + root), 0.5 * (-qb - root)] {
            let second = u * u - 2.0 * ca * v * u + v * v - a2 / b2 * kv;
            if u <= 0.0 || second.abs() > 1e-6 * (1.0 + u * u + v * v) {
                continue;
            }
            let s1 = (b2 / kv).sqrt();
            let cam = [j1 * s1, j2 * (u * s1), j3 * (v * s1)];
            if let Ok(pose) = crate::align::umeyama_se3(&points[..], &cam, None) {
                // Reject spurious roots: the pose must reproduce the bearings.
                let ok = points.iter().zip(bearings).all(|(p, j)| {
                    let q = pose.act(p);
                    q.z > 0.0 && q.normalize().dot(j) > 1.0 - 1e-6
                });
                if ok
                    && !out.iter().any(|o: &SE3<f64>| {
                        o.rotation_distance(&pose) < 1e-9
                            && (o.translation() - pose.translation()).norm() < 1e-9
                    })
                {
                    out.push(pose);
                }
            }
        }
    }
    out
}

fn reprojection_sq(k: &Pinhole, pose: &SE3<f64>, p: &Vector3<f64>, uv: &Vector2<f64>) -> f64 {
    match k.project(&pose.act(p)) {
        Some(q) => (q - uv).norm_squared(),
        None => f64::INFINITY,
    }
}

fn validate(
    points: &[Vector3<f64>],
    pixels: &[Vector2<f64>],
    k: &Pinhole,
    params: &PnpParams,
) -> Result<(), GeomError> {
    if points.len() != pixels.len() {
        return Err(GeomError::Invalid(format!(
            "PnP: {} points but {} pixels",
            points.len(),
            pixels.len()
        )));
    }
    if points.len() < 4 {
        return Err(GeomError::Invalid(format!(
            "PnP needs at least 4 matches, got {}",
            points.len()
        )));
    }
    if !points.iter().all(|p| p.iter().all(|x| x.is_finite()))
        || !pixels.iter().all(|p| p.iter().all(|x| x.is_finite()))
    {
        return Err(GeomError::Invalid(
            "PnP: a point or pixel is NaN or infinite".into(),
        ));
    }
    k.validate()?;
    let valid = params.reprojection_threshold_px > 0.0
        && params.confidence > 0.0
        && params.confidence < 1.0
        && params.max_iterations > 0;
    if !valid {
        return Err(GeomError::Invalid(format!(
            "invalid PnP parameters {params:?}"
        )));
    }
    Ok(())
}

/// Robust PnP: RANSAC over P3P samples (a fourth point of each sample
/// must also reproject within the threshold before the model is scored on
/// all matches), the iteration count adapted to the inlier ratio for the
/// requested confidence, then [`refine`] on the inliers.
pub fn pnp_ransac(
    points: &[Vector3<f64>],
    pixels: &[Vector2<f64>],
    k: &Pinhole,
    params: &PnpParams,
) -> Result<PnpResult, GeomError> {
    validate(points, pixels, k, params)?;
    let n = points.len();
    let thr2 = params.reprojection_threshold_px.powi(2);
    let bearings: Vec<Vector3<f64>> = pixels.iter().map(|p| k.bearing(p.x, p.y)).collect();
    let mut rng = Rng::new(params.seed);
    let mut best: Option<(usize, f64, SE3<f64>)> = None;
    let mut needed = params.max_iterations;
    let mut it = 0;
    while it < needed.min(params.max_iterations) {
        it += 1;
        let mut idx = [0usize; 4];
        for s in 0..4 {
            loop {
                let c = rng.below(n);
                if !idx[..s].contains(&c) {
                    idx[s] = c;
                    break;
                }
            }
        }
        let b = [bearings[idx[0]], bearings[idx[1]], bearings[idx[2]]];
        let p = [points[idx[0]], points[idx[1]], points[idx[2]]];
        for pose in p3p(&b, &p) {
            if reprojection_sq(k, &pose, &points[idx[3]], &pixels[idx[3]]) > thr2 {
                continue;
            }
            let (mut count, mut cost) = (0usize, 0.0);
            for (pt, uv) in points.iter().zip(pixels) {
                let e = reprojection_sq(k, &pose, pt, uv);
                if e <= thr2 {
                    count += 1;
                    cost += e;
                }
            }
            if best
                .as_ref()
                .is_none_or(|&(c, s, _)| count > c || (count == c && cost < s))
            {
                best = Some((count, cost, pose));
                let w = count as f64 / n as f64;
                let miss = 1.0 - w.powi(4);
                needed = if miss <= f64::EPSILON {
                    it
                } else {
                    let r = ((1.0 - params.confidence).ln() / miss.ln()).ceil();
                    if r.is_finite() {
                        (r as usize).max(it)
                    } else {
                        params.max_iterations
                    }
                };
            }
        }
    }
    let (_, _, mut pose) = best.ok_or_else(|| {
        GeomError::NoSolution(format!("PnP-RANSAC found no pose in {it} iterations"))
    })?;
    let inliers_of = |pose: &SE3<f64>| -> Vec<bool> {
        points
            .iter()
            .zip(pixels)
            .map(|(p, uv)| reprojection_sq(k, pose, p, uv) <= thr2)
            .collect()
    };
    let mut inliers = inliers_of(&pose);
    if params.refine {
        for _ in 0..2 {
            pose = refine(points, pixels, &inliers, k, &pose, 20);
            inliers = inliers_of(&pose);
        }
    }
    let (mut se, mut m) = (0.0, 0usize);
    for (i, &ok) in inliers.iter().enumerate() {
        if ok {
            se += reprojection_sq(k, &pose, &points[i], &pixels[i]);
            m += 1;
        }
    }
    if m < 4 {
        return Err(GeomError::NoSolution(format!(
            "PnP-RANSAC: only {m} inliers"
        )));
    }
    Ok(PnpResult {
        cam_from_obj: pose,
        inliers,
        num_inliers: m,
        iterations: it,
        rms_px: (se / m as f64).sqrt(),
    })
}

/// Levenberg-Marquardt on the squared reprojection error of the matches
/// flagged in `use_match`, starting at `pose`; updates are left
/// perturbations `T <- exp(xi) T`. At most `iterations` steps.
pub fn refine(
    points: &[Vector3<f64>],
    pixels: &[Vector2<f64>],
    use_match: &[bool],
    k: &Pinhole,
    pose: &SE3<f64>,
    iterations: usize,
) -> SE3<f64> {
    let cost = |t: &SE3<f64>| -> f64 {
        points
            .iter()
            .zip(pixels)
            .zip(use_match)
            .filter(|(_, u)| **u)
            .map(|((p, uv), _)| reprojection_sq(k, t, p, uv))
            .sum()
    };
    let mut t = *pose;
    let mut c = cost(&t);
    let mut lambda = 1e-3;
    for _ in 0..iterations {
        let mut h = Matrix6::<f64>::zeros();
        let mut g = Vector6::<f64>::zeros();
        for ((p, uv), _) in points
            .iter()
            .zip(pixels)
            .zip(use_match)
            .filter(|(_, u)| **u)
        {
            let q = t.act(p);
            let Some(proj) = k.project(&q) else { continue };
            let r = proj - uv;
            // d q / d xi (left): [I, -[q]x].
            let mut dq = nalgebra::Matrix3x6::<f64>::zeros();
            dq.fixed_view_mut::<3, 3>(0, 0)
                .copy_from(&nalgebra::Matrix3::identity());
            dq.fixed_view_mut::<3, 3>(0, 3)
                .copy_from(&(-gsgtrack_lie::skew(&q)));
            let j = k.project_jacobian(&q) * dq;
            h += j.transpose() * j;
            g += j.transpose() * r;
        }
        let mut improved = false;
        for _ in 0..10 {
            let mut a = h;
            for d in 0..6 {
                a[(d, d)] += lambda * h[(d, d)].max(1e-9);
            }
            let Some(step) = a.cholesky().map(|ch| ch.solve(&(-g))) else {
                lambda *= 10.0;
                continue;
            };
            let cand = SE3::exp(&step) * t;
            let cc = cost(&cand);
            if cc < c {
                let small = step.norm() < 1e-12;
                t = cand;
                c = cc;
                lambda = (lambda * 0.1).max(1e-9);
                improved = !small;
                break;
            }
            lambda *= 10.0;
        }
        if !improved {
            break;
        }
    }
    t
}

/// A PnP problem as the oracle fixtures (`tests/fixtures/geometry/pnp_case*.json`)
/// and `gsgtrack bench pnp` store it: object points (metres), their pixels
/// (continuous coordinates), the intrinsic matrix and, when known, the true
/// pose. Other keys of the file are ignored.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PnpCase {
    /// Points in the object frame.
    pub points_obj: Vec<[f64; 3]>,
    /// Their pixels, one per point.
    pub pixels: Vec<[f64; 2]>,
    /// The 3x3 intrinsic matrix, row-major (skew ignored).
    #[serde(rename = "K")]
    pub k: [[f64; 3]; 3],
    /// The true `cam_from_obj` as a 4x4 matrix, row-major.
    #[serde(default)]
    pub cam_from_obj_true: Option<[[f64; 4]; 4]>,
}

impl PnpCase {
    /// The points as vectors.
    pub fn points(&self) -> Vec<Vector3<f64>> {
        self.points_obj.iter().map(|p| Vector3::from(*p)).collect()
    }

    /// The pixels as vectors.
    pub fn pixel_vectors(&self) -> Vec<Vector2<f64>> {
        self.pixels.iter().map(|p| Vector2::from(*p)).collect()
    }

    /// The camera of `K`.
    pub fn camera(&self) -> Pinhole {
        Pinhole::new(self.k[0][0], self.k[1][1], self.k[0][2], self.k[1][2])
    }

    /// The true pose, if the case has one and it is rigid.
    pub fn truth(&self) -> Option<SE3<f64>> {
        let m = self.cam_from_obj_true?;
        let flat: Vec<f64> = m.iter().flatten().copied().collect();
        SE3::from_matrix4(&nalgebra::Matrix4::from_row_slice(&flat)).ok()
    }
}
