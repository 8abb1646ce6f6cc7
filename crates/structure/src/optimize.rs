//! Confidence-aware geometric optimisation (the paper's `L_pg`, docs/ARCHITECTURE.md
//! step 8).
//!
//! For each edge `e` touching the current node and each node `v` of `e`,
//! for each sampled pixel `i` of `v` inside its mask with edge confidence
//! `C_i >= min_confidence`, the residual is
//!
//! `r_i = C_i (chi_i - world_from_edge X_i)`, `chi_i = obj_from_cam_v (d_i K^-1 [u_i, v_i, 1])`
//!
//! with `X_i` the edge's pointmap entry and `d_i` the pixel's depth.
//! Variables: the current node's pose, one depth per sampled pixel of every
//! node involved, one Sim(3) per edge. Poses of the other nodes are fixed,
//! which also fixes the gauge up to the scale a single reference node
//! leaves free; a weak prior on each depth towards its starting value
//! (relative sigma [`GeometricParams::depth_prior_rel_sigma`]) removes that
//! and keeps pixels seen by one edge well posed.
//!
//! **The scale.** By default ([`GeometricParams::scale_invariant`]) each
//! residual is also multiplied by `s0 / s`, the edge Sim(3)'s starting
//! scale over its current one, so it is measured in the edge's units. A
//! narrow field of view leaves one motion nearly free: every depth and the
//! Sim(3)'s scale shrunk by one factor about the (nearby) cameras. Absolute
//! residuals shrink with it wherever the pointmaps' noise cannot be fitted,
//! so the paper's loss as written rewards that motion and only the depth
//! priors hold it back; measured on a scene whose poses and depths are all
//! true, 3 mm of pointmap noise shrinks the current depths by 2.7% and
//! moves its camera 11 mm nearer, against 0.05% and 0.5 mm scale-invariant
//! (test `noisy_pointmaps_shrink_the_absolute_loss_but_not_the_scale_invariant_one`).
//!
//! **The norm.** The paper sums unsquared norms `C_i |chi_i - S X_i|`. We
//! minimise a Huber loss of the weighted residual instead (quadratic below
//! [`GeometricParams::huber_m`], linear above), i.e. iteratively
//! re-weighted least squares: far from the solution it is exactly the
//! paper's unsquared norm (robust to the prior's outliers), near it it is
//! smooth so Gauss-Newton converges quadratically rather than chattering
//! around the kink of `|.|` at zero.
//!
//! Solved by the crate's Gauss-Newton with the depths eliminated by the
//! Schur complement (each depth meets only poses and Sim(3)s), so each
//! iteration factors a system of `6 + 7 * edges` unknowns.

use std::time::Instant;

use gsgtrack_lie::{Action, LieGroup, SE3, Sim3};
use nalgebra::{SMatrix, Vector3};
use serde::{Deserialize, Serialize};

use crate::{StructureError, StructureGraph};
use gsgtrack_graph::factor::{FactorVars, Jacobians, Noise, NoiseModelFactor, Residual};
use gsgtrack_graph::linear::{SchurComplement, SparseCholesky};
use gsgtrack_graph::optimizer::{GaussNewton, NonlinearParams, Optimizer, Termination};
use gsgtrack_graph::robust::Huber;
use gsgtrack_graph::{FactorGraph, GraphError, Key, NoiseModel, Values};

