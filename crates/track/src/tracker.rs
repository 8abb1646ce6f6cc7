//! The tracker: DESIGN.md's steps 1-9, one frame at a time.

use std::time::Instant;

use gsgtrack_graph::structure::{
    Edge, GeometricReport, Node, StructureGraph, StructureSnapshot, align_edge_to_source,
    optimize_current, pixel_centre, source_frame_scale,
};
use gsgtrack_lie::rng::Rng;
use gsgtrack_lie::{Action, LieGroup, SE3};
use gsgtrack_prune::pnp::pnp_ransac;
use gsgtrack_prune::{EdgeRecord, PrunerChain};
use gsgtrack_splat::density::retain_tagged;
use gsgtrack_splat::{Adam, GaussianModel, LearningRates, RenderOutput, RenderSettings, Renderer};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::TrackError;
use crate::config::{ScaleConfig, TrackerConfig, TrackingMethod};
use crate::frame::{Frame, View};
use crate::insert::{Candidate, insert_entropy_guided, normals};
use crate::optim::{MapView, RefineSettings, camera, refine, silhouette_iou, track_pose};
use crate::prior::{PairPrediction, PairPrior};

/// How a frame's pose was obtained.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FrameStatus {
    /// The first frame: the object frame is defined here.
    Initialised,
    /// Tracked from the previous pose.
    Tracked,
    /// Recovered by relocalisation against the keyframes.
    Relocalised,
    /// No mask: the previous pose is repeated.
    Lost,
}

/// Wall time of a frame's phases, seconds.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Timings {
    /// Cropping.
    pub crop: f64,
    /// Pair-prior calls.
    pub prior: f64,
    /// Pose tracking (and relocalisation).
    pub tracking: f64,
    /// Structure graph: edges, pruning, geometric optimisation.
    pub graph: f64,
    /// Insertion, refinement, pruning of the model.
    pub mapping: f64,
    /// Everything.
    pub total: f64,
}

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
}

impl From<&GeometricReport> for GeometricSummary {
    fn from(r: &GeometricReport) -> Self {
        Self {
            edges: r.edges,
            residuals: r.residuals,
            iterations: r.iterations,
            initial_error: r.initial_error,
            final_error: r.final_error,
        }
    }
}

/// What happened on one frame (one entry of `run.json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FrameResult {
    /// Frame index.
    pub frame: usize,
    /// The estimate (object frame: the first camera's axes, origin at the
    /// first frame's object centroid).
    pub cam_from_obj: SE3<f64>,
    /// The pose after tracking, before the structure graph and mapping.
    pub tracked_cam_from_obj: SE3<f64>,
    /// How it was obtained.
    pub status: FrameStatus,
    /// Became a keyframe.
    pub keyframe: bool,
    /// Tracking iterations.
    pub tracking_iterations: usize,
    /// Tracking loss at the end.
    pub tracking_loss: f64,
    /// Silhouette IoU after tracking.
    pub iou: f64,
    /// Mean refinement loss (keyframes).
    pub mapping_loss: Option<f64>,
    /// The geometric optimisation (keyframes with edges).
    pub geometric: Option<GeometricSummary>,
    /// Pruner verdicts on this keyframe's edges.
    pub pruning: Vec<EdgeRecord>,
    /// Gaussians after the frame.
    pub gaussians: usize,
    /// Phase timings.
    pub seconds: Timings,
}

impl FrameResult {
    /// A frame's result before tracking details: `cam_from_obj` as both
    /// the final and the tracked pose, no keyframe, no graph, no mapping.
    fn new(frame: usize, cam_from_obj: SE3<f64>, status: FrameStatus, gaussians: usize) -> Self {
        Self {
            frame,
            cam_from_obj,
            tracked_cam_from_obj: cam_from_obj,
            status,
            keyframe: false,
            tracking_iterations: 0,
            tracking_loss: 0.0,
            iou: 0.0,
            mapping_loss: None,
            geometric: None,
            pruning: Vec::new(),
            gaussians,
            seconds: Timings::default(),
        }
    }
}

/// A stored keyframe: its crop, pose and depth target.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Keyframe {
    /// The crop.
    pub view: View,
    /// Pose.
    pub cam_from_obj: SE3<f64>,
    /// Depth target (crop pixels, 0 = none).
    pub depth: Vec<f32>,
    /// Its confidence.
    pub confidence: Vec<f32>,
}

