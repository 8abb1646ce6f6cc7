//! The final refinement (`mapping.final_iterations`): after the last
//! frame, every stored keyframe takes its turn, so the model ends fitted
//! to all of them and not mostly to the last; the poses do not move
//! unless `mapping.final_refine_poses` refines them with it.

#![allow(clippy::unwrap_used)] // test code: a panic is the failure report

mod common;

use gsgtrack_lie::SE3;
use gsgtrack_splat::CpuRenderer;
use gsgtrack_track::Tracker;

/// Mean PSNR of the model over the stored keyframes' visible masks, at
/// their stored poses.
fn keyframes_psnr(tracker: &Tracker<CpuRenderer>) -> f64 {
    let kfs = tracker.keyframes().as_slice();
    let mut r = CpuRenderer::new();
    kfs.iter()
        .map(|k| {
            let out = tracker
                .map()
                .render(&mut r, &k.view, &k.cam_from_obj)
                .unwrap();
            gsgtrack_eval::metrics::psnr(&out.rgb, &k.view.rgb, 3, Some(&k.view.mask)).unwrap()
        })
        .sum::<f64>()
        / kfs.len() as f64
}

/// Every frame's reported pose, then every stored keyframe's.
fn all_poses(t: &Tracker<CpuRenderer>) -> (Vec<SE3<f64>>, Vec<SE3<f64>>) {
    (
        t.results().iter().map(|r| r.cam_from_obj).collect(),
        t.keyframes()
            .as_slice()
            .iter()
            .map(|k| k.cam_from_obj)
            .collect(),
    )
}

fn tracker(final_iterations: usize) -> Tracker<CpuRenderer> {
    tracker_with(final_iterations, 1.0)
}

/// [`tracker`] whose final refinement lowers the means' learning rate to
/// `fraction` of `mapping.lr_means`.
fn tracker_with(final_iterations: usize, fraction: f32) -> Tracker<CpuRenderer> {
    tracker_posed(final_iterations, fraction, false)
}

/// [`tracker_with`], the final refinement also refining the keyframes'
/// poses when `refine_poses`.
fn tracker_posed(
    final_iterations: usize,
    fraction: f32,
    refine_poses: bool,
) -> Tracker<CpuRenderer> {
    let mut cfg = common::small_config();
    cfg.keyframe.max_interval = 1;
    cfg.mapping.final_iterations = final_iterations;
    cfg.mapping.final_lr_means_fraction = fraction;
    cfg.mapping.final_refine_poses = refine_poses;
    let (frames, prior) = common::mustard(10, 2, true, &cfg);
    let mut t = Tracker::new(cfg, Box::new(prior), CpuRenderer::new()).unwrap();
    for f in &frames {
        t.step(f).unwrap();
    }
    t
}

#[test]
fn the_final_refinement_fits_every_keyframe_better_and_moves_no_pose() {
    let mut t = tracker(300);
    let poses = all_poses(&t);
    let before = keyframes_psnr(&t);
    let n_before = t.map().len();
    let loss = t.refine_final().unwrap();
    let after = keyframes_psnr(&t);
    eprintln!(
        "{} keyframes: {before:.2} dB -> {after:.2} dB, {n_before} -> {} Gaussians",
        t.keyframes().len(),
        t.map().len()
    );
    assert!(loss.is_some_and(|l| l.is_finite() && l > 0.0), "{loss:?}");
    assert!(t.keyframes().len() >= 5);
    // No new Gaussians (opacity pruning may remove some).
    assert!(t.map().len() <= n_before);
    assert!(after > before + 0.5, "{before:.2} dB -> {after:.2} dB");
    assert_eq!(poses, all_poses(&t));
}

#[test]
fn the_final_refinement_raises_the_sh_degree_and_leaves_the_online_model_alone() {
    let run = |final_degree: usize| {
        let mut cfg = common::small_config();
        cfg.keyframe.max_interval = 1;
        cfg.mapping.final_iterations = 300;
        cfg.mapping.sh_degree = 1;
        cfg.mapping.final_sh_degree = final_degree;
        let (frames, prior) = common::mustard(10, 2, true, &cfg);
        let mut t = Tracker::new(cfg, Box::new(prior), CpuRenderer::new()).unwrap();
        for f in &frames {
            t.step(f).unwrap();
        }
        let online = t.model().clone();
        t.refine_final().unwrap();
        (online, t)
    };
    let (online1, t1) = run(1);
    let (online3, t3) = run(3);
    // Online the degree is `sh_degree`'s whatever the final one.
    assert_eq!(online1, online3);
    assert_eq!(online1.sh_degree, 1);
    assert_eq!(t1.model().sh_degree, 1);
    assert_eq!(t3.model().sh_degree, 3);
    assert_eq!(t3.model().sh_rest.len(), t3.model().len() * 45);
    let (a, b) = (keyframes_psnr(&t1), keyframes_psnr(&t3));
    eprintln!("keyframes after the final refinement: degree 1 {a:.2} dB, degree 3 {b:.2} dB");
    // Measured 28.18 and 28.42 dB (on the 100-frame benchmark the final
    // model gains about 0.5 dB, docs/RESULTS.md "SH degree 3").
    assert!(b > a, "degree 1 {a:.2} dB, degree 3 {b:.2} dB");
}