/// Parameters of [`optimize_current`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GeometricParams {
    /// Pixels with edge confidence below this are left out (the paper: 2).
    pub min_confidence: f32,
    /// One depth variable every `depth_stride` pixels in x and y (the
    /// depth sub-resolution; 1 = every pixel).
    pub depth_stride: usize,
    /// Noise of the placed pointmaps, metres: the pixel residuals are
    /// whitened by it (so that they weigh against the depth priors).
    pub point_sigma_m: f64,
    /// Huber threshold on the confidence-weighted residual norm, metres.
    pub huber_m: f64,
    /// Sigma of the prior of each current-frame depth towards its starting
    /// value (the render at the initial pose), relative to the depth (0: no
    /// prior).
    pub depth_prior_rel_sigma: f64,
    /// The same for the reference nodes' depths, which earlier
    /// optimisations and the 3DGS model have already settled. Free depths
    /// slide along their rays, so without this the reference side fixes an
    /// edge's Sim(3) only up to the weak-perspective ambiguity of a narrow
    /// field of view (an orbit about the object trades against a shift).
    pub reference_depth_prior_rel_sigma: f64,
    /// Iteration limit (the paper: about 300).
    pub max_iterations: usize,
    /// Stop when the relative error decrease falls below this.
    pub relative_error_tol: f64,
    /// How each Gauss-Newton step is solved.
    pub linear_solver: GeometricSolver,
    /// Prior holding each edge's Sim(3) near the source camera's frame,
    /// `(rotation sigma in degrees, translation sigma in metres)`, its scale
    /// free (ours; `None` for a free Sim(3)). DUSt3R's pointmaps are in the
    /// source camera's frame, so this is what the edge frame is; without it
    /// a distorted source pointmap rotates the Sim(3) and the error passes
    /// to the current pose.
    pub edge_frame_prior: Option<(f64, f64)>,
    /// Prior on the current pose at its starting value (the tracked pose),
    /// `(rotation sigma in degrees, translation sigma in metres)` (ours;
    /// `None`: none). Photometric tracking measures the translation far
    /// better than a pair prior whose relative translation is off by a few
    /// percent of the object distance; this fuses the two instead of
    /// letting the graph overwrite the tracker.
    pub current_pose_prior: Option<(f64, f64)>,
    /// Pixel residuals in units of each edge's scale
    /// ([`Pixel::scale_invariant`], ours; default true). With absolute
    /// residuals (false, the paper's loss as written) the optimum shrinks
    /// the depths towards the cameras wherever the pointmaps' noise
    /// cannot be fitted, held back only by the depth priors.
    pub scale_invariant: bool,
}

/// The linear solver of the geometric optimisation.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GeometricSolver {
    /// Depths eliminated by the Schur complement (the default).
    Schur,
    /// Sparse Cholesky of the whole system (the reference the benchmark
    /// compares with).
    Sparse,
}

impl Default for GeometricParams {
    fn default() -> Self {
        Self {
            min_confidence: 2.0,
            depth_stride: 4,
            point_sigma_m: 0.001,
            huber_m: 0.002,
            depth_prior_rel_sigma: 0.05,
            reference_depth_prior_rel_sigma: 0.01,
            max_iterations: 300,
            relative_error_tol: 1e-6,
            linear_solver: GeometricSolver::Schur,
            edge_frame_prior: Some((0.5, 0.002)),
            current_pose_prior: Some((5.0, 0.003)),
            scale_invariant: true,
        }
    }
}

/// What [`optimize_current`] did.
#[derive(Clone, Debug, Serialize)]
pub struct GeometricReport {
    /// Edges used.
    pub edges: usize,
    /// Pixel residuals (3 rows each).
    pub residuals: usize,
    /// Depth variables (eliminated by the Schur complement).
    pub depth_variables: usize,
    /// Error before.
    pub initial_error: f64,
    /// Error after.
    pub final_error: f64,
    /// Gauss-Newton iterations.
    pub iterations: usize,
    /// Why it stopped.
    pub termination: Termination,
    /// Wall time, seconds.
    pub seconds: f64,
}

/// `r = c k (X (d ray) - S x)` for a pose `X = obj_from_cam` (SE3), a
/// depth `d` (scalar) and an edge transform `S = world_from_edge` (Sim3):
/// one pixel of the structure graph's geometric loss. `k = s0 / s` with `s`
/// the Sim(3)'s scale and `s0` a constant (its starting value) when the
/// factor is scale-invariant ([`Pixel::scale_invariant`]), else `k = 1`.
/// Jacobians under right perturbations: `c k R [I, -[q]x]` for the pose
/// with `q = d ray`, `c k R ray` for the depth, `-c k dS x/dS` for the
/// Sim(3), whose `sigma` column gains `-r` when `k = s0 / s`.
#[derive(Clone, Debug)]
pub struct Pixel {
    ray: Vector3<f64>,
    target: Vector3<f64>,
    weight: f64,
    /// `s0`, or `None` for `k = 1`.
    scale0: Option<f64>,
}

/// The factor of [`Pixel`]: keys `[pose, depth, edge]`.
pub type PixelFactor = NoiseModelFactor<Pixel>;

impl Pixel {
    /// The factor on `[pose, depth, edge]` keys for a pixel with ray
    /// `K^-1 [u, v, 1]`, its edge point `target` and confidence `weight`.
    pub fn factor(
        keys: [Key; 3],
        ray: Vector3<f64>,
        target: Vector3<f64>,
        weight: f64,
        noise: Noise,
    ) -> Result<PixelFactor, GraphError> {
        Self::with_scale0(keys, ray, target, weight, None, noise)
    }