/// Everything needed to continue a run (checkpoints).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct TrackerState {
    /// The 3DGS model (object frame).
    pub model: GaussianModel,
    /// Its optimiser.
    pub adam: Adam,
    /// Frame that inserted each Gaussian.
    pub tags: Vec<u32>,
    /// The structure graph.
    pub graph: StructureSnapshot,
    /// Keyframes.
    pub keyframes: Vec<Keyframe>,
    /// Last pose.
    pub last_pose: Option<SE3<f64>>,
    /// The previous frame was lost.
    pub lost: bool,
    /// Metric scale applied to the first pointmap.
    pub scale: f64,
    /// Object diameter estimate, metres.
    pub diameter: f64,
    /// The generator.
    pub rng: Rng,
    /// Per-frame results so far (the pruner verdicts included).
    pub results: Vec<FrameResult>,
}

/// The tracker's end product.
#[derive(Clone, Debug)]
pub struct Reconstruction {
    /// The 3DGS model in the object frame.
    pub model: GaussianModel,
    /// Per-frame results (poses included).
    pub results: Vec<FrameResult>,
    /// The fused point cloud of the keyframes' optimised depths
    /// (confidence > 2), object frame, before downsampling.
    pub fused_points: Vec<[f64; 3]>,
    /// Colours of the fused points.
    pub fused_colors: Vec<[f32; 3]>,
    /// Object diameter estimate.
    pub diameter: f64,
}

/// The GSGTrack tracker over a renderer `R` and a pair prior.
pub struct Tracker<R: Renderer> {
    cfg: TrackerConfig,
    prior: Box<dyn PairPrior>,
    renderer: R,
    model: GaussianModel,
    adam: Adam,
    tags: Vec<u32>,
    graph: StructureGraph,
    keyframes: Vec<Keyframe>,
    last_pose: Option<SE3<f64>>,
    lost: bool,
    scale: f64,
    diameter: f64,
    rng: Rng,
    results: Vec<FrameResult>,
    chain: PrunerChain,
}

/// A pair prediction's target pointmap in the object frame.
struct Placed {
    /// Object-frame point per pixel of the target view (`None`: outside
    /// the mask or below the confidence threshold).
    points: Vec<Option<Vector3<f64>>>,
    /// The prior's confidence per target pixel.
    confidence: Vec<f32>,
}

/// Pixels below this prior confidence are not used for geometry (the
/// paper excludes C < 2).
const MIN_CONFIDENCE: f32 = 2.0;

fn median(mut v: Vec<f64>) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    Some(v[v.len() / 2])
}

fn v3(p: &[f32; 3]) -> Vector3<f64> {
    Vector3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]))
}

impl<R: Renderer> Tracker<R> {
    /// A tracker (the configuration is validated).
    pub fn new(
        cfg: TrackerConfig,
        prior: Box<dyn PairPrior>,
        renderer: R,
    ) -> Result<Self, TrackError> {
        cfg.validate().map_err(TrackError::Config)?;
        let lr = LearningRates {
            means: cfg.mapping.lr_means,
            ..Default::default()
        };
        let chain = PrunerChain::from_config(&cfg.graph.pruners);
        Ok(Self {
            rng: Rng::new(cfg.seed),
            cfg,
            prior,
            renderer,
            model: GaussianModel::new(0)?,
            adam: Adam::new(lr),
            tags: Vec::new(),
            graph: StructureGraph::new(),
            keyframes: Vec::new(),
            last_pose: None,
            lost: false,
            scale: 1.0,
            diameter: 0.0,
            results: Vec::new(),
            chain,
        })
    }

    /// A tracker continuing from a checkpoint.
    pub fn from_state(
        cfg: TrackerConfig,
        prior: Box<dyn PairPrior>,
        renderer: R,
        s: TrackerState,
    ) -> Result<Self, TrackError> {
        let mut t = Self::new(cfg, prior, renderer)?;
        t.model = s.model;
        t.adam = s.adam;
        t.tags = s.tags;
        t.graph = StructureGraph::from_snapshot(s.graph)?;
        t.keyframes = s.keyframes;
        t.last_pose = s.last_pose;
        t.lost = s.lost;
        t.scale = s.scale;
        t.diameter = s.diameter;
        t.rng = s.rng;
        t.results = s.results;
        Ok(t)
    }

    /// A checkpoint of the whole state.
    pub fn state(&self) -> TrackerState {
        TrackerState {
            model: self.model.clone(),
            adam: self.adam.clone(),
            tags: self.tags.clone(),
            graph: self.graph.snapshot(),
            keyframes: self.keyframes.clone(),
            last_pose: self.last_pose,
            lost: self.lost,
            scale: self.scale,
            diameter: self.diameter,
            rng: self.rng.clone(),
            results: self.results.clone(),
        }
    }

    /// Frames processed so far.
    pub fn frames_done(&self) -> usize {
        self.results.len()
    }

    /// Per-frame results so far.
    pub fn results(&self) -> &[FrameResult] {
        &self.results
    }

