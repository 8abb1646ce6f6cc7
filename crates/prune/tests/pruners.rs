//! Each pruner drops the bad edge it is built for and keeps the good ones,
//! on a synthetic ellipsoid scene; chains from TOML record every verdict.

#![allow(clippy::unwrap_used)] // test code: a panic is the failure report

use gsgtrack_lie::rng::Rng;
use gsgtrack_lie::{Action, LieGroup, Sim3};
use gsgtrack_lie::{SE3, SO3};
use gsgtrack_prune::{
    ChainConfig, ChamferPruner, ConfidencePruner, EdgeContext, PointwisePruner,
    PoseConsistencyPruner, Pruner, PrunerChain, median_pixel_distance,
};
use gsgtrack_structure::testing::{
    Ellipsoid, PredictionNoise, make_edge, make_node, ring_view, test_ellipsoid,
};
use gsgtrack_structure::{Edge, Node, Pinhole, StructureGraph};
use nalgebra::Vector3;

const W: usize = 128;
const H: usize = 96;

fn ellipsoid() -> Ellipsoid {
    test_ellipsoid()
}

/// A camera 0.45 m from the object, `deg` degrees around it.
fn view(deg: f64) -> SE3<f64> {
    ring_view(deg)
}

/// Reference frame 0, current frame 1 (tracked pose 1 degree off the truth).
fn nodes() -> (Node, Node, SE3<f64>) {
    let e = ellipsoid();
    let k = Pinhole::new(280.0, 280.0, 64.0, 48.0);
    let r = make_node(0, view(0.0), k, W, H, &e);
    let c = make_node(1, view(20.0), k, W, H, &e);
    let truth = c.cam_from_obj;
    let tracked = truth
        * SE3::from_parts(
            SO3::exp(&Vector3::new(0.0, 1f64.to_radians(), 0.0)),
            Vector3::zeros(),
        );
    (r, c, tracked)
}

fn graph_with(edge: Edge) -> StructureGraph {
    let (r, mut c, tracked) = nodes();
    c.cam_from_obj = tracked;
    let mut g = StructureGraph::new();
    g.add_node(r).unwrap();
    g.add_node(c).unwrap();
    g.add_edge(0, 1, edge).unwrap();
    g
}

fn good_edge() -> Edge {
    let (r, c, _) = nodes();
    make_edge(
        &r,
        &c,
        &c.cam_from_obj,
        &PredictionNoise {
            sigma: 0.0005,
            outlier_fraction: 0.05,
            ..Default::default()
        },
    )
}

/// The prior mistook the current view for its mirror under the
/// ellipsoid's 180-degree symmetry about the object's z axis.
fn flipped_edge() -> Edge {
    let (r, c, _) = nodes();
    let flip = SE3::from_parts(
        SO3::exp(&Vector3::new(0.0, 0.0, std::f64::consts::PI)),
        Vector3::zeros(),
    );
    make_edge(
        &r,
        &c,
        &(c.cam_from_obj * flip),
        &PredictionNoise {
            sigma: 0.0005,
            ..Default::default()
        },
    )
}

/// Garbage depth on the left half of the reference's object pixels (a
/// low-texture region the prior could not match), still confident.
fn garbage_edge() -> Edge {
    let (r, _, _) = nodes();
    let mut e = good_edge();
    let mut rng = Rng::new(4);
    let cols: Vec<usize> = (0..r.mask.len())
        .filter(|&i| r.mask[i])
        .map(|i| i % W)
        .collect();
    let mid = (cols.iter().min().unwrap() + cols.iter().max().unwrap()) / 2;
    for i in 0..r.mask.len() {
        if r.mask[i] && i % W < mid {
            let f = 1.0 + 0.3 * (rng.uniform() - 0.5);
            e.maps.points_u[i] = e.maps.points_u[i].map(|x| x * f as f32);
        }
    }
    e
}

