//! `gsgtrack bench prior`: how accurate a simulated prior's relative poses
//! are, in the terms DUSt3R reports on CO3Dv2 (RRA@15, RTA@15, mAA@30), on
//! the pairs the tracker asks for.
//!
//! For each synthetic sequence the keyframes and their edges are chosen as
//! the tracker would choose them on a perfect track, by the tracker's own
//! rules ([`gsgtrack_track::config::KeyframeConfig::is_keyframe_among`],
//! `gsgtrack_structure::ConnectionPolicy::choose_among`) on the true
//! poses (`keyframe.max_keyframes` is not applied: the benchmark's
//! sequences stay below it). Each pair's relative pose
//! `cam_v_from_cam_u` is then estimated from its pointmaps by the
//! configuration's pose-consistency pruner
//! (`PoseConsistencyPruner::pnp_pointmap`): PnP-RANSAC of `v`'s points (in
//! `u`'s camera frame, up to scale) against `v`'s pixels (by default within
//! 2 crop pixels).
//! The rotation error is the geodesic angle, the translation error the
//! angle between the translation directions (scale-free, as in DUSt3R's
//! evaluation); a pair without a PnP solution fails every threshold.

use std::path::{Path, PathBuf};

use gsgtrack_eval::io::Sequence;
use gsgtrack_eval::synth::{Preset, SynthParams};
use gsgtrack_lie::{LieGroup, SE3};
use gsgtrack_prune::{PoseConsistencyPruner, PrunerConfig};
use gsgtrack_track::config::tracker_chain;
use gsgtrack_track::prior::{CheckedPrediction, PairKind, SimulatedProfile};
use gsgtrack_track::structure::node_of;
use gsgtrack_track::{TrackerConfig, View};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::error::Result;
use crate::flow::{mesh_path, synthesise};
use crate::prior::PriorChoice;
use crate::sequence::load_frame;

/// DUSt3R's published multi-view pose accuracy on CO3Dv2 (CVPR 2024,
/// Table 2): RRA@15, RTA@15, mAA@30, percent.
pub const DUST3R_CO3D: [f64; 3] = [96.2, 86.8, 76.7];

/// What [`bench_prior`] measures.
#[derive(Clone, Debug)]
pub struct PriorBenchSpec {
    /// Objects: shipped names in `assets/ycb`, or mesh paths.
    pub objects: Vec<String>,
    /// Presets (`ho3d`, `onepose`): one sequence per object and preset.
    pub presets: Vec<Preset>,
    /// Frames per sequence.
    pub frames: usize,
    /// The sequences' seed.
    pub seed: u64,
    /// Work folder: sequences are synthesised into it once and reused.
    pub out: PathBuf,
    /// The profiles to measure, by name.
    pub profiles: Vec<(String, SimulatedProfile)>,
}

/// The profiles of `bench prior --profiles`: each a name of
/// [`SimulatedProfile::NAMES`], or `config` for the configuration's own
/// (`cfg.prior.simulated`). An unknown name is an error listing the known.
pub fn profiles_named(
    names: &[String],
    cfg: &TrackerConfig,
) -> Result<Vec<(String, SimulatedProfile)>> {
    names
        .iter()
        .map(|n| {
            if n == "config" {
                return Ok((n.clone(), cfg.prior.simulated.clone()));
            }
            SimulatedProfile::named(n)
                .map(|p| (n.clone(), p))
                .ok_or_else(|| {
                    crate::PipelineError::Invalid(format!(
                        "unknown profile '{n}' (expected config or {})",
                        SimulatedProfile::NAMES.join(", ")
                    ))
                })
        })
        .collect()
}

/// One pair: its baseline and errors.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct PairError {
    /// The true rotation between the two views, degrees.
    pub baseline_deg: f64,
    /// Relative-rotation error, degrees (180 without a PnP solution).
    pub rotation_deg: f64,
    /// Angle between the true and estimated translation directions,
    /// degrees (180 without a solution).
    pub translation_deg: f64,
    /// What the prior injected.
    pub injected: Option<PairKind>,
}

/// Accuracy of a set of pairs, percent.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PoseAccuracy {
    /// Pairs.
    pub pairs: usize,
    /// Relative rotation accuracy: rotation error below 15 degrees.
    pub rra15: f64,
    /// Relative translation accuracy: direction error below 15 degrees.
    pub rta15: f64,
    /// Mean over thresholds 1..=30 degrees of the share of pairs with both
    /// errors below the threshold.
    pub maa30: f64,
}

impl PoseAccuracy {
    /// The accuracy of `pairs` (all zero without pairs).
    pub fn of(pairs: &[PairError]) -> Self {
        if pairs.is_empty() {
            return Self::default();
        }
        let n = pairs.len() as f64;
        let share = |f: &dyn Fn(&PairError) -> bool| {
            100.0 * pairs.iter().filter(|p| f(p)).count() as f64 / n
        };
        let maa = (1..=30)
            .map(|t| {
                let t = f64::from(t);
                share(&|p| p.rotation_deg < t && p.translation_deg < t)
            })
            .sum::<f64>()
            / 30.0;
        Self {
            pairs: pairs.len(),
            rra15: share(&|p| p.rotation_deg < 15.0),
            rta15: share(&|p| p.translation_deg < 15.0),
            maa30: maa,
        }
    }
}

