//! The tracker: the paper's steps 1-9, one frame at a time. Each step lives
//! in its own module (see `docs/ARCHITECTURE.md`); [`Tracker`] holds the
//! state they share and runs them in order.

use std::time::Instant;

use gsgtrack_lie::rng::Rng;
use gsgtrack_lie::{Action, LieGroup, SE3};
use gsgtrack_prune::PrunerChain;
use gsgtrack_splat::{LearningRates, RenderOutput, RenderSettings, Renderer};
use gsgtrack_structure::StructureGraph;

use crate::TrackError;
use crate::config::{TrackerConfig, TrackingMethod};
use crate::frame::{Frame, Surround, View};
use crate::keyframes::{Keyframe, KeyframeStore};
use crate::map::GaussianMap;
use crate::prior::{PairPrior, infer_timed};
use crate::result::{
    FrameResult, FrameStatus, Reconstruction, Timings, TrackerState, carry_back_correction,
    carry_keyframe_poses,
};
use crate::structure::node_of;
use crate::{init, mapping, reloc, structure, tracking};

/// The GSGTrack tracker over a renderer `R` and a pair prior.
pub struct Tracker<R: Renderer> {
    cfg: TrackerConfig,
    prior: Box<dyn PairPrior>,
    renderer: R,
    chain: PrunerChain,
    map: GaussianMap,
    graph: StructureGraph,
    keyframes: KeyframeStore,
    last_pose: Option<SE3<f64>>,
    lost: bool,
    scale: f64,
    diameter: f64,
    rng: Rng,
    results: Vec<FrameResult>,
    /// The current frame's given pose (`tracking.method = "given"`).
    given: Option<SE3<f64>>,
}

/// Builds a [`Tracker`] with optional parts: a custom pruner chain instead
/// of the one `graph.pruners` describes, a checkpoint to continue from.
pub struct TrackerBuilder<R: Renderer> {
    cfg: TrackerConfig,
    prior: Box<dyn PairPrior>,
    renderer: R,
    chain: Option<PrunerChain>,
    state: Option<TrackerState>,
}

impl<R: Renderer> TrackerBuilder<R> {
    /// Uses `chain` for step 7's pruning (any [`gsgtrack_prune::Pruner`]s)
    /// instead of the configured one.
    pub fn pruners(mut self, chain: PrunerChain) -> Self {
        self.chain = Some(chain);
        self
    }

    /// Continues from a checkpoint.
    pub fn state(mut self, state: TrackerState) -> Self {
        self.state = Some(state);
        self
    }

    /// The tracker (the configuration is validated).
    pub fn build(self) -> Result<Tracker<R>, TrackError> {
        let cfg = self.cfg;
        cfg.validate().map_err(TrackError::Config)?;
        let lr = LearningRates {
            means: cfg.mapping.lr_means,
            sh_rest: cfg.mapping.lr_sh,
            ..Default::default()
        };
        let chain = self
            .chain
            .unwrap_or_else(|| PrunerChain::from_config(&cfg.graph.pruners));
        let mut t = Tracker {
            rng: Rng::new(cfg.seed),
            map: GaussianMap::new(lr)?,
            cfg,
            prior: self.prior,
            renderer: self.renderer,
            chain,
            graph: StructureGraph::new(),
            keyframes: KeyframeStore::new(),
            last_pose: None,
            lost: false,
            scale: 1.0,
            diameter: 0.0,
            results: Vec::new(),
            given: None,
        };
        if let Some(s) = self.state {
            t.map = GaussianMap::from_parts(s.model, s.adam, s.tags)?;
            t.graph = StructureGraph::from_snapshot(s.graph)?;
            t.keyframes = KeyframeStore::from_vec(s.keyframes);
            t.last_pose = s.last_pose;
            t.lost = s.lost;
            t.scale = s.scale;
            t.diameter = s.diameter;
            t.rng = s.rng;
            t.results = s.results;
        }
        Ok(t)
    }
}