/// The same garbage on the current frame's side instead.
fn target_garbage_edge() -> Edge {
    let (_, c, _) = nodes();
    let mut e = good_edge();
    let mut rng = Rng::new(5);
    let cols: Vec<usize> = (0..c.mask.len())
        .filter(|&i| c.mask[i])
        .map(|i| i % W)
        .collect();
    let mid = (cols.iter().min().unwrap() + cols.iter().max().unwrap()) / 2;
    for i in 0..c.mask.len() {
        if c.mask[i] && i % W < mid {
            let f = 1.0 + 0.3 * (rng.uniform() - 0.5);
            e.maps.points_v[i] = e.maps.points_v[i].map(|x| x * f as f32);
        }
    }
    e
}

fn low_confidence_edge() -> Edge {
    let mut e = good_edge();
    for c in e
        .maps
        .confidence_u
        .iter_mut()
        .chain(e.maps.confidence_v.iter_mut())
    {
        *c = c.min(1.5);
    }
    e
}

fn judge(p: &dyn Pruner, edge: Edge) -> gsgtrack_prune::Verdict {
    let g = graph_with(edge);
    let v = p
        .judge(&EdgeContext {
            graph: &g,
            u: 0,
            v: 1,
            current: 1,
            object_diameter: ellipsoid().diameter(),
        })
        .unwrap();
    eprintln!("{}: {}", v.pruner, v.reason);
    v
}

#[test]
fn pose_consistency_drops_the_symmetry_flip() {
    let p = PoseConsistencyPruner::default();
    let good = judge(&p, good_edge());
    assert!(good.keep && good.score < 3.0, "{good:?}");
    let flip = judge(&p, flipped_edge());
    assert!(!flip.keep && flip.score > 150.0, "{flip:?}");
    assert!(flip.reason.contains("deg"), "{}", flip.reason);
    // The flip's geometry is self-consistent: the other pruners keep it.
    assert!(judge(&ChamferPruner::default(), flipped_edge()).keep);
    assert!(judge(&ConfidencePruner::default(), flipped_edge()).keep);
}

#[test]
fn chamfer_drops_garbage_geometry() {
    let p = ChamferPruner::default();
    let good = judge(&p, good_edge());
    assert!(good.keep, "{good:?}");
    let bad = judge(&p, garbage_edge());
    assert!(
        !bad.keep && bad.score > 2.0 * good.score,
        "good {good:?}, bad {bad:?}"
    );
    assert!(judge(&ConfidencePruner::default(), garbage_edge()).keep);
}

#[test]
fn chamfer_on_both_sides_also_drops_garbage_on_the_current_frame() {
    let one = ChamferPruner::default();
    let both = ChamferPruner {
        both_sides: true,
        ..ChamferPruner::default()
    };
    // The reference side alone does not see it.
    assert!(judge(&one, target_garbage_edge()).keep);
    let bad = judge(&both, target_garbage_edge());
    assert!(!bad.keep, "{bad:?}");
    assert!(bad.reason.contains("frame 1"), "{}", bad.reason);
    // A good pair passes on both sides, and the flip's self-consistent
    // geometry still passes (pose consistency's job).
    let good = judge(&both, good_edge());
    assert!(good.keep && good.score < 0.5 * bad.score, "{good:?}");
    assert!(judge(&both, flipped_edge()).keep);
}

#[test]
fn confidence_drops_the_unsure_pair() {
    let p = ConfidencePruner::default();
    let good = judge(&p, good_edge());
    assert!(good.keep && good.score > 1.0, "{good:?}");
    let low = judge(&p, low_confidence_edge());
    assert!(!low.keep && low.score < 0.5, "{low:?}");
    // mu = (1/wh) sum sum is reported too, and is wh times the per-pixel form.
    assert!(low.reason.contains("mu = "), "{}", low.reason);
}

