//! Properties of the metrics that need no reference values: ADD/ADD-S and
//! their AUC on exact cases, first-frame alignment, voxel downsampling,
//! Chamfer of an empty cloud, the silhouette IoU with occluders. (The
//! figures against scikit-image, evo, scipy and BundleSDF's AUC are in the
//! top-level `oracles` suite, `tests/oracles/metrics.rs`.)

#![allow(clippy::unwrap_used)] // test code: a panic is the failure report

use gsgtrack_eval::metrics;
use gsgtrack_lie::{Action, LieGroup, SE3};
use nalgebra::Vector3;

#[test]
fn metric_properties() {
    // Identical poses: zero errors, perfect AUC.
    let t = SE3::from_translation(Vector3::new(0.1, 0.0, 0.5));
    let pts = vec![
        Vector3::new(0.01, 0.0, 0.0),
        Vector3::new(0.0, 0.02, 0.0),
        Vector3::new(0.0, 0.0, 0.03),
    ];
    assert_eq!(metrics::add(&t, &t, &pts), 0.0);
    assert_eq!(metrics::adds(&t, &t, &pts), 0.0);
    assert!((metrics::auc_vocap(&[0.0; 10], 0.1) - 100.0).abs() < 1e-12);
    assert_eq!(metrics::auc_vocap(&[0.5; 3], 0.1), 0.0);
    // ADD-S <= ADD always.
    let e = SE3::from_translation(Vector3::new(0.11, 0.01, 0.49));
    assert!(metrics::adds(&t, &e, &pts) <= metrics::add(&t, &e, &pts));
    // First-frame alignment makes frame 0 exact.
    let est = vec![e, e * SE3::from_translation(Vector3::new(0.0, 0.0, 0.01))];
    let al = metrics::align_first_frame(&est, &[t, t]);
    assert!((al[0].to_matrix4() - t.to_matrix4()).amax() < 1e-12);
    // Voxel downsampling keeps one centroid per voxel.
    let cloud = vec![
        [0.001, 0.001, 0.001],
        [0.002, 0.002, 0.002],
        [0.011, 0.0, 0.0],
    ];
    let ds = metrics::voxel_downsample(&cloud, 0.005);
    assert_eq!(ds.len(), 2);
    assert!((ds[0][0] - 0.0015).abs() < 1e-12);
    assert!(metrics::chamfer(&[], &cloud).is_infinite());
}

/// The silhouette IoU leaves occluder pixels out of the union, not out of
/// the intersection.
#[test]
fn silhouette_iou_ignores_occluders_outside_the_mask() {
    let alpha = [0.9f32, 0.9, 0.9, 0.1];
    let mask = [true, true, false, false];
    assert!((metrics::silhouette_iou(&alpha, &mask, None) - 2.0 / 3.0).abs() < 1e-12);
    let occ = [false, false, true, true];
    assert_eq!(metrics::silhouette_iou(&alpha, &mask, Some(&occ)), 1.0);
    // An occluder flag on a mask pixel is ignored (the mask wins).
    let occ = [true, false, false, false];
    let alpha = [0.1f32, 0.9, 0.1, 0.1];
    assert!((metrics::silhouette_iou(&alpha, &mask, Some(&occ)) - 0.5).abs() < 1e-12);
}

#[test]
fn ray_errors_split_the_position_error_about_the_viewing_ray() {
    use gsgtrack_lie::SO3;
    // The centre at (0, 0, 0.5) in the camera: the ray is +z.
    let gt = SE3::from_parts(SO3::exp(&Vector3::new(0.2, -0.1, 0.3)), Vector3::zeros());
    let centre = gt.rotation().inverse().act(&Vector3::new(0.0, 0.0, 0.5));
    let moved = |d: Vector3<f64>| SE3::from_parts(*gt.rotation(), d);
    let (along, across) =
        metrics::ray_errors(&gt, &moved(Vector3::new(0.03, -0.04, 0.02)), &centre);
    assert!(
        (along - 0.02).abs() < 1e-12 && (across - 0.05).abs() < 1e-12,
        "{along} {across}"
    );
    // Nearer than the truth: negative.
    let (along, across) = metrics::ray_errors(&gt, &moved(Vector3::new(0.0, 0.0, -0.01)), &centre);
    assert!(
        (along + 0.01).abs() < 1e-12 && across < 1e-12,
        "{along} {across}"
    );
    // A rotation about the centre moves nothing.
    let turned = SE3::from_parts(
        SO3::exp(&Vector3::new(0.0, 0.4, 0.0)) * *gt.rotation(),
        Vector3::zeros(),
    );
    let spun = SE3::from_parts(
        *turned.rotation(),
        gt.act(&centre) - turned.rotation().act(&centre),
    );
    let (along, across) = metrics::ray_errors(&gt, &spun, &centre);
    assert!(along.abs() < 1e-12 && across < 1e-12, "{along} {across}");
}