    /// The same factor measured in units of the edge's scale: the residual
    /// is multiplied by `scale0 / s`, `s` the edge Sim(3)'s scale, so that
    /// shrinking the whole configuration about the cameras (every depth and
    /// the Sim(3)'s scale by one factor, which a narrow field of view
    /// leaves nearly free) no longer shrinks the residuals with it. The
    /// plain factor's absolute residuals reward that shrinking whenever
    /// the pointmaps' noise cannot be fitted away, and the depths then
    /// settle nearer the cameras than the data put them (docs/RESULTS.md "The
    /// structure graph's scale"). `scale0` must be positive (the edge's
    /// starting scale makes `k = 1` at the start).
    pub fn scale_invariant(
        keys: [Key; 3],
        ray: Vector3<f64>,
        target: Vector3<f64>,
        weight: f64,
        scale0: f64,
        noise: Noise,
    ) -> Result<PixelFactor, GraphError> {
        Self::with_scale0(keys, ray, target, weight, Some(scale0), noise)
    }

    /// [`Pixel::scale_invariant`] with `scale0`, [`Pixel::factor`] without.
    fn with_scale0(
        keys: [Key; 3],
        ray: Vector3<f64>,
        target: Vector3<f64>,
        weight: f64,
        scale0: Option<f64>,
        noise: Noise,
    ) -> Result<PixelFactor, GraphError> {
        PixelFactor::from_residual(
            keys,
            Pixel {
                ray,
                target,
                weight,
                scale0,
            },
            noise,
        )
    }
}

impl Residual for Pixel {
    fn dim(&self) -> usize {
        3
    }
    fn evaluate(
        &self,
        vars: &FactorVars<'_>,
        residual: &mut [f64],
        jacobians: Option<&mut Jacobians<'_>>,
    ) -> Result<(), GraphError> {
        let x: &SE3<f64> = vars.get(0)?;
        let d: &f64 = vars.get(1)?;
        let s: &Sim3<f64> = vars.get(2)?;
        let q = self.ray * *d;
        let k = self.weight * self.scale0.map_or(1.0, |s0| s0 / s.scale());
        let r = (x.act(&q) - s.act(&self.target)) * k;
        residual.copy_from_slice(r.as_slice());
        if let Some(j) = jacobians {
            let rot = x.rotation().to_matrix();
            let jx: SMatrix<f64, 3, 6> = x.act_jacobian_right(&q) * k;
            j.set(0, &jx);
            j.set(1, &(rot * self.ray * k));
            let mut js: SMatrix<f64, 3, 7> = s.act_jacobian_right(&self.target) * (-k);
            if self.scale0.is_some() {
                // d k / d sigma = -k under S Exp(xi) (scale s e^sigma).
                let mut col = js.fixed_view_mut::<3, 1>(0, 6);
                col -= r;
            }
            j.set(2, &js);
        }
        Ok(())
    }
}

/// `r = d - d0` on a depth (whitened by its noise).
#[derive(Clone, Debug)]
struct DepthPrior {
    depth: f64,
}

impl Residual for DepthPrior {
    fn dim(&self) -> usize {
        1
    }
    fn evaluate(
        &self,
        vars: &FactorVars<'_>,
        residual: &mut [f64],
        jacobians: Option<&mut Jacobians<'_>>,
    ) -> Result<(), GraphError> {
        let d: &f64 = vars.get(0)?;
        residual[0] = d - self.depth;
        if let Some(j) = jacobians {
            j.set(0, &SMatrix::<f64, 1, 1>::identity());
        }
        Ok(())
    }
}

fn pose_key(slot: usize) -> Key {
    Key::symbol('x', slot as u64)
}
fn depth_key(slot: usize, pixel: usize) -> Key {
    Key::symbol('d', ((slot as u64) << 32) | pixel as u64)
}
fn edge_key(slot: usize) -> Key {
    Key::symbol('e', slot as u64)
}

/// The sampled pixels of a `width x height` map with stride `s`: the
/// centre pixel of each `s x s` block.
fn samples(width: usize, height: usize, s: usize) -> impl Iterator<Item = usize> {
    let h = s / 2;
    (0..height.div_ceil(s)).flat_map(move |r| {
        (0..width.div_ceil(s)).map(move |c| {
            let (x, y) = ((c * s + h).min(width - 1), (r * s + h).min(height - 1));
            y * width + x
        })
    })
}

