//! The three pruners of the paper, and the pointwise one (ours).

use gsgtrack_lie::{Action, LieGroup, SE3, Sim3};
use gsgtrack_structure::{Node, StructureGraph, align_edge, align_edge_to_source, point_f64};
use kiddo::{ImmutableKdTree, SquaredEuclidean};
use serde::{Deserialize, Serialize};

use crate::{EdgeContext, PruneError, Pruner, Verdict};
use gsgtrack_geom::pnp::{PnpParams, PnpResult};
use nalgebra::Vector3;

fn node(g: &StructureGraph, f: usize) -> Result<&Node, PruneError> {
    g.node(f)
        .ok_or_else(|| PruneError::Invalid(format!("frame {f} has no node")))
}

/// The paper's edge confidence `mu = (1/wh) sum(C_u M_u) sum(C_v M_v)`
/// and its per-pixel form `mean(C_u M_u) mean(C_v M_v)` (= `mu / wh` for
/// nodes of `w x h` pixels), returned as `(mu, mu_per_pixel)`.
pub fn edge_confidence(g: &StructureGraph, u: usize, v: usize) -> Result<(f64, f64), PruneError> {
    let e = g
        .edge(u, v)
        .ok_or_else(|| PruneError::Invalid(format!("no edge {u} -> {v}")))?;
    let (nu, nv) = (node(g, u)?, node(g, v)?);
    let sum = |c: &[f32], m: &[bool]| {
        c.iter()
            .zip(m)
            .filter(|(_, m)| **m)
            .map(|(c, _)| f64::from(*c))
            .sum::<f64>()
    };
    let (su, sv) = (
        sum(&e.maps.confidence_u, &nu.mask),
        sum(&e.maps.confidence_v, &nv.mask),
    );
    let (wu, wv) = (nu.mask.len() as f64, nv.mask.len() as f64);
    Ok((su * sv / (wu * wv).sqrt(), (su / wu) * (sv / wv)))
}

/// Drops an edge whose pair-prior confidence is low: the per-pixel form of
/// the paper's `mu` (`mean(C_u M_u) mean(C_v M_v)`) below
/// `min_mean_product`. The per-pixel form is compared rather than `mu`
/// itself because `mu` grows with the crop size, so one threshold would
/// not fit every resolution; both are reported.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ConfidencePruner {
    /// Threshold `tau_c` on `mean(C_u M_u) mean(C_v M_v)`. With the object
    /// covering about half the crop and DUSt3R-like confidences (1 = none,
    /// 3-10 on good surfaces), good pairs score 2-20, failed pairs below
    /// 0.5.
    pub min_mean_product: f64,
    /// Average the confidences over each node's mask instead of its whole
    /// crop (ours; default off): the score is then the product of the two
    /// mean object confidences, free of the mask's area (the whole-crop
    /// form is mostly the mask's area). Measured on the four 60-frame
    /// sequences of the README, it does not separate the simulated prior's
    /// failures: under `reference` good pairs score 16-28 (1st percentile
    /// to median) and garbage 22 (median) to 30, so any threshold that
    /// catches most garbage loses a third of the good pairs or more; under
    /// `dust3r` garbage is as confident as good pairs by design.
    pub per_mask_pixel: bool,
}

impl Default for ConfidencePruner {
    fn default() -> Self {
        Self {
            min_mean_product: 0.5,
            per_mask_pixel: false,
        }
    }
}

/// `mean_{M_u}(C_u) mean_{M_v}(C_v)`: the product of the two mean
/// confidences over each node's mask pixels (0 when a mask is empty).
pub fn edge_object_confidence(g: &StructureGraph, u: usize, v: usize) -> Result<f64, PruneError> {
    let e = g
        .edge(u, v)
        .ok_or_else(|| PruneError::Invalid(format!("no edge {u} -> {v}")))?;
    let (nu, nv) = (node(g, u)?, node(g, v)?);
    let mean = |c: &[f32], m: &[bool]| {
        let (s, n) = c
            .iter()
            .zip(m)
            .filter(|(_, m)| **m)
            .fold((0.0, 0usize), |(s, n), (c, _)| (s + f64::from(*c), n + 1));
        if n == 0 { 0.0 } else { s / n as f64 }
    };
    Ok(mean(&e.maps.confidence_u, &nu.mask) * mean(&e.maps.confidence_v, &nv.mask))
}