#[test]
fn confidence_per_mask_pixel_is_the_product_of_the_mean_object_confidences() {
    let p = ConfidencePruner {
        min_mean_product: 4.0,
        per_mask_pixel: true,
    };
    let edge = good_edge();
    let (r, c, _) = nodes();
    let mean = |conf: &[f32], mask: &[bool]| {
        let on: Vec<f64> = conf
            .iter()
            .zip(mask)
            .filter(|(_, m)| **m)
            .map(|(c, _)| f64::from(*c))
            .collect();
        on.iter().sum::<f64>() / on.len() as f64
    };
    let want = mean(&edge.maps.confidence_u, &r.mask) * mean(&edge.maps.confidence_v, &c.mask);
    let good = judge(&p, edge);
    assert!(good.keep, "{good:?}");
    assert!(
        (good.score - want).abs() < 1e-9 * want,
        "{} vs {want}",
        good.score
    );
    // The whole-crop form is smaller by the two mask fractions.
    let crop = judge(&ConfidencePruner::default(), good_edge());
    let frac = |m: &[bool]| m.iter().filter(|&&x| x).count() as f64 / m.len() as f64;
    assert!((crop.score - want * frac(&r.mask) * frac(&c.mask)).abs() < 1e-9 * want);
    // Confidences of at most 1.5 score at most 2.25.
    let low = judge(&p, low_confidence_edge());
    assert!(!low.keep && low.score <= 2.25, "{low:?}");
}

#[test]
fn chain_from_toml_prunes_and_records() {
    let cfg: ChainConfig = toml::from_str(
        r#"
        short_circuit = false
        [[pruners]]
        kind = "confidence"
        min_mean_product = 0.5
        [[pruners]]
        kind = "pose_consistency"
        max_rotation_deg = 10.0
        [pruners.pnp]
        seed = 3
        "#,
    )
    .unwrap();
    let mut chain = PrunerChain::from_config(&cfg);
    assert_eq!(chain.names(), ["confidence", "pose_consistency"]);

    // Current frame 1 with a good edge from 0 and a flipped one from 2.
    let (r, c, tracked) = nodes();
    let r2 = make_node(2, view(45.0), r.intrinsics, W, H, &ellipsoid());
    let flip = SE3::from_parts(
        SO3::exp(&Vector3::new(0.0, 0.0, std::f64::consts::PI)),
        Vector3::zeros(),
    );
    let bad = make_edge(
        &r2,
        &c,
        &(c.cam_from_obj * flip),
        &PredictionNoise::default(),
    );
    let mut g = graph_with(good_edge());
    g.add_node(r2).unwrap();
    g.add_edge(2, 1, bad).unwrap();
    assert_eq!(g.node(1).unwrap().cam_from_obj, tracked);
    let records = chain.prune(&mut g, 1, ellipsoid().diameter()).unwrap();
    assert_eq!(g.edge_pairs(), vec![(0, 1)]);
    assert_eq!(records.len(), 2);
    let dropped = records.iter().find(|r| !r.keep).unwrap();
    assert_eq!((dropped.u, dropped.v), (2, 1));
    // Without short-circuiting every pruner gave a verdict, with reasons.
    assert_eq!(dropped.verdicts.len(), 2);
    assert!(
        dropped.verdicts[0].keep && !dropped.verdicts[1].keep,
        "{dropped:?}"
    );
    assert_eq!(chain.log().len(), 2);
    let json = serde_json::to_string(chain.log()).unwrap();
    assert!(
        json.contains("pose_consistency") && json.contains("PnP"),
        "{json}"
    );
    let _ = r;

    // A typo in the configuration is an error naming the field.
    let err = toml::from_str::<ChainConfig>("[[pruners]]\nkind = \"chamfer\"\nmax_relativ = 0.1\n")
        .unwrap_err()
        .to_string();
    assert!(err.contains("max_relativ"), "{err}");
    let err = toml::from_str::<ChainConfig>("[[pruners]]\nkind = \"magic\"\n")
        .unwrap_err()
        .to_string();
    assert!(err.contains("magic"), "{err}");
    let err = chain.prune(&mut g, 1, 0.0).unwrap_err().to_string();
    assert!(err.contains("diameter"), "{err}");
}

