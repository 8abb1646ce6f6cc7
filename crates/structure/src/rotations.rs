//! Rotation averaging over the keyframe nodes (ours; docs/ARCHITECTURE.md
//! step 8).
//!
//! The paper's geometric optimisation refines the current node only: every
//! earlier node's pose is fixed, so the current rotation is an average of
//! the reference nodes' rotations composed with their edges, and each
//! node's own error passes on to every node placed from it. Nothing later
//! corrects a keyframe once it is placed, so the keyframes carry
//! independent errors of several degrees which the next keyframe inherits
//! from whichever references it happens to join.
//!
//! Here every kept edge also measures the relative rotation of its two
//! cameras, by PnP of each view's pointmap against its own pixels
//! ([`measure_edge_rotation`]): the pointmaps share the edge frame, so
//! `cam_v_from_edge cam_u_from_edge^-1` is the rotation from camera `u` to
//! camera `v`, whatever the edge frame and its scale. A reprojection fit
//! is blind to depth errors along each view's rays (a pair prior's largest
//! error), which bend a 3D alignment of the same points. After each new
//! keyframe, [`average_rotations`] solves for every node's rotation from
//! all the measured edges at once (the first node fixed as the gauge, a
//! Cauchy kernel against the edges the pruners missed), as a pose graph
//! does for odometry; translations stay as they are.
//!
//! The unknowns are `obj_from_cam` rotations `W_k`, and an edge `u -> v`
//! measuring `R_vu = cam_v_from_cam_u` is a [`BetweenFactor`] on
//! `(W_u, W_v)` with measurement `R_vu^-1` (`W_u^-1 W_v = cam_u_from_cam_v`).

use std::collections::{BTreeMap, BTreeSet};

use gsgtrack_geom::pnp::PnpParams;
use gsgtrack_graph::factor::{BetweenFactor, Noise, PriorFactor};
use gsgtrack_graph::optimizer::{LevenbergMarquardt, Optimizer};
use gsgtrack_graph::robust::Cauchy;
use gsgtrack_graph::{FactorGraph, Key, NoiseModel, Values};
use gsgtrack_lie::{LieGroup, SE3, SO3};
use serde::{Deserialize, Serialize};

use crate::{Node, StructureError, StructureGraph};

/// Parameters of [`measure_edge_rotation`] and [`average_rotations`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RotationAveragingParams {
    /// Run it (ours; on by default in the tracker).
    pub enabled: bool,
    /// Noise of one edge's measured relative rotation, degrees (4: on
    /// the Table 3 bottle under the simulated `reference` prior the good
    /// pairs' measurements are 5.6 degrees off the truth, median).
    pub sigma_deg: f64,
    /// Cauchy kernel scale, in sigmas (0: plain least squares).
    pub cauchy_sigmas: f64,
    /// Prior of each free node on the rotation it had before, degrees
    /// (0: none; nodes joined to the first by no measured path then stay).
    pub node_prior_deg: f64,
    /// Levenberg-Marquardt iteration limit.
    pub max_iterations: usize,
    /// Pixels with edge confidence below this are not matched.
    pub min_confidence: f32,
    /// At most this many matches per view (an even subsample).
    pub max_matches: usize,
    /// The PnP-RANSAC of each view.
    pub pnp: PnpParams,
    /// Also average the rotations of pairs that the pruners dropped on
    /// their implied position alone (ours; default on): the tracker keeps
    /// their measurement as a rotation-only factor
    /// ([`crate::StructureGraph::add_rotation_only`]) while their
    /// pointmaps stay out of the geometry.
    pub dropped_on_translation: bool,
}

impl Default for RotationAveragingParams {
    fn default() -> Self {
        Self {
            enabled: true,
            sigma_deg: 4.0,
            cauchy_sigmas: 2.0,
            node_prior_deg: 0.0,
            max_iterations: 50,
            min_confidence: 2.0,
            max_matches: 1000,
            pnp: PnpParams {
                reprojection_threshold_px: 2.0,
                ..PnpParams::default()
            },
            dropped_on_translation: true,
        }
    }
}