impl Pruner for ConfidencePruner {
    fn name(&self) -> &'static str {
        "confidence"
    }
    fn judge(&self, ctx: &EdgeContext<'_>) -> Result<Verdict, PruneError> {
        let (mu, per_pixel) = edge_confidence(ctx.graph, ctx.u, ctx.v)?;
        if self.per_mask_pixel {
            let score = edge_object_confidence(ctx.graph, ctx.u, ctx.v)?;
            let keep = score >= self.min_mean_product;
            return Ok(Verdict {
                pruner: self.name().into(),
                keep,
                score,
                threshold: self.min_mean_product,
                reason: format!(
                    "mean_M(C_u) mean_M(C_v) = {score:.3} (mu = {mu:.1}) {} {}",
                    if keep { ">=" } else { "<" },
                    self.min_mean_product
                ),
            });
        }
        let keep = per_pixel >= self.min_mean_product;
        Ok(Verdict {
            pruner: self.name().into(),
            keep,
            score: per_pixel,
            threshold: self.min_mean_product,
            reason: format!(
                "mean(C_u M_u) mean(C_v M_v) = {per_pixel:.3} (mu = {mu:.1}) {} {}",
                if keep { ">=" } else { "<" },
                self.min_mean_product
            ),
        })
    }
}

/// Symmetric Chamfer distance `0.5 mean_a d(a, B) + 0.5 mean_b d(b, A)`
/// (k-d tree nearest neighbours); infinite if a cloud is empty.
pub fn chamfer_distance(a: &[[f64; 3]], b: &[[f64; 3]]) -> f64 {
    if a.is_empty() || b.is_empty() {
        return f64::INFINITY;
    }
    let one_way = |from: &[[f64; 3]], to: &[[f64; 3]]| -> f64 {
        let Ok(tree) = ImmutableKdTree::<f64, 3>::new_from_slice(to) else {
            return f64::INFINITY;
        };
        from.iter()
            .map(|p| {
                tree.query(p)
                    .nearest_one::<SquaredEuclidean<f64>>()
                    .execute()
                    .distance
                    .sqrt()
            })
            .sum::<f64>()
            / from.len() as f64
    };
    0.5 * one_way(a, b) + 0.5 * one_way(b, a)
}

/// Drops an edge whose prediction of the reference node disagrees with
/// that node's own geometry: the reference pointmap is aligned to the
/// node's unprojected depth by weighted Umeyama Sim(3) (weights: the
/// confidences), and the Chamfer distance between the two clouds,
/// relative to the object diameter, must stay below `max_relative`.
/// Garbage geometry (low texture, a failed match) cannot be aligned and
/// scores high. With `both_sides`, the target's pointmap, aligned the same
/// way to the target node's geometry (its depth where it has one: the
/// model's render at the tracked pose), is scored as well, and the larger
/// of the two scores decides: a pair whose target side is garbage is
/// caught too. A symmetric flip of the other node is not seen here (the
/// pose-consistency pruner catches it).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ChamferPruner {
    /// Threshold on Chamfer / object diameter.
    pub max_relative: f64,
    /// Pixels with confidence below this are left out.
    pub min_confidence: f32,
    /// Also score the target's side against the target node's geometry
    /// (default off). Measured on the four 60-frame `ho3d` sequences of the
    /// README (reference profile): it caught 6 of 45 garbage pairs more and
    /// lost 6 of 373 good ones, with the rotation error unchanged; the
    /// reference profile's garbage (a smooth surface near the object's
    /// median depth) aligns as well as a good pointmap does, so a Chamfer
    /// test cannot see it, and the `dust3r` profile's garbage (a wrong
    /// relative pose) is caught by pose consistency.
    pub both_sides: bool,
}

impl Default for ChamferPruner {
    fn default() -> Self {
        Self {
            max_relative: 0.04,
            min_confidence: 2.0,
            both_sides: false,
        }
    }
}

/// The pixels of node `n` on which a side of an edge (`points`, with
/// confidences `conf`) is compared with the node's own geometry: inside
/// its mask, with a depth, and predicted with confidence `>= min`.
fn judged_pixels<'a>(
    n: &'a Node,
    points: &[[f32; 3]],
    conf: &'a [f32],
    min: f32,
) -> impl Iterator<Item = usize> + 'a {
    (0..n.mask.len().min(points.len()).min(conf.len()))
        .filter(move |&i| n.mask[i] && conf[i] >= min && n.depth[i] > 0.0)
}

