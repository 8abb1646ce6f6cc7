//! The Gaussian model's growth and supervision: the three-class occlusion
//! rule, depth seeded from the structure graph's edges where the model does
//! not cover the mask, and insertion there by step 9.

#![allow(clippy::unwrap_used)] // test code: a panic is the failure report

use gsgtrack_lie::rng::Rng;
use gsgtrack_lie::{SE3, Sim3};
use gsgtrack_splat::{CpuRenderer, LearningRates};
use gsgtrack_structure::{Edge, Pinhole, Pointmaps, StructureGraph};
use gsgtrack_track::insert::candidates;
use gsgtrack_track::keyframes::{Keyframe, KeyframeStore};
use gsgtrack_track::map::GaussianMap;
use gsgtrack_track::mapping::map_keyframe;
use gsgtrack_track::occlusion::{OcclusionConfig, PixelClass, alpha_loss, classify};
use gsgtrack_track::structure::{DepthFit, fit_edges_to_model, node_of, seed_missing_depth};
use gsgtrack_track::{Frame, TrackerConfig, View};
use nalgebra::Vector3;

const W: usize = 32;

/// A 32 x 32 frame whose mask
/// is the square `[8, 24)^2`, with an optional occluder bar over rows
/// 14..18 that hides the square's middle.
fn frame(occluder: bool) -> Frame {
    let inside = |x: usize, y: usize| (8..24).contains(&x) && (8..24).contains(&y);
    let bar = |y: usize| (14..18).contains(&y);
    let mask = (0..W * W)
        .map(|i| inside(i % W, i / W) && !(occluder && bar(i / W)))
        .collect();
    Frame {
        index: 0,
        width: W,
        height: W,
        rgb: (0..3 * W * W).map(|i| ((i / 3) % 5) as f32 / 5.0).collect(),
        mask,
        occluder: occluder.then(|| (0..W * W).map(|i| bar(i / W)).collect()),
        intrinsics: Pinhole::new(40.0, 40.0, 16.0, 16.0),
        depth: None,
    }
}

/// The crop of `f`: a margin of half the mask's side on each side makes
/// it the whole frame (checked).
fn view_of(f: &Frame) -> View {
    let v = View::of(f, [W, W], 0.5).unwrap();
    assert_eq!(
        (v.intrinsics.fx, v.intrinsics.cx),
        (40.0, 16.0),
        "the crop is the frame"
    );
    v
}

#[test]
fn the_rule_takes_the_occluder_mask_then_the_hull_and_asks_nothing_of_unknown_pixels() {
    let cfg = OcclusionConfig::default();
    let f = frame(true);
    let v = view_of(&f);
    let c = classify(&v, &cfg);
    let at = |x: usize, y: usize| c[y * W + x];
    assert_eq!(at(12, 10), PixelClass::Object);
    // Under the bar, its 2-pixel dilation, and the bar beyond the square:
    // the occluder mask says "unknown" wherever the hand is.
    assert_eq!(at(12, 15), PixelClass::Unknown);
    assert_eq!(at(2, 12), PixelClass::Unknown);
    assert_eq!(at(2, 15), PixelClass::Unknown);
    assert_eq!(at(2, 2), PixelClass::Background);
    // Without occluder masks the hull gaps stand in: only the bar inside
    // the square's hull (dilated) is unknown; the bar outside it is
    // background.
    let no_masks = OcclusionConfig {
        occluder_masks: false,
        ..cfg.clone()
    };
    let c = classify(&v, &no_masks);
    assert_eq!(c[15 * W + 12], PixelClass::Unknown);
    assert_eq!(c[15 * W + 2], PixelClass::Background);
    // No rule for gaps at all: the bar is background.
    let none = OcclusionConfig {
        occluder_masks: false,
        hull_gaps: false,
        ..cfg.clone()
    };
    assert_eq!(classify(&v, &none)[15 * W + 12], PixelClass::Background);
    // The alpha terms: pulled up on the object, down on the background,
    // nothing on unknown pixels.
    let c = classify(&v, &cfg);
    let alpha = vec![0.25f32; W * W];
    let (value, grad) = alpha_loss(&alpha, &c, 2.0);
    let n = (W * W) as f64;
    let count = |k: PixelClass| c.iter().filter(|&&x| x == k).count() as f64;
    let want = 2.0 * (0.75 * count(PixelClass::Object) + 0.25 * count(PixelClass::Background)) / n;
    assert!((value - want).abs() < 1e-9, "{value} vs {want}");
    for (g, k) in grad.iter().zip(&c) {
        let expect = match k {
            PixelClass::Object => -2.0 / n,
            PixelClass::Background => 2.0 / n,
            PixelClass::Unknown => 0.0,
        };
        assert!((f64::from(*g) - expect).abs() < 1e-9);
    }
}

