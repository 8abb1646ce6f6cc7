//! The Gaussian map: the 3DGS model of the object, its optimiser state and
//! the frame that inserted each Gaussian, kept in step.
//!
//! Three parallel arrays (the model's Gaussians, Adam's moments, the tags)
//! must always have the same length and order: every operation that adds,
//! removes or reorders Gaussians (insertion, density control, mask-based
//! pruning) goes through [`GaussianMap`], which keeps that invariant.

use gsgtrack_lie::SE3;
use gsgtrack_lie::rng::Rng;
use gsgtrack_splat::density::{
    DensityParams, DensityReport, DensityStats, densify_and_prune_tagged, retain_tagged,
};
use gsgtrack_splat::{
    Adam, GaussianModel, Gradients, LearningRates, RenderOutput, RenderSettings, Renderer,
};

use crate::TrackError;
use crate::frame::View;
use crate::insert::{Candidate, insert_entropy_guided};

/// The object model with its optimiser and insertion tags.
#[derive(Clone, Debug)]
pub struct GaussianMap {
    model: GaussianModel,
    adam: Adam,
    tags: Vec<u32>,
}

impl GaussianMap {
    /// An empty map (SH degree 0) whose Adam uses `lr`.
    pub fn new(lr: LearningRates) -> Result<Self, TrackError> {
        Ok(Self {
            model: GaussianModel::new(0)?,
            adam: Adam::new(lr),
            tags: Vec::new(),
        })
    }

    /// A map from its parts (a checkpoint); the tags must match the model.
    pub fn from_parts(
        model: GaussianModel,
        adam: Adam,
        tags: Vec<u32>,
    ) -> Result<Self, TrackError> {
        if tags.len() != model.len() {
            return Err(TrackError::Input(format!(
                "checkpoint: {} insertion tags for {} Gaussians",
                tags.len(),
                model.len()
            )));
        }
        Ok(Self { model, adam, tags })
    }

    /// The parts, for a checkpoint or the final reconstruction.
    pub fn into_parts(self) -> (GaussianModel, Adam, Vec<u32>) {
        (self.model, self.adam, self.tags)
    }

    /// The model (object frame).
    pub fn model(&self) -> &GaussianModel {
        &self.model
    }

    /// Moves every Gaussian centre by `f` (object frame); the optimiser
    /// state stays (a small warp of the geometry, not a new model).
    pub fn warp_means(&mut self, mut f: impl FnMut([f32; 3]) -> [f32; 3]) {
        for m in &mut self.model.means {
            *m = f(*m);
        }
    }

    /// The optimiser state.
    pub fn adam(&self) -> &Adam {
        &self.adam
    }

    /// The frame that inserted each Gaussian.
    pub fn tags(&self) -> &[u32] {
        &self.tags
    }

    /// Number of Gaussians.
    pub fn len(&self) -> usize {
        self.model.len()
    }

    /// No Gaussians yet.
    pub fn is_empty(&self) -> bool {
        self.model.is_empty()
    }

    /// Entropy-guided insertion of up to `budget` Gaussians (plus `inward`
    /// companions each) from `candidates` of `view`, tagged `tag`; `grid`
    /// is the voxel grid size `K`. Returns how many were added.
    #[allow(clippy::too_many_arguments)]
    pub fn insert(
        &mut self,
        view: &View,
        candidates: &[Candidate],
        grid: usize,
        budget: usize,
        inward: usize,
        tag: u32,
        rng: &mut Rng,
    ) -> usize {
        let before = self.model.len();
        let added = insert_entropy_guided(
            &mut self.model,
            candidates,
            &view.grey(),
            view.width(),
            view.height(),
            grid,
            budget,
            inward,
            rng,
        );
        self.tags
            .extend(std::iter::repeat_n(tag, self.model.len() - before));
        added
    }

    /// Raises the model's SH degree to `degree` (never lowers it), with
    /// Adam's moments of the SH coefficients following. Returns whether it
    /// changed.
    pub fn raise_sh_degree(&mut self, degree: usize) -> Result<bool, TrackError> {
        if degree <= self.model.sh_degree {
            return Ok(false);
        }
        let old = self.model.sh_rest_len();
        self.model.set_sh_degree(degree)?;
        self.adam
            .relayout_sh(self.model.len(), old, self.model.sh_rest_len());
        Ok(true)
    }

    /// One Adam step of the model on `grads`.
    pub fn adam_step(&mut self, grads: &Gradients) -> Result<(), TrackError> {
        let lr = self.adam.lr;
        self.adam_step_with(grads, &lr)
    }

    /// One Adam step of the model on `grads` at the learning rates `lr`
    /// (a schedule; the optimiser's own rates stay as they are).
    pub fn adam_step_with(
        &mut self,
        grads: &Gradients,
        lr: &gsgtrack_splat::LearningRates,
    ) -> Result<(), TrackError> {
        Ok(self.adam.step_with(&mut self.model, grads, lr)?)
    }

    /// 3DGS density control (clone, split, prune) with the tags in step.
    pub fn densify(
        &mut self,
        stats: &mut DensityStats,
        params: &DensityParams,
        extent: f32,
        rng: &mut Rng,
    ) -> DensityReport {
        densify_and_prune_tagged(
            &mut self.model,
            &mut self.adam,
            stats,
            params,
            extent,
            rng,
            &mut self.tags,
        )
    }

    /// Keeps the Gaussians where `keep` is true (one entry per Gaussian).
    pub fn retain(&mut self, keep: &[bool]) {
        retain_tagged(&mut self.model, &mut self.adam, &mut self.tags, keep);
    }

    /// Renders the model in `view` at `cam_from_obj`.
    pub fn render<R: Renderer>(
        &self,
        renderer: &mut R,
        view: &View,
        cam_from_obj: &SE3<f64>,
    ) -> Result<RenderOutput, TrackError> {
        Ok(renderer.render(
            &self.model,
            &view.camera(cam_from_obj)?,
            &RenderSettings::default(),
        )?)
    }

    /// A keyframe's depth: `target` where it has a value, else the render's
    /// (normalised) depth where the render covers the pixel (alpha > 0.5),
    /// 0 outside the mask and elsewhere.
    pub fn depth_or_render<R: Renderer>(
        &self,
        renderer: &mut R,
        view: &View,
        cam_from_obj: &SE3<f64>,
        target: &[f32],
    ) -> Result<Vec<f32>, TrackError> {
        let out = self.render(renderer, view, cam_from_obj)?;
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
}
