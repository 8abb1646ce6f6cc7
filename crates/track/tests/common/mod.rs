//! A small synthetic `ho3d` sequence as tracker input, shared by the
//! tracker-level tests.

#![allow(dead_code, clippy::unwrap_used)] // each test binary uses a part

use std::collections::BTreeMap;

use gsgtrack_eval::synth::mesh::Mesh;
use gsgtrack_eval::synth::{Preset, SynthParams, Synthesizer};
use gsgtrack_lie::SE3;
use gsgtrack_structure::Pinhole;
use gsgtrack_track::Frame;
use gsgtrack_track::TrackerConfig;
use gsgtrack_track::prior::{GroundTruthFrame, SimulatedPrior};

/// The defaults at a small scale for the mapping tests (48 x 48 crops,
/// fewer iterations and Gaussians), so a 30-frame run takes seconds.
pub fn small_config() -> TrackerConfig {
    let mut cfg = TrackerConfig::default();
    cfg.crop.size = [48, 48];
    cfg.init.iterations = 60;
    cfg.init.max_gaussians = 1500;
    cfg.tracking.iterations = 10;
    cfg.mapping.iterations = 30;
    cfg.mapping.density.max_gaussians = Some(3000);
    cfg
}

/// `frames` frames of the mustard bottle's `ho3d` sequence `seed` at
/// 160 x 120, as tracker frames (with the hand's mask when `occluder`),
/// and the simulated prior of `cfg` on their ground truth.
pub fn mustard(
    frames: usize,
    seed: u64,
    occluder: bool,
    cfg: &TrackerConfig,
) -> (Vec<Frame>, SimulatedPrior) {
    let (f, p, _) = mustard_posed(frames, seed, occluder, cfg);
    (f, p)
}

/// [`mustard`] with every frame's true `cam_from_obj`.
pub fn mustard_posed(
    frames: usize,
    seed: u64,
    occluder: bool,
    cfg: &TrackerConfig,
) -> (Vec<Frame>, SimulatedPrior, Vec<SE3<f64>>) {
    let mesh = Mesh::read(
        &std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../assets/ycb/006_mustard_bottle_textured.gltf"),
    )
    .unwrap();
    let params = SynthParams {
        width: 160,
        height: 120,
        focal: 154.0,
        ..SynthParams::new(Preset::Ho3d, frames, seed)
    };
    let synth = Synthesizer::new(&mesh, params.clone()).unwrap();
    let rendered: Vec<_> = (0..frames).map(|i| synth.frame(i)).collect();
    let truth: BTreeMap<usize, GroundTruthFrame> = rendered
        .iter()
        .enumerate()
        .map(|(i, f)| {
            (
                i,
                GroundTruthFrame {
                    cam_from_obj: f.cam_from_obj,
                    depth: f.depth.clone(),
                    width: params.width,
                    height: params.height,
                },
            )
        })
        .collect();
    let poses: Vec<SE3<f64>> = rendered.iter().map(|f| f.cam_from_obj).collect();
    let source = Box::new(move |i: usize| Ok(truth[&i].clone()));
    let prior = SimulatedPrior::new(source, cfg.prior.simulated.clone(), 1).unwrap();
    let k = params.intrinsics();
    let frames = rendered
        .into_iter()
        .enumerate()
        .map(|(i, f)| Frame {
            index: i,
            width: params.width,
            height: params.height,
            rgb: f.rgb,
            mask: f.mask,
            occluder: if occluder { f.occluder } else { None },
            intrinsics: Pinhole::new(
                f64::from(k.fx),
                f64::from(k.fy),
                f64::from(k.cx),
                f64::from(k.cy),
            ),
            depth: Some(f.depth),
        })
        .collect();
    (frames, prior, poses)
}
