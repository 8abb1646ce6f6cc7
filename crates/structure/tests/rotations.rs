//! Rotation averaging over the keyframe nodes: each edge's PnP-measured
//! relative rotation, and the joint solve that corrects every node.

#![allow(clippy::unwrap_used)] // test code: a panic is the failure report

use gsgtrack_lie::{LieGroup, SE3, SO3};
use gsgtrack_structure::testing::{
    PredictionNoise, make_edge, make_node, ring_view, test_ellipsoid,
};
use gsgtrack_structure::{
    Pinhole, RotationAveragingParams, StructureError, StructureGraph, average_rotations,
    measure_edge_rotation,
};
use nalgebra::Vector3;

const W: usize = 128;
const H: usize = 96;

fn k() -> Pinhole {
    Pinhole::new(280.0, 280.0, 64.0, 48.0)
}

fn rot(axis: [f64; 3], deg: f64) -> SO3<f64> {
    SO3::exp(&(Vector3::from(axis).normalize() * deg.to_radians()))
}

/// `cam_v_from_cam_u` of the true poses.
fn truth(u: &SE3<f64>, v: &SE3<f64>) -> SO3<f64> {
    v.rotation().compose(&u.rotation().inverse())
}

fn degrees(a: &SO3<f64>, b: &SO3<f64>) -> f64 {
    a.between(b).log().norm().to_degrees()
}

#[test]
fn an_edge_measures_its_cameras_relative_rotation_whatever_its_scale() {
    let e = test_ellipsoid();
    let mut g = StructureGraph::new();
    let (pu, pv) = (ring_view(0.0), ring_view(25.0));
    g.add_node(make_node(0, pu, k(), W, H, &e)).unwrap();
    g.add_node(make_node(4, pv, k(), W, H, &e)).unwrap();
    let predict = |g: &StructureGraph| {
        let (nu, nv) = (g.node(0).unwrap().clone(), g.node(4).unwrap().clone());
        let noise = PredictionNoise {
            scale: 2.3,
            ..PredictionNoise::default()
        };
        make_edge(&nu, &nv, &nv.cam_from_obj, &noise)
    };
    let edge = predict(&g);
    g.add_edge(0, 4, edge).unwrap();
    assert_eq!(g.edge(0, 4).unwrap().measured_rotation, None);
    let params = RotationAveragingParams::default();
    let measured = measure_edge_rotation(&mut g, 0, 4, &params)
        .unwrap()
        .unwrap();
    let err = degrees(&measured, &truth(&pu, &pv));
    assert!(err < 0.3, "measured {err} degrees from the truth");
    assert_eq!(g.edge(0, 4).unwrap().measured_rotation, Some(measured));
    // A pointmap with too few confident pixels measures nothing.
    g.edge_mut(0, 4)
        .unwrap()
        .maps
        .confidence_v
        .iter_mut()
        .for_each(|c| *c = 1.0);
    assert_eq!(measure_edge_rotation(&mut g, 0, 4, &params).unwrap(), None);
    assert_eq!(g.edge(0, 4).unwrap().measured_rotation, None);
    assert!(matches!(
        measure_edge_rotation(&mut g, 0, 9, &params),
        Err(StructureError::UnknownFrame(9))
    ));
}

/// Six nodes 15 degrees apart, each joined to the next two, with the
/// true relative rotations turned by `noise(i)` degrees, and the node
/// poses (but the first) turned 4-10 degrees off the truth.
fn scene(noise: impl Fn(usize) -> f64) -> (StructureGraph, Vec<SE3<f64>>) {
    let e = test_ellipsoid();
    let mut g = StructureGraph::new();
    let truth_poses: Vec<SE3<f64>> = (0..6).map(|i| ring_view(15.0 * i as f64)).collect();
    for (i, p) in truth_poses.iter().enumerate() {
        let off = if i == 0 {
            SO3::identity()
        } else {
            rot([1.0, 0.3 * i as f64, -0.5], 4.0 + i as f64)
        };
        let start = SE3::from_parts(off.compose(p.rotation()), *p.translation());
        let mut n = make_node(i, *p, k(), 32, 24, &e);
        n.cam_from_obj = start;
        g.add_node(n).unwrap();
    }
    let mut j = 0;
    for u in 0..6 {
        for v in [u + 1, u + 2] {
            if v < 6 {
                let (nu, nv) = (g.node(u).unwrap().clone(), g.node(v).unwrap().clone());
                let mut edge = make_edge(&nu, &nv, &nv.cam_from_obj, &PredictionNoise::default());
                let r = truth(&truth_poses[u], &truth_poses[v]);
                edge.measured_rotation =
                    Some(rot([0.2, 1.0, 0.4 * j as f64], noise(j)).compose(&r));
                g.add_edge(u, v, edge).unwrap();
                j += 1;
            }
        }
    }
    (g, truth_poses)
}