impl<R: Renderer> Tracker<R> {
    /// A builder for a tracker with custom parts.
    pub fn builder(
        cfg: TrackerConfig,
        prior: Box<dyn PairPrior>,
        renderer: R,
    ) -> TrackerBuilder<R> {
        TrackerBuilder {
            cfg,
            prior,
            renderer,
            chain: None,
            state: None,
        }
    }

    /// A tracker (the configuration is validated).
    pub fn new(
        cfg: TrackerConfig,
        prior: Box<dyn PairPrior>,
        renderer: R,
    ) -> Result<Self, TrackError> {
        Self::builder(cfg, prior, renderer).build()
    }

    /// A tracker continuing from a checkpoint.
    pub fn from_state(
        cfg: TrackerConfig,
        prior: Box<dyn PairPrior>,
        renderer: R,
        s: TrackerState,
    ) -> Result<Self, TrackError> {
        Self::builder(cfg, prior, renderer).state(s).build()
    }

    /// A checkpoint of the whole state.
    pub fn state(&self) -> TrackerState {
        TrackerState {
            model: self.map.model().clone(),
            adam: self.map.adam().clone(),
            tags: self.map.tags().to_vec(),
            graph: self.graph.snapshot(),
            keyframes: self.keyframes.as_slice().to_vec(),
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
    pub fn model(&self) -> &gsgtrack_splat::GaussianModel {
        self.map.model()
    }

    /// The Gaussian map (model, optimiser state, insertion tags).
    pub fn map(&self) -> &GaussianMap {
        &self.map
    }

    /// The stored keyframes.
    pub fn keyframes(&self) -> &KeyframeStore {
        &self.keyframes
    }

    /// The structure graph.
    pub fn graph(&self) -> &StructureGraph {
        &self.graph
    }

    /// The pruner chain, with the log of every verdict so far.
    pub fn pruners(&self) -> &PrunerChain {
        &self.chain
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
            .render(self.map.model(), camera, &RenderSettings::default())?)
    }

    /// The pose step 4 will start the next frame from (the last pose,
    /// turned by the keyframes' rotation rate; relocalisation after a lost
    /// frame may replace it); `None` before the first frame. Mask
    /// propagation renders the model here.
    pub fn predicted_pose(&self) -> Option<SE3<f64>> {
        self.last_pose.map(|_| {
            tracking::predict_start(
                self.keyframes.as_slice(),
                self.last_pose,
                self.lost,
                &self.cfg.tracking,
            )
        })
    }

    /// Processes the next frame (frames must come in order): step 1's crop,
    /// then step 3 on the first frame, steps 4-9 on the others; a frame
    /// without a mask is lost and repeats the previous pose.
    pub fn step(&mut self, frame: &Frame) -> Result<FrameResult, TrackError> {
        if self.cfg.tracking.method == TrackingMethod::Given {
            return Err(TrackError::Input(format!(
                "frame {}: tracking.method = \"given\" needs each frame's pose (Tracker::step_at; gsgtrack run reads annotated_poses/)",
                frame.index
            )));
        }
        self.step_inner(frame)
    }

    /// Processes the next frame at a known `cam_from_obj` (under
    /// `tracking.method = "given"`): the first frame's model is built in
    /// that pose's object frame, later frames are not tracked, and their
    /// keyframes are mapped at the given pose without refining it. The
    /// result's pose is the given one.
    pub fn step_at(
        &mut self,
        frame: &Frame,
        cam_from_obj: SE3<f64>,
    ) -> Result<FrameResult, TrackError> {
        if self.cfg.tracking.method != TrackingMethod::Given {
            return Err(TrackError::Input(format!(
                "frame {}: a given pose needs tracking.method = \"given\"",
                frame.index
            )));
        }
        self.given = Some(cam_from_obj);
        let r = self.step_inner(frame);
        self.given = None;
        r
    }

    fn step_inner(&mut self, frame: &Frame) -> Result<FrameResult, TrackError> {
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
        let mut result = match (view, self.results.is_empty()) {
            (None, true) => {
                return Err(TrackError::Input(format!(
                    "frame {}: the first frame's mask is empty; the object must be visible to start",
                    frame.index
                )));
            }
            (None, false) => {
                self.lost = true;
                let pose = self.given.or(self.last_pose).unwrap_or_else(SE3::identity);
                FrameResult::new(frame.index, pose, FrameStatus::Lost, self.map.len())
            }
            (Some(view), true) => self.initialise(frame, view, &mut timings)?,
            (Some(view), false) => self.track(frame, view, &mut timings)?,
        };
        result.seconds = timings;
        result.seconds.total = t0.elapsed().as_secs_f64();
        if result.status != FrameStatus::Lost {
            self.lost = false;
        }
        self.last_pose = Some(result.cam_from_obj);
        self.results.push(result.clone());
        if self.cfg.keyframe.carry_back_correction {
            carry_back_correction(&mut self.results);
        }
        Ok(result)
    }

    /// Steps 2-3 on the first frame: the first pointmap, the scale, the
    /// object frame, the first Gaussians, the first keyframe.
    fn initialise(
        &mut self,
        frame: &Frame,
        view: View,
        timings: &mut Timings,
    ) -> Result<FrameResult, TrackError> {
        let pred = infer_timed(&mut *self.prior, &view, &view, &mut timings.prior)?;
        let t = Instant::now();
        let init = init::initialise(
            &mut self.renderer,
            &mut self.map,
            frame,
            &view,
            &pred,
            &self.cfg,
            self.given,
            &mut self.rng,
        )?;
        self.scale = init.scale;
        self.diameter = init.diameter;
        let pose = init.cam_from_obj;
        let depth = self
            .map
            .depth_or_render(&mut self.renderer, &view, &pose, &init.depth)?;
        let surround = self.surround_of(frame, &view);
        self.store_keyframe(view, surround, pose, depth, init.confidence)?;
        timings.mapping = t.elapsed().as_secs_f64();
        Ok(FrameResult {
            keyframe: true,
            iou: 1.0,
            mapping_loss: Some(init.loss),
            ..FrameResult::new(frame.index, pose, FrameStatus::Initialised, self.map.len())
        })
    }

    /// The masks around `view`'s crop that its keyframe keeps for
    /// mask-based pruning (`mapping.prune_surround`), under the occlusion
    /// rule.
    fn surround_of(&self, frame: &Frame, view: &View) -> Option<Surround> {
        let factor = self.cfg.mapping.prune_surround;
        (self.cfg.occlusion.enabled && factor > 1.0)
            .then(|| Surround::of(frame, &view.crop, factor))
    }

    /// Steps 4-9 on a frame after the first (`view` its crop).
    fn track(
        &mut self,
        frame: &Frame,
        view: View,
        timings: &mut Timings,
    ) -> Result<FrameResult, TrackError> {
        let t = Instant::now();
        let cfg = &self.cfg;
        let min_c = cfg.graph.geometric.min_confidence;
        // Step 4: the starting pose, or relocalisation after a lost frame.
        let mut status = FrameStatus::Tracked;
        let kfs = self.keyframes.as_slice();
        // A given pose (`tracking.method = "given"`) is the start and the
        // answer: no prediction, no relocalisation.
        let mut start = self.given.unwrap_or_else(|| {
            tracking::predict_start(kfs, self.last_pose, self.lost, &cfg.tracking)
        });
        if self.lost
            && self.given.is_none()
            && let Some(pose) = reloc::relocalise(
                &mut *self.prior,
                &self.keyframes,
                &view,
                &cfg.reloc,
                min_c,
                &mut timings.prior,
            )?
        {
            start = pose;
            status = FrameStatus::Relocalised;
        }
        // The DUSt3R-like baseline tracks by PnP on the placed pair prior.
        let pnp = cfg.tracking.enabled
            && cfg.tracking.method == TrackingMethod::PairPnp
            && status != FrameStatus::Relocalised;
        let mut placed = None;
        if pnp && let Some(kf) = self.keyframes.last() {
            placed = reloc::place_pair(&mut *self.prior, kf, &view, min_c, &mut timings.prior)?;
            if let Some((_, pose)) = placed
                .as_ref()
                .and_then(|p| reloc::pnp_placed(p, &view, &cfg.reloc))
            {
                start = pose;
            }
        }
        // Step 5: pose tracking against the frozen model.
        let (model, r) = (self.map.model(), &mut self.renderer);
        let outcome = if cfg.tracking.enabled && !pnp && self.given.is_none() {
            tracking::track_coarse_to_fine(r, model, &view, &start, &cfg.tracking, &cfg.occlusion)?
        } else {
            tracking::hold(r, model, &view, &start)?
        };
        timings.tracking = t.elapsed().as_secs_f64() - timings.prior;
        // Step 6: the keyframe test.
        let keyframe = self
            .keyframes
            .is_keyframe(view.frame, &outcome.pose, &cfg.keyframe);
        let mut result = FrameResult {
            keyframe,
            tracking_iterations: outcome.iterations,
            tracking_loss: outcome.loss,
            iou: outcome.iou,
            start_cam_from_obj: start,
            tracking_rotation_deg: start.rotation_distance(&outcome.pose).to_degrees(),
            ..FrameResult::new(view.frame, outcome.pose, status, self.map.len())
        };
        if !keyframe {
            return Ok(result);
        }
        // Steps 7-8: node, edges, pruning, geometric optimisation.
        let t = Instant::now();
        let prior_before = timings.prior;
        let empty = vec![0.0f32; view.pixels()];
        let rendered =
            self.map
                .depth_or_render(&mut self.renderer, &view, &outcome.pose, &empty)?;
        let mut target = structure::add_keyframe(
            &mut self.graph,
            &mut self.chain,
            &mut *self.prior,
            &self.keyframes,
            &view,
            outcome.pose,
            rendered,
            &cfg.graph,
            cfg.tracking.enabled,
            // Given poses are the answer: the rotation averaging may not
            // turn the keyframes.
            self.given.is_some(),
            self.diameter,
            &mut timings.prior,
        )?;
        if let Some(g) = self.given {
            target.cam_from_obj = g;
        }
        for &(frame, p) in &target.moved {
            self.keyframes.set_pose(frame, p);
        }
        if cfg.init.fuse_first_view
            && let Some(k0) = self.keyframes.as_slice().first()
            && self.graph.edge(k0.view.frame, view.frame).is_some()
        {
            let first = k0.view.frame;
            // The predictions averaged so far: the first keyframe's own and
            // every earlier kept edge to it (from the results, which a
            // checkpoint keeps).
            let count = 1 + self
                .results
                .iter()
                .flat_map(|r| &r.pruning)
                .filter(|r| r.keep && r.u == first)
                .count();
            // The model's own depth of the first view, which the warp moves.
            let empty = vec![0.0f32; k0.view.pixels()];
            let model_depth =
                self.map
                    .depth_or_render(&mut self.renderer, &k0.view, &k0.cam_from_obj, &empty)?;
            crate::fuse::fuse_first_view(
                &mut self.map,
                &mut self.keyframes,
                &mut self.graph,
                view.frame,
                count,
                min_c,
                cfg.init.fuse_radius_px,
                &model_depth,
            );
        }
        // Without a graph depth, the baselines take it from the pair prior.
        if !target.from_graph
            && (pnp || cfg.mapping.insert_from_prior)
            && let Some(kf) = self.keyframes.last()
        {
            if placed.is_none() {
                placed = reloc::place_pair(&mut *self.prior, kf, &view, min_c, &mut timings.prior)?;
            }
            if let Some(p) = &placed {
                p.write_depth(
                    &target.cam_from_obj,
                    &mut target.depth,
                    &mut target.confidence,
                );
            }
        }
        timings.graph = t.elapsed().as_secs_f64() - (timings.prior - prior_before);
        // Step 9: insertion, refinement, mask-based pruning.
        let t = Instant::now();
        let mapped = mapping::map_keyframe(
            &mut self.renderer,
            &mut self.map,
            &self.keyframes,
            &view,
            target.cam_from_obj,
            &target.depth,
            &target.confidence,
            cfg,
            &mut self.rng,
        )?;
        let (loss, pose) = (mapped.loss, mapped.pose);
        self.set_keyframe_poses(&mapped.past_poses);
        if let Some(n) = self.graph.node_mut(view.frame) {
            n.cam_from_obj = pose;
            n.confidence = target.confidence.clone();
        }
        let surround = self.surround_of(frame, &view);
        self.store_keyframe(view, surround, pose, target.depth, target.confidence)?;
        timings.mapping = t.elapsed().as_secs_f64();
        result.cam_from_obj = pose;
        result.mapping_loss = Some(loss);
        result.geometric = target.geometric;
        result.pruning = target.pruning;
        result.rotations = target.rotations;
        result.gaussians = self.map.len();
        Ok(result)
    }

    /// Stores a keyframe (and its graph node, if the graph has none yet),
    /// dropping the most redundant keyframes with their nodes past
    /// `keyframe.max_keyframes`.
    fn store_keyframe(
        &mut self,
        view: View,
        surround: Option<Surround>,
        cam_from_obj: SE3<f64>,
        depth: Vec<f32>,
        confidence: Vec<f32>,
    ) -> Result<(), TrackError> {
        if self.graph.node(view.frame).is_none() {
            self.graph.add_node(node_of(
                &view,
                cam_from_obj,
                depth.clone(),
                confidence.clone(),
            ))?;
        }
        let keyframe = Keyframe {
            view,
            cam_from_obj,
            depth,
            confidence,
            surround,
        };
        for frame in self
            .keyframes
            .push(keyframe, self.cfg.keyframe.max_keyframes)
        {
            if self.graph.node(frame).is_some() {
                self.graph.remove_node(frame)?;
            }
        }
        Ok(())
    }

    /// Sets refined keyframe poses, `(frame, cam_from_obj)`, in the
    /// keyframe store and on the keyframes' graph nodes.
    fn set_keyframe_poses(&mut self, poses: &[(usize, SE3<f64>)]) {
        for &(frame, p) in poses {
            self.keyframes.set_pose(frame, p);
            if let Some(n) = self.graph.node_mut(frame) {
                n.cam_from_obj = p;
            }
        }
    }

    /// The final refinement of the model over every stored keyframe
    /// (`mapping.final_iterations`; see [`mapping::refine_final`]): call it
    /// once after the last frame, before [`Tracker::finish`]. The poses do
    /// not change unless `mapping.final_refine_poses` is on: then every
    /// keyframe but the first is refined with the model and every frame's
    /// result is carried along (see [`carry_keyframe_poses`]). Returns its
    /// last epoch's mean loss, `None` when disabled.
    pub fn refine_final(&mut self) -> Result<Option<f64>, TrackError> {
        let Some(out) = mapping::refine_final(
            &mut self.renderer,
            &mut self.map,
            &self.keyframes,
            &self.cfg,
            &mut self.rng,
        )?
        else {
            return Ok(None);
        };
        self.set_keyframe_poses(&out.poses);
        if self.cfg.mapping.final_refine_poses {
            let kf: Vec<(usize, SE3<f64>)> = self
                .keyframes
                .as_slice()
                .iter()
                .map(|k| (k.view.frame, k.cam_from_obj))
                .collect();
            carry_keyframe_poses(&mut self.results, &kf);
        }
        Ok(Some(out.loss))
    }

    /// Ends the run: the model, the results and the fused point cloud of
    /// the keyframes' depths (confidence > 2).
    pub fn finish(self) -> Reconstruction {
        let mut pts = Vec::new();
        let mut cols = Vec::new();
        for k in self.keyframes.as_slice() {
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
            model: self.map.into_parts().0,
            results: self.results,
            fused_points: pts,
            fused_colors: cols,
            diameter: self.diameter,
        }
    }
}