/// Current frame 1 (truth at 20 degrees) tracked 25 degrees off, with
/// good edges from references at 0 and 40 degrees (frames 0 and 2) and,
/// if `flip`, a confident symmetry flip from a reference at 5 degrees
/// (frame 3).
fn lost_rotation_graph(good: &[usize], flip: bool) -> StructureGraph {
    off_tracked_graph(good, flip, |truth| {
        truth
            * SE3::from_parts(
                SO3::exp(&Vector3::new(0.0, 25f64.to_radians(), 0.0)),
                Vector3::zeros(),
            )
    })
}

/// The graph of [`lost_rotation_graph`] with the current frame tracked at
/// `tracked(truth)`.
fn off_tracked_graph(
    good: &[usize],
    flip: bool,
    tracked: impl Fn(SE3<f64>) -> SE3<f64>,
) -> StructureGraph {
    let e = ellipsoid();
    let k = Pinhole::new(280.0, 280.0, 64.0, 48.0);
    let mut c = make_node(1, view(20.0), k, W, H, &e);
    let truth = c.cam_from_obj;
    c.cam_from_obj = tracked(truth);
    let noise = PredictionNoise {
        sigma: 0.0005,
        outlier_fraction: 0.05,
        ..Default::default()
    };
    let mut g = StructureGraph::new();
    g.add_node(c.clone()).unwrap();
    for (frame, deg) in [(0usize, 0.0), (2, 40.0)] {
        if good.contains(&frame) {
            let r = make_node(frame, view(deg), k, W, H, &e);
            let edge = make_edge(&r, &c, &truth, &noise);
            g.add_node(r).unwrap();
            g.add_edge(frame, 1, edge).unwrap();
        }
    }
    if flip {
        let r = make_node(3, view(5.0), k, W, H, &e);
        let turn = SE3::from_parts(
            SO3::exp(&Vector3::new(0.0, 0.0, std::f64::consts::PI)),
            Vector3::zeros(),
        );
        let edge = make_edge(&r, &c, &(truth * turn), &noise);
        g.add_node(r).unwrap();
        g.add_edge(3, 1, edge).unwrap();
    }
    g
}

fn verdicts(
    p: &PoseConsistencyPruner,
    g: &StructureGraph,
) -> Vec<(usize, gsgtrack_prune::Verdict)> {
    g.edges_of(1)
        .into_iter()
        .map(|(u, v)| {
            let verdict = p
                .judge(&EdgeContext {
                    graph: g,
                    u,
                    v,
                    current: 1,
                    object_diameter: ellipsoid().diameter(),
                })
                .unwrap();
            eprintln!("edge {u}: {}", verdict.reason);
            (u, verdict)
        })
        .collect()
}

#[test]
fn pose_consistency_by_consensus_keeps_agreeing_edges_when_tracking_lost_the_rotation() {
    let plain = PoseConsistencyPruner::default();
    let consensus = PoseConsistencyPruner {
        consensus: true,
        ..PoseConsistencyPruner::default()
    };
    let g = lost_rotation_graph(&[0, 2], true);
    // Against the tracked pose, every edge disagrees by about 25 degrees
    // (the flip by far more): all are dropped, and the graph cannot
    // correct the rotation.
    for (u, v) in verdicts(&plain, &g) {
        assert!(!v.keep, "edge {u}: {}", v.reason);
        assert!(v.score > 20.0, "edge {u}: {}", v.score);
    }
    // The two good edges agree with each other and outvote the tracked
    // pose; the flip agrees with neither and is still dropped.
    for (u, v) in verdicts(&consensus, &g) {
        if u == 3 {
            assert!(!v.keep && v.score > 150.0, "flip: {}", v.reason);
        } else {
            assert!(v.keep && v.score < 3.0, "edge {u}: {}", v.reason);
            assert!(v.reason.contains("consensus (edge"), "{}", v.reason);
            assert!(v.reason.contains("2 of 4 agree"), "{}", v.reason);
        }
    }
    // One edge against the tracked pose is a tie, which the tracked pose
    // wins: a single edge cannot overrule tracking.
    let single = lost_rotation_graph(&[0], false);
    let v = verdicts(&consensus, &single);
    assert!(!v[0].1.keep, "{}", v[0].1.reason);
    assert!(
        v[0].1
            .reason
            .contains("consensus (tracked pose, 1 of 2 agree)"),
        "{}",
        v[0].1.reason
    );
    // With the tracked pose right, consensus changes nothing.
    assert_eq!(
        judge(&consensus, good_edge()).keep,
        judge(&plain, good_edge()).keep
    );
}

