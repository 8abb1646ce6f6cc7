//! Steps 7-8: a keyframe joins the structure graph. It becomes a node;
//! edges to chosen earlier nodes carry the pair prior's pointmaps, each
//! placed by a Sim(3) fitted to the reference node; the pruner chain drops
//! bad edges; the confidence-aware geometric optimisation corrects the
//! keyframe's pose and gives its depth target.

use gsgtrack_lie::{Action, LieGroup, SE3, Sim3};
use gsgtrack_prune::{EdgeRecord, PrunerChain};
use gsgtrack_structure::point_f64;
use gsgtrack_structure::{
    Edge, GeometricReport, Node, StructureGraph, align_edge_to_source, optimize_current,
};
use nalgebra::{DVector, Vector3};
use serde::{Deserialize, Serialize};

use crate::TrackError;
use crate::frame::View;
use crate::init::median;
use crate::keyframes::KeyframeStore;
use crate::prior::{PairPrior, infer_timed};
use gsgtrack_prune::ChainConfig;
use gsgtrack_structure::{
    ConnectionPolicy, GeometricParams, RotationAveragingParams, RotationAveragingReport,
    average_rotations, measure_edge_rotation,
};

/// The geometric optimisation's figures for a keyframe.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GeometricSummary {
    /// Edges used.
    pub edges: usize,
    /// Residuals.
    pub residuals: usize,
    /// Iterations.
    pub iterations: usize,
    /// Error before.
    pub initial_error: f64,
    /// Error after.
    pub final_error: f64,
    /// The result was refused: it turned the keyframe further from the
    /// tracked pose than any surviving edge does, by more than
    /// [`GraphConfig::refuse_beyond_edges_deg`] (see [`beyond_edges`]); the
    /// keyframe kept the tracked pose and its depth before the
    /// optimisation.
    #[serde(default)]
    pub refused: bool,
    /// The rotation between the optimised pose and the tracked one,
    /// degrees.
    #[serde(default)]
    pub correction_deg: f64,
    /// The farthest surviving edge's own pose from the tracked one,
    /// degrees (see [`farthest_edge_deg`]).
    #[serde(default)]
    pub farthest_edge_deg: Option<f64>,
}

impl From<&GeometricReport> for GeometricSummary {
    fn from(r: &GeometricReport) -> Self {
        Self {
            edges: r.edges,
            residuals: r.residuals,
            iterations: r.iterations,
            initial_error: r.initial_error,
            final_error: r.final_error,
            refused: false,
            correction_deg: 0.0,
            farthest_edge_deg: None,
        }
    }
}

/// How far the farthest surviving edge puts the keyframe from its tracked
/// pose: the largest rotation (degrees) among the kept edges'
/// `pose_consistency` verdicts (the pose each edge implies by PnP against
/// the tracked one). `None` when no kept edge has such a verdict (pruning
/// off, or a chain without that pruner).
pub fn farthest_edge_deg(pruning: &[EdgeRecord]) -> Option<f64> {
    pruning
        .iter()
        .filter(|r| r.keep)
        .flat_map(|r| &r.verdicts)
        .filter(|v| v.pruner == "pose_consistency" && v.score.is_finite())
        .map(|v| v.score)
        .fold(None, |m: Option<f64>, x| Some(m.map_or(x, |m| m.max(x))))
}

/// Whether the geometric optimisation's pose `optimised` turns the
/// keyframe further from `tracked` than the farthest surviving edge's own
/// pose ([`farthest_edge_deg`]) plus `margin_deg`. The optimum of the
/// edges' pixel residuals should lie among the poses the edges imply;
/// beyond all of them, the depths and the pose have slid together into a
/// wrong solution. `false` when there is no edge pose to compare with.
pub fn beyond_edges(
    tracked: &SE3<f64>,
    optimised: &SE3<f64>,
    pruning: &[EdgeRecord],
    margin_deg: f64,
) -> bool {
    farthest_edge_deg(pruning)
        .is_some_and(|f| optimised.rotation_distance(tracked).to_degrees() > f + margin_deg)
}

