//! The simulated prior's error structure and profiles: the `dust3r`
//! profile's terms move the points off the camera rays and bias PnP, its
//! garbage pairs are wrong on both sides at normal confidence, its
//! confidence follows the error only in part, and `prior.simulated.profile`
//! selects a profile in TOML and `--set`.

#![allow(clippy::unwrap_used)] // test code: a panic is the failure report

mod common;

use gsgtrack_geom::pixel_centre;
use gsgtrack_geom::pnp::{PnpParams, pnp_ransac};
use gsgtrack_lie::{Action, LieGroup, SE3};
use gsgtrack_track::prior::{PairKind, PairPrediction, PairPrior, SimulatedProfile};
use gsgtrack_track::{Frame, TrackerConfig, View};
use nalgebra::Vector3;

const FRAMES: usize = 13;

/// The test sequence's frames, their crops, the prior and the true poses.
type Setup = (Vec<Frame>, Vec<View>, Box<dyn PairPrior>, Vec<SE3<f64>>);

/// The test sequence under `profile`, its crops at 96 x 96 and true poses.
fn setup(profile: SimulatedProfile) -> Setup {
    let mut cfg = TrackerConfig::default();
    cfg.prior.simulated = profile;
    let (frames, prior, poses) = common::mustard_posed(FRAMES, 2, false, &cfg);
    let views = frames
        .iter()
        .map(|f| View::of(f, [96, 96], 0.15).unwrap())
        .collect();
    (frames, views, Box::new(prior), poses)
}

fn point(p: &[f32; 3]) -> Vector3<f64> {
    Vector3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]))
}

/// Mean distance (crop pixels) between the object pixels' centres and
/// their points of view `u` projected with the crop's true intrinsics: 0
/// when every point lies on its pixel's ray.
fn off_ray_px(pred: &PairPrediction, u: &View) -> f64 {
    let mut sum = 0.0;
    let mut n = 0;
    for i in (0..u.pixels()).filter(|&i| u.mask[i]) {
        let q = u.intrinsics.project(&point(&pred.points_u[i])).unwrap();
        sum += (q - pixel_centre(i, u.width())).norm();
        n += 1;
    }
    sum / n as f64
}

/// PnP-RANSAC of `v`'s confident object points (in `u`'s frame) against
/// `v`'s pixels: the relative pose and the inlier share.
fn pnp(pred: &PairPrediction, v: &View) -> (SE3<f64>, f64) {
    let idx: Vec<usize> = (0..v.pixels())
        .filter(|&i| v.mask[i] && pred.confidence_v[i] >= 2.0)
        .collect();
    let obj: Vec<Vector3<f64>> = idx.iter().map(|&i| point(&pred.points_v[i])).collect();
    let pix: Vec<_> = idx.iter().map(|&i| pixel_centre(i, v.width())).collect();
    let params = PnpParams {
        reprojection_threshold_px: 1.0,
        ..PnpParams::default()
    };
    let r = pnp_ransac(&obj, &pix, &v.intrinsics, &params).unwrap();
    (r.cam_from_obj, r.num_inliers as f64 / obj.len() as f64)
}

/// The perfect profile with one change.
fn perfect_with(f: impl FnOnce(&mut SimulatedProfile)) -> SimulatedProfile {
    let mut p = SimulatedProfile::perfect();
    f(&mut p);
    p
}

/// Off-ray distance, relative-rotation error (deg), translation-direction
/// error (deg) and PnP inlier share of pair (0, 6) under `profile`.
fn pair_figures(profile: SimulatedProfile) -> (f64, f64, f64, f64) {
    let (_, views, mut prior, poses) = setup(profile);
    let (u, v) = (&views[0], &views[6]);
    let pred = prior.infer(u, v).unwrap();
    let truth = poses[6] * poses[0].inverse();
    let (est, inliers) = pnp(&pred, v);
    let t = |x: &SE3<f64>| x.translation().normalize();
    (
        off_ray_px(&pred, u),
        est.rotation_distance(&truth).to_degrees(),
        t(&est).dot(&t(&truth)).clamp(-1.0, 1.0).acos().to_degrees(),
        inliers,
    )
}

#[test]
fn the_network_like_terms_move_points_off_their_rays_and_bias_pnp() {
    let perfect = pair_figures(SimulatedProfile::perfect());
    let focal = pair_figures(perfect_with(|p| p.focal_error_sigma = 0.05));
    let warp = pair_figures(perfect_with(|p| p.warp_sigma = 0.01));
    let field = pair_figures(perfect_with(|p| p.depth_field_sigma = 0.04));
    eprintln!("perfect {perfect:?}\nfocal {focal:?}\nwarp {warp:?}\nfield {field:?}");
    // Perfect: on the rays, PnP exact with every match an inlier.
    assert!(perfect.0 < 1e-3, "{perfect:?}");
    assert!(perfect.1 < 0.05 && perfect.2 < 0.5, "{perfect:?}");
    assert!(perfect.3 > 0.99, "{perfect:?}");
    // A depth field stays on the rays (the reference profile's error).
    assert!(field.0 < 1e-3, "{field:?}");
    // A focal error and a lateral warp leave them...
    assert!(focal.0 > 0.2, "{focal:?}");
    assert!(warp.0 > 0.2, "{warp:?}");
    // ...and PnP's pose moves with them (the focal error mostly along
    // the optical axis: the translation's direction), while the warp,
    // not rigid, also costs inliers.
    assert!(focal.2 > 10.0 * perfect.2.max(0.05), "{focal:?}");
    assert!(warp.1 > 10.0 * perfect.1.max(0.01), "{warp:?}");
    assert!(warp.3 < perfect.3 - 0.05, "{warp:?}");
}