/// The number that follows `key` in `text`.
fn number_after(text: &str, key: &str) -> f64 {
    let rest = &text[text
        .find(key)
        .unwrap_or_else(|| panic!("no {key:?} in {text}"))
        + key.len()..];
    let end = rest
        .find(|c: char| !(c.is_ascii_digit() || c == '.'))
        .unwrap_or(rest.len());
    rest[..end]
        .parse()
        .unwrap_or_else(|_| panic!("no number after {key:?} in {text}"))
}

#[test]
fn pose_consistency_by_translation_consensus_keeps_edges_when_the_tracked_distance_drifted() {
    let plain = PoseConsistencyPruner::default();
    let by_position = PoseConsistencyPruner {
        translation_consensus: true,
        ..PoseConsistencyPruner::default()
    };
    // Tracked 0.4 diameters too far along the viewing axis (a model whose
    // scale drifted), the rotation right.
    let drift = 0.4 * ellipsoid().diameter();
    let farther =
        |truth: SE3<f64>| SE3::from_parts(SO3::identity(), Vector3::new(0.0, 0.0, drift)) * truth;
    let g = off_tracked_graph(&[0, 2], true, farther);
    // Against the tracked position both good edges are dropped for their
    // translation, although their rotation agrees.
    for (u, v) in verdicts(&plain, &g) {
        assert!(!v.keep, "edge {u}: {}", v.reason);
        if u != 3 {
            assert!(v.score < 3.0, "edge {u}: {}", v.reason);
            let t = number_after(&v.reason, "translation ");
            assert!((0.35..0.45).contains(&t), "{}", v.reason);
        }
    }
    // They agree with each other on the position and outvote the tracked
    // one; the flip fails the rotation test and does not vote.
    for (u, v) in verdicts(&by_position, &g) {
        if u == 3 {
            assert!(!v.keep && v.score > 150.0, "flip: {}", v.reason);
            assert!(!v.reason.contains("consensus"), "{}", v.reason);
        } else {
            assert!(v.keep, "edge {u}: {}", v.reason);
            assert!(
                v.reason.contains("consensus position (edge") && v.reason.contains("2 of 3 agree;"),
                "{}",
                v.reason
            );
            // Near the consensus, 0.4 diameters from the tracked position.
            assert!(
                number_after(&v.reason, "translation ") < 0.1,
                "{}",
                v.reason
            );
            let t = number_after(&v.reason, "agree; ");
            assert!((0.35..0.45).contains(&t), "{}", v.reason);
        }
    }
    // One edge against the tracked position is a tie, which tracking wins.
    let single = off_tracked_graph(&[0], false, farther);
    let v = verdicts(&by_position, &single);
    assert!(!v[0].1.keep, "{}", v[0].1.reason);
    assert!(
        v[0].1
            .reason
            .contains("consensus position (tracked; 1 of 2 agree; 0.3"),
        "{}",
        v[0].1.reason
    );
    // A rotation that tracking lost is still judged against the tracked
    // rotation: translation consensus does not let the edges outvote it.
    for (u, v) in verdicts(&by_position, &lost_rotation_graph(&[0, 2], false)) {
        assert!(!v.keep && v.score > 20.0, "edge {u}: {}", v.reason);
    }
    // With the tracked pose right, it changes nothing.
    assert_eq!(
        judge(&by_position, good_edge()).keep,
        judge(&plain, good_edge()).keep
    );
}