    /// The current model.
    pub fn model(&self) -> &GaussianModel {
        &self.model
    }

    /// The structure graph.
    pub fn graph(&self) -> &StructureGraph {
        &self.graph
    }

    /// The configuration.
    pub fn config(&self) -> &TrackerConfig {
        &self.cfg
    }

    /// Renders the model at `cam_from_obj` through a full camera
    /// (e.g. the ground-truth views, for PSNR/SSIM).
    pub fn render(&mut self, camera: &gsgtrack_splat::Camera) -> Result<RenderOutput, TrackError> {
        Ok(self
            .renderer
            .render(&self.model, camera, &RenderSettings::default())?)
    }

    /// Processes the next frame (frames must come in order).
    pub fn step(&mut self, frame: &Frame) -> Result<FrameResult, TrackError> {
        let t0 = Instant::now();
        frame.validate()?;
        if frame.index != self.results.len() {
            return Err(TrackError::Input(format!(
                "expected frame {}, got frame {}",
                self.results.len(),
                frame.index
            )));
        }
        let mut timings = Timings::default();
        let t = Instant::now();
        let view = View::of(frame, self.cfg.crop.size, self.cfg.crop.margin);
        timings.crop = t.elapsed().as_secs_f64();
        let result = match (view, self.results.is_empty()) {
            (None, true) => {
                return Err(TrackError::Input(format!(
                    "frame {}: the first frame's mask is empty; the object must be visible to start",
                    frame.index
                )));
            }
            (None, false) => {
                self.lost = true;
                let pose = self.last_pose.unwrap_or_else(SE3::identity);
                FrameResult::new(frame.index, pose, FrameStatus::Lost, self.model.len())
            }
            (Some(view), true) => self.initialise(frame, view, &mut timings)?,
            (Some(view), false) => self.track(view, &mut timings)?,
        };
        let mut result = result;
        result.seconds = timings;
        result.seconds.total = t0.elapsed().as_secs_f64();
        if result.status != FrameStatus::Lost {
            self.lost = false;
        }
        self.last_pose = Some(result.cam_from_obj);
        self.results.push(result.clone());
        Ok(result)
    }

    fn infer(
        &mut self,
        u: &View,
        v: &View,
        timings: &mut Timings,
    ) -> Result<PairPrediction, TrackError> {
        let t = Instant::now();
        let p = self.prior.infer(u, v)?;
        p.validate(u, v)?;
        timings.prior += t.elapsed().as_secs_f64();
        Ok(p)
    }

    /// Steps 2-3: the first pointmap, the scale, the object frame, the
    /// first Gaussians and their optimisation.
    fn initialise(
        &mut self,
        frame: &Frame,
        view: View,
        timings: &mut Timings,
    ) -> Result<FrameResult, TrackError> {
        let pred = self.infer(&view, &view, timings)?;
        let t = Instant::now();
        let (w, h) = (view.width(), view.height());
        let usable_at = |i: usize| {
            view.mask[i] && pred.confidence_u[i] >= MIN_CONFIDENCE && pred.points_u[i][2] > 0.0
        };
        let usable: Vec<usize> = (0..w * h).filter(|&i| usable_at(i)).collect();
        if usable.len() < 20 {
            return Err(TrackError::Input(format!(
                "frame {}: only {} confident object pixels in the first pointmap",
                frame.index,
                usable.len()
            )));
        }
        self.scale = match &self.cfg.scale {
            ScaleConfig::FirstFrameDepth => {
                let depth = frame.depth.as_ref().ok_or_else(|| {
                    TrackError::Input(format!("frame {}: scale source first_frame_depth needs the first frame's depth map (depth/{:06}.png)", frame.index, frame.index))
                })?;
                let crop_depth = view
                    .crop
                    .resample_nearest(depth, frame.width, frame.height, 0.0);
                median(
                    usable
                        .iter()
                        .filter(|&&i| crop_depth[i] > 0.0)
                        .map(|&i| f64::from(crop_depth[i]) / f64::from(pred.points_u[i][2]))
                        .collect(),
                )
                .ok_or_else(|| {
                    TrackError::Input(format!(
                        "frame {}: the first depth map has no value inside the mask",
                        frame.index
                    ))
                })?
            }
            ScaleConfig::ObjectDiameter { diameter } => {
                diameter
                    / robust_extent(
                        &usable
                            .iter()
                            .map(|&i| v3(&pred.points_u[i]))
                            .collect::<Vec<_>>(),
                    )
                    .max(1e-9)
            }
            ScaleConfig::None => 1.0,
        };
        let points: Vec<Option<Vector3<f64>>> = (0..w * h)
            .map(|i| usable_at(i).then(|| v3(&pred.points_u[i]) * self.scale))
            .collect();
        let cam_pts: Vec<Vector3<f64>> = points.iter().flatten().copied().collect();
        let centroid = cam_pts.iter().fold(Vector3::zeros(), |a, p| a + p) / cam_pts.len() as f64;
        self.diameter = robust_extent(&cam_pts);
        let pose = SE3::from_translation(centroid);
        let depth: Vec<f32> = points
            .iter()
            .map(|p| p.map_or(0.0, |p| p.z as f32))
            .collect();
        let confidence = pred.confidence_u.clone();
        self.insert(
            &view,
            &pose,
            &points,
            &confidence,
            self.cfg.init.gaussians,
            frame.index as u32,
            None,
        );
        let (extent, density) = ((self.diameter * 0.5) as f32, self.cfg.mapping.density);
        let settings = RefineSettings {
            iterations: self.cfg.init.iterations,
            densify_every: self.cfg.mapping.densify_every,
            density: &density,
            extent,
            depth_weight: self.cfg.init.depth_weight,
            refine_pose: false,
            pose_lr: (0.0, 0.0),
            photometric_in_mask: false,
            ignore_occluded: false,
        };
        let views = [MapView {
            view: &view,
            depth: &depth,
            confidence: &confidence,
            pose,
        }];
        let (loss, _) = refine(
            &mut self.renderer,
            &mut self.model,
            &mut self.adam,
            &mut self.tags,
            &views,
            &settings,
            &mut self.rng,
        )?;
        // The first keyframe and graph node.
        let node_depth = self.node_depth(&view, &pose, &depth)?;
        self.add_keyframe(&view, pose, node_depth, confidence)?;
        timings.mapping = t.elapsed().as_secs_f64();
        Ok(FrameResult {
            keyframe: true,
            iou: 1.0,
            mapping_loss: Some(loss),
            ..FrameResult::new(
                frame.index,
                pose,
                FrameStatus::Initialised,
                self.model.len(),
            )
        })
    }