/// The tracked object position `tracked` (camera frame) moved along its
/// own viewing ray by `share` of the way to the distance that `graph`
/// (the geometric optimisation's position) has along that ray: its
/// direction, and so its place across the image, stays the tracked one.
/// `share` 0 gives `tracked`, 1 the graph's distance; a position at the
/// camera centre is returned as it is.
pub fn distance_towards(tracked: &Vector3<f64>, graph: &Vector3<f64>, share: f64) -> Vector3<f64> {
    let d = tracked.norm();
    if share == 0.0 || d == 0.0 {
        return *tracked;
    }
    let ray = tracked / d;
    ray * (d + share * (graph.dot(&ray) - d))
}

/// What the structure graph makes of a new keyframe.
#[derive(Clone, Debug)]
pub struct GraphOutcome {
    /// The keyframe's pose: the optimised rotation (and translation unless
    /// `keep_tracked_translation`), or the tracked pose when the graph
    /// gave nothing.
    pub cam_from_obj: SE3<f64>,
    /// Its depth target: the optimised depths, or the given render.
    pub depth: Vec<f32>,
    /// The depth target's confidence: the best surviving edge's per pixel
    /// (at least 1).
    pub confidence: Vec<f32>,
    /// `depth` came from the geometric optimisation.
    pub from_graph: bool,
    /// The pruner verdicts on the new edges.
    pub pruning: Vec<EdgeRecord>,
    /// The geometric optimisation, when it ran.
    pub geometric: Option<GeometricSummary>,
    /// The rotation averaging, when it ran.
    pub rotations: Option<RotationAveragingReport>,
    /// The earlier nodes the rotation averaging turned, with their new
    /// poses (already written into the graph), in frame order.
    pub moved: Vec<(usize, SE3<f64>)>,
}

/// The structure-graph node of a keyframe view.
pub fn node_of(view: &View, cam_from_obj: SE3<f64>, depth: Vec<f32>, confidence: Vec<f32>) -> Node {
    Node {
        frame: view.frame,
        cam_from_obj,
        intrinsics: view.intrinsics,
        width: view.width(),
        height: view.height(),
        mask: view.mask.clone(),
        depth,
        confidence,
    }
}