/// The baseline bins of the report, degrees of true rotation.
pub const BASELINE_BINS: [(f64, f64); 4] = [(0.0, 10.0), (10.0, 20.0), (20.0, 40.0), (40.0, 180.1)];

/// One profile's figures.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PriorBenchRow {
    /// The profile's name.
    pub profile: String,
    /// Over every pair.
    #[serde(flatten)]
    pub overall: PoseAccuracy,
    /// By baseline bin (`"0-10"`, `"10-20"`, `"20-40"`, `"40-180"` degrees).
    pub bins: Vec<(String, PoseAccuracy)>,
    /// Over the pairs the prior left good.
    pub good: PoseAccuracy,
    /// Injected garbage pairs.
    pub garbage: usize,
    /// Injected symmetry flips.
    pub flips: usize,
}

impl PriorBenchRow {
    /// The row of `pairs` under `profile`.
    pub fn of(profile: &str, pairs: &[PairError]) -> Self {
        let bins = BASELINE_BINS
            .iter()
            .map(|&(lo, hi)| {
                let inside: Vec<PairError> = pairs
                    .iter()
                    .filter(|p| p.baseline_deg >= lo && p.baseline_deg < hi)
                    .copied()
                    .collect();
                (
                    format!("{lo:.0}-{:.0}", hi.min(180.0)),
                    PoseAccuracy::of(&inside),
                )
            })
            .collect();
        let good: Vec<PairError> = pairs
            .iter()
            .filter(|p| p.injected.is_none_or(|k| !k.is_failure()))
            .copied()
            .collect();
        let count = |k: PairKind| pairs.iter().filter(|p| p.injected == Some(k)).count();
        Self {
            profile: profile.into(),
            overall: PoseAccuracy::of(pairs),
            bins,
            good: PoseAccuracy::of(&good),
            garbage: count(PairKind::Garbage),
            flips: count(PairKind::Flip),
        }
    }
}

/// The keyframes and edges of a perfect track over `poses` (see the
/// module doc): pairs `(u, v)` of frame indices, `u` the earlier keyframe.
pub fn tracker_pairs(poses: &[SE3<f64>], cfg: &TrackerConfig) -> Vec<(usize, usize)> {
    let mut keyframes: Vec<usize> = Vec::new();
    let mut pairs = Vec::new();
    let earlier = |keyframes: &[usize]| -> Vec<(usize, &SE3<f64>)> {
        keyframes.iter().map(|&k| (k, &poses[k])).collect()
    };
    for (i, p) in poses.iter().enumerate() {
        if !cfg.keyframe.is_keyframe_among(i, p, earlier(&keyframes)) {
            continue;
        }
        let mut chosen = cfg.graph.connect.choose_among(earlier(&keyframes), p);
        chosen.sort_unstable();
        pairs.extend(chosen.into_iter().map(|k| (k, i)));
        keyframes.push(i);
    }
    pairs
}

/// The pose-consistency pruner of `cfg`'s chain (the tracker's default
/// one when the chain has none): it matches a pointmap to its pixels.
fn pose_pruner(cfg: &TrackerConfig) -> PoseConsistencyPruner {
    let find = |c: &gsgtrack_prune::ChainConfig| {
        c.pruners.iter().find_map(|p| match p {
            PrunerConfig::PoseConsistency(p) => Some(p.clone()),
            _ => None,
        })
    };
    find(&cfg.graph.pruners)
        .or_else(|| find(&tracker_chain()))
        .unwrap_or_default()
}

/// The relative pose `cam_v_from_cam_u` a prediction implies (PnP-RANSAC
/// of `v`'s confident object points against its pixels, as `pruner`
/// matches them), or `None`.
fn implied_relative(
    pruner: &PoseConsistencyPruner,
    pred: &gsgtrack_track::prior::PairPrediction,
    v: &View,
) -> Result<Option<SE3<f64>>> {
    let n = v.pixels();
    let node = node_of(v, SE3::identity(), vec![0.0; n], vec![1.0; n]);
    Ok(pruner
        .pnp_pointmap(&pred.points_v, &pred.confidence_v, &node, |p| p)
        .map_err(gsgtrack_track::TrackError::from)?
        .ok()
        .map(|(r, _)| r.cam_from_obj))
}

fn angle_deg(a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    let (na, nb) = (a.norm(), b.norm());
    if na < 1e-12 || nb < 1e-12 {
        return 180.0;
    }
    (a.dot(b) / (na * nb)).clamp(-1.0, 1.0).acos().to_degrees()
}