    /// The depth a node keeps: the target where given, else the render.
    fn node_depth(
        &mut self,
        view: &View,
        pose: &SE3<f64>,
        target: &[f32],
    ) -> Result<Vec<f32>, TrackError> {
        let out = self.renderer.render(
            &self.model,
            &camera(view, pose)?,
            &RenderSettings::default(),
        )?;
        Ok((0..view.pixels())
            .map(|i| {
                if !view.mask[i] {
                    0.0
                } else if target[i] > 0.0 {
                    target[i]
                } else if out.alpha[i] > 0.5 {
                    out.depth[i] / out.alpha[i]
                } else {
                    0.0
                }
            })
            .collect())
    }

    fn add_keyframe(
        &mut self,
        view: &View,
        pose: SE3<f64>,
        depth: Vec<f32>,
        confidence: Vec<f32>,
    ) -> Result<(), TrackError> {
        if self.graph.node(view.frame).is_none() {
            self.graph
                .add_node(node_of(view, pose, depth.clone(), confidence.clone()))?;
        }
        self.keyframes.push(Keyframe {
            view: view.clone(),
            cam_from_obj: pose,
            depth,
            confidence,
        });
        let max = self.cfg.keyframe.max_keyframes;
        while max > 0 && self.keyframes.len() > max.max(3) {
            self.evict_keyframe()?;
        }
        Ok(())
    }

    /// Drops the most redundant keyframe (see `KeyframeConfig::max_keyframes`)
    /// with its node and edges.
    fn evict_keyframe(&mut self) -> Result<(), TrackError> {
        let n = self.keyframes.len();
        let nearest = |i: usize| {
            (0..n)
                .filter(|&j| j != i)
                .map(|j| {
                    self.keyframes[i]
                        .cam_from_obj
                        .rotation_distance(&self.keyframes[j].cam_from_obj)
                })
                .fold(f64::INFINITY, f64::min)
        };
        // Neither the first (it fixes the object frame) nor the newest; on a
        // tie the oldest goes.
        let Some(victim) = (1..n - 1).min_by(|&a, &b| nearest(a).total_cmp(&nearest(b))) else {
            return Ok(());
        };
        let kf = self.keyframes.remove(victim);
        if self.graph.node(kf.view.frame).is_some() {
            self.graph.remove_node(kf.view.frame)?;
        }
        Ok(())
    }

