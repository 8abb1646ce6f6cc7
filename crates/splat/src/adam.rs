//! Adam over the parameter groups of a [`GaussianModel`], with per-group
//! learning rates (3DGS's defaults).

use rayon::prelude::*;

use crate::sh::C0;
use crate::{GaussianModel, Gradients, SplatError};

/// Parameters a parallel task of [`Adam::step_with`] updates.
const CHUNK: usize = 8192;

/// Learning rate of each parameter group (0 freezes a group).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LearningRates {
    /// Means (world units per step). 3DGS: 1.6e-4 times the scene extent;
    /// the GSGTrack paper uses 3.2e-5.
    pub means: f32,
    /// Quaternions (1e-3).
    pub rotations: f32,
    /// Log-scales (5e-3).
    pub log_scales: f32,
    /// Opacity logits (2.5e-2).
    pub opacity_logits: f32,
    /// RGB colours: 3DGS's 2.5e-3 on `f_dc`, times `C0` since
    /// `rgb = 0.5 + C0 f_dc` (so the steps are the same).
    pub colors: f32,
    /// Higher SH bands (3DGS: 2.5e-3 / 20).
    pub sh_rest: f32,
}

impl Default for LearningRates {
    fn default() -> Self {
        Self {
            means: 1.6e-4,
            rotations: 1e-3,
            log_scales: 5e-3,
            opacity_logits: 2.5e-2,
            colors: 2.5e-3 * C0,
            sh_rest: 2.5e-3 / 20.0,
        }
    }
}

/// First and second moments of one group.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
struct Moments {
    m: Vec<f32>,
    v: Vec<f32>,
}

impl Moments {
    fn resize(&mut self, n: usize) {
        self.m.resize(n, 0.0);
        self.v.resize(n, 0.0);
    }

    fn retain(&mut self, keep: &[bool], width: usize) {
        let filter = |x: &[f32]| -> Vec<f32> {
            x.chunks_exact(width.max(1))
                .zip(keep)
                .filter(|(_, k)| **k)
                .flat_map(|(c, _)| c.iter().copied())
                .collect()
        };
        self.m = filter(&self.m);
        self.v = filter(&self.v);
    }
}

/// Adam (`beta1 = 0.9`, `beta2 = 0.999`, `eps = 1e-15` as 3DGS).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Adam {
    /// Learning rates.
    pub lr: LearningRates,
    /// First-moment decay.
    pub beta1: f32,
    /// Second-moment decay.
    pub beta2: f32,
    /// Denominator guard.
    pub eps: f32,
    step: u32,
    groups: [Moments; 6],
}

impl Adam {
    /// A fresh optimiser.
    pub fn new(lr: LearningRates) -> Self {
        Self {
            lr,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-15,
            step: 0,
            groups: Default::default(),
        }
    }

    /// Steps taken.
    pub fn steps(&self) -> u32 {
        self.step
    }

    /// One update of `model` from `grads` (both of the same length).
    pub fn step(&mut self, model: &mut GaussianModel, grads: &Gradients) -> Result<(), SplatError> {
        let lr = self.lr;
        self.step_with(model, grads, &lr)
    }

    /// [`Adam::step`] at the learning rates `lr` instead of [`Adam::lr`]
    /// (a schedule; the stored rates stay as they are).
    pub fn step_with(
        &mut self,
        model: &mut GaussianModel,
        grads: &Gradients,
        lr: &LearningRates,
    ) -> Result<(), SplatError> {
        let n = model.len();
        if grads.means.len() != n {
            return Err(SplatError::Size(format!(
                "gradients for {} Gaussians, model has {n}",
                grads.means.len()
            )));
        }
        let k = model.sh_rest_len();
        self.step += 1;
        let t = self.step as i32;
        let (b1, b2, eps) = (self.beta1, self.beta2, self.eps);
        let c1 = 1.0 - b1.powi(t);
        let c2 = 1.0 - b2.powi(t);
        let log_scale_g: Vec<f32> = (0..n).flat_map(|i| grads.log_scale(model, i)).collect();
        let logit_g: Vec<f32> = (0..n).map(|i| grads.opacity_logit(model, i)).collect();
        let lrs = [
            lr.means,
            lr.rotations,
            lr.log_scales,
            lr.opacity_logits,
            lr.colors,
            lr.sh_rest,
        ];
        let params: [&mut [f32]; 6] = [
            model.means.as_flattened_mut(),
            model.rotations.as_flattened_mut(),
            model.log_scales.as_flattened_mut(),
            &mut model.opacity_logits,
            model.colors.as_flattened_mut(),
            &mut model.sh_rest,
        ];
        let gs: [&[f32]; 6] = [
            grads.means.as_flattened(),
            grads.rotations.as_flattened(),
            &log_scale_g,
            &logit_g,
            grads.colors.as_flattened(),
            if k > 0 { &grads.sh_rest } else { &[] },
        ];
        for (((p, g), mom), lr) in params
            .into_iter()
            .zip(gs)
            .zip(self.groups.iter_mut())
            .zip(lrs)
        {
            mom.resize(p.len());
            if lr == 0.0 || g.len() != p.len() {
                continue;
            }
            // Element by element, so the chunks (run in parallel) give the
            // same bits as one serial loop.
            p.par_chunks_mut(CHUNK)
                .zip(g.par_chunks(CHUNK))
                .zip(mom.m.par_chunks_mut(CHUNK))
                .zip(mom.v.par_chunks_mut(CHUNK))
                .for_each(|(((p, g), m), v)| {
                    for (((x, &gi), m), v) in p.iter_mut().zip(g).zip(m).zip(v) {
                        *m = b1 * *m + (1.0 - b1) * gi;
                        *v = b2 * *v + (1.0 - b2) * gi * gi;
                        *x -= lr * (*m / c1) / ((*v / c2).sqrt() + eps);
                    }
                });
        }
        Ok(())
    }

    /// Follows a model edit: Gaussians appended since the last step get
    /// zero moments, then the moments of removed Gaussians (`keep[i]`
    /// false, `keep` as long as the edited model) are dropped, as
    /// [`GaussianModel::retain`] does to the model.
    pub fn retain(&mut self, keep: &[bool], sh_rest_len: usize) {
        let widths = [3, 4, 3, 1, 3, sh_rest_len];
        for (g, w) in self.groups.iter_mut().zip(widths) {
            if !g.m.is_empty() && w > 0 {
                g.resize(keep.len() * w);
                g.retain(keep, w);
            }
        }
    }

    /// Follows [`GaussianModel::set_sh_degree`] on a model of `n`
    /// Gaussians whose per-Gaussian SH block went from `old` to `new`
    /// values: the moments of the kept coefficients stay, the new bands'
    /// start at zero.
    pub fn relayout_sh(&mut self, n: usize, old: usize, new: usize) {
        let g = &mut self.groups[5];
        if g.m.len() == n * old && old > 0 {
            g.m = crate::model::relayout(&g.m, n, old, new);
            g.v = crate::model::relayout(&g.v, n, old, new);
        } else {
            // No step taken on this group yet: the next step sizes it.
            g.m.clear();
            g.v.clear();
        }
    }

    /// Zeroes the moments of the opacity group (after an opacity reset).
    pub fn reset_opacity_moments(&mut self) {
        let g = &mut self.groups[3];
        g.m.iter_mut().for_each(|x| *x = 0.0);
        g.v.iter_mut().for_each(|x| *x = 0.0);
    }
}