#[test]
fn no_final_iterations_leave_the_model_as_it_is() {
    let mut t = tracker(0);
    let model = t.model().clone();
    assert_eq!(t.refine_final().unwrap(), None);
    assert_eq!(t.model(), &model);
}

#[test]
fn a_falling_means_rate_acts_in_the_final_refinement_only_and_is_restored_after_it() {
    let mut constant = tracker_with(300, 1.0);
    let mut falling = tracker_with(300, 0.01);
    // The fraction only acts in the final refinement.
    assert_eq!(constant.model(), falling.model());
    constant.refine_final().unwrap();
    falling.refine_final().unwrap();
    assert_ne!(constant.model(), falling.model());
    let (a, b) = (keyframes_psnr(&constant), keyframes_psnr(&falling));
    eprintln!("constant rate {a:.2} dB, falling to 1% {b:.2} dB");
    // On this small model it fits the keyframes about as well (27.5 and
    // 27.3 dB); on the 60-frame can with true poses and the perfect prior
    // it gained 1.5 dB (docs/RESULTS.md "What limits the model").
    assert!(
        (b - a).abs() < 1.0,
        "constant rate {a:.2} dB, falling {b:.2} dB"
    );
    assert_eq!(
        falling.map().adam().lr.means,
        common::small_config().mapping.lr_means
    );
}

#[test]
fn refined_final_poses_are_reported_fit_the_model_better_and_keep_the_gauge() {
    let mut fixed = tracker_posed(300, 1.0, false);
    let mut free = tracker_posed(300, 1.0, true);
    // The switch acts in the final refinement only.
    assert_eq!(all_poses(&fixed), all_poses(&free));
    // The poses `step` returned (the frames between keyframes have taken
    // their keyframe's correction since: `keyframe.carry_back_correction`).
    let online: Vec<SE3<f64>> = free
        .results()
        .iter()
        .map(|r| r.online_cam_from_obj.unwrap_or(r.cam_from_obj))
        .collect();
    fixed.refine_final().unwrap();
    free.refine_final().unwrap();
    let (reported, stored) = all_poses(&free);
    let first = free.keyframes().as_slice()[0].view.frame;
    assert_eq!(reported[first], online[first], "the gauge moved");
    // Every keyframe reports its refined pose; the rest moved with them and
    // keep the online pose beside it.
    for (k, p) in free.keyframes().as_slice().iter().zip(&stored) {
        assert_eq!(reported[k.view.frame], *p, "keyframe {}", k.view.frame);
    }
    let moved = free
        .results()
        .iter()
        .filter(|r| r.online_cam_from_obj.is_some())
        .count();
    assert!(moved >= free.results().len() - 1, "{moved} moved");
    for (r, o) in free.results().iter().zip(&online) {
        assert_eq!(r.online_cam_from_obj.unwrap_or(r.cam_from_obj), *o);
    }
    let (a, b) = (keyframes_psnr(&fixed), keyframes_psnr(&free));
    eprintln!("poses fixed {a:.2} dB, refined {b:.2} dB");
    assert!(b > a + 0.2, "poses fixed {a:.2} dB, refined {b:.2} dB");
}

/// `keyframe.carry_back_correction` moves only the reported poses of the
/// frames between keyframes: tracking, the keyframes and the model are the
/// same with it off, and each moved frame keeps the pose `step` returned
/// beside the new one.
#[test]
fn carrying_a_keyframes_correction_back_moves_only_the_frames_between() {
    let run = |carry: bool| {
        let mut cfg = common::small_config();
        cfg.keyframe.max_interval = 3;
        cfg.keyframe.carry_back_correction = carry;
        cfg.mapping.final_iterations = 0;
        let (frames, prior) = common::mustard(8, 2, true, &cfg);
        let mut t = Tracker::new(cfg, Box::new(prior), CpuRenderer::new()).unwrap();
        let stepped: Vec<SE3<f64>> = frames
            .iter()
            .map(|f| t.step(f).unwrap().cam_from_obj)
            .collect();
        (t, stepped)
    };
    let (off, off_stepped) = run(false);
    let (on, on_stepped) = run(true);
    assert_eq!(on_stepped, off_stepped, "tracking changed");
    assert_eq!(all_poses(&on).1, all_poses(&off).1, "keyframes changed");
    assert_eq!(on.map().model().means, off.map().model().means);
    let mut moved = 0;
    for (r, stepped) in on.results().iter().zip(&on_stepped) {
        assert_eq!(r.online_cam_from_obj.unwrap_or(r.cam_from_obj), *stepped);
        if r.keyframe {
            assert_eq!(r.cam_from_obj, *stepped, "keyframe {}", r.frame);
        } else if r.cam_from_obj != *stepped {
            moved += 1;
        }
    }
    // Frames 1, 2, 4 and 5 lie between keyframes 0, 3 and 6; 7 follows
    // the last one.
    let keyframes: Vec<usize> = on
        .results()
        .iter()
        .filter(|r| r.keyframe)
        .map(|r| r.frame)
        .collect();
    assert_eq!(keyframes, [0, 3, 6]);
    assert_eq!(moved, 4);
    assert!(
        off.results()
            .iter()
            .all(|r| r.online_cam_from_obj.is_none())
    );
}