/// Steps 7-8 for keyframe `view` at its tracked pose `tracked` with the
/// model's rendered depth `rendered`: node, edges to the nodes
/// `cfg.connect` chooses (each with the pair prior against that stored
/// keyframe), pruning by `chain`, then the geometric optimisation. With
/// the graph off (`cfg.enabled` false) the tracked pose and the render come
/// back unchanged. `diameter` scales the pruners' thresholds; the prior's
/// time is added to `prior_seconds`. With `poses_given` (the keyframes'
/// poses are the answer, `tracking.method = "given"`) the rotation
/// averaging does not run.
#[allow(clippy::too_many_arguments)]
pub fn add_keyframe(
    graph: &mut StructureGraph,
    chain: &mut PrunerChain,
    prior: &mut dyn PairPrior,
    keyframes: &KeyframeStore,
    view: &View,
    tracked: SE3<f64>,
    rendered: Vec<f32>,
    cfg: &GraphConfig,
    tracking_enabled: bool,
    poses_given: bool,
    diameter: f64,
    prior_seconds: &mut f64,
) -> Result<GraphOutcome, TrackError> {
    let mut out = GraphOutcome {
        cam_from_obj: tracked,
        depth: rendered,
        confidence: vec![1.0f32; view.pixels()],
        from_graph: false,
        pruning: Vec::new(),
        geometric: None,
        rotations: None,
        moved: Vec::new(),
    };
    if !cfg.enabled {
        return Ok(out);
    }
    graph.add_node(node_of(
        view,
        tracked,
        out.depth.clone(),
        out.confidence.clone(),
    ))?;
    for f in cfg.connect.choose(graph, &tracked, Some(view.frame)) {
        let Some(kf) = keyframes.find(f) else {
            continue;
        };
        let pred = infer_timed(prior, &kf.view, view, prior_seconds)?;
        let edge = Edge::new(pred, Sim3::identity());
        graph.add_edge(f, view.frame, edge)?;
        match align_edge_to_source(graph, f, view.frame, cfg.geometric.min_confidence) {
            Ok(s) => {
                if let Some(e) = graph.edge_mut(f, view.frame) {
                    e.world_from_edge = s;
                }
            }
            Err(_) => {
                graph.remove_edge(f, view.frame)?;
            }
        }
    }
    let averaging = cfg.optimize && cfg.rotation_averaging.enabled && !poses_given;
    // Every edge is measured before the pruners run (they do not read the
    // measurement), so that with `dropped_on_translation` a pair dropped on
    // its position alone still gives its rotation.
    let mut measured = Vec::new();
    if averaging {
        for (u, v) in graph.edges_of(view.frame) {
            if let Some(r) = measure_edge_rotation(graph, u, v, &cfg.rotation_averaging)? {
                measured.push((u, v, r));
            }
        }
    }
    if cfg.prune && !graph.edges_of(view.frame).is_empty() {
        out.pruning = chain.prune(graph, view.frame, diameter.max(1e-6))?;
        // Dropped by pose consistency with its rotation within tau_r: the
        // position failed, the rotation did not.
        let on_translation = |r: &EdgeRecord| {
            !r.keep
                && r.verdicts.last().is_some_and(|v| {
                    v.pruner == "pose_consistency" && !v.keep && v.score <= v.threshold
                })
        };
        if cfg.rotation_averaging.dropped_on_translation {
            for r in out.pruning.iter().filter(|r| on_translation(r)) {
                if let Some(&(u, v, rot)) = measured.iter().find(|m| (m.0, m.1) == (r.u, r.v)) {
                    graph.add_rotation_only(u, v, rot)?;
                }
            }
        }
        for r in &mut out.pruning {
            r.injected = prior.injected(r.u, r.v);
        }
    }
    if cfg.fit_depth_to_model != DepthFit::None {
        let fits = fit_edges_to_model(
            graph,
            view.frame,
            &out.depth,
            cfg.geometric.min_confidence,
            cfg.fit_depth_to_model,
        );
        for r in &mut out.pruning {
            r.depth_fit = fits
                .iter()
                .find(|(u, _)| *u == r.u && r.v == view.frame)
                .map(|f| f.1);
        }
    }
    if cfg.seed_depth_from_edges
        && seed_missing_depth(
            graph,
            view.frame,
            cfg.geometric.min_confidence,
            cfg.seed_whole_neighbourhood,
        ) > 0
        && let Some(n) = graph.node(view.frame)
    {
        out.depth = n.depth.clone();
    }
    for (u, v) in graph.edges_of(view.frame) {
        if let Some(e) = graph.edge(u, v) {
            let c = if v == view.frame {
                &e.maps.confidence_v
            } else {
                &e.maps.confidence_u
            };
            for (dst, src) in out.confidence.iter_mut().zip(c) {
                *dst = dst.max(*src);
            }
        }
    }
    if cfg.optimize && !graph.edges_of(view.frame).is_empty() {
        // Nothing usable (e.g. every pixel below the confidence threshold)
        // is not an error: the tracked pose and the render stay.
        if let Ok(rep) = optimize_current(graph, view.frame, &cfg.geometric) {
            let mut summary = GeometricSummary::from(&rep);
            summary.farthest_edge_deg = farthest_edge_deg(&out.pruning);
            if let Some(n) = graph.node_mut(view.frame) {
                summary.correction_deg = n.cam_from_obj.rotation_distance(&tracked).to_degrees();
                summary.refused = beyond_edges(
                    &tracked,
                    &n.cam_from_obj,
                    &out.pruning,
                    cfg.refuse_beyond_edges_deg,
                );
                if summary.refused {
                    // The node goes back to the tracked pose and the depth
                    // it had, so that later edges are not placed by this
                    // result; the keyframe keeps both.
                    n.cam_from_obj = tracked;
                    n.depth = out.depth.clone();
                } else {
                    out.cam_from_obj = n.cam_from_obj;
                    out.depth = n.depth.clone();
                    out.from_graph = true;
                }
            }
            let refused = summary.refused;
            out.geometric = Some(summary);
            if refused {
                return Ok(out);
            }
            if cfg.keep_tracked_translation && tracking_enabled {
                // The graph fixes the rotation the photometric loss is
                // nearly blind to, but its translation carries the pair
                // prior's relative-translation error (a few percent of the
                // object distance), which photometric tracking measures far
                // better: keep the tracked object position, re-oriented
                // about the object centre (with `distance_share`, moved
                // that share of the way to the graph's distance along its
                // ray: tracking's distance drifts, the graph's does not).
                let position = distance_towards(
                    tracked.translation(),
                    out.cam_from_obj.translation(),
                    cfg.distance_share,
                );
                out.cam_from_obj = SE3::from_parts(*out.cam_from_obj.rotation(), position);
            }
        }
    }
    let first = graph.frames().next();
    if averaging
        && let Some(first) = first
        && first != view.frame
    {
        let (moved, report) = average_rotations(graph, first, &cfg.rotation_averaging)?;
        for (f, pose) in moved {
            if f == view.frame {
                out.cam_from_obj =
                    SE3::from_parts(*pose.rotation(), *out.cam_from_obj.translation());
            } else {
                out.moved.push((f, pose));
            }
        }
        out.rotations = Some(report);
    }
    if cfg.depth_follows_pose
        && out.from_graph
        && let Some(n) = graph.node_mut(view.frame)
    {
        out.depth = reexpress_depth(
            &out.depth,
            |i| n.intrinsics.unproject_pixel(i, n.width, 1.0),
            &n.cam_from_obj,
            &out.cam_from_obj,
        );
        n.depth = out.depth.clone();
        n.cam_from_obj = out.cam_from_obj;
    }
    Ok(out)
}