impl ChamferPruner {
    /// Chamfer / diameter between `points` (confidence `conf`), placed by
    /// `s`, and node `n`'s own geometry, over `n`'s mask pixels with a
    /// depth and a confident prediction; `Err` with a reason when fewer
    /// than 10 pixels qualify.
    fn side(
        &self,
        s: &Sim3<f64>,
        n: &Node,
        points: &[[f32; 3]],
        conf: &[f32],
        diameter: f64,
    ) -> Result<f64, String> {
        let (mut pred, mut own) = (Vec::new(), Vec::new());
        for i in judged_pixels(n, points, conf, self.min_confidence) {
            let p = s.act(&point_f64(&points[i]));
            pred.push([p.x, p.y, p.z]);
            let q = n.point_obj(i);
            own.push([q.x, q.y, q.z]);
        }
        if pred.len() < 10 {
            return Err(format!(
                "only {} confident pixels on frame {}",
                pred.len(),
                n.frame
            ));
        }
        Ok(chamfer_distance(&pred, &own) / diameter)
    }
}

/// A verdict on a distance between an aligned prediction and a node's
/// geometry: `(frame, rel, diameter)` are the judged frame, the distance
/// over the object diameter and the diameter (metres); `within` picks the
/// comparison shown (`<=` or `>`), `suffix` is appended to the reason.
fn distance_verdict(
    pruner: &str,
    measure: &str,
    (frame, rel, diameter): (usize, f64, f64),
    threshold: f64,
    within: bool,
    suffix: &str,
) -> Verdict {
    Verdict {
        pruner: pruner.into(),
        keep: within,
        score: rel,
        threshold,
        reason: format!(
            "{measure} of the aligned prediction of frame {frame} = {:.2} mm = {rel:.4} x diameter {} {threshold}{suffix}",
            rel * diameter * 1000.0,
            if within { "<=" } else { ">" },
        ),
    }
}

impl Pruner for ChamferPruner {
    fn name(&self) -> &'static str {
        "chamfer"
    }
    fn judge(&self, ctx: &EdgeContext<'_>) -> Result<Verdict, PruneError> {
        let (target, reference) = ctx.target_and_reference();
        let g = ctx.graph;
        let e = g
            .edge(ctx.u, ctx.v)
            .ok_or_else(|| PruneError::Invalid(format!("no edge {} -> {}", ctx.u, ctx.v)))?;
        let n = node(g, reference)?;
        let (points, conf) = if reference == ctx.u {
            (&e.maps.points_u, &e.maps.confidence_u)
        } else {
            (&e.maps.points_v, &e.maps.confidence_v)
        };
        let fail = |reason: String| Verdict {
            pruner: "chamfer".into(),
            keep: false,
            score: f64::INFINITY,
            threshold: self.max_relative,
            reason,
        };
        let s: Sim3<f64> = match align_edge(g, ctx.u, ctx.v, self.min_confidence, Some(target)) {
            Ok(s) => s,
            Err(err) => {
                return Ok(fail(format!(
                    "cannot align the prediction of frame {reference}: {err}"
                )));
            }
        };
        let rel = match self.side(&s, n, points, conf, ctx.object_diameter) {
            Ok(r) => r,
            Err(reason) => return Ok(fail(reason)),
        };
        // The target side, where the target node has geometry to compare
        // with (none at all, e.g. a first render that covers nothing: not
        // judged).
        let (t_points, t_conf) = if reference == ctx.u {
            (&e.maps.points_v, &e.maps.confidence_v)
        } else {
            (&e.maps.points_u, &e.maps.confidence_u)
        };
        let other = if self.both_sides {
            let nt = node(g, target)?;
            // Aligned to the target node alone: its shape is judged, not
            // the pair's relative pose (pose consistency judges that).
            align_edge(g, ctx.u, ctx.v, self.min_confidence, Some(reference))
                .ok()
                .and_then(|st| {
                    self.side(&st, nt, t_points, t_conf, ctx.object_diameter)
                        .ok()
                })
        } else {
            None
        };
        let (rel, frame) = match other {
            Some(o) if o > rel => (o, target),
            _ => (rel, reference),
        };
        let keep = rel <= self.max_relative;
        Ok(distance_verdict(
            self.name(),
            "Chamfer",
            (frame, rel, ctx.object_diameter),
            self.max_relative,
            keep,
            "",
        ))
    }
}