/// A plane 0.5 m ahead of camera `u` (identity), seen by node `v` from
/// the same place: the edge's pointmaps hold the plane in u's frame at
/// half the metric scale (as DUSt3R's are up to scale).
fn plane_graph(v_depth: Vec<f32>) -> (StructureGraph, View) {
    let f = frame(false);
    let v = view_of(&f);
    let n = v.pixels();
    let pose = SE3::from_translation(Vector3::new(0.0, 0.0, 0.0));
    let mut g = StructureGraph::new();
    let mut u_node = node_of(&v, pose, vec![0.5; n], vec![5.0; n]);
    u_node.frame = 0;
    g.add_node(u_node).unwrap();
    let mut v_node = node_of(&v, pose, v_depth, vec![1.0; n]);
    v_node.frame = 1;
    g.add_node(v_node).unwrap();
    let plane: Vec<[f32; 3]> = (0..n)
        .map(|i| {
            let p = v.intrinsics.unproject_pixel(i, W, 0.25);
            [p.x as f32, p.y as f32, p.z as f32]
        })
        .collect();
    let maps = Pointmaps {
        points_u: plane.clone(),
        points_v: plane,
        confidence_u: vec![5.0; n],
        confidence_v: vec![5.0; n],
    };
    let s = Sim3::new(*pose.rotation(), *pose.translation(), 2.0).unwrap();
    g.add_edge(0, 1, Edge::new(maps, s)).unwrap();
    (g, v)
}

#[test]
fn seeding_gives_uncovered_mask_pixels_the_edges_depth_and_keeps_the_rest() {
    let f = frame(false);
    let n = W * W;
    // The model covers the left half of the square (at a slightly wrong
    // depth the optimisation would correct); the right half has none.
    let depth: Vec<f32> = (0..n)
        .map(|i| if f.mask[i] && i % W < 16 { 0.49 } else { 0.0 })
        .collect();
    let (mut g, _) = plane_graph(depth.clone());
    let seeded = seed_missing_depth(&mut g, 1, 2.0, false);
    let right = (0..n).filter(|&i| f.mask[i] && i % W >= 16).count();
    assert_eq!(seeded, right);
    let d = &g.node(1).unwrap().depth;
    for (i, &di) in d.iter().enumerate() {
        if !f.mask[i] {
            assert_eq!(di, 0.0, "pixel {i} off the mask");
        } else if i % W < 16 {
            assert_eq!(di, 0.49, "pixel {i} kept");
        } else {
            assert!((di - 0.5).abs() < 1e-5, "pixel {i}: {di}");
        }
    }
    // Below the confidence threshold nothing is seeded.
    let (mut g, _) = plane_graph(depth);
    assert_eq!(seed_missing_depth(&mut g, 1, 6.0, false), 0);
}

#[test]
fn flying_pixels_confident_by_chance_are_not_seeded_under_the_neighbourhood_rule() {
    let f = frame(false);
    let n = W * W;
    // The square's outer 2-pixel ring flies (1.6 times deeper, confidence
    // 1.5, below the threshold of 2) except every fifth of its pixels,
    // confident by chance (2.5).
    let ring = |i: usize| {
        let (x, y) = (i % W, i / W);
        f.mask[i] && !((10..22).contains(&x) && (10..22).contains(&y))
    };
    let lucky = |i: usize| ring(i) && i.is_multiple_of(5);
    let seeded = |whole: bool| {
        let (mut g, v) = plane_graph(vec![0.0; n]);
        let e = g.edge_mut(0, 1).unwrap();
        for i in (0..n).filter(|&i| ring(i)) {
            let p = v.intrinsics.unproject_pixel(i, W, 0.25 * 1.6);
            e.maps.points_v[i] = [p.x as f32, p.y as f32, p.z as f32];
            e.maps.confidence_v[i] = if lucky(i) { 2.5 } else { 1.5 };
        }
        seed_missing_depth(&mut g, 1, 2.0, whole);
        g.node(1).unwrap().depth.clone()
    };
    // Pixel by pixel, the lucky ones are seeded at the flying depth.
    let alone = seeded(false);
    assert!((0..n).any(lucky));
    for i in (0..n).filter(|&i| ring(i)) {
        let expect = if lucky(i) { 0.8 } else { 0.0 };
        assert!((alone[i] - expect).abs() < 1e-5, "pixel {i}: {}", alone[i]);
    }
    // Over the whole window none is, and the surface loses only the
    // one-pixel rim beside the ring.
    let whole = seeded(true);
    for i in (0..n).filter(|&i| f.mask[i]) {
        let (x, y) = (i % W, i / W);
        let inner = (11..21).contains(&x) && (11..21).contains(&y);
        let expect = if inner { 0.5 } else { 0.0 };
        assert!((whole[i] - expect).abs() < 1e-5, "pixel {i}: {}", whole[i]);
    }
}

