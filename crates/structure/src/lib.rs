//! The geometric structure graph of GSGTrack (steps 7 and 8 of `docs/ARCHITECTURE.md`).
//!
//! Nodes are keyframes (and the current frame): pose, crop intrinsics,
//! mask, depth and confidence maps. A directed edge `u -> v` holds what the
//! pair prior predicted for the two frames: pointmaps `X_u`, `X_v` (one
//! point per pixel of each node, both in the edge's own frame),
//! confidences `C_u`, `C_v`, and the Sim(3) `world_from_edge` that places
//! the prediction in the object (world) frame. Pruners
//! (`gsgtrack-prune`) judge edges; [`optimize`] refines the current pose,
//! the depths and the edge transforms.
//!
//! Built on `petgraph::stable_graph::StableDiGraph`, so removing a node or
//! an edge keeps every other index valid; nodes are addressed by their
//! frame id.
//!
//! This crate is GSGTrack's own; the factor graph and solver it optimises
//! with (`gsgtrack-graph`) are generic, like GTSAM's nonlinear layer.

#![deny(missing_docs)]

mod align;
pub mod optimize;
pub mod pnp;
pub mod rotations;
pub mod testing;

use std::collections::BTreeMap;

use gsgtrack_lie::{SE3, SO3, Sim3};
use petgraph::Direction;
use petgraph::stable_graph::{EdgeIndex, NodeIndex, StableDiGraph};
use petgraph::visit::{EdgeRef, IntoEdgeReferences};
use serde::{Deserialize, Serialize};

pub use align::{align_edge, align_edge_to_source, source_frame_scale, weighted_median};
/// The camera type of nodes (re-exported from `gsgtrack-geom`, the one
/// pinhole type of the workspace), with its pixel helpers.
pub use gsgtrack_geom::{Pinhole, pixel_centre, point_f64};
pub use optimize::{
    GeometricParams, GeometricReport, GeometricSolver, Pixel, PixelFactor, optimize_current,
};
pub use pnp::pnp_pointmap;
pub use rotations::{
    MovedNodes, RotationAveragingParams, RotationAveragingReport, average_rotations,
    measure_edge_rotation,
};

/// Why a structure-graph operation was refused.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum StructureError {
    /// The frame has no node.
    #[error("frame {0} has no node in the structure graph")]
    UnknownFrame(usize),
    /// A node for the frame exists already.
    #[error("frame {0} already has a node")]
    DuplicateFrame(usize),
    /// Map sizes do not match the node's image size.
    #[error("{0}")]
    Size(String),
    /// Non-finite or impossible values.
    #[error("{0}")]
    Invalid(String),
}

/// A keyframe (or the current frame).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Node {
    /// Frame id in the sequence.
    pub frame: usize,
    /// Pose of the object in this camera.
    pub cam_from_obj: SE3<f64>,
    /// Intrinsics of the node's crop, continuous pixel coordinates.
    pub intrinsics: Pinhole,
    /// Crop width in pixels.
    pub width: usize,
    /// Crop height in pixels.
    pub height: usize,
    /// Object mask, row-major.
    pub mask: Vec<bool>,
    /// Depth along the optical axis (metres, 0 = unknown), row-major.
    pub depth: Vec<f32>,
    /// Per-pixel confidence of the depth, row-major.
    pub confidence: Vec<f32>,
}

impl Node {
    /// Checks the map sizes and values.
    pub fn validate(&self) -> Result<(), StructureError> {
        let n = self.width * self.height;
        if n == 0 {
            return Err(StructureError::Size(format!(
                "node of frame {} has an empty image",
                self.frame
            )));
        }
        for (name, len) in [
            ("mask", self.mask.len()),
            ("depth", self.depth.len()),
            ("confidence", self.confidence.len()),
        ] {
            if len != n {
                return Err(StructureError::Size(format!(
                    "node of frame {}: {name} has {len} values for {}x{} pixels",
                    self.frame, self.width, self.height
                )));
            }
        }
        if !self.depth.iter().all(|d| d.is_finite() && *d >= 0.0)
            || !self.confidence.iter().all(|c| c.is_finite())
        {
            return Err(StructureError::Invalid(format!(
                "node of frame {}: depth must be finite and >= 0, confidence finite",
                self.frame
            )));
        }
        self.intrinsics
            .validate()
            .map_err(|e| StructureError::Invalid(e.to_string()))
    }