/// Drops an edge whose pointmaps disagree pixel by pixel with the nodes'
/// own geometry (ours). Each side of the edge is aligned to its node alone
/// (weighted, trimmed Umeyama Sim(3) on corresponding pixels,
/// [`align_edge`] with the other node left out), and the median distance
/// between a pixel's predicted point and the node's own point at that
/// pixel, relative to the object diameter, is the side's score; the larger
/// of the two decides. The target node's geometry is its depth where it
/// has one (the model's render at the tracked pose).
///
/// Unlike the Chamfer distance, which pairs every point with its nearest
/// neighbour and so forgives points that slid along the surface or along
/// their rays, the pixel-wise distance sees a pointmap whose depths belong
/// to another surface: a pair prior that failed on one view (the
/// simulated `reference` profile's garbage, a smooth surface near the
/// object's median depth) while the relative pose, and so pose
/// consistency, stays right. A symmetric flip is not seen here (each side
/// is aligned on its own; pose consistency catches it).
///
/// Not in the tracker's default chain: on held-out sequences it did not
/// lower the rotation error (docs/RESULTS.md "A pointwise pruner and a steadier
/// rate"); `configs/ablations/with_pointwise_pruner.toml` adds it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PointwisePruner {
    /// Threshold on the median pixel distance / object diameter.
    pub max_relative: f64,
    /// Pixels with confidence below this are left out.
    pub min_confidence: f32,
    /// An edge beyond `max_relative` is dropped only if its score is also
    /// beyond this many times the best (lowest) score of the current
    /// frame's other edges (ours; 0: the threshold alone; an edge with no
    /// other edge to compare with: the threshold alone). The target side is
    /// compared with the render at the tracked pose, so a tracked pose that
    /// is off raises every edge's score; without the comparison the pruner
    /// then drops every edge, and the graph can no longer correct the pose
    /// (seen on a 100-frame sequence: the rotation ran away to 130
    /// degrees). While the frame's best edge scores well below the
    /// threshold, the threshold alone decides; the median of the other
    /// edges instead of the best let too many failed pairs through (README
    /// "A pointwise pruner and a steadier rate").
    pub consensus_ratio: f64,
}

impl Default for PointwisePruner {
    fn default() -> Self {
        Self {
            max_relative: 0.13,
            min_confidence: 2.0,
            consensus_ratio: 1.5,
        }
    }
}

/// The median of `|s(points[i]) - n.point_obj(i)|` over node `n`'s mask
/// pixels with a depth and confidence `>= min_confidence`, or why there is
/// none (fewer than 10 such pixels).
pub fn median_pixel_distance(
    s: &Sim3<f64>,
    n: &Node,
    points: &[[f32; 3]],
    conf: &[f32],
    min_confidence: f32,
) -> Result<f64, String> {
    let mut d: Vec<f64> = judged_pixels(n, points, conf, min_confidence)
        .map(|i| (s.act(&point_f64(&points[i])) - n.point_obj(i)).norm())
        .collect();
    if d.len() < 10 {
        return Err(format!(
            "only {} confident pixels with a depth on frame {}",
            d.len(),
            n.frame
        ));
    }
    let mid = d.len() / 2;
    let (_, m, _) = d.select_nth_unstable_by(mid, f64::total_cmp);
    Ok(*m)
}

