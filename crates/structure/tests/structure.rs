//! The structure graph: operations, the connection policy, snapshots, the
//! geometric optimisation's Jacobians and its recovery of a perturbed pose
//! on a synthetic ellipsoid scene.

#![allow(clippy::unwrap_used)] // test code: a panic is the failure report

use gsgtrack_graph::factor::Noise;
use gsgtrack_graph::testing::{analytic_jacobians, check_factor_jacobians};
use gsgtrack_graph::{Key, NoiseModel, Values};
use gsgtrack_lie::{LieGroup, SE3, SO3, Sim3};
use gsgtrack_structure::testing::{
    Ellipsoid, PredictionNoise, displaced_node, make_edge, make_node, ring_view, test_ellipsoid,
};
use gsgtrack_structure::{
    ConnectionPolicy, GeometricParams, GeometricSolver, Pinhole, Pixel, StructureError,
    StructureGraph, StructureSnapshot, align_edge, optimize_current,
};
use nalgebra::{SVector, Vector3, Vector6};

const W: usize = 128;
const H: usize = 96;

fn k() -> Pinhole {
    Pinhole::new(280.0, 280.0, 64.0, 48.0)
}

fn ellipsoid() -> Ellipsoid {
    test_ellipsoid()
}

/// A camera 0.45 m from the object, `deg` degrees around it.
fn view(deg: f64) -> SE3<f64> {
    ring_view(deg)
}

#[test]
fn graph_operations_and_snapshot() {
    let e = ellipsoid();
    let mut g = StructureGraph::new();
    for (f, deg) in [(0, 0.0), (3, 20.0), (7, 40.0), (9, 60.0)] {
        g.add_node(make_node(f, view(deg), k(), W, H, &e)).unwrap();
    }
    assert_eq!(
        g.add_node(make_node(3, view(0.0), k(), W, H, &e))
            .unwrap_err(),
        StructureError::DuplicateFrame(3)
    );
    let noise = PredictionNoise::default();
    for (u, v) in [(0, 3), (3, 7), (0, 7), (7, 9)] {
        let (nu, nv) = (g.node(u).unwrap().clone(), g.node(v).unwrap().clone());
        g.add_edge(u, v, make_edge(&nu, &nv, &nv.cam_from_obj, &noise))
            .unwrap();
    }
    assert_eq!(g.edge_count(), 4);
    assert_eq!(g.neighbours(7), vec![0, 3, 9]);
    assert_eq!(g.edges_of(3), vec![(0, 3), (3, 7)]);

    // A mis-sized edge is refused with the sizes in the message.
    let mut bad = g.edge(0, 3).unwrap().clone();
    bad.maps.points_v.pop();
    let err = g.add_edge(0, 3, bad).unwrap_err().to_string();
    assert!(
        err.contains("points_v has 12287 entries, the node 12288 pixels"),
        "{err}"
    );
    assert!(matches!(
        g.add_edge(0, 5, g.edge(0, 3).unwrap().clone()),
        Err(StructureError::UnknownFrame(5))
    ));

    // Snapshot round trip through JSON.
    let json = serde_json::to_string(&g.snapshot()).unwrap();
    let back =
        StructureGraph::from_snapshot(serde_json::from_str::<StructureSnapshot>(&json).unwrap())
            .unwrap();
    assert!(
        back.snapshot() == g.snapshot(),
        "the snapshot does not round-trip"
    );

    // Removing a node removes its edges; indices of the others stay valid.
    g.remove_node(3).unwrap();
    assert_eq!(g.edge_pairs(), vec![(0, 7), (7, 9)]);
    assert_eq!(g.node(9).unwrap().frame, 9);
    g.remove_edge(7, 9).unwrap();
    assert_eq!(g.neighbours(9), Vec::<usize>::new());
}

#[test]
fn connection_policy_picks_nearest_rotations_and_the_latest() {
    let e = ellipsoid();
    let mut g = StructureGraph::new();
    for (f, deg) in [(0, 0.0), (1, 90.0), (2, 180.0), (3, 270.0), (4, 100.0)] {
        g.add_node(make_node(f, view(deg), k(), W, H, &e)).unwrap();
    }
    let policy = ConnectionPolicy {
        nearest_by_rotation: 2,
        most_recent: 1,
    };
    // A new frame at 85 degrees: nearest are 90 (frame 1) and 100 (4); the
    // most recent not chosen is 3.
    assert_eq!(policy.choose(&g, &view(85.0), None), vec![1, 4, 3]);
    assert_eq!(policy.choose(&g, &view(85.0), Some(4)), vec![1, 0, 3]);
}