/// The depth map `depth` (0: none), measured from the camera at `from`
/// (`cam_from_obj`), as seen from `to`: each pixel keeps its ray and
/// takes the depth its object point has in `to`'s camera, `z` of
/// `to from^-1 (d ray)`. `ray(i)` is pixel `i`'s ray with `z = 1`. The
/// points' sideways shift is not resampled: the keyframes' pose changes
/// here (the tracked position kept, the rotation averaged) move the
/// object by millimetres across the view but up to centimetres along it.
pub fn reexpress_depth(
    depth: &[f32],
    ray: impl Fn(usize) -> nalgebra::Vector3<f64>,
    from: &SE3<f64>,
    to: &SE3<f64>,
) -> Vec<f32> {
    let t = *to * from.inverse();
    depth
        .iter()
        .enumerate()
        .map(|(i, &d)| {
            (d > 0.0)
                .then(|| t.act(&(ray(i) * f64::from(d))).z)
                .filter(|z| *z > 0.0 && z.is_finite())
                .map_or(0.0, |z| z as f32)
        })
        .collect()
}

/// How [`fit_edges_to_model`] corrects an edge's pointmap of the current
/// view towards the model.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DepthFit {
    /// No correction: the edge's Sim(3), fitted to the reference node, is
    /// all (the default).
    #[default]
    None,
    /// One depth factor per edge.
    Scale,
    /// A depth factor affine in the image coordinates, `a + b x + c y`.
    Affine,
}