impl PointwisePruner {
    /// Edge `(u, v)`'s score judged for frame `current` (the larger side's
    /// median pixel distance / `diameter`, and that side's frame; the target
    /// is `current` if the edge touches it, else `v`, as in
    /// [`EdgeContext::target_and_reference`]), or why there is none.
    fn score(
        &self,
        g: &StructureGraph,
        u: usize,
        v: usize,
        current: usize,
        diameter: f64,
    ) -> Result<Result<(f64, usize), String>, PruneError> {
        let e = g
            .edge(u, v)
            .ok_or_else(|| PruneError::Invalid(format!("no edge {u} -> {v}")))?;
        let side = |f: usize| -> Result<Result<f64, String>, PruneError> {
            let (points, conf, other) = if f == u {
                (&e.maps.points_u, &e.maps.confidence_u, v)
            } else {
                (&e.maps.points_v, &e.maps.confidence_v, u)
            };
            let n = node(g, f)?;
            Ok(align_edge(g, u, v, self.min_confidence, Some(other))
                .map_err(|err| err.to_string())
                .and_then(|s| median_pixel_distance(&s, n, points, conf, self.min_confidence))
                .map(|d| d / diameter))
        };
        // The reference side must be judged; the target side only where its
        // node has geometry (a first render that covers nothing: not judged).
        let (target, reference) = if u == current { (u, v) } else { (v, u) };
        let rel = match side(reference)? {
            Ok(rel) => rel,
            Err(reason) => return Ok(Err(format!("frame {reference}: {reason}"))),
        };
        Ok(Ok(match side(target)? {
            Ok(t) if t > rel => (t, target),
            _ => (rel, reference),
        }))
    }
}

impl Pruner for PointwisePruner {
    fn name(&self) -> &'static str {
        "pointwise"
    }
    fn judge(&self, ctx: &EdgeContext<'_>) -> Result<Verdict, PruneError> {
        let g = ctx.graph;
        let (rel, frame) = match self.score(g, ctx.u, ctx.v, ctx.current, ctx.object_diameter)? {
            Ok(s) => s,
            Err(reason) => {
                return Ok(Verdict {
                    pruner: "pointwise".into(),
                    keep: false,
                    score: f64::INFINITY,
                    threshold: self.max_relative,
                    reason,
                });
            }
        };
        // The other edges of the current frame: a tracked pose that is off
        // raises every edge's score together (the render it is compared
        // with shows another side of the object), a failed pair alone.
        // Needed only for an edge beyond the threshold.
        let beyond = rel > self.max_relative;
        let mut others = Vec::new();
        if beyond && self.consensus_ratio > 0.0 {
            for (a, b) in g.edges_of(ctx.current) {
                if (a, b) != (ctx.u, ctx.v)
                    && let Ok((r, _)) = self.score(g, a, b, ctx.current, ctx.object_diameter)?
                {
                    others.push(r);
                }
            }
        }
        let best = others.into_iter().min_by(f64::total_cmp);
        let outlier = best.is_none_or(|m| rel > self.consensus_ratio * m);
        let keep = !(beyond && outlier);
        let versus = match best {
            Some(m) if beyond => format!(
                "; the frame's best other edge: {m:.4}, so {} {:.1} x that",
                if outlier { "beyond" } else { "within" },
                self.consensus_ratio
            ),
            _ => String::new(),
        };
        let mut v = distance_verdict(
            self.name(),
            "median pixel distance",
            (frame, rel, ctx.object_diameter),
            self.max_relative,
            !beyond,
            &versus,
        );
        v.keep = keep;
        Ok(v)
    }
}