/// The current frame's side replaced by a smooth surface near the object's
/// median depth along each pixel's ray, at normal confidence: a pair prior
/// that failed on one view while the relative pose stayed right.
fn median_surface_edge() -> Edge {
    let (r, c, _) = nodes();
    let mut e = good_edge();
    // Edge frame = the reference camera; the current camera's points.
    let cam_c_from_edge = c.cam_from_obj * r.cam_from_obj.inverse();
    let mut zs: Vec<f32> = (0..c.mask.len())
        .filter(|&i| c.mask[i])
        .map(|i| c.depth[i])
        .collect();
    zs.sort_by(f32::total_cmp);
    let z_med = f64::from(zs[zs.len() / 2]);
    for i in 0..c.mask.len() {
        if c.mask[i] {
            let x = (i % W) as f64 / W as f64;
            let z = z_med * (1.0 + 0.03 * (6.0 * x).sin());
            let (px, py) = ((i % W) as f64 + 0.5, (i / W) as f64 + 0.5);
            let p = cam_c_from_edge
                .inverse()
                .act(&c.intrinsics.unproject(px, py, z));
            e.maps.points_v[i] = [p.x as f32, p.y as f32, p.z as f32];
        }
    }
    e
}

#[test]
fn pointwise_drops_a_side_whose_depths_belong_to_another_surface() {
    // This scene's good pairs score under 0.01 (0.5 mm noise on a 12 cm
    // ellipsoid); the surface at the median depth 0.05.
    let p = PointwisePruner {
        max_relative: 0.03,
        ..PointwisePruner::default()
    };
    let good = judge(&p, good_edge());
    assert!(good.keep, "{good:?}");
    let bad = judge(&p, median_surface_edge());
    assert!(
        !bad.keep && bad.score > 3.0 * good.score,
        "{bad:?} vs {good:?}"
    );
    assert!(bad.reason.contains("frame 1"), "{}", bad.reason);
    // The reference side is judged as well.
    let bad_ref = judge(&p, garbage_edge());
    assert!(!bad_ref.keep, "{bad_ref:?}");
    assert!(bad_ref.reason.contains("frame 0"), "{}", bad_ref.reason);
    // Each side aligned on its own: the flip's geometry passes (pose
    // consistency's job), like the Chamfer pruner's.
    assert!(judge(&p, flipped_edge()).keep);
}

#[test]
fn pointwise_median_is_the_median_of_the_pixel_distances() {
    let (r, _, _) = nodes();
    // Every predicted point is the node's own point moved 2 mm along x,
    // but the first fifth (in pixel order) of them 50 mm: the median
    // ignores them.
    let on: Vec<usize> = (0..r.mask.len())
        .filter(|&i| r.mask[i] && r.depth[i] > 0.0)
        .collect();
    let mut points = vec![[0.0f32; 3]; r.mask.len()];
    for (k, &i) in on.iter().enumerate() {
        let d = if k < on.len() / 5 { 0.05 } else { 0.002 };
        let q = r.point_obj(i) + Vector3::new(d, 0.0, 0.0);
        points[i] = [q.x as f32, q.y as f32, q.z as f32];
    }
    let conf = vec![5.0f32; r.mask.len()];
    let id = Sim3::identity();
    let m = median_pixel_distance(&id, &r, &points, &conf, 2.0).unwrap();
    assert!((m - 0.002).abs() < 1e-6, "{m}");
    // Too few confident pixels: a reason, not a number.
    let low = vec![1.0f32; r.mask.len()];
    let err = median_pixel_distance(&id, &r, &points, &low, 2.0).unwrap_err();
    assert!(err.contains("only 0 confident pixels"), "{err}");
}

