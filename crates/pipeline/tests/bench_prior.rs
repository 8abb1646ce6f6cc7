//! `gsgtrack bench prior` as a library: the accuracy figures on hand-made
//! errors, the tracker's pairs on a known trajectory, and a perfect prior
//! measured exact on a synthetic sequence.

#![allow(clippy::unwrap_used)] // test code: a panic is the failure report

use gsgtrack_eval::synth::{Preset, SynthParams};
use gsgtrack_lie::{SE3, SO3};
use gsgtrack_pipeline::bench_prior::{
    PairError, PoseAccuracy, PriorBenchRow, pair_errors, tracker_pairs,
};
use gsgtrack_pipeline::flow::{asset, synthesise};
use gsgtrack_track::TrackerConfig;
use gsgtrack_track::prior::{PairKind, SimulatedProfile};
use nalgebra::Vector3;

fn err(rotation_deg: f64, translation_deg: f64) -> PairError {
    PairError {
        baseline_deg: 12.0,
        rotation_deg,
        translation_deg,
        injected: Some(PairKind::Good),
    }
}

#[test]
fn rra_rta_and_maa_count_the_pairs_below_each_threshold() {
    let pairs = [
        err(1.0, 1.0),
        err(10.0, 20.0),
        err(20.0, 5.0),
        err(180.0, 180.0),
    ];
    let a = PoseAccuracy::of(&pairs);
    assert_eq!(a.pairs, 4);
    assert_eq!(a.rra15, 50.0);
    assert_eq!(a.rta15, 50.0);
    // Both errors below t: the first pair for t = 2..=30 (29 thresholds),
    // the second and third for t = 21..=30 (10 each), the last never.
    let maa = 100.0 * (29.0 + 10.0 + 10.0) / (4.0 * 30.0);
    assert!((a.maa30 - maa).abs() < 1e-12, "{} vs {maa}", a.maa30);
    assert_eq!(PoseAccuracy::of(&[]), PoseAccuracy::default());
    // Rows bin by baseline and count the failures apart.
    let mut flip = err(179.0, 90.0);
    flip.injected = Some(PairKind::Flip);
    flip.baseline_deg = 45.0;
    let row = PriorBenchRow::of("x", &[pairs[0], flip]);
    assert_eq!((row.flips, row.garbage), (1, 0));
    assert_eq!(row.good.pairs, 1);
    assert_eq!(row.good.rra15, 100.0);
    assert_eq!(row.overall.rra15, 50.0);
    let bins: Vec<(&str, usize)> = row
        .bins
        .iter()
        .map(|(b, a)| (b.as_str(), a.pairs))
        .collect();
    assert_eq!(
        bins,
        [("0-10", 0), ("10-20", 1), ("20-40", 0), ("40-180", 1)]
    );
}

#[test]
fn the_pairs_are_the_keyframes_and_edges_of_a_perfect_track() {
    // 2 degrees a frame about the vertical: no frame is 10 degrees from
    // every keyframe before the third frame after the last one, so a
    // keyframe every 3 frames, each joined to all earlier ones (6 nearest).
    let poses: Vec<SE3<f64>> = (0..10)
        .map(|i| {
            SE3::from_parts(
                SO3::exp(&(Vector3::y() * (2.0 * i as f64).to_radians())),
                Vector3::new(0.0, 0.0, 0.5),
            )
        })
        .collect();
    let cfg = TrackerConfig::default();
    assert_eq!(
        tracker_pairs(&poses, &cfg),
        [(0, 3), (0, 6), (3, 6), (0, 9), (3, 9), (6, 9)]
    );
    // Fast turns: a keyframe every frame by rotation, each joined to the 6
    // nearest in rotation and, as the tracker does, the most recent one not
    // already chosen (frame 1).
    let fast: Vec<SE3<f64>> = (0..9)
        .map(|i| {
            SE3::from_parts(
                SO3::exp(&(Vector3::y() * (12.0 * i as f64).to_radians())),
                Vector3::new(0.0, 0.0, 0.5),
            )
        })
        .collect();
    let pairs = tracker_pairs(&fast, &cfg);
    let of8: Vec<usize> = pairs.iter().filter(|p| p.1 == 8).map(|p| p.0).collect();
    assert_eq!(of8, [1, 2, 3, 4, 5, 6, 7]);
}

#[test]
fn a_perfect_prior_measures_exact_and_the_reference_does_not() {
    let dir = std::env::temp_dir().join(format!("gsg-bench-prior-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let params = SynthParams {
        width: 200,
        height: 150,
        focal: 192.0,
        ..SynthParams::new(Preset::Ho3d, 10, 3)
    };
    synthesise(&asset("006_mustard_bottle_textured.gltf"), params, &dir).unwrap();
    let cfg = TrackerConfig::default();
    let perfect = pair_errors(&dir, &cfg, &SimulatedProfile::perfect()).unwrap();
    assert!(perfect.len() >= 3, "{} pairs", perfect.len());
    for p in &perfect {
        assert!(p.rotation_deg < 0.1 && p.translation_deg < 1.0, "{p:?}");
        assert_eq!(p.injected, Some(PairKind::Good));
    }
    let reference = pair_errors(&dir, &cfg, &SimulatedProfile::reference()).unwrap();
    assert_eq!(reference.len(), perfect.len());
    let worst = reference.iter().map(|p| p.rotation_deg).fold(0.0, f64::max);
    assert!(
        worst > 0.5,
        "reference profile: largest rotation error {worst}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