/// Drops an edge whose implied pose of the tracked frame disagrees with
/// the tracked pose (symmetry flips, wrong matches): the edge's pointmap of
/// the target frame, placed in the world by the Sim(3) that aligns the
/// reference side to the reference node, gives 2D-3D matches (target pixel
/// centre, world point); PnP-RANSAC turns them into a pose, and the
/// relative pose reference -> target is compared with the tracked one.
/// Translation errors are relative to the object diameter.
///
/// With `consensus`, the pose an edge is compared with is not always the
/// tracked one: the tracked pose and every edge's implied pose of the
/// current frame each count the candidates within both tolerances, and the
/// one with the most (the tracked pose on a tie) is the reference. Two or
/// more edges that agree with each other then outvote a tracked pose that
/// has lost the rotation, instead of being dropped for disagreeing with it.
///
/// With `translation_consensus` (ours), only the translation is judged by
/// consensus: the rotation is still compared with the tracked rotation,
/// and an edge beyond `tau_t` of the tracked object position is kept when
/// it is within `tau_t` of the most supported position among the tracked
/// one and the implied positions of the frame's edges that pass the
/// rotation test (the tracked one on a tie, so one edge cannot overrule
/// tracking). Photometric tracking measures the object's distance worst (a
/// model that grows slightly too large or too small carries the tracked
/// distance with it), so edges to early keyframes, which hold the scale
/// the first frame fixed, disagree with a drifted tracked position; they
/// agree with each other.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PoseConsistencyPruner {
    /// `tau_r`: largest rotation disagreement, degrees.
    pub max_rotation_deg: f64,
    /// `tau_t`: largest disagreement of the object's position in the target
    /// camera, as a fraction of the object diameter.
    pub max_translation_relative: f64,
    /// Pixels with confidence below this give no match.
    pub min_confidence: f32,
    /// At most this many matches (an even subsample of the pixels).
    pub max_matches: usize,
    /// Compare with the consensus of the tracked pose and the edges'
    /// implied poses instead of the tracked pose alone (ours).
    pub consensus: bool,
    /// Judge the translation against the consensus of the tracked position
    /// and the edges' implied positions, the rotation against the tracked
    /// rotation (ours; see the type's documentation). Ignored with
    /// `consensus`, which already takes the whole pose by consensus.
    pub translation_consensus: bool,
    /// Widen `tau_t` by the position error the edge's own rotation
    /// disagreement explains (ours; default off): an edge whose relative
    /// rotation is off by `theta` from the tracked one places the object
    /// `theta` times its distance from the reference camera off, laterally,
    /// however right its surface is. So the tolerance becomes
    /// `tau_t + theta * distance / diameter` (`theta` in radians). A failed
    /// current-view surface with a right relative pose (the `reference`
    /// profile's garbage) shifts the position without turning the pose,
    /// and is still dropped.
    pub translation_allows_rotation: bool,
    /// Judge only the object's position across the viewing ray, not along
    /// it (ours; default off): `tau_t` bounds the part of the offset
    /// perpendicular to the ray through the compared (tracked) object
    /// centre. Photometric tracking measures the object's distance worst,
    /// and a tracked distance that drifted drops good edges for a depth
    /// offset alone, while a failed pair's wrong relative pose moves the
    /// object across the image too. With `translation_consensus` as well,
    /// an edge beyond the lateral tolerance is then judged by its whole
    /// offset from the consensus position.
    pub translation_lateral_only: bool,
    /// The RANSAC.
    pub pnp: PnpParams,
}

impl Default for PoseConsistencyPruner {
    fn default() -> Self {
        Self {
            max_rotation_deg: 15.0,
            max_translation_relative: 0.25,
            min_confidence: 2.0,
            max_matches: 2000,
            consensus: false,
            translation_consensus: false,
            translation_allows_rotation: false,
            translation_lateral_only: false,
            pnp: PnpParams::default(),
        }
    }
}

/// Of `n` candidates, the index with the largest `support` and that
/// support; the first (the tracked pose) on a tie.
fn most_supported(n: usize, support: impl Fn(usize) -> usize) -> (usize, usize) {
    let mut best = (0, support(0));
    for i in 1..n {
        let s = support(i);
        if s > best.1 {
            best = (i, s);
        }
    }
    best
}

/// An edge's implied pose of its target frame.
struct Implied {
    cam_from_obj: SE3<f64>,
    inliers: usize,
    matches: usize,
}

impl PoseConsistencyPruner {
    /// The pose of `target` that edge `(u, v)` implies by PnP-RANSAC, or why
    /// there is none (the edge then fails the test).
    fn implied(
        &self,
        g: &StructureGraph,
        u: usize,
        v: usize,
        target: usize,
    ) -> Result<Result<Implied, String>, PruneError> {
        let reference = if target == u { v } else { u };
        let e = g
            .edge(u, v)
            .ok_or_else(|| PruneError::Invalid(format!("no edge {u} -> {v}")))?;
        let nt = node(g, target)?;
        let (points, conf) = if target == u {
            (&e.maps.points_u, &e.maps.confidence_u)
        } else {
            (&e.maps.points_v, &e.maps.confidence_v)
        };
        // The edge frame is the source camera's (DUSt3R's convention): place
        // it by that camera's pose and a fitted scale when the reference is
        // the source, by a free Sim(3) otherwise.
        let placed = if reference == u {
            align_edge_to_source(g, u, v, self.min_confidence)
        } else {
            align_edge(g, u, v, self.min_confidence, Some(target))
        };
        let s = match placed {
            Ok(s) => s,
            Err(err) => {
                return Ok(Err(format!(
                    "cannot place the edge by frame {reference}: {err}"
                )));
            }
        };
        Ok(self
            .pnp_pointmap(points, conf, nt, |p| s.act(&p))?
            .map(|(r, matches)| Implied {
                cam_from_obj: r.cam_from_obj,
                inliers: r.num_inliers,
                matches,
            }))
    }