#[test]
fn pixel_factor_jacobians_match_finite_differences() {
    let keys = [
        Key::symbol('x', 0),
        Key::symbol('d', 1),
        Key::symbol('e', 0),
    ];
    let noise = Noise::from(NoiseModel::isotropic(3, 0.001).unwrap());
    let f = Pixel::factor(
        keys,
        Vector3::new(0.1, -0.2, 1.0),
        Vector3::new(0.3, 0.1, 0.9),
        4.0,
        noise,
    )
    .unwrap();
    let mut values = Values::new();
    values.insert(
        keys[0],
        SE3::exp(&Vector6::new(0.1, -0.2, 0.3, 0.4, -0.5, 0.2)),
    );
    values.insert(keys[1], 0.47f64);
    values.insert(
        keys[2],
        Sim3::exp(&SVector::<f64, 7>::from_column_slice(&[
            0.05, 0.1, -0.1, 0.3, 0.2, -0.1, 0.2,
        ])),
    );
    check_factor_jacobians(&f, &values, 1e-6).unwrap();
    // The scale-invariant factor: the residual scaled by s0 / s, and the
    // extra term of the Sim(3)'s scale column.
    let g = Pixel::scale_invariant(
        keys,
        Vector3::new(0.1, -0.2, 1.0),
        Vector3::new(0.3, 0.1, 0.9),
        4.0,
        1.7,
        Noise::from(NoiseModel::isotropic(3, 0.001).unwrap()),
    )
    .unwrap();
    check_factor_jacobians(&g, &values, 1e-6).unwrap();
    let (rf, _) = analytic_jacobians(&f, &values).unwrap();
    let (rg, _) = analytic_jacobians(&g, &values).unwrap();
    let s = values.get::<Sim3<f64>>(keys[2]).unwrap().scale();
    for (a, b) in rf.iter().zip(&rg) {
        assert!((b - a * 1.7 / s).abs() < 1e-12, "{rf:?} {rg:?}");
    }
}

/// Two reference nodes at their true poses and depths, the current node 5
/// degrees and 2 cm off with the depth rendered at that wrong pose, and an
/// edge from each reference with 0.3 mm noise, its own scale and 5%
/// confident outliers (1.5-3 cm). The recovered rotation error grows about
/// linearly with the pointmap noise (about 0.7 degrees per mm here: the
/// depths slide along their rays, so orbiting the object trades against a
/// shift under this narrow field of view).
fn perturbed_scene() -> (StructureGraph, SE3<f64>, Vec<f32>) {
    let e = ellipsoid();
    let (a, b, c) = (
        make_node(0, view(-15.0), k(), W, H, &e),
        make_node(1, view(25.0), k(), W, H, &e),
        make_node(2, view(8.0), k(), W, H, &e),
    );
    let truth = c.cam_from_obj;
    let true_depth = c.depth.clone();
    let mut g = StructureGraph::new();
    g.add_node(a.clone()).unwrap();
    g.add_node(b.clone()).unwrap();
    // 5 degrees about the object centre, then 2 cm in the camera frame.
    let turn = SO3::exp(&(Vector3::new(0.6, -0.5, 0.62).normalize() * 5f64.to_radians()));
    let shift = Vector3::new(0.012, -0.01, 0.0124).normalize() * 0.02;
    let start = SE3::from_translation(shift) * truth * SE3::from_parts(turn, Vector3::zeros());
    g.add_node(displaced_node(&c, start, &e)).unwrap();
    for (i, r) in [&a, &b].into_iter().enumerate() {
        let noise = PredictionNoise {
            scale: 1.3 + 0.5 * i as f64,
            outlier_fraction: 0.05,
            sigma: 0.0003,
            seed: 10 + i as u64,
            ..Default::default()
        };
        g.add_edge(r.frame, 2, make_edge(r, &c, &c.cam_from_obj, &noise))
            .unwrap();
        let s = align_edge(&g, r.frame, 2, 2.0, Some(2)).unwrap();
        g.edge_mut(r.frame, 2).unwrap().world_from_edge = s;
    }
    (g, truth, true_depth)
}