    /// Pixel `i` unprojected with its depth, in the object frame.
    pub fn point_obj(&self, i: usize) -> nalgebra::Vector3<f64> {
        let p = self
            .intrinsics
            .unproject_pixel(i, self.width, f64::from(self.depth[i]));
        gsgtrack_lie::Action::act(&gsgtrack_lie::LieGroup::inverse(&self.cam_from_obj), &p)
    }
}

/// A pair's pointmaps: one point per pixel of each view, both in the
/// pair's frame (view `u`'s camera up to scale), with confidences
/// (DUSt3R-style, >= 1). What a pair prior predicts
/// (`gsgtrack_track::prior::PairPrediction` is this type) and what a
/// structure-graph [`Edge`] holds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Pointmaps {
    /// Points of view `u`'s pixels.
    pub points_u: Vec<[f32; 3]>,
    /// Points of view `v`'s pixels, in `u`'s frame.
    pub points_v: Vec<[f32; 3]>,
    /// Confidence per pixel of `u`.
    pub confidence_u: Vec<f32>,
    /// Confidence per pixel of `v`.
    pub confidence_v: Vec<f32>,
}

/// The pair prior's prediction for two nodes, placed in the world.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Edge {
    /// The pointmaps, in the edge frame.
    pub maps: Pointmaps,
    /// The edge frame in the world (object) frame.
    pub world_from_edge: Sim3<f64>,
    /// The rotation `cam_v_from_cam_u` the pointmaps imply, once measured
    /// ([`rotations::measure_edge_rotation`]; `None` before, or when it
    /// failed). [`rotations::average_rotations`] reads it.
    #[serde(default)]
    pub measured_rotation: Option<SO3<f64>>,
}

impl Edge {
    /// An edge holding `maps`, placed by `world_from_edge`, not measured.
    pub fn new(maps: Pointmaps, world_from_edge: Sim3<f64>) -> Self {
        Self {
            maps,
            world_from_edge,
            measured_rotation: None,
        }
    }
}

/// Which earlier nodes a new keyframe connects to.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ConnectionPolicy {
    /// The `k` nodes nearest by rotation geodesic distance of `cam_from_obj`
    /// (default 6). On a steady turn the 3 nearest are the last 3
    /// keyframes, and the graph chains the pair prior's relative-pose
    /// errors like odometry; 6 reach back to older keyframes that still
    /// overlap and hold the drift down (README "Where it departs": on four
    /// 60-frame `ho3d` sequences the mean / max rotation error fell from
    /// 8.0 / 21.6 to 5.7 / 12.0 degrees).
    pub nearest_by_rotation: usize,
    /// Plus the most recent nodes (by frame id).
    pub most_recent: usize,
}

impl Default for ConnectionPolicy {
    fn default() -> Self {
        Self {
            nearest_by_rotation: 6,
            most_recent: 1,
        }
    }
}

impl ConnectionPolicy {
    /// The frames a node with pose `cam_from_obj` should connect to, among
    /// `graph`'s nodes other than `exclude`: the nearest by rotation first,
    /// then the most recent not already chosen; no frame twice.
    pub fn choose(
        &self,
        graph: &StructureGraph,
        cam_from_obj: &SE3<f64>,
        exclude: Option<usize>,
    ) -> Vec<usize> {
        self.choose_among(
            graph
                .nodes()
                .filter(|n| Some(n.frame) != exclude)
                .map(|n| (n.frame, &n.cam_from_obj)),
            cam_from_obj,
        )
    }

    /// [`ConnectionPolicy::choose`] among `candidates`, given as
    /// `(frame, cam_from_obj)`: the nearest by rotation first (ties to the
    /// earlier frame), then the most recent not already chosen.
    pub fn choose_among<'a>(
        &self,
        candidates: impl IntoIterator<Item = (usize, &'a SE3<f64>)>,
        cam_from_obj: &SE3<f64>,
    ) -> Vec<usize> {
        let mut by_rotation: Vec<(f64, usize)> = candidates
            .into_iter()
            .map(|(f, p)| (p.rotation_distance(cam_from_obj), f))
            .collect();
        let mut recent: Vec<usize> = by_rotation.iter().map(|&(_, f)| f).collect();
        by_rotation.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        let mut chosen: Vec<usize> = by_rotation
            .iter()
            .take(self.nearest_by_rotation)
            .map(|&(_, f)| f)
            .collect();
        recent.sort_unstable_by(|a, b| b.cmp(a));
        let extra: Vec<usize> = recent
            .into_iter()
            .filter(|f| !chosen.contains(f))
            .take(self.most_recent)
            .collect();
        chosen.extend(extra);
        chosen
    }
}