/// Corrects, for each edge of node `frame`, the current view's placed
/// pointmap along its camera rays by a smooth depth factor (`fit`) fitted
/// where the model already covers the view (`rendered > 0`, the render's
/// depth at the tracked pose): a pair prior bends each pair's depth
/// differently (DUSt3R's smooth depth error; the simulated prior's depth
/// field), and a Sim(3) fitted on the reference side leaves the current
/// side's bend. Uncorrected, the newly visible surface seeded from it
/// (see [`seed_missing_depth`]) meets the model at a step and drifts the
/// model's scale. The factor is a confidence-weighted least-squares fit of
/// `rendered / placed depth`, refitted once without the residuals beyond 3
/// median absolute deviations, and clamped to `[0.8, 1.25]`; edges with
/// fewer than 30 covered pixels are left as they are. Returns the
/// corrected edges' source frames, each with its factor at the image
/// centre (the fitted `a`; for `scale` the factor itself).
pub fn fit_edges_to_model(
    graph: &mut StructureGraph,
    frame: usize,
    rendered: &[f32],
    min_confidence: f32,
    fit: DepthFit,
) -> Vec<(usize, f64)> {
    let Some(n) = graph.node(frame).filter(|_| fit != DepthFit::None) else {
        return Vec::new();
    };
    let (w, h, pose) = (n.width, n.height, n.cam_from_obj);
    let basis = |i: usize| {
        let x = ((i % w) as f64 + 0.5) / w as f64 * 2.0 - 1.0;
        let y = ((i / w) as f64 + 0.5) / h as f64 * 2.0 - 1.0;
        match fit {
            DepthFit::Affine => DVector::from_vec(vec![1.0, x, y]),
            _ => DVector::from_element(1, 1.0),
        }
    };
    let mut corrected = Vec::new();
    for (u, v) in graph.edges_of(frame) {
        if v != frame {
            continue;
        }
        let Some(e) = graph.edge(u, v) else {
            continue;
        };
        let s = e.world_from_edge;
        let placed: Vec<Option<nalgebra::Vector3<f64>>> = e
            .maps
            .points_v
            .iter()
            .map(|p| {
                let q = pose.act(&s.act(&point_f64(p)));
                (q.z > 0.0 && q.z.is_finite()).then_some(q)
            })
            .collect();
        let samples: Vec<(usize, f64, f64)> = (0..placed.len().min(rendered.len()))
            .filter_map(|i| {
                let q = placed[i]?;
                let c = *e.maps.confidence_v.get(i)?;
                (rendered[i] > 0.0 && c >= min_confidence)
                    .then(|| (i, f64::from(rendered[i]) / q.z, f64::from(c)))
            })
            .collect();
        // Too few samples: no fit, the edge stays as it is.
        let Some(mut coef) = weighted_fit(&samples, &basis, None) else {
            continue;
        };
        let Some(mad) = median(
            samples
                .iter()
                .map(|&(i, r, _)| (r - basis(i).dot(&coef)).abs())
                .collect(),
        ) else {
            continue;
        };
        if let Some(c) = weighted_fit(&samples, &basis, Some((&coef, 3.0 * mad.max(1e-6)))) {
            coef = c;
        }
        let obj_from_cam = pose.inverse();
        let edge_from_world = s.inverse();
        let points: Vec<[f32; 3]> = placed
            .iter()
            .enumerate()
            .map(|(i, q)| match q {
                Some(q) => {
                    let f = basis(i).dot(&coef).clamp(0.8, 1.25);
                    let x = edge_from_world.act(&obj_from_cam.act(&(q * f)));
                    [x.x as f32, x.y as f32, x.z as f32]
                }
                None => e.maps.points_v[i],
            })
            .collect();
        if let Some(e) = graph.edge_mut(u, v) {
            e.maps.points_v = points;
            corrected.push((u, coef[0]));
        }
    }
    corrected
}

/// The fewest samples [`fit_edges_to_model`] fits a factor to.
const MIN_FIT_SAMPLES: usize = 30;