/// Optimises the pose of `current`, the depths of the nodes its edges
/// touch, and those edges' `world_from_edge`, writing the results back into
/// the graph (each sampled depth's change scales its `stride x stride`
/// block). Errors if `current` has no node or no usable pixel.
pub fn optimize_current(
    graph: &mut StructureGraph,
    current: usize,
    params: &GeometricParams,
) -> Result<GeometricReport, StructureError> {
    let t0 = Instant::now();
    if params.depth_stride == 0
        || !(params.huber_m > 0.0)
        || !(params.point_sigma_m > 0.0)
        || !(params.depth_prior_rel_sigma >= 0.0)
        || !(params.reference_depth_prior_rel_sigma >= 0.0)
    {
        return Err(StructureError::Invalid(format!(
            "invalid geometric parameters {params:?}"
        )));
    }
    graph
        .node(current)
        .ok_or(StructureError::UnknownFrame(current))?;
    let edges = graph.edges_of(current);
    if edges.is_empty() {
        return Err(StructureError::Invalid(format!(
            "frame {current} has no edges to optimise over"
        )));
    }
    // Slots: nodes in frame order of appearance.
    let mut node_frames: Vec<usize> = vec![current];
    for &(u, v) in &edges {
        for f in [u, v] {
            if !node_frames.contains(&f) {
                node_frames.push(f);
            }
        }
    }
    let slot_of = |f: usize| node_frames.iter().position(|&g| g == f).unwrap_or(0);
    let stride = params.depth_stride;
    let mut fg = FactorGraph::new();
    let mut values = Values::new();
    for (slot, &f) in node_frames.iter().enumerate() {
        let n = graph.node(f).ok_or(StructureError::UnknownFrame(f))?;
        values.insert(pose_key(slot), n.cam_from_obj.inverse());
        if f != current {
            fg.fix(pose_key(slot));
        } else if let Some(sigmas) = params.current_pose_prior {
            let noise = rigid_prior_noise(sigmas, None)?;
            fg.add(
                gsgtrack_graph::factor::PriorFactor::<SE3<f64>, 6>::new(
                    pose_key(slot),
                    n.cam_from_obj.inverse(),
                    noise,
                )
                .map_err(|err| StructureError::Invalid(err.to_string()))?,
            );
        }
    }
    let point_noise = NoiseModel::isotropic(3, params.point_sigma_m)
        .map_err(|e| StructureError::Invalid(e.to_string()))?;
    let huber_noise =
        Noise::from(point_noise).with_robust(Huber(params.huber_m / params.point_sigma_m));
    let mut residuals = 0usize;
    let mut depth_vars: Vec<(usize, usize, f64)> = Vec::new();
    for (eslot, &(u, v)) in edges.iter().enumerate() {
        let e = graph
            .edge(u, v)
            .ok_or_else(|| StructureError::Invalid(format!("no edge {u} -> {v}")))?;
        values.insert(edge_key(eslot), e.world_from_edge);
        if let Some(sigmas) = params.edge_frame_prior {
            // The edge frame is camera u's (DUSt3R's convention): hold the
            // Sim(3)'s rotation and translation near u's pose, scale free.
            if let Some(nu) = graph.node(u) {
                let o = nu.cam_from_obj.inverse();
                let anchor = Sim3::new(*o.rotation(), *o.translation(), e.world_from_edge.scale())
                    .map_err(|err| StructureError::Invalid(err.to_string()))?;
                // The scale is free: a sigma far beyond any log-scale.
                let noise = rigid_prior_noise(sigmas, Some(1e3))?;
                fg.add(
                    gsgtrack_graph::factor::PriorFactor::<Sim3<f64>, 7>::new(
                        edge_key(eslot),
                        anchor,
                        noise,
                    )
                    .map_err(|err| StructureError::Invalid(err.to_string()))?,
                );
            }
        }
        for (f, points, conf) in [
            (u, &e.maps.points_u, &e.maps.confidence_u),
            (v, &e.maps.points_v, &e.maps.confidence_v),
        ] {
            let n = graph.node(f).ok_or(StructureError::UnknownFrame(f))?;
            let slot = slot_of(f);
            for i in samples(n.width, n.height, stride) {
                let (c, d0) = (conf[i], f64::from(n.depth[i]));
                if !n.mask[i] || c < params.min_confidence || d0 <= 0.0 {
                    continue;
                }
                let dk = depth_key(slot, i);
                if !values.contains(dk) {
                    values.insert(dk, d0);
                    depth_vars.push((slot, i, d0));
                }
                fg.add(
                    Pixel::with_scale0(
                        [pose_key(slot), dk, edge_key(eslot)],
                        n.intrinsics.unproject_pixel(i, n.width, 1.0),
                        crate::point_f64(&points[i]),
                        f64::from(c),
                        params.scale_invariant.then(|| e.world_from_edge.scale()),
                        huber_noise.clone(),
                    )
                    .map_err(|e| StructureError::Invalid(e.to_string()))?,
                );
                residuals += 1;
            }
        }
    }
    if residuals == 0 {
        return Err(StructureError::Invalid(format!(
            "frame {current}: no pixel inside the masks with confidence >= {} and a depth",
            params.min_confidence
        )));
    }
    for &(slot, i, d0) in &depth_vars {
        let rel = if slot == 0 {
            params.depth_prior_rel_sigma
        } else {
            params.reference_depth_prior_rel_sigma
        };
        if rel > 0.0 {
            let sigma = rel * d0;
            let noise = NoiseModel::isotropic(1, sigma)
                .map_err(|e| StructureError::Invalid(e.to_string()))?;
            fg.add(
                NoiseModelFactor::from_residual(
                    [depth_key(slot, i)],
                    DepthPrior { depth: d0 },
                    noise,
                )
                .map_err(|e| StructureError::Invalid(e.to_string()))?,
            );
        }
    }
    let nl = NonlinearParams {
        max_iterations: params.max_iterations,
        relative_error_tol: params.relative_error_tol,
        absolute_error_tol: 0.0,
        error_tol: 0.0,
    };
    let solved = match params.linear_solver {
        GeometricSolver::Schur => {
            let solver =
                SchurComplement::new(|k: Key, dim: usize| dim == 1 && k.chr() == Some('d'));
            GaussNewton::with_solver(nl, solver).optimize(&fg, values)
        }
        GeometricSolver::Sparse => {
            GaussNewton::with_solver(nl, SparseCholesky::new()).optimize(&fg, values)
        }
    };
    let (result, report) = solved
        .map_err(|e| StructureError::Invalid(format!("geometric optimisation failed: {e}")))?;

    // Write back: the current pose, the edges, the depths.
    let x: &SE3<f64> = result
        .get(pose_key(0))
        .map_err(|e| StructureError::Invalid(e.to_string()))?;
    let cam_from_obj = x.inverse();
    if let Some(n) = graph.node_mut(current) {
        n.cam_from_obj = cam_from_obj;
    }
    for (eslot, &(u, v)) in edges.iter().enumerate() {
        let s: Sim3<f64> = *result
            .get(edge_key(eslot))
            .map_err(|e| StructureError::Invalid(e.to_string()))?;
        if let Some(e) = graph.edge_mut(u, v) {
            e.world_from_edge = s;
        }
    }
    for &(slot, i, d0) in &depth_vars {
        let d: f64 = *result
            .get(depth_key(slot, i))
            .map_err(|e| StructureError::Invalid(e.to_string()))?;
        let ratio = (d / d0) as f32;
        if let Some(n) = graph.node_mut(node_frames[slot]) {
            let (w, h) = (n.width, n.height);
            let (bx, by) = ((i % w) / stride * stride, (i / w) / stride * stride);
            for y in by..(by + stride).min(h) {
                for x in bx..(bx + stride).min(w) {
                    n.depth[y * w + x] *= ratio;
                }
            }
            n.depth[i] = d as f32;
        }
    }
    Ok(GeometricReport {
        edges: edges.len(),
        residuals,
        depth_variables: depth_vars.len(),
        initial_error: report.initial_error,
        final_error: report.final_error,
        iterations: report.iterations,
        termination: report.termination,
        seconds: t0.elapsed().as_secs_f64(),
    })
}

/// The noise of a prior on a pose `(rho, phi[, sigma])` from `(rotation
/// sigma in degrees, translation sigma in metres)` and, for Sim(3), the
/// log-scale sigma.
fn rigid_prior_noise(
    (rot_deg, trans_m): (f64, f64),
    log_scale: Option<f64>,
) -> Result<NoiseModel, StructureError> {
    let (r, t) = (rot_deg.to_radians().max(1e-9), trans_m.max(1e-9));
    let mut sigmas = vec![t, t, t, r, r, r];
    sigmas.extend(log_scale);
    NoiseModel::diagonal_sigmas(&sigmas).map_err(|err| StructureError::Invalid(err.to_string()))
}