#[test]
fn errors_grow_with_the_baseline() {
    let p = perfect_with(|p| {
        p.warp_sigma = 0.005;
        p.baseline_growth_per_10deg = 1.0;
    });
    let (_, views, mut prior, poses) = setup(p);
    // The second view's off-ray distance, measured in its own frame: its
    // points moved back by the true relative pose.
    let off_v = |prior: &mut Box<dyn PairPrior>, j: usize| {
        let pred = prior.infer(&views[0], &views[j]).unwrap();
        let back = poses[j] * poses[0].inverse();
        let v = &views[j];
        let mut sum = 0.0;
        let mut n = 0;
        for i in (0..v.pixels()).filter(|&i| v.mask[i]) {
            let q = v.intrinsics.project(&back.act(&point(&pred.points_v[i])));
            if let Some(q) = q {
                sum += (q - pixel_centre(i, v.width())).norm();
                n += 1;
            }
        }
        (
            sum / n as f64,
            poses[0].rotation_distance(&poses[j]).to_degrees(),
        )
    };
    let (near, near_deg) = off_v(&mut prior, 1);
    let (far, far_deg) = off_v(&mut prior, FRAMES - 1);
    eprintln!("near {near} px at {near_deg} deg, far {far} px at {far_deg} deg");
    assert!(far_deg > 3.0 * near_deg);
    assert!(far > 1.3 * near, "near {near} far {far}");
}

#[test]
fn dust3r_garbage_pairs_are_wrong_on_both_sides_at_normal_confidence() {
    let p = perfect_with(|p| {
        p.garbage_rate = 1.0;
        p.garbage_wrong_pose = true;
    });
    let (frames, views, mut prior, poses) = setup(p);
    let good = {
        let (_, v, mut pr, _) = setup(SimulatedProfile::perfect());
        let pred = pr.infer(&v[0], &v[6]).unwrap();
        mean_object(&pred.confidence_v, &v[6])
    };
    for j in [3, 6, 9] {
        let (u, v) = (&views[0], &views[j]);
        let pred = prior.infer(u, v).unwrap();
        assert_eq!(prior.injected(0, j), Some(PairKind::Garbage));
        // v: placed by a wrong relative pose, 30-150 degrees off.
        let (est, _) = pnp(&pred, v);
        let err = est
            .rotation_distance(&(poses[j] * poses[0].inverse()))
            .to_degrees();
        assert!((25.0..=155.0).contains(&err), "pair (0, {j}): {err} deg");
        // u: its depth bent (relative to the true depth, scale removed).
        let truth = frames[0].depth.as_ref().unwrap();
        let true_z = u
            .crop
            .resample_nearest(truth, frames[0].width, frames[0].height, 0.0);
        let ratios: Vec<f64> = (0..u.pixels())
            .filter(|&i| u.mask[i] && true_z[i] > 0.0)
            .map(|i| f64::from(pred.points_u[i][2]) / f64::from(true_z[i]))
            .collect();
        let mut sorted = ratios.clone();
        sorted.sort_by(f64::total_cmp);
        let med = sorted[sorted.len() / 2];
        let bend = ratios.iter().map(|r| (r / med - 1.0).abs()).sum::<f64>() / ratios.len() as f64;
        assert!(bend > 0.02, "pair (0, {j}): u's depth bent by {bend}");
        // Confident as a good pair is.
        let c = mean_object(&pred.confidence_v, v);
        assert!(
            c > 0.8 * good,
            "pair (0, {j}): confidence {c} vs good {good}"
        );
    }
}

fn mean_object(conf: &[f32], v: &View) -> f64 {
    let on: Vec<f64> = (0..v.pixels())
        .filter(|&i| v.mask[i])
        .map(|i| f64::from(conf[i]))
        .collect();
    on.iter().sum::<f64>() / on.len() as f64
}

/// Spearman rank correlation.
fn spearman(a: &[f64], b: &[f64]) -> f64 {
    let rank = |x: &[f64]| {
        let mut idx: Vec<usize> = (0..x.len()).collect();
        idx.sort_by(|&i, &j| x[i].total_cmp(&x[j]));
        let mut r = vec![0.0; x.len()];
        for (k, &i) in idx.iter().enumerate() {
            r[i] = k as f64;
        }
        r
    };
    let (ra, rb) = (rank(a), rank(b));
    let n = a.len() as f64;
    let m = (n - 1.0) / 2.0;
    let cov: f64 = ra.iter().zip(&rb).map(|(x, y)| (x - m) * (y - m)).sum();
    let var: f64 = ra.iter().map(|x| (x - m) * (x - m)).sum();
    cov / var
}