    /// Entropy-guided insertion from per-pixel camera-frame points; only
    /// pixels where `uncovered` is true (if given).
    #[allow(clippy::too_many_arguments)]
    fn insert(
        &mut self,
        view: &View,
        pose: &SE3<f64>,
        points: &[Option<Vector3<f64>>],
        confidence: &[f32],
        budget: usize,
        tag: u32,
        uncovered: Option<&[bool]>,
    ) -> usize {
        let (w, h) = (view.width(), view.height());
        let nrm = normals(points, w, h);
        let obj_from_cam = pose.inverse();
        let rot = obj_from_cam.rotation().to_matrix();
        let cands: Vec<Candidate> = (0..w * h)
            .filter(|&i| points[i].is_some() && uncovered.is_none_or(|u| u[i]))
            .filter_map(|i| {
                let p = points[i]?;
                Some(Candidate {
                    pixel: i,
                    point: obj_from_cam.act(&p),
                    normal: rot * nrm[i],
                    color: [view.rgb[3 * i], view.rgb[3 * i + 1], view.rgb[3 * i + 2]],
                    confidence: confidence[i].max(1.0),
                    footprint: p.z / view.intrinsics.fx,
                })
            })
            .collect();
        let before = self.model.len();
        let added = insert_entropy_guided(
            &mut self.model,
            &cands,
            &view.grey(),
            w,
            h,
            self.cfg.init.grid,
            budget,
            self.cfg.init.inward_samples,
            &mut self.rng,
        );
        self.tags.resize(before, 0);
        self.tags
            .extend(std::iter::repeat_n(tag, self.model.len() - before));
        added
    }