    /// PnP-RANSAC of node `n`'s pointmap (`points`, confidences `conf`)
    /// against its pixels, as this pruner matches them: the pixels inside
    /// its mask with confidence >= `min_confidence`, an even subsample of at
    /// most `max_matches`, each point moved by `place`, against its pixel
    /// centre under the node's intrinsics. Gives the result and the number
    /// of matches, or why there is none (fewer than 6 matches, or no
    /// solution). Only the node's mask, width, intrinsics and frame are
    /// read.
    pub fn pnp_pointmap(
        &self,
        points: &[[f32; 3]],
        conf: &[f32],
        n: &Node,
        place: impl Fn(Vector3<f64>) -> Vector3<f64>,
    ) -> Result<Result<(PnpResult, usize), String>, PruneError> {
        Ok(gsgtrack_structure::pnp_pointmap(
            points,
            conf,
            n,
            self.min_confidence,
            self.max_matches,
            &self.pnp,
            |p| Some(place(p)),
        )?)
    }

    /// Rotation (degrees) and object-position (fraction of the diameter)
    /// disagreement of two poses of one frame.
    fn disagreement(a: &SE3<f64>, b: &SE3<f64>, diameter: f64) -> (f64, f64) {
        (
            a.rotation_distance(b).to_degrees(),
            (a.translation() - b.translation()).norm() / diameter,
        )
    }

    /// The implied poses of `target` of its edges that have one (`this`:
    /// the judged edge's, already computed), each named after the edge's
    /// other node.
    fn edge_poses(
        &self,
        g: &StructureGraph,
        target: usize,
        this: (usize, usize, &SE3<f64>),
    ) -> Result<Vec<(SE3<f64>, String)>, PruneError> {
        let mut poses = Vec::new();
        for (a, b) in g.edges_of(target) {
            let pose = if (a, b) == (this.0, this.1) {
                Some(*this.2)
            } else {
                self.implied(g, a, b, target)?.ok().map(|x| x.cam_from_obj)
            };
            if let Some(p) = pose {
                let other = if a == target { b } else { a };
                poses.push((p, format!("edge {other}'s")));
            }
        }
        Ok(poses)
    }

    /// The pose edges of `target` are compared with, and what it is: the
    /// tracked pose, or (with `consensus`) the candidate that most others
    /// agree with.
    fn reference_pose(
        &self,
        g: &StructureGraph,
        target: usize,
        this: (usize, usize, &SE3<f64>),
        diameter: f64,
    ) -> Result<(SE3<f64>, String), PruneError> {
        let tracked = node(g, target)?.cam_from_obj;
        if !self.consensus {
            return Ok((tracked, "tracked".into()));
        }
        let mut cands = vec![(tracked, "tracked".to_string())];
        cands.extend(self.edge_poses(g, target, this)?);
        let support = |i: usize| {
            cands
                .iter()
                .filter(|(q, _)| {
                    let (r, t) = Self::disagreement(&cands[i].0, q, diameter);
                    r <= self.max_rotation_deg && t <= self.max_translation_relative
                })
                .count()
        };
        let best = most_supported(cands.len(), support);
        let (pose, name) = cands.swap_remove(best.0);
        Ok((
            pose,
            format!(
                "consensus ({name} pose, {} of {} agree)",
                best.1,
                cands.len() + 1
            ),
        ))
    }
}