#[test]
fn geometric_optimisation_recovers_pose_and_depth() {
    let (mut g, truth, true_depth) = perturbed_scene();
    let before = g.node(2).unwrap().cam_from_obj;
    assert!((before.rotation_distance(&truth).to_degrees() - 5.0).abs() < 1e-9);
    assert!(((before.translation() - truth.translation()).norm() - 0.02).abs() < 1e-9);
    let params = GeometricParams {
        depth_stride: 2,
        ..Default::default()
    };
    let report = optimize_current(&mut g, 2, &params).unwrap();
    let after = g.node(2).unwrap().cam_from_obj;
    let rot = after.rotation_distance(&truth).to_degrees();
    let trans = (after.translation() - truth.translation()).norm();
    assert!(
        rot < 0.5 && trans < 0.002,
        "pose off by {rot:.3} deg, {:.2} mm ({report:?})",
        trans * 1000.0
    );
    assert!(
        report.final_error < report.initial_error * 0.2,
        "{report:?}"
    );
    // Depths of the current node at the sampled pixels that were used.
    let n = g.node(2).unwrap();
    let mut rel: Vec<f64> = Vec::new();
    for (i, (&d, &t)) in n.depth.iter().zip(&true_depth).enumerate() {
        let (x, y) = (i % W, i / W);
        if x % 2 == 1 && y % 2 == 1 && d > 0.0 && t > 0.0 {
            rel.push((f64::from(d) / f64::from(t) - 1.0).abs());
        }
    }
    rel.sort_by(f64::total_cmp);
    let median = rel[rel.len() / 2];
    let p90 = rel[rel.len() * 9 / 10];
    assert!(
        rel.len() > 100 && median < 0.01 && p90 < 0.01,
        "{} depths, median {median:.4}, p90 {p90:.4}",
        rel.len()
    );
}

/// Two reference nodes and the current one, all at their true poses and
/// depths, with edges whose pointmaps carry `sigma` metres of white noise
/// (a pair prior's noise that no pose or depth can fit away). Returns the
/// graph and the current node's true depth.
fn noisy_true_scene(sigma: f64) -> (StructureGraph, Vec<f32>) {
    let e = ellipsoid();
    let (a, b, c) = (
        make_node(0, view(-15.0), k(), W, H, &e),
        make_node(1, view(25.0), k(), W, H, &e),
        make_node(2, view(8.0), k(), W, H, &e),
    );
    let true_depth = c.depth.clone();
    let mut g = StructureGraph::new();
    for n in [&a, &b, &c] {
        g.add_node(n.clone()).unwrap();
    }
    for (i, r) in [&a, &b].into_iter().enumerate() {
        let noise = PredictionNoise {
            scale: 1.3 + 0.5 * i as f64,
            sigma,
            seed: 20 + i as u64,
            ..Default::default()
        };
        g.add_edge(r.frame, 2, make_edge(r, &c, &c.cam_from_obj, &noise))
            .unwrap();
        let s = align_edge(&g, r.frame, 2, 2.0, Some(2)).unwrap();
        g.edge_mut(r.frame, 2).unwrap().world_from_edge = s;
    }
    (g, true_depth)
}

/// The median of the current node's optimised depth over its true depth
/// at the sampled pixels, and its camera's distance change, metres.
fn depth_ratio_after(
    mut g: StructureGraph,
    true_depth: &[f32],
    scale_invariant: bool,
) -> (f64, f64) {
    let before = g.node(2).unwrap().cam_from_obj;
    let params = GeometricParams {
        depth_stride: 2,
        scale_invariant,
        ..Default::default()
    };
    optimize_current(&mut g, 2, &params).unwrap();
    let n = g.node(2).unwrap();
    let mut ratio: Vec<f64> = n
        .depth
        .iter()
        .zip(true_depth)
        .enumerate()
        .filter(|&(i, (&d, &t))| {
            (i % W) % 2 == 1 && (i / W) % 2 == 1 && d > 0.0 && t > 0.0 && n.mask[i]
        })
        .map(|(_, (&d, &t))| f64::from(d) / f64::from(t))
        .collect();
    ratio.sort_by(f64::total_cmp);
    assert!(ratio.len() > 100, "{} depths", ratio.len());
    let moved = n.cam_from_obj.translation().norm() - before.translation().norm();
    (ratio[ratio.len() / 2], moved)
}