/// Frame 1 seen from reference frames 0, 2 and 3, tracked at `tracked`
/// (its depth rendered there, as the tracker's model would), with good
/// pairs except where `garbage` names the reference frame whose pair
/// failed on frame 1's side.
fn three_edges(tracked: SE3<f64>, garbage: Option<usize>) -> StructureGraph {
    let e = ellipsoid();
    let k = Pinhole::new(280.0, 280.0, 64.0, 48.0);
    let truth = make_node(1, view(20.0), k, W, H, &e);
    let mut g = StructureGraph::new();
    g.add_node(make_node(1, tracked, k, W, H, &e)).unwrap();
    for (f, deg) in [(0, 0.0), (2, -10.0), (3, 45.0)] {
        let r = make_node(f, view(deg), k, W, H, &e);
        let mut edge = make_edge(
            &r,
            &truth,
            &truth.cam_from_obj,
            &PredictionNoise {
                sigma: 0.0005,
                seed: f as u64,
                ..Default::default()
            },
        );
        if garbage == Some(f) {
            let cam_c_from_edge = truth.cam_from_obj * r.cam_from_obj.inverse();
            for i in 0..truth.mask.len() {
                if truth.mask[i] {
                    let (px, py) = ((i % W) as f64 + 0.5, (i / W) as f64 + 0.5);
                    let p = cam_c_from_edge
                        .inverse()
                        .act(&truth.intrinsics.unproject(px, py, 0.45));
                    edge.maps.points_v[i] = [p.x as f32, p.y as f32, p.z as f32];
                }
            }
        }
        g.add_node(r).unwrap();
        g.add_edge(f, 1, edge).unwrap();
    }
    g
}

fn judge_all(p: &PointwisePruner, g: &StructureGraph) -> Vec<gsgtrack_prune::Verdict> {
    [0, 2, 3]
        .iter()
        .map(|&u| {
            let v = p
                .judge(&EdgeContext {
                    graph: g,
                    u,
                    v: 1,
                    current: 1,
                    object_diameter: ellipsoid().diameter(),
                })
                .unwrap();
            eprintln!("{u} -> 1: {}", v.reason);
            v
        })
        .collect()
}

#[test]
fn pointwise_keeps_the_edges_when_the_tracked_pose_is_off_and_drops_the_odd_one() {
    // Good pairs at the right pose score under 0.01 in this scene.
    let p = PointwisePruner {
        max_relative: 0.012,
        ..PointwisePruner::default()
    };
    let alone = PointwisePruner {
        consensus_ratio: 0.0,
        ..p.clone()
    };
    // Tracked 15 degrees off: every good edge scores beyond the threshold,
    // and the threshold alone would drop them all.
    let off = view(20.0)
        * SE3::from_parts(
            SO3::exp(&Vector3::new(0.0, 15f64.to_radians(), 0.0)),
            Vector3::zeros(),
        );
    let g = three_edges(off, None);
    let v = judge_all(&alone, &g);
    assert!(v.iter().all(|v| !v.keep && v.score > 0.012), "{v:?}");
    // Compared with the frame's other edges, none stands out.
    let v = judge_all(&p, &g);
    assert!(v.iter().all(|v| v.keep), "{v:?}");
    assert!(v[0].reason.contains("best other edge"), "{}", v[0].reason);
    // Tracked well, the pair that failed on frame 1 is the odd one out.
    let g = three_edges(view(20.0), Some(3));
    let v = judge_all(&p, &g);
    assert!(v[0].keep && v[1].keep, "{v:?}");
    assert!(!v[2].keep && v[2].score > 3.0 * v[0].score, "{v:?}");
}

/// The current view's points turned `deg` degrees about the reference
/// camera (the edge frame's origin): a pair whose relative rotation is off,
/// which places the object laterally off in the current camera.
fn turned_edge(deg: f64) -> Edge {
    let mut e = good_edge();
    let r = SO3::exp(&Vector3::new(0.0, deg.to_radians(), 0.0));
    for p in &mut e.maps.points_v {
        let q = r.act(&Vector3::new(
            f64::from(p[0]),
            f64::from(p[1]),
            f64::from(p[2]),
        ));
        *p = [q.x as f32, q.y as f32, q.z as f32];
    }
    e
}