/// Weighted least squares of `ratio ~ basis(i) . coef` over `samples`
/// `(pixel, ratio, weight)`, leaving out those farther than `trim.1` from
/// `trim.0`'s fit; `None` with fewer than [`MIN_FIT_SAMPLES`] left.
fn weighted_fit(
    samples: &[(usize, f64, f64)],
    basis: &dyn Fn(usize) -> DVector<f64>,
    trim: Option<(&DVector<f64>, f64)>,
) -> Option<DVector<f64>> {
    let m = basis(0).len();
    let mut ata = nalgebra::DMatrix::<f64>::zeros(m, m);
    let mut atb = DVector::<f64>::zeros(m);
    let mut used = 0;
    for &(i, r, wt) in samples {
        let b = basis(i);
        if let Some((c, limit)) = trim
            && (r - b.dot(c)).abs() > limit
        {
            continue;
        }
        ata += &b * b.transpose() * wt;
        atb += &b * (r * wt);
        used += 1;
    }
    if used < MIN_FIT_SAMPLES {
        return None;
    }
    ata.cholesky().map(|c| c.solve(&atb))
}

/// Gives the mask pixels of node `frame` that have no depth (the model
/// does not cover them yet: newly visible surface) the depth of their
/// point in the surviving edges' pointmaps, placed by each edge's Sim(3)
/// and seen from the node's pose; where several edges see a pixel, the one
/// with the highest confidence (at least `min_confidence`; with
/// `whole_neighbourhood`, in the pixel's 3 x 3 window of that edge too, see
/// [`crate::insert::confident_pixels`]) wins. The
/// geometric optimisation then refines these depths with the rest, and
/// step 9 inserts Gaussians there. Returns how many pixels were seeded.
pub fn seed_missing_depth(
    graph: &mut StructureGraph,
    frame: usize,
    min_confidence: f32,
    whole_neighbourhood: bool,
) -> usize {
    let Some(n) = graph.node(frame) else {
        return 0;
    };
    let mut best: Vec<(f32, f32)> = vec![(0.0, 0.0); n.depth.len()];
    for (u, v) in graph.edges_of(frame) {
        let Some(e) = graph.edge(u, v) else {
            continue;
        };
        let (points, conf) = if v == frame {
            (&e.maps.points_v, &e.maps.confidence_v)
        } else {
            (&e.maps.points_u, &e.maps.confidence_u)
        };
        let confident = crate::insert::confident_pixels(
            conf,
            n.width,
            n.height,
            min_confidence,
            whole_neighbourhood,
        );
        for i in 0..n.depth.len().min(points.len()).min(confident.len()) {
            if !n.mask[i] || n.depth[i] > 0.0 || !confident[i] || conf[i] <= best[i].1 {
                continue;
            }
            let q = n
                .cam_from_obj
                .act(&e.world_from_edge.act(&point_f64(&points[i])));
            if q.z > 0.0 && q.z.is_finite() {
                best[i] = (q.z as f32, conf[i]);
            }
        }
    }
    let seeded = best.iter().filter(|b| b.0 > 0.0).count();
    if let Some(n) = graph.node_mut(frame) {
        for (d, b) in n.depth.iter_mut().zip(&best) {
            if b.0 > 0.0 {
                *d = b.0;
            }
        }
    }
    seeded
}

