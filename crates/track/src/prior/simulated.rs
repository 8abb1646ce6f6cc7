//! A simulated pair prior for synthetic sequences, made from their ground
//! truth with DUSt3R-like errors (`docs/ARCHITECTURE.md`, "Pair priors", reference
//! profile).

use std::collections::BTreeMap;

use gsgtrack_lie::rng::Rng;
use gsgtrack_lie::{Action, LieGroup, SE3, SO3};
use nalgebra::{Matrix3, Vector3};

pub use gsgtrack_prune::PairKind;

use super::{PairPrediction, PairPrior, SimulatedProfile};
use crate::TrackError;
use crate::frame::View;

/// One ground-truth frame.
#[derive(Clone, Debug)]
pub struct GroundTruthFrame {
    /// True pose.
    pub cam_from_obj: SE3<f64>,
    /// True depth of the object (metres, 0 = none), full resolution.
    pub depth: Vec<f32>,
    /// Width.
    pub width: usize,
    /// Height.
    pub height: usize,
}

/// Where the simulated prior reads the ground truth (the CLI reads the
/// sequence folder; tests may hold frames in memory).
pub type GroundTruthSource = Box<dyn FnMut(usize) -> Result<GroundTruthFrame, TrackError> + Send>;

/// The simulated prior (see the module doc and [`SimulatedProfile`]).
pub struct SimulatedPrior {
    source: GroundTruthSource,
    profile: SimulatedProfile,
    seed: u64,
    cache: BTreeMap<usize, GroundTruthFrame>,
    /// Pairs predicted so far and what was injected, for reports.
    pub log: Vec<(usize, usize, PairKind)>,
}

