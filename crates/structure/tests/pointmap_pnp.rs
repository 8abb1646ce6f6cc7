//! The shared PnP of a node's pointmap against its own pixels.

#![allow(clippy::unwrap_used)] // test code: a panic is the failure report

use gsgtrack_geom::pnp::PnpParams;
use gsgtrack_lie::LieGroup;
use gsgtrack_structure::testing::{make_node, ring_view, test_ellipsoid};
use gsgtrack_structure::{Pinhole, pnp_pointmap};

#[test]
fn a_nodes_own_points_give_its_pose_and_place_can_leave_points_out() {
    let pose = ring_view(30.0);
    let n = make_node(
        7,
        pose,
        Pinhole::new(280.0, 280.0, 64.0, 48.0),
        128,
        96,
        &test_ellipsoid(),
    );
    let points: Vec<[f32; 3]> = (0..n.depth.len())
        .map(|i| {
            let p = n.point_obj(i);
            [p.x as f32, p.y as f32, p.z as f32]
        })
        .collect();
    let conf = vec![1.0_f32; points.len()];
    let params = PnpParams::default();
    let inside = n.mask.iter().filter(|&&m| m).count();
    assert!(inside > 400, "{inside} mask pixels");

    let (r, matches) = pnp_pointmap(&points, &conf, &n, 0.5, 400, &params, Some)
        .unwrap()
        .unwrap();
    // An even subsample: every `ceil(inside / 400)`-th candidate.
    assert_eq!(matches, inside.div_ceil(inside.div_ceil(400)));
    let err = r.cam_from_obj.between(&pose).log().norm();
    assert!(err < 1e-4, "pose off by {err}");

    // Points that `place` leaves out are not matched.
    let (_, half) = pnp_pointmap(&points, &conf, &n, 0.5, 400, &params, |p| {
        (p.x > 0.0).then_some(p)
    })
    .unwrap()
    .unwrap();
    assert!(half > 0 && half < matches, "{half} of {matches}");

    // Too few confident pixels is a reason, not an error.
    let mut low = vec![0.0_f32; points.len()];
    for c in low.iter_mut().take(3) {
        *c = 1.0;
    }
    let why = pnp_pointmap(&points, &low, &n, 0.5, 400, &params, Some)
        .unwrap()
        .unwrap_err();
    assert!(
        why.starts_with("only ") && why.ends_with("confident pixels on frame 7"),
        "{why}"
    );
}