#[test]
fn the_edges_pointmap_is_bent_onto_the_model_where_it_covers_before_seeding() {
    let f = frame(false);
    let n = W * W;
    let x_of = |i: usize| ((i % W) as f64 + 0.5) / W as f64 * 2.0 - 1.0;
    // The model covers the left half of the square, 2% nearer than the
    // edge's plane (0.5 m) and tilted by 10% across the image; the right
    // half is uncovered.
    let covered = |i: usize| f.mask[i] && i % W < 16;
    let model_depth = |i: usize| 0.49 * (1.0 + 0.1 * x_of(i));
    let rendered: Vec<f32> = (0..n)
        .map(|i| {
            if covered(i) {
                model_depth(i) as f32
            } else {
                0.0
            }
        })
        .collect();
    let seeded_after = |fit: DepthFit| {
        let (mut g, _) = plane_graph(rendered.clone());
        let corrected = fit_edges_to_model(&mut g, 1, &rendered, 2.0, fit);
        seed_missing_depth(&mut g, 1, 2.0, false);
        (corrected, g.node(1).unwrap().depth.clone())
    };
    // No fit: the right half gets the edge's own depth.
    let (c, d) = seeded_after(DepthFit::None);
    assert!(c.is_empty());
    let right: Vec<usize> = (0..n).filter(|&i| f.mask[i] && i % W >= 16).collect();
    assert!(right.iter().all(|&i| (d[i] - 0.5).abs() < 1e-5));
    // One factor: the covered half's mean ratio (0.98 times the tilt's
    // mean over the left half, where x < 0).
    let (c, d) = seeded_after(DepthFit::Scale);
    assert_eq!(c.len(), 1);
    let mean_ratio = (0..n)
        .filter(|&i| covered(i))
        .map(|i| model_depth(i) / 0.5)
        .sum::<f64>()
        / (0..n).filter(|&i| covered(i)).count() as f64;
    assert_eq!(c[0].0, 0, "the edge's source");
    assert!(
        (c[0].1 - mean_ratio).abs() < 1e-6,
        "{:?} against {mean_ratio}",
        c[0]
    );
    for &i in &right {
        assert!(
            (f64::from(d[i]) - 0.5 * mean_ratio).abs() < 1e-4,
            "pixel {i}: {} against {}",
            d[i],
            0.5 * mean_ratio
        );
    }
    // Affine: the model's tilt continues into the uncovered half.
    let (_, d) = seeded_after(DepthFit::Affine);
    for &i in &right {
        assert!(
            (f64::from(d[i]) - model_depth(i)).abs() < 1e-4,
            "pixel {i}: {} against {}",
            d[i],
            model_depth(i)
        );
    }
    // The covered pixels keep the model's depth.
    assert!((0..n).filter(|&i| covered(i)).all(|i| d[i] == rendered[i]));
    // Too few covered pixels (under 30): the edge is left as it is.
    let sparse: Vec<f32> = (0..n)
        .map(|i| {
            if covered(i) && i % 5 == 0 {
                rendered[i]
            } else {
                0.0
            }
        })
        .collect();
    let few = (0..n).filter(|&i| sparse[i] > 0.0).count();
    assert!(few < 30, "{few}");
    let (mut g, _) = plane_graph(sparse.clone());
    assert!(fit_edges_to_model(&mut g, 1, &sparse, 2.0, DepthFit::Scale).is_empty());
}