fn mix(seed: u64, u: usize, v: usize) -> u64 {
    let mut r = Rng::new(
        seed ^ (u as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
            ^ (v as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F),
    );
    r.next_u64()
}

fn randn3(rng: &mut Rng) -> Vector3<f64> {
    Vector3::new(rng.normal(), rng.normal(), rng.normal())
}

/// A smooth random field of standard deviation `sigma` over a `w x h`
/// image: normal values on a `(cells + 1)^2` grid, bilinearly interpolated
/// and rescaled to the wanted deviation.
fn smooth_field(rng: &mut Rng, w: usize, h: usize, cells: usize, sigma: f64) -> Vec<f64> {
    let g = cells + 1;
    let grid: Vec<f64> = (0..g * g).map(|_| rng.normal()).collect();
    let mut f: Vec<f64> = (0..w * h)
        .map(|i| {
            let (x, y) = (
                ((i % w) as f64 + 0.5) / w as f64 * cells as f64,
                ((i / w) as f64 + 0.5) / h as f64 * cells as f64,
            );
            let (x0, y0) = (
                (x.floor() as usize).min(cells - 1),
                (y.floor() as usize).min(cells - 1),
            );
            let (ax, ay) = (x - x0 as f64, y - y0 as f64);
            let at = |cx: usize, cy: usize| grid[cy * g + cx];
            (at(x0, y0) * (1.0 - ax) + at(x0 + 1, y0) * ax) * (1.0 - ay)
                + (at(x0, y0 + 1) * (1.0 - ax) + at(x0 + 1, y0 + 1) * ax) * ay
        })
        .collect();
    let n = f.len().max(1) as f64;
    let mean = f.iter().sum::<f64>() / n;
    let sd = (f.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n)
        .sqrt()
        .max(1e-12);
    for v in &mut f {
        *v = (*v - mean) / sd * sigma;
    }
    f
}

/// Distance (crop pixels, 4-neighbour steps) from each mask pixel to the
/// nearest non-mask pixel, capped at `cap`.
fn boundary_distance(mask: &[bool], w: usize, h: usize, cap: usize) -> Vec<usize> {
    let mut d: Vec<usize> = mask.iter().map(|&m| if m { cap } else { 0 }).collect();
    for _ in 0..cap {
        let prev = d.clone();
        for i in 0..w * h {
            if prev[i] == 0 {
                continue;
            }
            let (x, y) = (i % w, i / w);
            let mut m = prev[i];
            if x == 0 || y == 0 || x + 1 == w || y + 1 == h {
                m = m.min(1);
            }
            for j in [i.wrapping_sub(1), i + 1, i.wrapping_sub(w), i + w] {
                if j < w * h && (j % w).abs_diff(x) <= 1 {
                    m = m.min(prev[j] + 1);
                }
            }
            d[i] = m;
        }
    }
    d
}

impl SimulatedPrior {
    /// A prior reading ground truth from `source`; `seed` makes every pair's
    /// draw reproducible (it depends only on the seed and the frame pair).
    pub fn new(
        source: GroundTruthSource,
        profile: SimulatedProfile,
        seed: u64,
    ) -> Result<Self, TrackError> {
        profile
            .validate()
            .map_err(|m| TrackError::Config(format!("prior.simulated.{m}")))?;
        Ok(Self {
            source,
            profile,
            seed,
            cache: BTreeMap::new(),
            log: Vec::new(),
        })
    }

    fn truth(&mut self, frame: usize) -> Result<GroundTruthFrame, TrackError> {
        if let Some(f) = self.cache.get(&frame) {
            return Ok(f.clone());
        }
        let f = (self.source)(frame)?;
        if f.depth.len() != f.width * f.height {
            return Err(TrackError::Prior(format!(
                "ground truth of frame {frame}: depth has {} pixels for {}x{}",
                f.depth.len(),
                f.width,
                f.height
            )));
        }
        if self.cache.len() >= 16
            && let Some(&k) = self.cache.keys().next()
        {
            self.cache.remove(&k);
        }
        self.cache.insert(frame, f.clone());
        Ok(f)
    }
}

/// Per-pixel true depth (crop pixels) of a view.
fn view_depth(view: &View, gt: &GroundTruthFrame) -> Vec<f64> {
    view.crop
        .resample_nearest(&gt.depth, gt.width, gt.height, 0.0)
        .iter()
        .map(|&d| f64::from(d))
        .collect()
}

impl PairPrior for SimulatedPrior {
    fn name(&self) -> String {
        "simulated".into()
    }

    fn injected(&self, u: usize, v: usize) -> Option<PairKind> {
        self.log
            .iter()
            .rev()
            .find(|(a, b, _)| (*a, *b) == (u, v))
            .map(|t| t.2)
    }

    fn infer(&mut self, u: &View, v: &View) -> Result<PairPrediction, TrackError> {
        let p = self.profile.clone();
        let (gu, gv) = (self.truth(u.frame)?, self.truth(v.frame)?);
        let mut rng = Rng::new(mix(self.seed, u.frame, v.frame));
        let scale = (p.scale_range[0].ln()
            + rng.uniform() * (p.scale_range[1].ln() - p.scale_range[0].ln()))
        .exp();
        let kind = if u.frame == v.frame {
            PairKind::Good
        } else {
            let r = rng.uniform();
            if r < p.garbage_rate {
                PairKind::Garbage
            } else if r < p.garbage_rate + p.flip_rate {
                PairKind::Flip
            } else {
                PairKind::Good
            }
        };
        let (du, dv) = (view_depth(u, &gu), view_depth(v, &gv));
        // The object's centre and main axis (object frame), from v's points.
        let obj_pts: Vec<Vector3<f64>> = (0..v.pixels())
            .filter(|&i| v.mask[i] && dv[i] > 0.0)
            .map(|i| {
                let (x, y) = ((i % v.width()) as f64 + 0.5, (i / v.width()) as f64 + 0.5);
                gv.cam_from_obj
                    .inverse()
                    .act(&v.intrinsics.unproject(x, y, dv[i]))
            })
            .collect();
        let centre =
            obj_pts.iter().fold(Vector3::zeros(), |a, p| a + p) / obj_pts.len().max(1) as f64;
        let mut cov = Matrix3::zeros();
        for q in &obj_pts {
            cov += (q - centre) * (q - centre).transpose();
        }
        let axis = cov.symmetric_eigen();
        let main = axis
            .eigenvectors
            .column(axis.eigenvalues.imax())
            .into_owned();
        // Relative pose cam_u_from_cam_v with noise about the object centre.
        let t_uv = gu.cam_from_obj * gv.cam_from_obj.inverse();
        let angle = t_uv.rotation().log().norm();
        let rot_sigma = p.rotation_noise_deg.to_radians() + p.rotation_noise_fraction * angle;
        let dist = gu.cam_from_obj.translation().norm();
        let noise_rot = SO3::exp(&(randn3(&mut rng) * rot_sigma));
        let noise_t = randn3(&mut rng) * (p.translation_noise_fraction * dist);
        // The network's focal error, shared by both views (drawn only when
        // the profile has one, so that the reference profile's draws stay
        // as they were).
        let focal = if p.focal_error_sigma > 0.0 {
            1.0 + p.focal_error_sigma * rng.normal()
        } else {
            1.0
        };
        // A garbage pair as a network fails: a wrong relative pose.
        let wrong_pose = p.garbage_wrong_pose && kind == PairKind::Garbage;
        let noise_rot = if wrong_pose {
            let axis = randn3(&mut rng).normalize();
            let deg = 30.0 + 120.0 * rng.uniform();
            SO3::exp(&(axis * deg.to_radians())) * noise_rot
        } else {
            noise_rot
        };
        // The second view's errors grow with the baseline.
        let growth_v = 1.0 + p.baseline_growth_per_10deg * angle.to_degrees() / 10.0;
        let c_u = gu.cam_from_obj.act(&centre);
        // p_u' = R_n (p_u - c_u) + c_u + t_n.
        let perturb =
            |q: Vector3<f64>| -> Vector3<f64> { noise_rot.act(&(q - c_u)) + c_u + noise_t };
        let flip = SO3::exp(&(main * std::f64::consts::PI));
        let predict = |view: &View,
                       depth: &[f64],
                       gt: &GroundTruthFrame,
                       is_v: bool,
                       rng: &mut Rng|
         -> (Vec<[f32; 3]>, Vec<f32>) {
            let (w, h) = (view.width(), view.height());
            // The correlation length is 1/cells of the original frame's
            // width: the crop spans crop_width / scale original pixels.
            let span = w as f64 / view.crop.scale / gt.width.max(1) as f64;
            let cells = ((p.depth_field_cells as f64 * span).round() as usize).max(1);
            let field = smooth_field(rng, w, h, cells, p.depth_field_sigma);
            let garbage = smooth_field(rng, w, h, 3, 0.25);
            let warp = (p.warp_sigma > 0.0).then(|| {
                let wx = smooth_field(rng, w, h, cells, p.warp_sigma);
                (wx, smooth_field(rng, w, h, cells, p.warp_sigma))
            });
            // The part of the confidence that does not follow the error.
            let decoy = (p.confidence_error_coupling < 1.0)
                .then(|| smooth_field(rng, w, h, cells, p.depth_field_sigma));
            let growth = if is_v { growth_v } else { 1.0 };
            let grey = view.grey();
            // Distances are capped one past the band, so interior pixels
            // never count as boundary.
            let band = boundary_distance(&view.mask, w, h, p.boundary_band_px.ceil() as usize + 1);
            let object: Vec<usize> = (0..w * h)
                .filter(|&i| view.mask[i] && depth[i] > 0.0)
                .collect();
            let mut zs: Vec<f64> = object.iter().map(|&i| depth[i]).collect();
            zs.sort_by(f64::total_cmp);
            let z_med = zs.get(zs.len() / 2).copied().unwrap_or(0.5);
            let z_bg = p.background_depth_factor * z_med;
            let mut pts = Vec::with_capacity(w * h);
            let mut conf = Vec::with_capacity(w * h);
            for i in 0..w * h {
                let (x, y) = ((i % w) as f64 + 0.5, (i / w) as f64 + 0.5);
                let on = view.mask[i] && depth[i] > 0.0;
                let (z, mut c) = if on {
                    let gx = grey[(i / w) * w + (i % w + 1).min(w - 1)]
                        - grey[(i / w) * w + (i % w).saturating_sub(1)];
                    let gy = grey[((i / w + 1).min(h - 1)) * w + i % w]
                        - grey[((i / w).saturating_sub(1)) * w + i % w];
                    let low = f64::from(0.5 * (gx * gx + gy * gy).sqrt()) < p.low_texture_gradient;
                    let factor = if low { p.low_texture_noise_factor } else { 1.0 };
                    let factor = factor * growth;
                    let rel = factor * (field[i] + p.depth_white_sigma * rng.normal());
                    let mut z = depth[i] * (1.0 + rel);
                    let expected = factor * (p.depth_field_sigma + p.depth_white_sigma).max(1e-3);
                    let seen = match &decoy {
                        Some(d) => {
                            let k = p.confidence_error_coupling;
                            k * rel.abs() + (1.0 - k) * (factor * d[i]).abs()
                        }
                        None => rel.abs(),
                    };
                    let mut c = p.confidence_good.ln() - 0.8 * seen / expected + 0.3 * rng.normal()
                        - if low { 1.0 } else { 0.0 };
                    let d = band[i] as f64;
                    if d <= p.boundary_band_px {
                        // Flying pixels: blended towards the background.
                        let wgt = 0.5 * (1.0 - (d - 1.0) / p.boundary_band_px).clamp(0.0, 1.0);
                        z = (1.0 - wgt) * z + wgt * z_bg;
                        c = -0.5 + 0.3 * rng.normal();
                    }
                    if kind == PairKind::Garbage && !wrong_pose && is_v {
                        z = z_med * (1.0 + garbage[i]);
                        c = 3f64.ln() + 0.3 * rng.normal();
                    } else if wrong_pose && !is_v {
                        // The reference side bent as well, confidently.
                        z *= 1.0 + 0.4 * garbage[i];
                    }
                    (z, c)
                } else {
                    (
                        z_bg * (1.0 + 0.05 * rng.normal()),
                        -1.5 + 0.3 * rng.normal(),
                    )
                };
                let mut cam = view.intrinsics.unproject(x, y, z.max(1e-3));
                if focal != 1.0 {
                    // Seen through the focal length `focal` times the true.
                    cam.x /= focal;
                    cam.y /= focal;
                }
                if let Some((wx, wy)) = &warp {
                    cam.x += wx[i] * growth * cam.z;
                    cam.y += wy[i] * growth * cam.z;
                }
                let q = if is_v {
                    let mut o = gt.cam_from_obj.inverse().act(&cam);
                    if on && kind == PairKind::Flip {
                        o = flip.act(&(o - centre)) + centre;
                        c = c.max(p.confidence_good.ln());
                    }
                    perturb(gu.cam_from_obj.act(&o))
                } else {
                    cam
                };

                let q = q * scale;
                pts.push([q.x as f32, q.y as f32, q.z as f32]);
                conf.push((1.0 + c.clamp(-4.0, 3.5).exp()) as f32);
            }
            (pts, conf)
        };
        let (points_u, confidence_u) = predict(u, &du, &gu, false, &mut rng);
        let (points_v, confidence_v) = if u.frame == v.frame && u == v {
            (points_u.clone(), confidence_u.clone())
        } else {
            predict(v, &dv, &gv, true, &mut rng)
        };
        self.log.push((u.frame, v.frame, kind));
        let out = PairPrediction {
            points_u,
            points_v,
            confidence_u,
            confidence_v,
        };
        Ok(out)
    }
}