/// The structure graph.
#[derive(Clone, Debug, Default)]
pub struct StructureGraph {
    graph: StableDiGraph<Node, Edge>,
    by_frame: BTreeMap<usize, NodeIndex>,
    rotation_only: Vec<(usize, usize, SO3<f64>)>,
}

/// A serialisable copy of the graph (checkpoints): nodes in frame order,
/// edges as `(source frame, target frame, edge)`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StructureSnapshot {
    /// The nodes.
    pub nodes: Vec<Node>,
    /// The edges.
    pub edges: Vec<(usize, usize, Edge)>,
    /// The rotation-only measurements ([`StructureGraph::rotation_only`]).
    #[serde(default)]
    pub rotation_only: Vec<(usize, usize, SO3<f64>)>,
}

impl StructureGraph {
    /// An empty graph.
    pub fn new() -> Self {
        Self::default()
    }

    fn index(&self, frame: usize) -> Result<NodeIndex, StructureError> {
        self.by_frame
            .get(&frame)
            .copied()
            .ok_or(StructureError::UnknownFrame(frame))
    }

    /// Adds a node (validated); its frame must be new.
    pub fn add_node(&mut self, node: Node) -> Result<(), StructureError> {
        node.validate()?;
        if self.by_frame.contains_key(&node.frame) {
            return Err(StructureError::DuplicateFrame(node.frame));
        }
        let frame = node.frame;
        let idx = self.graph.add_node(node);
        self.by_frame.insert(frame, idx);
        Ok(())
    }

    /// Removes a node and its edges, returning it.
    pub fn remove_node(&mut self, frame: usize) -> Result<Node, StructureError> {
        let idx = self.index(frame)?;
        self.by_frame.remove(&frame);
        self.rotation_only
            .retain(|(u, v, _)| *u != frame && *v != frame);
        self.graph
            .remove_node(idx)
            .ok_or(StructureError::UnknownFrame(frame))
    }

    /// Adds (or replaces) the edge `u -> v`; the pointmaps and confidences
    /// must have one entry per pixel of their node.
    pub fn add_edge(&mut self, u: usize, v: usize, edge: Edge) -> Result<(), StructureError> {
        let (iu, iv) = (self.index(u)?, self.index(v)?);
        if u == v {
            return Err(StructureError::Invalid(format!(
                "an edge needs two different frames (got {u} twice)"
            )));
        }
        let (nu, nv) = (&self.graph[iu], &self.graph[iv]);
        for (name, len, n) in [
            ("points_u", edge.maps.points_u.len(), nu.mask.len()),
            ("confidence_u", edge.maps.confidence_u.len(), nu.mask.len()),
            ("points_v", edge.maps.points_v.len(), nv.mask.len()),
            ("confidence_v", edge.maps.confidence_v.len(), nv.mask.len()),
        ] {
            if len != n {
                return Err(StructureError::Size(format!(
                    "edge {u} -> {v}: {name} has {len} entries, the node {n} pixels"
                )));
            }
        }
        if !edge
            .maps
            .points_u
            .iter()
            .chain(&edge.maps.points_v)
            .flatten()
            .all(|x| x.is_finite())
            || !gsgtrack_lie::LieGroup::is_finite(&edge.world_from_edge)
        {
            return Err(StructureError::Invalid(format!(
                "edge {u} -> {v}: non-finite points or transform"
            )));
        }
        if let Some(e) = self.graph.find_edge(iu, iv) {
            self.graph[e] = edge;
        } else {
            self.graph.add_edge(iu, iv, edge);
        }
        Ok(())
    }

    /// Removes the edge `u -> v`, returning it.
    pub fn remove_edge(&mut self, u: usize, v: usize) -> Result<Edge, StructureError> {
        let e = self.edge_index(u, v)?;
        self.graph
            .remove_edge(e)
            .ok_or_else(|| StructureError::Invalid(format!("no edge {u} -> {v}")))
    }

    fn edge_index(&self, u: usize, v: usize) -> Result<EdgeIndex, StructureError> {
        self.graph
            .find_edge(self.index(u)?, self.index(v)?)
            .ok_or_else(|| StructureError::Invalid(format!("no edge {u} -> {v}")))
    }

    /// The node of `frame`.
    pub fn node(&self, frame: usize) -> Option<&Node> {
        self.by_frame.get(&frame).map(|&i| &self.graph[i])
    }