/// Every tracker pair of the sequence in `seq_dir` under `profile`.
pub fn pair_errors(
    seq_dir: &Path,
    cfg: &TrackerConfig,
    profile: &SimulatedProfile,
) -> Result<Vec<PairError>> {
    let seq = Sequence::open(seq_dir)?;
    let poses: Vec<SE3<f64>> = seq.poses()?;
    let mut cfg = cfg.clone();
    cfg.prior.simulated = profile.clone();
    let mut prior = PriorChoice::Simulated.build(&seq, &cfg)?;
    let pairs = tracker_pairs(&poses, &cfg);
    let pruner = pose_pruner(&cfg);
    let mut views: std::collections::BTreeMap<usize, Option<View>> = Default::default();
    let mut view = |i: usize| -> Result<Option<View>> {
        if let Some(v) = views.get(&i) {
            return Ok(v.clone());
        }
        let frame = load_frame(&seq, i, seq.rgb(i)?, false, None)?;
        let v = View::of(&frame, cfg.crop.size, cfg.crop.margin);
        views.insert(i, v.clone());
        Ok(v)
    };
    let mut out = Vec::with_capacity(pairs.len());
    for (u, v) in pairs {
        let (Some(vu), Some(vv)) = (view(u)?, view(v)?) else {
            continue;
        };
        let pred = prior.infer(&vu, &vv)?;
        pred.validate(&vu, &vv)?;
        let truth = poses[v] * poses[u].inverse();
        let (rotation_deg, translation_deg) = match implied_relative(&pruner, &pred, &vv)? {
            Some(est) => (
                est.rotation_distance(&truth).to_degrees(),
                angle_deg(est.translation(), truth.translation()),
            ),
            None => (180.0, 180.0),
        };
        out.push(PairError {
            baseline_deg: poses[u].rotation_distance(&poses[v]).to_degrees(),
            rotation_deg,
            translation_deg,
            injected: prior.injected(u, v),
        });
    }
    Ok(out)
}

/// Synthesises (once) and measures every sequence of `spec` under each of
/// its profiles: one row per profile over all the sequences' pairs.
pub fn bench_prior(cfg: &TrackerConfig, spec: &PriorBenchSpec) -> Result<Vec<PriorBenchRow>> {
    let mut dirs = Vec::new();
    for obj in &spec.objects {
        let path = mesh_path(obj);
        let name = path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        for &preset in &spec.presets {
            let dir = spec.out.join(format!(
                "{name}-{preset:?}-{}-seed{}",
                spec.frames, spec.seed
            ));
            if !dir.join("synth.json").is_file() {
                eprintln!(
                    "bench prior: synthesising {} {preset:?} frames of {name} (seed {}) ...",
                    spec.frames, spec.seed
                );
                synthesise(
                    &path,
                    SynthParams::new(preset, spec.frames, spec.seed),
                    &dir,
                )?;
            }
            dirs.push(dir);
        }
    }
    let mut rows = Vec::new();
    for (name, profile) in &spec.profiles {
        let mut all = Vec::new();
        for d in &dirs {
            all.extend(pair_errors(d, cfg, profile)?);
        }
        eprintln!("bench prior: {name}: {} pairs", all.len());
        rows.push(PriorBenchRow::of(name, &all));
    }
    Ok(rows)
}

/// `bench prior --json`: one object keyed by profile name.
pub fn bench_prior_json(rows: &[PriorBenchRow]) -> Result<serde_json::Value> {
    let mut obj = serde_json::Map::new();
    for r in rows {
        obj.insert(r.profile.clone(), serde_json::to_value(r)?);
    }
    Ok(serde_json::Value::Object(obj))
}

/// The rows as a Markdown table, with DUSt3R's published figures first.
pub fn bench_prior_table(rows: &[PriorBenchRow]) -> String {
    let [r, t, m] = DUST3R_CO3D;
    let mut s = String::from(
        "| profile | pairs | RRA@15 | RTA@15 | mAA@30 | good pairs RRA@15 / RTA@15 / mAA@30 | garbage / flips | by baseline (deg): RRA@15 / RTA@15 / mAA@30 (pairs) |\n|---|---|---|---|---|---|---|---|\n",
    );
    s.push_str(&format!(
        "| DUSt3R on CO3Dv2 (published) | - | {r:.1} | {t:.1} | {m:.1} | - | - | - |\n"
    ));
    for row in rows {
        let bins: Vec<String> = row
            .bins
            .iter()
            .filter(|(_, a)| a.pairs > 0)
            .map(|(b, a)| {
                format!(
                    "{b}: {:.1} / {:.1} / {:.1} ({})",
                    a.rra15, a.rta15, a.maa30, a.pairs
                )
            })
            .collect();
        s.push_str(&format!(
            "| {} | {} | {:.1} | {:.1} | {:.1} | {:.1} / {:.1} / {:.1} | {} / {} | {} |\n",
            row.profile,
            row.overall.pairs,
            row.overall.rra15,
            row.overall.rta15,
            row.overall.maa30,
            row.good.rra15,
            row.good.rta15,
            row.good.maa30,
            row.garbage,
            row.flips,
            bins.join("; ")
        ));
    }
    s
}