    /// Steps 4-9 for a frame after the first.
    fn track(&mut self, view: View, timings: &mut Timings) -> Result<FrameResult, TrackError> {
        let t = Instant::now();
        let mut status = FrameStatus::Tracked;
        let mut start = self.last_pose.unwrap_or_else(SE3::identity);
        if self.cfg.tracking.constant_velocity
            && !self.lost
            && let [.., k0, k1] = self.keyframes.as_slice()
            && k1.view.frame > k0.view.frame
        {
            // The rotation rate between the last two keyframes (whose poses the
            // structure graph has corrected), applied about the object centre
            // for the frames since the last keyframe's successor.
            let gap = (k1.view.frame - k0.view.frame) as f64;
            let step = gsgtrack_lie::SO3::exp(
                &((*k1.cam_from_obj.rotation() * k0.cam_from_obj.rotation().inverse()).log() / gap),
            );
            start = SE3::from_parts(step * *start.rotation(), *start.translation());
        }
        if self.lost
            && let Some(pose) = self.relocalise(&view, timings)?
        {
            start = pose;
            status = FrameStatus::Relocalised;
        }
        // The pair prior placed against the last keyframe, when a setting
        // needs it (PnP tracking, or a depth target from the prior).
        let mut placed: Option<Placed> = None;
        let pnp_tracking = self.cfg.tracking.enabled
            && self.cfg.tracking.method == TrackingMethod::PairPnp
            && status != FrameStatus::Relocalised;
        if pnp_tracking && let Some(kf) = self.keyframes.last().cloned() {
            placed = self.place_pair(&kf, &view, timings)?;
            if let Some(pose) = placed.as_ref().and_then(|p| self.pnp_placed(p, &view)) {
                start = pose.1;
            }
        }
        let outcome = if self.cfg.tracking.enabled && !pnp_tracking {
            track_pose(
                &mut self.renderer,
                &self.model,
                &view,
                &start,
                &self.cfg.tracking,
            )?
        } else {
            let out = self.renderer.render(
                &self.model,
                &camera(&view, &start)?,
                &RenderSettings::default(),
            )?;
            crate::optim::TrackOutcome {
                pose: start,
                iterations: 0,
                loss: 0.0,
                iou: silhouette_iou(&out.alpha, &view.mask),
            }
        };
        timings.tracking = t.elapsed().as_secs_f64() - timings.prior;
        let mut pose = outcome.pose;
        let threshold = self.cfg.keyframe.rotation_threshold_deg.to_radians();
        let since = self
            .keyframes
            .last()
            .map_or(usize::MAX, |k| view.frame.saturating_sub(k.view.frame));
        let interval = self.cfg.keyframe.max_interval;
        let is_keyframe = self
            .keyframes
            .iter()
            .all(|k| k.cam_from_obj.rotation_distance(&pose) > threshold)
            || (interval > 0 && since >= interval);
        let mut result = FrameResult {
            keyframe: is_keyframe,
            tracking_iterations: outcome.iterations,
            tracking_loss: outcome.loss,
            iou: outcome.iou,
            ..FrameResult::new(view.frame, pose, status, self.model.len())
        };
        if !is_keyframe {
            return Ok(result);
        }
        // Steps 7-8: node, edges, pruning, geometric optimisation.
        let t = Instant::now();
        let prior_before = timings.prior;
        let empty = vec![0.0f32; view.pixels()];
        let rendered = self.node_depth(&view, &pose, &empty)?;
        let mut depth = rendered.clone();
        let mut confidence = vec![1.0f32; view.pixels()];
        let mut depth_from_graph = false;
        if self.cfg.graph.enabled {
            self.graph
                .add_node(node_of(&view, pose, rendered.clone(), confidence.clone()))?;
            let chosen = self
                .cfg
                .graph
                .connect
                .choose(&self.graph, &pose, Some(view.frame));
            for f in chosen {
                let Some(kf) = self
                    .keyframes
                    .iter()
                    .find(|k| k.view.frame == f)
                    .map(|k| k.view.clone())
                else {
                    continue;
                };
                let pred = self.infer(&kf, &view, timings)?;
                let edge = Edge {
                    points_u: pred.points_u,
                    points_v: pred.points_v,
                    confidence_u: pred.confidence_u,
                    confidence_v: pred.confidence_v,
                    world_from_edge: gsgtrack_lie::Sim3::identity(),
                };
                self.graph.add_edge(f, view.frame, edge)?;
                match align_edge_to_source(
                    &self.graph,
                    f,
                    view.frame,
                    self.cfg.graph.geometric.min_confidence,
                ) {
                    Ok(s) => {
                        if let Some(e) = self.graph.edge_mut(f, view.frame) {
                            e.world_from_edge = s;
                        }
                    }
                    Err(_) => {
                        self.graph.remove_edge(f, view.frame)?;
                    }
                }
            }
            if self.cfg.graph.prune && !self.graph.edges_of(view.frame).is_empty() {
                result.pruning =
                    self.chain
                        .prune(&mut self.graph, view.frame, self.diameter.max(1e-6))?;
            }
            if self.cfg.graph.optimize && !self.graph.edges_of(view.frame).is_empty() {
                match optimize_current(&mut self.graph, view.frame, &self.cfg.graph.geometric) {
                    Ok(rep) => {
                        result.geometric = Some(GeometricSummary::from(&rep));
                        if let Some(n) = self.graph.node(view.frame) {
                            pose = n.cam_from_obj;
                            depth = n.depth.clone();
                            depth_from_graph = true;
                        }
                        if self.cfg.graph.keep_tracked_translation && self.cfg.tracking.enabled {
                            // The graph fixes the rotation the photometric loss
                            // is nearly blind to, but its translation carries the
                            // pair prior's relative-translation error (a few
                            // percent of the object distance), which photometric
                            // tracking measures far better: keep the tracked
                            // object position, re-oriented about the object
                            // centre.
                            pose = SE3::from_parts(*pose.rotation(), *outcome.pose.translation());
                        }
                        // The depth target's confidence: the best edge's.
                        for (u, v) in self.graph.edges_of(view.frame) {
                            if let Some(e) = self.graph.edge(u, v) {
                                let c = if v == view.frame {
                                    &e.confidence_v
                                } else {
                                    &e.confidence_u
                                };
                                for (dst, src) in confidence.iter_mut().zip(c) {
                                    *dst = dst.max(*src);
                                }
                            }
                        }
                    }
                    Err(_) => {
                        // Nothing usable (e.g. every pixel below the confidence
                        // threshold): keep the tracked pose and the render.
                    }
                }
            }
        }
        if !depth_from_graph
            && (pnp_tracking || self.cfg.mapping.insert_from_prior)
            && let Some(kf) = self.keyframes.last().cloned()
        {
            if placed.is_none() {
                placed = self.place_pair(&kf, &view, timings)?;
            }
            if let Some(p) = &placed {
                // The prior's geometry where it has some, the render elsewhere.
                for (i, q) in p.points.iter().enumerate() {
                    if let Some(q) = q {
                        let z = pose.act(q).z;
                        if z > 0.0 {
                            depth[i] = z as f32;
                            confidence[i] = p.confidence[i];
                        }
                    }
                }
            }
        }
        timings.graph = t.elapsed().as_secs_f64() - (timings.prior - prior_before);
        // Step 9: insertion, refinement, mask-based pruning.
        let t = Instant::now();
        let (loss, refined) = self.map_keyframe(&view, pose, &depth, &confidence)?;
        pose = refined;
        if let Some(n) = self.graph.node_mut(view.frame) {
            n.cam_from_obj = pose;
            n.confidence = confidence.clone();
        }
        // The keyframe keeps its depth target: the graph's, the prior's, or
        // (when neither gave one) the render.
        self.add_keyframe(&view, pose, depth, confidence)?;
        timings.mapping = t.elapsed().as_secs_f64();
        result.cam_from_obj = pose;
        result.mapping_loss = Some(loss);
        result.gaussians = self.model.len();
        Ok(result)
    }