impl PoseConsistencyPruner {
    /// The object position in `target`'s camera that the translation of an
    /// edge beyond `tau_t` of the tracked position is compared with under
    /// `translation_consensus`, and what it is: among the tracked position
    /// and the implied positions of `target`'s edges whose rotation passes
    /// the test against the tracked rotation (`this` is the judged edge's
    /// implied pose), the one with the most candidates within `tau_t` (the
    /// tracked one on a tie), with which it is and how many agree.
    fn translation_reference(
        &self,
        g: &StructureGraph,
        target: usize,
        this: (usize, usize, &SE3<f64>),
        tracked: &SE3<f64>,
        diameter: f64,
    ) -> Result<(Vector3<f64>, String), PruneError> {
        let mut cands = vec![(*tracked.translation(), "tracked".to_string())];
        cands.extend(
            self.edge_poses(g, target, this)?
                .into_iter()
                .filter(|(p, _)| p.rotation_distance(tracked).to_degrees() <= self.max_rotation_deg)
                .map(|(p, name)| (*p.translation(), name)),
        );
        let tol = self.max_translation_relative * diameter;
        let support = |i: usize| {
            cands
                .iter()
                .filter(|(q, _)| (cands[i].0 - q).norm() <= tol)
                .count()
        };
        let best = most_supported(cands.len(), support);
        let n = cands.len();
        let (position, name) = cands.swap_remove(best.0);
        Ok((position, format!("{name}; {} of {n} agree", best.1)))
    }
}

impl Pruner for PoseConsistencyPruner {
    fn name(&self) -> &'static str {
        "pose_consistency"
    }
    fn judge(&self, ctx: &EdgeContext<'_>) -> Result<Verdict, PruneError> {
        let (target, reference) = ctx.target_and_reference();
        let g = ctx.graph;
        let fail = |reason: String| Verdict {
            pruner: "pose_consistency".into(),
            keep: false,
            score: f64::INFINITY,
            threshold: self.max_rotation_deg,
            reason,
        };
        let res = match self.implied(g, ctx.u, ctx.v, target)? {
            Ok(r) => r,
            Err(reason) => return Ok(fail(reason)),
        };
        let (against, what) = if target == ctx.current {
            self.reference_pose(
                g,
                target,
                (ctx.u, ctx.v, &res.cam_from_obj),
                ctx.object_diameter,
            )?
        } else {
            (node(g, target)?.cam_from_obj, "tracked".into())
        };
        // The object's position in the target camera is what an object-size
        // tolerance means (the relative pose's own translation would mix in
        // the rotation error times the camera distance); the rotation
        // disagreement is the relative pose's, reference -> target.
        let nr = node(g, reference)?.cam_from_obj;
        let rel_pnp = res.cam_from_obj * nr.inverse();
        let rel_against = against * nr.inverse();
        let rot = rel_pnp.rotation_distance(&rel_against).to_degrees();
        let offset = res.cam_from_obj.translation() - against.translation();
        let mut position = String::new();
        let mut trans = offset.norm() / ctx.object_diameter;
        if self.translation_lateral_only
            && let Some(ray) = against.translation().try_normalize(1e-12)
        {
            let along = offset.dot(&ray);
            position = format!(
                " across the viewing ray ({:.3} along it)",
                along / ctx.object_diameter
            );
            trans = (offset - ray * along).norm() / ctx.object_diameter;
        }
        if self.translation_consensus
            && !self.consensus
            && target == ctx.current
            && rot <= self.max_rotation_deg
            && trans > self.max_translation_relative
        {
            let (p, what) = self.translation_reference(
                g,
                target,
                (ctx.u, ctx.v, &res.cam_from_obj),
                &against,
                ctx.object_diameter,
            )?;
            let from_tracked = trans;
            trans = (res.cam_from_obj.translation() - p).norm() / ctx.object_diameter;
            position = format!(
                " from the consensus position ({what}; {from_tracked:.3} from the tracked one)"
            );
        }
        let max_trans = if self.translation_allows_rotation {
            self.max_translation_relative
                + rot.to_radians() * nr.translation().norm() / ctx.object_diameter
        } else {
            self.max_translation_relative
        };
        let keep = rot <= self.max_rotation_deg && trans <= max_trans;
        Ok(Verdict {
            pruner: self.name().into(),
            keep,
            score: rot,
            threshold: self.max_rotation_deg,
            reason: format!(
                "PnP ({} of {} inliers) vs {what} relative pose {reference} -> {target}: {rot:.2} deg (max {}), translation {trans:.3} x diameter{position} (max {max_trans:.3}); object at ({:.4}, {:.4}, {:.4}) m",
                res.inliers,
                res.matches,
                self.max_rotation_deg,
                res.cam_from_obj.translation().x,
                res.cam_from_obj.translation().y,
                res.cam_from_obj.translation().z
            ),
        })
    }
}