    /// The node of `frame`, mutably.
    pub fn node_mut(&mut self, frame: usize) -> Option<&mut Node> {
        self.by_frame
            .get(&frame)
            .copied()
            .map(move |i| &mut self.graph[i])
    }

    /// The edge `u -> v`.
    pub fn edge(&self, u: usize, v: usize) -> Option<&Edge> {
        self.edge_index(u, v).ok().map(|e| &self.graph[e])
    }

    /// The edge `u -> v`, mutably.
    pub fn edge_mut(&mut self, u: usize, v: usize) -> Option<&mut Edge> {
        let e = self.edge_index(u, v).ok()?;
        Some(&mut self.graph[e])
    }

    /// Frame ids in increasing order.
    pub fn frames(&self) -> impl Iterator<Item = usize> + '_ {
        self.by_frame.keys().copied()
    }

    /// Nodes in frame order.
    pub fn nodes(&self) -> impl Iterator<Item = &Node> + '_ {
        self.by_frame.values().map(|&i| &self.graph[i])
    }

    /// Number of nodes.
    pub fn node_count(&self) -> usize {
        self.graph.node_count()
    }

    /// Number of edges.
    pub fn edge_count(&self) -> usize {
        self.graph.edge_count()
    }

    /// All edges as `(u, v)` frame pairs, sorted.
    pub fn edge_pairs(&self) -> Vec<(usize, usize)> {
        let mut out: Vec<(usize, usize)> = (&self.graph)
            .edge_references()
            .map(|e| (self.graph[e.source()].frame, self.graph[e.target()].frame))
            .collect();
        out.sort_unstable();
        out
    }

    /// Edges touching `frame` (either direction), as sorted `(u, v)` pairs.
    pub fn edges_of(&self, frame: usize) -> Vec<(usize, usize)> {
        let Ok(i) = self.index(frame) else {
            return Vec::new();
        };
        let mut out: Vec<(usize, usize)> = [Direction::Outgoing, Direction::Incoming]
            .iter()
            .flat_map(|&d| self.graph.edges_directed(i, d))
            .map(|e| (self.graph[e.source()].frame, self.graph[e.target()].frame))
            .collect();
        out.sort_unstable();
        out.dedup();
        out
    }

    /// Frames sharing an edge with `frame`, sorted.
    pub fn neighbours(&self, frame: usize) -> Vec<usize> {
        let mut out: Vec<usize> = self
            .edges_of(frame)
            .into_iter()
            .map(|(u, v)| if u == frame { v } else { u })
            .collect();
        out.sort_unstable();
        out.dedup();
        out
    }

    /// Keeps the relative rotation `cam_v_from_cam_u` measured on a pair
    /// that was dropped from the graph, for the rotation averaging alone
    /// ([`rotations::average_rotations`] reads it beside the edges'
    /// measurements; it goes with either node). Errors if a node is
    /// missing.
    pub fn add_rotation_only(
        &mut self,
        u: usize,
        v: usize,
        cam_v_from_cam_u: SO3<f64>,
    ) -> Result<(), StructureError> {
        self.index(u)?;
        self.index(v)?;
        self.rotation_only.push((u, v, cam_v_from_cam_u));
        Ok(())
    }

    /// The rotation-only measurements, as `(u, v, cam_v_from_cam_u)`, in
    /// the order they were added.
    pub fn rotation_only(&self) -> &[(usize, usize, SO3<f64>)] {
        &self.rotation_only
    }

    /// A serialisable copy.
    pub fn snapshot(&self) -> StructureSnapshot {
        let nodes = self.nodes().cloned().collect();
        let edges = self
            .edge_pairs()
            .into_iter()
            .filter_map(|(u, v)| self.edge(u, v).map(|e| (u, v, e.clone())))
            .collect();
        StructureSnapshot {
            nodes,
            edges,
            rotation_only: self.rotation_only.clone(),
        }
    }

    /// Rebuilds a graph from a snapshot (validating everything again).
    pub fn from_snapshot(s: StructureSnapshot) -> Result<Self, StructureError> {
        let mut g = Self::new();
        for n in s.nodes {
            g.add_node(n)?;
        }
        for (u, v, e) in s.edges {
            g.add_edge(u, v, e)?;
        }
        for (u, v, r) in s.rotation_only {
            g.add_rotation_only(u, v, r)?;
        }
        Ok(g)
    }
}