/// The structure graph, its pruners and its optimisation (steps 7, 8).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GraphConfig {
    /// Build the structure graph (the ablation "without graph": no).
    pub enabled: bool,
    /// Which earlier nodes a keyframe connects to.
    pub connect: ConnectionPolicy,
    /// Prune edges (the ablation "without pruning": no).
    pub prune: bool,
    /// The pruner chain.
    pub pruners: ChainConfig,
    /// Run the geometric optimisation (the ablation "without geometric
    /// optimisation": no).
    pub optimize: bool,
    /// Its parameters (paper: confidence >= 2, about 300 iterations).
    pub geometric: GeometricParams,
    /// Seed the depth of mask pixels the model does not cover from the
    /// surviving edges' pointmaps before the geometric optimisation (ours;
    /// see [`seed_missing_depth`]): the growth of the model into newly
    /// visible surface.
    pub seed_depth_from_edges: bool,
    /// A pixel is seeded from an edge only where the edge's confidence
    /// reaches `geometric.min_confidence` over its whole 3 x 3 window (ours,
    /// default off; see [`crate::insert::confident_pixels`]), not at the
    /// pixel alone. Flying pixels at a depth edge have low confidence, but
    /// a few of them pass any threshold in each edge, and the most
    /// confident edge wins a pixel, so they grow floaters behind the
    /// silhouette. On, the IoU and rotation improved under the `reference`
    /// prior, but surface whose confidence is near the threshold was
    /// seeded less, and the forgetting test's first view fell by 2.1 dB
    /// (docs/RESULTS.md "What limits the model, and flying pixels").
    pub seed_whole_neighbourhood: bool,
    /// Before seeding, bend each edge's current-view pointmap onto the
    /// model where the model covers the view (ours, default `none`; see
    /// [`fit_edges_to_model`] and docs/RESULTS.md "The model's geometry"). With
    /// `scale`, on the four 60-frame `ho3d` sequences the object's
    /// distance error fell on every one (mean 5.1% to 4.1%) and ADD
    /// AUC@10cm rose from 75.2 to 80.3 (`reference` prior) and 87.7 to
    /// 89.5 (`dust3r`), but the rotation error rose under `hard` and the
    /// first view's PSNR fell by 2.2 dB in the forgetting test (its
    /// factors run to 1.3 there: the edges and the model disagree on the
    /// scale, and the fit follows the model); `affine` lost one
    /// sequence's rotation (31 degrees).
    pub fit_depth_to_model: DepthFit,
    /// Take only the rotation from the geometric optimisation and keep the
    /// tracked translation (the object centre's position in the camera)
    /// (ours; see the README).
    pub keep_tracked_translation: bool,
    /// With `keep_tracked_translation`: the share of the way the kept
    /// position moves along its viewing ray towards the geometric
    /// optimisation's distance (ours; 0: the tracked distance; 1: the
    /// graph's; see [`distance_towards`]). Photometric tracking measures
    /// the distance worst and lets it drift; the graph's scatters without
    /// drifting. The default, 0.3, raised ADD AUC@10cm in every benchmark
    /// group and Table 3 under both prior profiles (docs/RESULTS.md "A
    /// share of the graph's distance, the default").
    pub distance_share: f64,
    /// The keyframe's depth target, and its graph node's depth, re-expressed
    /// at the pose the keyframe is given (see [`reexpress_depth`]) rather
    /// than left at the geometric optimisation's pose (ours). With
    /// `keep_tracked_translation` and the rotation averaging the two differ
    /// by 1-2 cm along the viewing ray (spread), which the depth otherwise
    /// carries into mapping and into every later edge placed on the node.
    /// Default off: measured worse in two of three benchmark groups, since
    /// the depth left at the graph's pose carries the graph's opinion of
    /// the distance into mapping (docs/RESULTS.md "The structure graph's scale").
    pub depth_follows_pose: bool,
    /// Refuse the geometric optimisation's pose (and depths) when it turns
    /// the keyframe from the tracked pose by more than the farthest
    /// surviving edge's own PnP pose does, plus this many degrees (ours;
    /// default 3; `inf` never refuses; see [`beyond_edges`]). On six
    /// 60-frame `ho3d` sequences every keyframe the graph and mapping had
    /// moved more than 15 degrees from its tracked pose ended worse, four
    /// of the five beyond all of their edges. With a 3-degree margin the
    /// six sequences' mean / mean-of-max rotation error fell from
    /// 6.0 / 16.7 to 5.4 / 12.0 degrees, and no sequence's rotation got
    /// worse; with none (0) the mean was 5.7 but good corrections were
    /// refused too (docs/RESULTS.md "On several sequences").
    pub refuse_beyond_edges_deg: f64,
    /// After the geometric optimisation, solve every node's rotation from
    /// the relative rotations all kept edges measure by PnP (ours; see
    /// [`gsgtrack_structure::rotations`]): earlier keyframes are corrected
    /// too, instead of passing their errors on. Part of the optimisation:
    /// it runs only with [`GraphConfig::optimize`].
    pub rotation_averaging: RotationAveragingParams,
}