/// Rank correlation of confidence and |relative depth error| over the
/// object pixels away from the boundary, u's side of pairs (0, j), under
/// `profile` with the global scale fixed at 1 (so the error is known).
fn confidence_error_correlation(profile: SimulatedProfile) -> f64 {
    let (frames, views, mut prior, _) = setup(SimulatedProfile {
        scale_range: [1.0, 1.0],
        ..profile
    });
    let (mut conf, mut err) = (Vec::new(), Vec::new());
    let u = &views[0];
    let truth = frames[0].depth.as_ref().unwrap();
    let true_z = u
        .crop
        .resample_nearest(truth, frames[0].width, frames[0].height, 0.0);
    for j in [2, 4, 6, 8] {
        let pred = prior.infer(u, &views[j]).unwrap();
        for i in (0..u.pixels()).filter(|&i| u.mask[i] && true_z[i] > 0.0) {
            // Boundary pixels (flying, confidence near 1) left out.
            if pred.confidence_u[i] > 1.8 {
                conf.push(f64::from(pred.confidence_u[i]));
                err.push((f64::from(pred.points_u[i][2]) / f64::from(true_z[i]) - 1.0).abs());
            }
        }
    }
    spearman(&conf, &err)
}

#[test]
fn dust3r_confidence_follows_the_error_only_in_part() {
    let coupled = confidence_error_correlation(SimulatedProfile {
        confidence_error_coupling: 1.0,
        ..SimulatedProfile::dust3r()
    });
    let dust3r = confidence_error_correlation(SimulatedProfile::dust3r());
    eprintln!("rank correlation: coupling 1 {coupled}, dust3r {dust3r}");
    // With coupling 1 (the reference profile's rule) the confidence is made
    // from the exact error (and lower on low-texture pixels, whose error is
    // larger); dust3r's 30% from it, 70% from an independent field:
    // correlated, but less (measured -0.77 and -0.55; the band the README
    // states is -0.65 to -0.45).
    assert!(coupled < -0.7, "coupling 1: {coupled}");
    assert!((-0.65..=-0.45).contains(&dust3r), "dust3r {dust3r}");
    assert!(dust3r > coupled + 0.1, "{dust3r} vs {coupled}");
}

#[test]
fn profiles_are_chosen_by_name_in_toml_and_by_set() {
    let from = |text: &str| TrackerConfig::from_toml(text, "test");
    let d = from("[prior.simulated]\nprofile = \"dust3r\"\n").unwrap();
    assert_eq!(d.prior.simulated, SimulatedProfile::dust3r());
    // A value beside the name wins over the profile's.
    let d2 = from("[prior.simulated]\nprofile = \"dust3r\"\ngarbage_rate = 0.2\n").unwrap();
    assert_eq!(d2.prior.simulated.garbage_rate, 0.2);
    assert_eq!(
        d2.prior.simulated.warp_sigma,
        SimulatedProfile::dust3r().warp_sigma
    );
    // Written back as the name and what differs from it, and read back.
    let text = toml::to_string(&d2).unwrap();
    let table: toml::Table = toml::from_str(&text).unwrap();
    let sim = table["prior"]["simulated"].as_table().unwrap();
    let keys: Vec<&str> = sim.keys().map(String::as_str).collect();
    assert_eq!(keys, ["garbage_rate", "profile"]);
    assert_eq!(from(&text).unwrap(), d2);
    let json = serde_json::to_string(&d2).unwrap();
    assert_eq!(serde_json::from_str::<TrackerConfig>(&json).unwrap(), d2);
    // --set: the name switches the profile, keeping values set before it
    // that differ from the old profile; later values go over it.
    let cfg = TrackerConfig::default()
        .with_overrides(&[
            "prior.simulated.profile=hard",
            "prior.simulated.flip_rate=0.01",
        ])
        .unwrap();
    assert_eq!(
        cfg.prior.simulated,
        SimulatedProfile {
            flip_rate: 0.01,
            ..SimulatedProfile::hard()
        }
    );
    // Unknown names and keys are refused by name.
    let e = from("[prior.simulated]\nprofile = \"dustr\"\n")
        .unwrap_err()
        .to_string();
    assert!(e.contains("dustr") && e.contains("dust3r"), "{e}");
    let e = TrackerConfig::default()
        .with_overrides(&["prior.simulated.warp=0.1"])
        .unwrap_err()
        .to_string();
    assert!(e.contains("warp"), "{e}");
    // The hard profile doubles dust3r's failures and noise.
    let (h, d) = (SimulatedProfile::hard(), SimulatedProfile::dust3r());
    assert_eq!(h.garbage_rate, 2.0 * d.garbage_rate);
    assert_eq!(h.warp_sigma, 2.0 * d.warp_sigma);
    assert_eq!(h.focal_error_sigma, 2.0 * d.focal_error_sigma);
}