#[test]
fn averaging_corrects_every_node_and_keeps_translations_and_the_gauge() {
    let (mut g, truth_poses) = scene(|j| if j % 2 == 0 { 0.5 } else { -0.5 });
    let before: Vec<SE3<f64>> = g.nodes().map(|n| n.cam_from_obj).collect();
    let start_err: f64 = (1..6)
        .map(|i| degrees(before[i].rotation(), truth_poses[i].rotation()))
        .fold(0.0, f64::max);
    assert!(start_err > 9.0);
    let (moved, report) =
        average_rotations(&mut g, 0, &RotationAveragingParams::default()).unwrap();
    assert_eq!((report.nodes, report.edges), (5, 9));
    assert_eq!(
        moved.iter().map(|m| m.0).collect::<Vec<_>>(),
        vec![1, 2, 3, 4, 5]
    );
    assert!(report.final_error < report.initial_error);
    assert_eq!(g.node(0).unwrap().cam_from_obj, before[0]);
    for (f, pose) in &moved {
        let n = g.node(*f).unwrap();
        assert_eq!(n.cam_from_obj, *pose);
        assert_eq!(n.cam_from_obj.translation(), before[*f].translation());
        let err = degrees(n.cam_from_obj.rotation(), truth_poses[*f].rotation());
        assert!(
            err < 1.0,
            "node {f}: {err} degrees after, {start_err} before"
        );
    }
}

#[test]
fn the_cauchy_kernel_holds_against_a_wrong_edge() {
    // Edge 4 (nodes 2 -> 3) is 40 degrees off.
    let wrong = |j: usize| if j == 4 { 40.0 } else { 0.3 };
    let worst = |params: &RotationAveragingParams| {
        let (mut g, truth_poses) = scene(wrong);
        average_rotations(&mut g, 0, params).unwrap();
        (1..6)
            .map(|i| {
                degrees(
                    g.node(i).unwrap().cam_from_obj.rotation(),
                    truth_poses[i].rotation(),
                )
            })
            .fold(0.0, f64::max)
    };
    let robust = worst(&RotationAveragingParams::default());
    let plain = worst(&RotationAveragingParams {
        cauchy_sigmas: 0.0,
        ..RotationAveragingParams::default()
    });
    assert!(robust < 2.0, "Cauchy: worst node {robust} degrees");
    assert!(plain > 5.0, "least squares: worst node {plain} degrees");
}

#[test]
fn nodes_without_a_measured_path_stay_and_bad_input_is_refused() {
    let (mut g, _) = scene(|_| 0.0);
    // Cut node 5 off: its two edges (3 -> 5, 4 -> 5) measure nothing.
    for u in [3, 4] {
        g.edge_mut(u, 5).unwrap().measured_rotation = None;
    }
    let five = g.node(5).unwrap().cam_from_obj;
    let (moved, report) =
        average_rotations(&mut g, 0, &RotationAveragingParams::default()).unwrap();
    assert_eq!(report.nodes, 4);
    assert!(moved.iter().all(|m| m.0 != 5));
    assert_eq!(g.node(5).unwrap().cam_from_obj, five);
    // With a node prior it joins, held where it was.
    let (moved, _) = average_rotations(
        &mut g,
        0,
        &RotationAveragingParams {
            node_prior_deg: 5.0,
            ..RotationAveragingParams::default()
        },
    )
    .unwrap();
    assert!(
        moved.iter().all(|m| m.0 != 5),
        "node 5 touches no measured edge"
    );
    assert!(matches!(
        average_rotations(&mut g, 11, &RotationAveragingParams::default()),
        Err(StructureError::UnknownFrame(11))
    ));
    let bad = RotationAveragingParams {
        sigma_deg: 0.0,
        ..RotationAveragingParams::default()
    };
    assert!(matches!(
        average_rotations(&mut g, 0, &bad),
        Err(StructureError::Invalid(_))
    ));
}

#[test]
fn rotation_only_measurements_join_the_average_and_survive_a_snapshot() {
    let (mut g, truth_poses) = scene(|_| 0.0);
    // Node 5's two edges measure nothing, but a dropped pair 4 -> 5 left
    // its (true) rotation.
    for u in [3, 4] {
        g.edge_mut(u, 5).unwrap().measured_rotation = None;
    }
    g.add_rotation_only(4, 5, truth(&truth_poses[4], &truth_poses[5]))
        .unwrap();
    assert!(matches!(
        g.add_rotation_only(4, 17, SO3::identity()),
        Err(StructureError::UnknownFrame(17))
    ));
    // A checkpoint keeps it.
    let mut restored = StructureGraph::from_snapshot(g.snapshot()).unwrap();
    assert_eq!(restored.rotation_only(), g.rotation_only());
    let (moved, report) =
        average_rotations(&mut restored, 0, &RotationAveragingParams::default()).unwrap();
    assert_eq!((report.nodes, report.edges), (5, 8));
    assert!(moved.iter().any(|m| m.0 == 5));
    let err = degrees(
        restored.node(5).unwrap().cam_from_obj.rotation(),
        truth_poses[5].rotation(),
    );
    assert!(err < 1.0, "node 5: {err} degrees");
    // It goes with either node.
    restored.remove_node(5).unwrap();
    assert!(restored.rotation_only().is_empty());
}