/// The nodes [`average_rotations`] turned: `(frame, new cam_from_obj)`,
/// in frame order.
pub type MovedNodes = Vec<(usize, SE3<f64>)>;

/// What [`average_rotations`] did.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RotationAveragingReport {
    /// Nodes whose rotation was solved for (the fixed one left out).
    pub nodes: usize,
    /// Measured edges used.
    pub edges: usize,
    /// The largest change of a node's rotation, degrees.
    pub max_change_deg: f64,
    /// The mean change, degrees.
    pub mean_change_deg: f64,
    /// Total error before and after.
    pub initial_error: f64,
    /// Total error after.
    pub final_error: f64,
}

/// `cam_from_edge` of node `n` by [`crate::pnp_pointmap`] of its pointmap
/// (the points in front of the edge frame's camera only), or `None` when
/// there is no solution.
fn cam_from_edge(
    points: &[[f32; 3]],
    conf: &[f32],
    n: &Node,
    params: &RotationAveragingParams,
) -> Option<SE3<f64>> {
    let found = crate::pnp_pointmap(
        points,
        conf,
        n,
        params.min_confidence,
        params.max_matches,
        &params.pnp,
        |p| (p.z > 0.0).then_some(p),
    );
    match found {
        Ok(Ok((r, _))) => Some(r.cam_from_obj),
        _ => None,
    }
}

/// Measures edge `u -> v`'s relative rotation `cam_v_from_cam_u` by PnP of
/// each view's pointmap against its own pixels, and stores it in the edge
/// ([`crate::Edge::measured_rotation`]; `None` when either PnP fails).
/// Errors if the edge or a node is missing.
pub fn measure_edge_rotation(
    graph: &mut StructureGraph,
    u: usize,
    v: usize,
    params: &RotationAveragingParams,
) -> Result<Option<SO3<f64>>, StructureError> {
    let nu = graph.node(u).ok_or(StructureError::UnknownFrame(u))?;
    let nv = graph.node(v).ok_or(StructureError::UnknownFrame(v))?;
    let e = graph
        .edge(u, v)
        .ok_or_else(|| StructureError::Invalid(format!("no edge {u} -> {v}")))?;
    let m = &e.maps;
    let measured = match (
        cam_from_edge(&m.points_u, &m.confidence_u, nu, params),
        cam_from_edge(&m.points_v, &m.confidence_v, nv, params),
    ) {
        (Some(a), Some(b)) => Some(b.rotation().compose(&a.rotation().inverse())),
        _ => None,
    };
    if let Some(e) = graph.edge_mut(u, v) {
        e.measured_rotation = measured;
    }
    Ok(measured)
}

fn key(frame: usize) -> Key {
    Key::symbol('r', frame as u64)
}