    /// Inserts Gaussians where the render leaves the mask uncovered,
    /// refines the model and the keyframe's pose with the most recent
    /// keyframes, then prunes the new Gaussians that fall outside the masks
    /// of several reference keyframes.
    fn map_keyframe(
        &mut self,
        view: &View,
        pose: SE3<f64>,
        depth: &[f32],
        confidence: &[f32],
    ) -> Result<(f64, SE3<f64>), TrackError> {
        let out = self.renderer.render(
            &self.model,
            &camera(view, &pose)?,
            &RenderSettings::default(),
        )?;
        let uncovered: Vec<bool> = (0..view.pixels())
            .map(|i| view.mask[i] && out.alpha[i] < 0.5)
            .collect();
        let points: Vec<Option<Vector3<f64>>> = (0..view.pixels())
            .map(|i| {
                (depth[i] > 0.0).then(|| {
                    view.intrinsics
                        .unproject_pixel(i, view.width(), f64::from(depth[i]))
                })
            })
            .collect();
        let tag = view.frame as u32;
        if uncovered.iter().filter(|&&u| u).count() > 4 {
            self.insert(
                view,
                &pose,
                &points,
                confidence,
                self.cfg.mapping.insert_gaussians,
                tag,
                Some(&uncovered),
            );
        }
        let m = &self.cfg.mapping;
        let density = m.density;
        let settings = RefineSettings {
            iterations: m.iterations,
            densify_every: m.densify_every,
            density: &density,
            extent: (self.diameter * 0.5) as f32,
            depth_weight: m.depth_weight,
            refine_pose: m.refine_pose,
            pose_lr: (
                self.cfg.tracking.lr_translation * 0.2,
                self.cfg.tracking.lr_rotation * 0.2,
            ),
            photometric_in_mask: m.photometric_in_mask,
            ignore_occluded: m.ignore_occluded,
        };
        let window: Vec<Keyframe> = self
            .keyframes
            .iter()
            .rev()
            .take(m.window)
            .cloned()
            .collect();
        let mut views = vec![MapView {
            view,
            depth,
            confidence,
            pose,
        }];
        for k in &window {
            views.push(MapView {
                view: &k.view,
                depth: &k.depth,
                confidence: &k.confidence,
                pose: k.cam_from_obj,
            });
        }
        let (loss, refined) = refine(
            &mut self.renderer,
            &mut self.model,
            &mut self.adam,
            &mut self.tags,
            &views,
            &settings,
            &mut self.rng,
        )?;
        self.prune_outside_masks(tag);
        Ok((loss, refined))
    }

    /// Removes Gaussians tagged `tag` whose centre projects inside the crop
    /// but outside the (1-pixel dilated) mask of at least
    /// `prune_outside_views` stored keyframes.
    fn prune_outside_masks(&mut self, tag: u32) {
        let need = self.cfg.mapping.prune_outside_views;
        if need == 0 || self.keyframes.len() < need {
            return;
        }
        let mut keep = vec![true; self.model.len()];
        for (g, kp) in keep.iter_mut().enumerate() {
            if self.tags.get(g) != Some(&tag) {
                continue;
            }
            let p = v3(&self.model.means[g]);
            let mut outside = 0;
            for k in &self.keyframes {
                let q = k.cam_from_obj.act(&p);
                let Some(uv) = k.view.intrinsics.project(&q) else {
                    continue;
                };
                let (w, h) = (k.view.width() as isize, k.view.height() as isize);
                let (x, y) = (uv.x.floor() as isize, uv.y.floor() as isize);
                if x < 0 || y < 0 || x >= w || y >= h {
                    continue;
                }
                let near_mask = (-1..=1).any(|dy| {
                    (-1..=1).any(|dx| {
                        let (xx, yy) = (x + dx, y + dy);
                        xx >= 0
                            && yy >= 0
                            && xx < w
                            && yy < h
                            && k.view.mask[(yy * w + xx) as usize]
                    })
                });
                if !near_mask {
                    outside += 1;
                }
            }
            if outside >= need {
                *kp = false;
            }
        }
        if keep.iter().any(|k| !k) {
            retain_tagged(&mut self.model, &mut self.adam, &mut self.tags, &keep);
        }
    }