#[test]
fn pose_consistency_can_let_the_rotation_explain_the_position() {
    let plain = PoseConsistencyPruner::default();
    let allowing = PoseConsistencyPruner {
        translation_allows_rotation: true,
        ..PoseConsistencyPruner::default()
    };
    // Turned 8 degrees about the reference camera, 0.45 m from the object:
    // the object lands about 6 cm (half a diameter) off, beyond tau_t.
    let v = judge(&plain, turned_edge(8.0));
    assert!(!v.keep, "{}", v.reason);
    assert!((6.0..10.0).contains(&v.score), "{}", v.reason);
    let t = number_after(&v.reason, "translation ");
    assert!(t > 0.3, "{}", v.reason);
    // Its rotation disagreement explains that offset: kept, the tolerance
    // widened by theta * distance / diameter.
    let w = judge(&allowing, turned_edge(8.0));
    assert!(w.keep, "{}", w.reason);
    let max = number_after(&w.reason, "diameter (max ");
    let want = 0.25 + v.score.to_radians() * 0.45 / ellipsoid().diameter();
    assert!((max - want).abs() < 0.05, "{max} vs {want}: {}", w.reason);
    // A good edge and a flip are judged as before.
    assert!(judge(&allowing, good_edge()).keep);
    assert!(!judge(&allowing, flipped_edge()).keep);
    // A failed current-view surface with the right relative pose moves the
    // position without turning the pose: no wider tolerance for it.
    let m = judge(&allowing, median_surface_edge());
    let mp = judge(&plain, median_surface_edge());
    assert_eq!(m.keep, mp.keep, "{} / {}", m.reason, mp.reason);
    assert!(
        number_after(&m.reason, "diameter (max ") < 0.25 + 0.1,
        "{}",
        m.reason
    );
}

#[test]
fn pose_consistency_can_judge_the_position_across_the_viewing_ray_only() {
    let plain = PoseConsistencyPruner::default();
    let lateral = PoseConsistencyPruner {
        translation_lateral_only: true,
        ..PoseConsistencyPruner::default()
    };
    let d = ellipsoid().diameter();
    // Tracked 0.4 diameters too far along the viewing axis: both good edges
    // are dropped against the whole offset, kept across the ray.
    let farther = |truth: SE3<f64>| {
        let ray = truth.translation().normalize();
        SE3::from_parts(*truth.rotation(), truth.translation() + ray * (0.4 * d))
    };
    let g = off_tracked_graph(&[0, 2], true, farther);
    for ((u, p), (_, l)) in verdicts(&plain, &g).into_iter().zip(verdicts(&lateral, &g)) {
        if u == 3 {
            // The flip fails the rotation test either way.
            assert!(!p.keep && !l.keep && l.score > 150.0, "flip: {}", l.reason);
            continue;
        }
        assert!(!p.keep, "edge {u}: {}", p.reason);
        assert!(l.keep, "edge {u}: {}", l.reason);
        assert!(
            number_after(&l.reason, "translation ") < 0.1,
            "{}",
            l.reason
        );
        let along = number_after(&l.reason, "ray (-");
        assert!((0.35..0.45).contains(&along), "{}", l.reason);
    }
    // Tracked 0.4 diameters off across the ray: dropped either way.
    let aside = |truth: SE3<f64>| {
        let ray = truth.translation().normalize();
        let across = ray.cross(&Vector3::new(0.0, 1.0, 0.0)).normalize();
        SE3::from_parts(*truth.rotation(), truth.translation() + across * (0.4 * d))
    };
    for (u, l) in verdicts(&lateral, &off_tracked_graph(&[0, 2], false, aside)) {
        assert!(!l.keep, "edge {u}: {}", l.reason);
        let t = number_after(&l.reason, "translation ");
        assert!((0.35..0.45).contains(&t), "{}", l.reason);
    }
    // With the tracked pose right, it changes nothing.
    assert_eq!(
        judge(&lateral, good_edge()).keep,
        judge(&plain, good_edge()).keep
    );
}