#[test]
fn noisy_pointmaps_shrink_the_absolute_loss_but_not_the_scale_invariant_one() {
    // 3 mm of pointmap noise (under 1% of the 0.45 m distance, a good pair
    // prior's): absolute residuals are smaller in a smaller world, so the
    // plain loss pulls the depths and the camera towards each other; the
    // scale-invariant loss keeps them where they are.
    let (g, true_depth) = noisy_true_scene(0.003);
    let (plain, plain_moved) = depth_ratio_after(g.clone(), &true_depth, false);
    let (inv, inv_moved) = depth_ratio_after(g, &true_depth, true);
    assert!(
        (inv - 1.0).abs() < 0.005 && inv_moved.abs() < 0.002,
        "scale-invariant: median depth ratio {inv:.4}, camera moved {:.1} mm",
        inv_moved * 1e3
    );
    assert!(
        plain < 0.98,
        "absolute: median depth ratio {plain:.4} (camera moved {:.1} mm), expected a shrink",
        plain_moved * 1e3
    );
}

#[test]
fn optimisation_refuses_bad_input() {
    let (mut g, _, _) = perturbed_scene();
    let err = optimize_current(&mut g, 5, &GeometricParams::default()).unwrap_err();
    assert_eq!(err, StructureError::UnknownFrame(5));
    let err = optimize_current(
        &mut g,
        2,
        &GeometricParams {
            depth_stride: 0,
            ..Default::default()
        },
    )
    .unwrap_err()
    .to_string();
    assert!(err.contains("invalid geometric parameters"), "{err}");
    let err = optimize_current(
        &mut g,
        2,
        &GeometricParams {
            min_confidence: 100.0,
            ..Default::default()
        },
    )
    .unwrap_err()
    .to_string();
    assert!(err.contains("no pixel"), "{err}");
}

#[test]
fn schur_and_plain_sparse_solves_agree() {
    let (mut a, _, _) = perturbed_scene();
    let mut b = a.clone();
    let p = GeometricParams {
        depth_stride: 4,
        max_iterations: 5,
        ..Default::default()
    };
    let ra = optimize_current(&mut a, 2, &p).unwrap();
    let rb = optimize_current(
        &mut b,
        2,
        &GeometricParams {
            linear_solver: GeometricSolver::Sparse,
            ..p
        },
    )
    .unwrap();
    assert_eq!(ra.iterations, rb.iterations);
    let (pa, pb) = (
        a.node(2).unwrap().cam_from_obj,
        b.node(2).unwrap().cam_from_obj,
    );
    assert!(
        pa.rotation_distance(&pb) < 1e-9 && (pa.translation() - pb.translation()).norm() < 1e-9
    );
    assert!((ra.final_error - rb.final_error).abs() < 1e-8 * ra.final_error);
}

#[test]
fn weighted_median_takes_the_half_weight_point() {
    use gsgtrack_structure::weighted_median;
    assert_eq!(weighted_median(&mut []), None);
    // Unsorted input; the weight of 3.0 dominates.
    let mut v = [(5.0, 1.0), (3.0, 10.0), (1.0, 1.0), (4.0, 1.0)];
    assert_eq!(weighted_median(&mut v), Some(3.0));
    assert_eq!(v.map(|p| p.0), [1.0, 3.0, 4.0, 5.0]);
    // Equal weights: the lower median; zero weights: the plain median.
    assert_eq!(
        weighted_median(&mut [(2.0, 1.0), (1.0, 1.0), (3.0, 1.0), (4.0, 1.0)]),
        Some(2.0)
    );
    assert_eq!(
        weighted_median(&mut [(2.0, 0.0), (1.0, 0.0), (3.0, 0.0)]),
        Some(2.0)
    );
}

#[test]
fn the_geometric_bench_table_has_a_row_per_case_and_refuses_no_edges() {
    use gsgtrack_structure::testing::geometric_bench_table;
    let t = geometric_bench_table(&[1, 2], &[(8, 6)], 2, 1).unwrap_or_else(|e| panic!("{e}"));
    let rows: Vec<&str> = t.lines().skip(2).collect();
    assert_eq!(rows.len(), 2, "{t}");
    assert!(
        rows[0].starts_with("| 1 | 8x6 |") && rows[1].starts_with("| 2 | 8x6 |"),
        "{t}"
    );
    let err = geometric_bench_table(&[0], &[(8, 6)], 2, 1).unwrap_err();
    assert!(err.to_string().contains("at least 1 edge"), "{err}");
}