    /// The pair prior between keyframe `kf` and `view`, placed in the
    /// object frame: the edge frame is the keyframe's camera up to scale
    /// (as in `align_edge_to_source`), so the scale is fitted to the
    /// keyframe's depth and the keyframe's pose places it. `None` when too
    /// few pixels qualify for the scale fit.
    fn place_pair(
        &mut self,
        kf: &Keyframe,
        view: &View,
        timings: &mut Timings,
    ) -> Result<Option<Placed>, TrackError> {
        let pred = self.infer(&kf.view, view, timings)?;
        let min_c = self.cfg.graph.geometric.min_confidence;
        let obj_from_kf = kf.cam_from_obj.inverse();
        let Ok(scale) = source_frame_scale(
            &kf.view.mask,
            &kf.depth,
            &pred.points_u,
            &pred.confidence_u,
            min_c,
        ) else {
            return Ok(None);
        };
        let Ok(s) =
            gsgtrack_lie::Sim3::new(*obj_from_kf.rotation(), *obj_from_kf.translation(), scale)
        else {
            return Ok(None);
        };
        let points = (0..view.pixels())
            .map(|i| {
                (view.mask[i] && pred.confidence_v[i] >= min_c)
                    .then(|| s.act(&v3(&pred.points_v[i])))
            })
            .collect();
        Ok(Some(Placed {
            points,
            confidence: pred.confidence_v,
        }))
    }

    /// PnP-RANSAC (the `reloc` settings) of placed points against this
    /// view's pixels: `(inliers, cam_from_obj)` with at least
    /// `reloc.min_inliers` inliers.
    fn pnp_placed(&self, placed: &Placed, view: &View) -> Option<(usize, SE3<f64>)> {
        let (mut obj, mut pix) = (Vec::new(), Vec::new());
        for (i, p) in placed.points.iter().enumerate() {
            if let Some(p) = p {
                obj.push(*p);
                pix.push(pixel_centre(i, view.width()));
            }
        }
        let min = self.cfg.reloc.min_inliers;
        if obj.len() < min {
            return None;
        }
        pnp_ransac(&obj, &pix, &view.intrinsics, &self.cfg.reloc.pnp)
            .ok()
            .filter(|r| r.num_inliers >= min)
            .map(|r| (r.num_inliers, r.cam_from_obj))
    }

    /// Step 4's relocalisation: the pair prior against the most recent
    /// stored keyframes ([`Self::place_pair`]), PnP-RANSAC on the current
    /// pixels; the pose with the most inliers (at least `min_inliers`).
    fn relocalise(
        &mut self,
        view: &View,
        timings: &mut Timings,
    ) -> Result<Option<SE3<f64>>, TrackError> {
        let mut order: Vec<usize> = (0..self.keyframes.len()).collect();
        order.sort_by_key(|&i| std::cmp::Reverse(self.keyframes[i].view.frame));
        let mut best: Option<(usize, SE3<f64>)> = None;
        for &ki in order.iter().take(self.cfg.reloc.max_keyframes) {
            let kf = self.keyframes[ki].clone();
            let Some(placed) = self.place_pair(&kf, view, timings)? else {
                continue;
            };
            if let Some((n, pose)) = self.pnp_placed(&placed, view)
                && best.as_ref().is_none_or(|(m, _)| n > *m)
            {
                best = Some((n, pose));
            }
        }
        Ok(best.map(|(_, p)| p))
    }

    /// Ends the run: the model, the results and the fused point cloud of
    /// the keyframes' depths (confidence > 2).
    pub fn finish(self) -> Reconstruction {
        let mut pts = Vec::new();
        let mut cols = Vec::new();
        for k in &self.keyframes {
            let obj_from_cam = k.cam_from_obj.inverse();
            for i in 0..k.view.pixels() {
                if k.view.mask[i] && k.depth[i] > 0.0 && k.confidence[i] > 2.0 {
                    let p = obj_from_cam.act(&k.view.intrinsics.unproject_pixel(
                        i,
                        k.view.width(),
                        f64::from(k.depth[i]),
                    ));
                    pts.push([p.x, p.y, p.z]);
                    cols.push([
                        k.view.rgb[3 * i],
                        k.view.rgb[3 * i + 1],
                        k.view.rgb[3 * i + 2],
                    ]);
                }
            }
        }
        Reconstruction {
            model: self.model,
            results: self.results,
            fused_points: pts,
            fused_colors: cols,
            diameter: self.diameter,
        }
    }
}

/// The structure-graph node of a keyframe view.
fn node_of(view: &View, cam_from_obj: SE3<f64>, depth: Vec<f32>, confidence: Vec<f32>) -> Node {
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

/// Robust extent of a point cloud: the diagonal of its 2nd-98th percentile
/// box.
fn robust_extent(points: &[Vector3<f64>]) -> f64 {
    if points.is_empty() {
        return 0.0;
    }
    let mut span = 0.0;
    for k in 0..3 {
        let mut v: Vec<f64> = points.iter().map(|p| p[k]).collect();
        v.sort_by(f64::total_cmp);
        let lo = v[v.len() * 2 / 100];
        let hi = v[(v.len() * 98 / 100).min(v.len() - 1)];
        span += (hi - lo).powi(2);
    }
    span.sqrt()
}