#[test]
fn step_9_inserts_gaussians_where_the_model_leaves_the_mask_uncovered() {
    let f = frame(false);
    let v = view_of(&f);
    let n = v.pixels();
    let pose = SE3::from_translation(Vector3::new(0.0, 0.0, 0.5));
    // A model of the left half of the square only.
    let mut map = GaussianMap::new(LearningRates::default()).unwrap();
    let points: Vec<Option<Vector3<f64>>> = (0..n)
        .map(|i| (v.mask[i] && i % W < 16).then(|| v.intrinsics.unproject_pixel(i, W, 0.5)))
        .collect();
    let cands = candidates(&v, &pose, &points, &vec![5.0; n], None);
    let mut rng = Rng::new(1);
    map.insert(&v, &cands, 8, 200, 0, 0, &mut rng);
    let mut r = CpuRenderer::new();
    let covered = |map: &GaussianMap, r: &mut CpuRenderer| -> usize {
        let out = map.render(r, &v, &pose).unwrap();
        (0..n)
            .filter(|&i| v.mask[i] && i % W >= 20 && out.alpha[i] > 0.5)
            .count()
    };
    let before = covered(&map, &mut r);
    // The depth target of the whole square (what seeding gives).
    let depth: Vec<f32> = (0..n).map(|i| if v.mask[i] { 0.5 } else { 0.0 }).collect();
    let mut cfg = TrackerConfig::default();
    cfg.mapping.iterations = 10;
    let out = map_keyframe(
        &mut r,
        &mut map,
        &KeyframeStore::new(),
        &v,
        pose,
        &depth,
        &vec![5.0; n],
        &cfg,
        &mut rng,
    )
    .unwrap();
    let after = covered(&map, &mut r);
    let right = (0..n).filter(|&i| v.mask[i] && i % W >= 20).count();
    assert!(out.inserted > 0, "nothing inserted");
    assert!(
        before * 10 < right && after * 10 > 8 * right,
        "right quarter covered {before} -> {after} of {right} pixels"
    );
}

/// A keyframe of `view` at `cam_from_obj` as mask-based pruning reads it
/// (pruning looks at the view's masks, the pose and the surround only).
fn pruning_keyframe(
    view: View,
    cam_from_obj: SE3<f64>,
    surround: Option<gsgtrack_track::Surround>,
) -> Keyframe {
    let n = view.pixels();
    Keyframe {
        view,
        cam_from_obj,
        depth: vec![0.0; n],
        confidence: vec![1.0; n],
        surround,
    }
}

/// The names of the Gaussians (one per named object-frame point) that
/// mask-based pruning under `rule` keeps with `store`.
fn kept_by_pruning<'a>(
    named: &[(&'a str, [f32; 3])],
    store: &KeyframeStore,
    rule: &gsgtrack_track::mapping::PruneRule,
) -> Vec<&'a str> {
    use gsgtrack_splat::{Adam, GaussianModel};
    let mut model = GaussianModel::new(0).unwrap();
    for (_, p) in named {
        model.push(*p, [1.0, 0.0, 0.0, 0.0], [0.01; 3], 0.9, [0.5; 3]);
    }
    let tags = vec![0; named.len()];
    let mut map =
        GaussianMap::from_parts(model, Adam::new(LearningRates::default()), tags).unwrap();
    gsgtrack_track::mapping::prune_outside_masks(
        &mut map,
        store,
        None,
        rule,
        &OcclusionConfig::default(),
    );
    named
        .iter()
        .filter(|(_, p)| map.model().means.contains(p))
        .map(|(name, _)| *name)
        .collect()
}

/// The default rule of the tests below (two keyframes, a 1-pixel margin,
/// the majority of all keyframes that see it).
const RULE: gsgtrack_track::mapping::PruneRule = gsgtrack_track::mapping::PruneRule {
    need: 2,
    margin_px: 1,
    majority: true,
    unsupported: false,
    beyond_crop_by_border: false,
    majority_of_judged: false,
    far_px: 0,
};