/// Solves every node's rotation from the measured relative rotations of
/// all edges and the graph's rotation-only measurements (see the module
/// documentation), with node `fixed` held, and
/// writes the rotations back (each node keeps its translation, so the
/// object turns about its origin). Only nodes joined to `fixed` by a path
/// of measured edges move, unless `node_prior_deg > 0`. Returns the new
/// `cam_from_obj` of every node that moved, in frame order, and a report.
/// Errors if `fixed` has no node or the parameters are invalid.
pub fn average_rotations(
    graph: &mut StructureGraph,
    fixed: usize,
    params: &RotationAveragingParams,
) -> Result<(MovedNodes, RotationAveragingReport), StructureError> {
    if !(params.sigma_deg > 0.0)
        || !(params.cauchy_sigmas >= 0.0)
        || !(params.node_prior_deg >= 0.0)
    {
        return Err(StructureError::Invalid(format!(
            "invalid rotation averaging parameters {params:?}"
        )));
    }
    graph
        .node(fixed)
        .ok_or(StructureError::UnknownFrame(fixed))?;
    let measured: Vec<(usize, usize, SO3<f64>)> = graph
        .edge_pairs()
        .into_iter()
        .filter_map(|(u, v)| {
            graph
                .edge(u, v)
                .and_then(|e| e.measured_rotation)
                .map(|r| (u, v, r))
        })
        .chain(graph.rotation_only().iter().copied())
        .collect();
    // The nodes that take part: with node priors every node touching a
    // measured edge, else those joined to the fixed node by measured edges.
    let mut adjacency: BTreeMap<usize, Vec<usize>> = BTreeMap::new();
    for &(u, v, _) in &measured {
        adjacency.entry(u).or_default().push(v);
        adjacency.entry(v).or_default().push(u);
    }
    let members: BTreeSet<usize> = if params.node_prior_deg > 0.0 {
        adjacency.keys().copied().chain([fixed]).collect()
    } else {
        let mut seen = BTreeSet::from([fixed]);
        let mut stack = vec![fixed];
        while let Some(f) = stack.pop() {
            for &g in adjacency.get(&f).into_iter().flatten() {
                if seen.insert(g) {
                    stack.push(g);
                }
            }
        }
        seen
    };
    let used: Vec<&(usize, usize, SO3<f64>)> = measured
        .iter()
        .filter(|(u, v, _)| members.contains(u) && members.contains(v))
        .collect();
    let mut report = RotationAveragingReport::default();
    if used.is_empty() {
        return Ok((Vec::new(), report));
    }
    let invalid = |e: gsgtrack_graph::GraphError| StructureError::Invalid(e.to_string());
    let mut fg = FactorGraph::new();
    let mut values = Values::new();
    for &f in &members {
        let n = graph.node(f).ok_or(StructureError::UnknownFrame(f))?;
        let w = n.cam_from_obj.rotation().inverse();
        values.insert(key(f), w);
        if f == fixed {
            fg.fix(key(f));
        } else if params.node_prior_deg > 0.0 {
            let noise =
                NoiseModel::isotropic(3, params.node_prior_deg.to_radians()).map_err(invalid)?;
            fg.add(PriorFactor::<SO3<f64>, 3>::new(key(f), w, noise).map_err(invalid)?);
        }
    }
    let edge_noise = NoiseModel::isotropic(3, params.sigma_deg.to_radians()).map_err(invalid)?;
    let edge_noise = if params.cauchy_sigmas > 0.0 {
        Noise::from(edge_noise).with_robust(Cauchy(params.cauchy_sigmas))
    } else {
        Noise::from(edge_noise)
    };
    for &&(u, v, r_vu) in &used {
        fg.add(
            BetweenFactor::<SO3<f64>, 3>::new(key(u), key(v), r_vu.inverse(), edge_noise.clone())
                .map_err(invalid)?,
        );
    }
    let lm_params = gsgtrack_graph::optimizer::LevenbergMarquardtParams {
        base: gsgtrack_graph::optimizer::NonlinearParams {
            max_iterations: params.max_iterations,
            ..Default::default()
        },
        ..Default::default()
    };
    let (result, rep) =
        LevenbergMarquardt::with_solver(lm_params, gsgtrack_graph::linear::SparseCholesky::new())
            .optimize(&fg, values)
            .map_err(|e| StructureError::Invalid(format!("rotation averaging failed: {e}")))?;
    report.nodes = members.len() - 1;
    report.edges = used.len();
    report.initial_error = rep.initial_error;
    report.final_error = rep.final_error;
    let mut moved = Vec::new();
    let mut total = 0.0;
    for &f in &members {
        if f == fixed {
            continue;
        }
        let w: &SO3<f64> = result.get(key(f)).map_err(invalid)?;
        if let Some(n) = graph.node_mut(f) {
            let new = SE3::from_parts(w.inverse(), *n.cam_from_obj.translation());
            let change = new.rotation_distance(&n.cam_from_obj).to_degrees();
            total += change;
            report.max_change_deg = report.max_change_deg.max(change);
            n.cam_from_obj = new;
            moved.push((f, new));
        }
    }
    report.mean_change_deg = total / report.nodes.max(1) as f64;
    Ok((moved, report))
}