/// The tracker's pruner chain: the paper's three pruners, with thresholds
/// (ours) set on the simulated reference profile: `tau_c` 0.1, because
/// heavily occluded frames (a hand over half the object) score 0.1-0.45
/// while failed pairs score below 0.1; `tau_r` 30 degrees, because the
/// tracked rotation between keyframes can be 10-20 degrees off before the
/// graph corrects it, and symmetry flips score 150-180; Chamfer 8% of the
/// diameter, because the reference profile's 4% low-frequency depth field
/// alone gives good pairs 2-5%; PnP inliers within 2 crop pixels. The
/// pointwise pruner (ours) is not in it: measured, it was no clear gain
/// (docs/RESULTS.md "A pointwise pruner and a steadier rate";
/// `configs/ablations/with_pointwise_pruner.toml` adds it). Pose
/// consistency judges the object's position by consensus
/// (`translation_consensus`, ours): a tracked distance that drifted no
/// longer drops every edge that disagrees with it (docs/RESULTS.md
/// "Translation by consensus, again";
/// `configs/ablations/no_translation_consensus.toml` turns it off).
pub fn tracker_chain() -> ChainConfig {
    use gsgtrack_prune::{ChamferPruner, ConfidencePruner, PoseConsistencyPruner, PrunerConfig};
    ChainConfig {
        pruners: vec![
            PrunerConfig::Confidence(ConfidencePruner {
                min_mean_product: 0.1,
                per_mask_pixel: false,
            }),
            PrunerConfig::Chamfer(ChamferPruner {
                max_relative: 0.08,
                ..ChamferPruner::default()
            }),
            PrunerConfig::PoseConsistency(PoseConsistencyPruner {
                max_rotation_deg: 30.0,
                translation_consensus: true,
                pnp: gsgtrack_geom::pnp::PnpParams {
                    reprojection_threshold_px: 2.0,
                    ..gsgtrack_geom::pnp::PnpParams::default()
                },
                ..PoseConsistencyPruner::default()
            }),
        ],
        short_circuit: true,
    }
}

impl Default for GraphConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            connect: ConnectionPolicy::default(),
            prune: true,
            pruners: tracker_chain(),
            optimize: true,
            geometric: GeometricParams::default(),
            seed_depth_from_edges: true,
            seed_whole_neighbourhood: false,
            fit_depth_to_model: DepthFit::None,
            keep_tracked_translation: true,
            distance_share: 0.3,
            depth_follows_pose: false,
            refuse_beyond_edges_deg: 3.0,
            rotation_averaging: RotationAveragingParams::default(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The position moves along its own ray only, by the share of the way
    /// to the graph's distance along that ray.
    #[test]
    fn the_kept_position_moves_along_its_ray_towards_the_graphs_distance() {
        let tracked: Vector3<f64> = Vector3::new(0.03, -0.04, 0.6);
        let d = tracked.norm();
        let ray: Vector3<f64> = tracked / d;
        // The graph's position: 5 cm further along the ray and 2 cm off it.
        let side = ray.cross(&Vector3::x()).normalize();
        let graph = ray * (d + 0.05) + side * 0.02;
        assert_eq!(distance_towards(&tracked, &graph, 0.0), tracked);
        for (share, moved) in [(0.3, 0.015), (1.0, 0.05)] {
            let p = distance_towards(&tracked, &graph, share);
            assert!((p.norm() - (d + moved)).abs() < 1e-12, "{share}: {p}");
            assert!(
                p.normalize().cross(&ray).norm() < 1e-12,
                "{share}: off the ray"
            );
        }
        let origin = Vector3::zeros();
        assert_eq!(distance_towards(&origin, &graph, 0.5), origin);
    }
}