/// Mask-based pruning, rule by rule, on two keyframes of the occluded
/// square (the occluder bar crosses the whole crop, so it reaches the
/// crop's border on both sides).
#[test]
fn mask_based_pruning_removes_background_and_by_its_switches_more() {
    use gsgtrack_track::mapping::PruneRule;
    let f = frame(true);
    let v = view_of(&f);
    let pose = SE3::from_translation(Vector3::new(0.0, 0.0, 0.5));
    let kf = || pruning_keyframe(v.clone(), pose, None);
    let store = KeyframeStore::from_vec(vec![kf(), kf()]);
    // Object-frame points (camera depth 0.5) seen at pixel (u, v).
    let at = |u: f64, y: f64| [((u - 16.0) / 80.0) as f32, ((y - 16.0) / 80.0) as f32, 0.0];
    let named = [
        ("object", at(12.5, 10.5)),
        ("background", at(2.5, 2.5)),
        ("under the occluder only", at(20.5, 15.5)),
        ("beyond the crop, next to background", at(-4.5, 4.5)),
        ("beyond the crop, next to the occluder", at(-4.5, 15.5)),
    ];
    let kept = |rule: PruneRule| kept_by_pruning(&named, &store, &rule);
    let base = RULE;
    assert_eq!(
        kept(base),
        [
            "object",
            "under the occluder only",
            "beyond the crop, next to background",
            "beyond the crop, next to the occluder"
        ]
    );
    assert_eq!(
        kept(PruneRule {
            beyond_crop_by_border: true,
            ..base
        }),
        [
            "object",
            "under the occluder only",
            "beyond the crop, next to the occluder"
        ]
    );
    assert_eq!(
        kept(PruneRule {
            unsupported: true,
            ..base
        }),
        [
            "object",
            "beyond the crop, next to background",
            "beyond the crop, next to the occluder"
        ]
    );
    // One keyframe is not enough for any rule.
    assert_eq!(kept(PruneRule { need: 3, ..base }).len(), 5);
}

/// Under the majority rule a keyframe that sees a Gaussian on an unknown
/// pixel (the hand) abstains with `majority_of_judged`; without, it votes
/// to keep it, so what hides behind the hand in most views stays.
#[test]
fn keyframes_that_see_a_gaussian_under_the_hand_abstain_from_the_majority() {
    use gsgtrack_track::mapping::PruneRule;
    let pose = SE3::from_translation(Vector3::new(0.0, 0.0, 0.5));
    let kf = |occluded: bool| pruning_keyframe(view_of(&frame(occluded)), pose, None);
    // Three keyframes with the hand's bar over rows 14..18, two without.
    let store = KeyframeStore::from_vec(vec![kf(true), kf(true), kf(true), kf(false), kf(false)]);
    let at = |u: f64, y: f64| [((u - 16.0) / 80.0) as f32, ((y - 16.0) / 80.0) as f32, 0.0];
    let named = [
        ("object", at(12.5, 10.5)),
        ("object under the bar", at(12.5, 15.5)),
        ("beside the object, under the bar in three", at(2.5, 15.5)),
        ("background", at(2.5, 2.5)),
    ];
    let kept = |majority_of_judged: bool| {
        let rule = PruneRule {
            majority_of_judged,
            ..RULE
        };
        kept_by_pruning(&named, &store, &rule)
    };
    // Background in two of five: no majority of all five.
    assert_eq!(
        kept(false),
        [
            "object",
            "object under the bar",
            "beside the object, under the bar in three"
        ]
    );
    // The three that see it on the hand abstain: background in both that
    // judge it. The object under the bar is on the mask where it is judged.
    assert_eq!(kept(true), ["object", "object under the bar"]);
}

/// Beyond a keyframe's crop, a hand that reaches the crop's border leaves
/// every projection there undecided, so Gaussians that drift beside the
/// hand were never pruned; the surround (the frame's masks over a window
/// three times the crop) tells background from hand there.
#[test]
fn pruning_beyond_the_crop_reads_the_surround_masks() {
    use gsgtrack_track::Surround;
    // A 96 x 96 frame, the object the square [40, 56)^2, a hand (bar)
    // over rows 46..50 from the left edge to the square's middle.
    const F: usize = 96;
    let square = |x: usize, y: usize| (40..56).contains(&x) && (40..56).contains(&y);
    let bar = |x: usize, y: usize| (46..50).contains(&y) && x < 48;
    let f = Frame {
        index: 0,
        width: F,
        height: F,
        rgb: vec![0.5; 3 * F * F],
        mask: (0..F * F)
            .map(|i| square(i % F, i / F) && !bar(i % F, i / F))
            .collect(),
        occluder: Some((0..F * F).map(|i| bar(i % F, i / F)).collect()),
        intrinsics: Pinhole::new(40.0, 40.0, 48.0, 48.0),
        depth: None,
    };
    // The crop is [32, 64)^2 at scale 1; the surround the whole frame at a
    // third of that.
    let v = View::of(&f, [32, 32], 0.5).unwrap();
    assert_eq!((v.crop.x0, v.crop.y0, v.crop.scale), (32.0, 32.0, 1.0));
    let s = Surround::of(&f, &v.crop, 3.0);
    assert_eq!((s.crop.x0, s.crop.y0, s.crop.width), (0.0, 0.0, 32));
    assert!((s.crop.scale - 1.0 / 3.0).abs() < 1e-12);
    // Crop pixel (-12.5, -1.5) is frame pixel (19.5, 30.5), surround pixel (6, 10).
    assert_eq!(s.crop.pixel_from(&v.crop, -12.5, -1.5), Some(10 * 32 + 6));
    assert_eq!(s.crop.pixel_from(&v.crop, 70.0, 0.0), None);
    let pose = SE3::from_translation(Vector3::new(0.0, 0.0, 0.5));
    let store = |surround: Option<Surround>| {
        let kf = pruning_keyframe(v.clone(), pose, surround);
        KeyframeStore::from_vec(vec![kf.clone(), kf])
    };
    // Object-frame points (camera depth 0.5) seen at frame pixel (u, v).
    let at = |u: f64, y: f64| [((u - 48.0) / 80.0) as f32, ((y - 48.0) / 80.0) as f32, 0.0];
    let named = [
        ("object", at(44.5, 42.5)),
        (
            "beyond the crop, on background beside the hand",
            at(20.5, 30.5),
        ),
        ("beyond the crop, on the hand", at(20.5, 47.5)),
        ("beyond the crop, below the hand", at(20.5, 62.5)),
    ];
    let kept = |store: &KeyframeStore| kept_by_pruning(&named, store, &RULE);
    // Without the surround the hand reaches the crop's border, so nothing
    // beyond the crop is judged.
    assert_eq!(kept(&store(None)).len(), 4);
    // With it: background beside and below the hand goes, the hand stays.
    assert_eq!(
        kept(&store(Some(s))),
        ["object", "beyond the crop, on the hand"]
    );
}

/// A keyframe that sees a Gaussian on background far from its mask decides
/// without the majority (`far_px`): a floater in front of the object lands
/// on the mask from three views and far beside it from two (its parallax is
/// large), while the object's edge lands just beyond the mask in the same
/// two (a pose error's few pixels) and stays.
#[test]
fn a_keyframe_that_sees_a_gaussian_far_from_its_mask_decides_without_the_majority() {
    use gsgtrack_track::mapping::PruneRule;
    let v = view_of(&frame(false));
    // Three keyframes at the pose, two moved 2.5 cm sideways: a point on
    // the object's plane (camera depth 0.5) moves 2 pixels, one at camera
    // depth 0.08 moves 12.5.
    let kf = |tx: f64| {
        let pose = SE3::from_translation(Vector3::new(tx, 0.0, 0.5));
        pruning_keyframe(v.clone(), pose, None)
    };
    let store = KeyframeStore::from_vec(vec![kf(0.0), kf(0.0), kf(0.0), kf(0.025), kf(0.025)]);
    // The object-frame point seen at column u, row 16.5 of the unmoved
    // keyframes, at camera depth z there.
    let at = |u: f64, z: f64| [((u - 16.0) * z / 40.0) as f32, 0.0, (z - 0.5) as f32];
    let named = [
        ("object", at(16.5, 0.5)),
        // Column 23.5 (the mask's last), moved to 25.5: 2 beyond the mask.
        ("edge", at(23.5, 0.5)),
        // Column 16 of the mask, moved to 28.5: 5 beyond the mask.
        ("floater", at(16.0, 0.08)),
    ];
    let kept = |far_px: usize| {
        let rule = PruneRule {
            far_px,
            majority_of_judged: true,
            ..RULE
        };
        kept_by_pruning(&named, &store, &rule)
    };
    // On background in two of five: the majority keeps both.
    assert_eq!(kept(0), ["object", "edge", "floater"]);
    // Within 4 pixels of the mask the majority still decides; beyond, the
    // two views that see the floater there remove it.
    assert_eq!(kept(4), ["object", "edge"]);
    // With 6 pixels the floater is near enough again.
    assert_eq!(kept(6), ["object", "edge", "floater"]);
}
