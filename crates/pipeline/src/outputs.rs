//! A run's output folder and its `run.json`.
//!
//! ```text
//! OUT/poses/NAME.txt                 4x4 cam_from_obj per frame (written as tracked)
//! OUT/model.ply                      the 3DGS model (object frame)
//! OUT/model_mesh.ply                the model's outer surface (gsgtrack_splat::surface), its largest part, vertex colours
//! OUT/points.ply                     fused keyframe depths (confidence > 2), 5 mm voxels
//! OUT/trajectory_obj_from_cam.tum    TUM trajectory (timestamps from the frame names, Sequence::timestamps)
//! OUT/transforms.json                the keyframes as a nerfstudio dataset (write_transforms_json)
//! OUT/results_bop.csv                BOP results (image ids: the frame names' numbers; scene and object ids from SEQ/bop.json, else 0 and 1)
//! OUT/renders/NAME.png               the model at the ground-truth views, when the sequence has poses
//! OUT/masks/NAME.png                 the propagated object masks (MaskSource::Propagate)
//! OUT/run.json                       RunReport: configuration, timings, per-frame results
//! OUT/checkpoint.bin                while a run is unfinished (see crate::checkpoint)
//! ```

use std::path::Path;

use gsgtrack_eval::io::image::write_rgb8;
use gsgtrack_eval::io::text::write_atomic;
use gsgtrack_eval::io::{BopResult, Sequence, write_bop_csv, write_tum};
use gsgtrack_eval::metrics::voxel_downsample;
use gsgtrack_lie::{LieGroup, SE3};
use gsgtrack_splat::{Camera, Renderer};
use gsgtrack_track::{FrameResult, Reconstruction, Tracker, TrackerConfig};
use serde::{Deserialize, Serialize};

use crate::error::Result;

/// The name of the run report in an output folder.
pub const RUN_JSON: &str = "run.json";

/// `run.json`'s record of the final refinement.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FinalRefinement {
    /// Iterations run.
    pub iterations: usize,
    /// Keyframes it rendered in turn.
    pub keyframes: usize,
    /// The mean loss of its last epoch.
    pub loss: f64,
    /// Its wall time, seconds (part of `seconds`).
    pub seconds: f64,
}

/// `run.json`: what a run was and how it went (keys in alphabetical order,
/// as earlier versions wrote them).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct RunReport {
    /// The configuration it ran with.
    pub config: TrackerConfig,
    /// Structure-graph edges the pruners dropped.
    pub edges_pruned: usize,
    /// Frames per second of this segment (tracking and the final
    /// refinement).
    pub fps: f64,
    /// Frames tracked in all.
    pub frames: usize,
    /// Gaussians in the final model.
    pub gaussians: usize,
    /// Keyframes.
    pub keyframes: usize,
    /// Frames without a mask.
    pub lost: usize,
    /// The final refinement over every keyframe
    /// (`mapping.final_iterations`), when it ran.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub final_refinement: Option<FinalRefinement>,
    /// The object diameter the tracker estimated, metres.
    pub object_diameter_m: f64,
    /// The process's peak resident memory, MiB (Linux).
    pub peak_rss_mib: Option<f64>,
    /// With propagated masks: their mean IoU against the sequence's own
    /// `masks/` where it has them (`None` otherwise).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub propagated_mask_iou: Option<f64>,
    /// Every frame's result.
    pub per_frame: Vec<FrameResult>,
    /// Pruner precision and recall against the failures the simulated
    /// prior injected (per pruner, then the chain; see
    /// [`gsgtrack_prune::score_pruners`]); empty for a real prior.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub pruner_scores: Vec<gsgtrack_prune::PrunerScore>,
    /// The pair prior (`simulated`, `file:DIR` or `worker:COMMAND`).
    pub prior: String,
    /// Frames recovered by relocalisation.
    pub relocalisations: usize,
    /// The rasterizer used.
    pub renderer: String,
    /// The frame this segment started at (0, or where `--resume` went on).
    pub resumed_at: usize,
    /// Wall time of this segment's tracking, seconds.
    pub seconds: f64,
    /// The sequence folder, as given.
    pub sequence: String,
}

impl RunReport {
    /// Writes it (pretty JSON, atomically).
    pub fn write(&self, path: &Path) -> Result<()> {
        Ok(write_atomic(
            path,
            &format!("{}\n", serde_json::to_string_pretty(self)?),
        )?)
    }

    /// Reads one.
    pub fn read(path: &Path) -> Result<Self> {
        use crate::error::Context;
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("cannot read {}", path.display()))?;
        serde_json::from_str(&text).with_context(|| format!("{} is not a run.json", path.display()))
    }
}

/// Renders the final model at every frame's estimated pose (the views
/// the paper's PSNR/SSIM compare with the input) into `OUT/renders`.
pub fn render_estimated_views<R: Renderer>(
    tracker: &mut Tracker<R>,
    seq: &Sequence,
    out: &Path,
) -> Result<()> {
    std::fs::create_dir_all(out.join("renders"))?;
    let poses: Vec<(usize, SE3<f64>)> = tracker
        .results()
        .iter()
        .map(|r| (r.frame, r.cam_from_obj))
        .collect();
    for (i, pose) in poses {
        let Some(name) = seq.frames.get(i) else {
            continue;
        };
        let cam = Camera::new(seq.intrinsics, seq.width, seq.height, pose.cast())?;
        let img = tracker.render(&cam)?;
        write_rgb8(
            &out.join("renders").join(format!("{name}.png")),
            seq.width,
            seq.height,
            &img.rgb,
        )?;
    }
    Ok(())
}

/// Writes `OUT/transforms.json`, the keyframes as a nerfstudio / instant-ngp
/// dataset (`camera_model` `OPENCV` without distortion, `fl_x`, `fl_y`,
/// `cx`, `cy` with pixel centres at +0.5 as COLMAP and nerfstudio take
/// them, `w`, `h`; per keyframe `file_path` (the frame's absolute path),
/// `mask_path` (the object mask used: the propagated `OUT/masks/` one or
/// the sequence's, when it exists) and `transform_matrix`: camera-to-object
/// in OpenGL axes (x right, y up, z back), i.e. `cam_from_obj^-1 *
/// diag(1, -1, -1, 1)`). The object frame is the world: any NeRF or 3DGS
/// trainer can refit the object from the tracked keyframes.
pub fn write_transforms_json(
    keyframes: &[(usize, SE3<f64>)],
    seq: &Sequence,
    out: &Path,
) -> Result<()> {
    let k = &seq.intrinsics;
    let abs = |p: &Path| {
        std::fs::canonicalize(p)
            .unwrap_or_else(|_| p.to_path_buf())
            .display()
            .to_string()
    };
    let frames: Vec<serde_json::Value> = keyframes
        .iter()
        .filter_map(|(i, pose)| {
            let name = seq.frames.get(*i)?;
            let m = pose.inverse().to_matrix4();
            // OpenCV camera axes to OpenGL's: flip y and z.
            let rows: Vec<Vec<f64>> = (0..4)
                .map(|r| {
                    (0..4)
                        .map(|c| {
                            if (c == 1 || c == 2) && r < 3 {
                                -m[(r, c)]
                            } else {
                                m[(r, c)]
                            }
                        })
                        .collect()
                })
                .collect();
            let mut f = serde_json::json!({
                "file_path": abs(&seq.rgb_files[*i]),
                "transform_matrix": rows,
                "frame": name,
            });
            let mask = [out.join("masks"), seq.dir.join("masks")]
                .into_iter()
                .map(|d| d.join(format!("{name}.png")))
                .find(|p| p.is_file());
            if let Some(m) = mask {
                f["mask_path"] = serde_json::Value::String(abs(&m));
            }
            Some(f)
        })
        .collect();
    let doc = serde_json::json!({
        "camera_model": "OPENCV",
        "fl_x": f64::from(k.fx),
        "fl_y": f64::from(k.fy),
        "cx": f64::from(k.cx),
        "cy": f64::from(k.cy),
        "w": seq.width,
        "h": seq.height,
        "k1": 0.0, "k2": 0.0, "p1": 0.0, "p2": 0.0,
        "frames": frames,
    });
    let text = serde_json::to_string_pretty(&doc)?;
    write_atomic(&out.join("transforms.json"), &text)?;
    Ok(())
}

/// Writes the model, the fused point cloud (5 mm voxels), the TUM
/// trajectory (timestamps from `seq`'s frame names) and the BOP results
/// (image ids from them too) of a finished run.
pub fn write_reconstruction(rec: &Reconstruction, seq: &Sequence, out: &Path) -> Result<()> {
    let (times, _) = seq.timestamps();
    let ids = seq.image_ids();
    gsgtrack_splat::ply::write(&rec.model, out.join("model.ply"))?;
    // The outer surface of the model's density (voxels of 1/100 of its
    // diameter, at most 112 a side: about 7 MB), its largest part
    // (floaters' blobs dropped).
    let voxel = (rec.diameter / 100.0).max(1e-4) as f32;
    let surface =
        gsgtrack_splat::surface::extract_surface(&rec.model, voxel, 0.5, 112).largest_component();
    gsgtrack_splat::ply::write_mesh(
        out.join("model_mesh.ply"),
        &surface.positions,
        &surface.colors,
        &surface.triangles,
    )?;
    let fused = voxel_downsample(&rec.fused_points, 0.005);
    let fused_f32: Vec<[f32; 3]> = fused
        .iter()
        .map(|p| [p[0] as f32, p[1] as f32, p[2] as f32])
        .collect();
    gsgtrack_splat::ply::write_points(out.join("points.ply"), &fused_f32, None)?;
    let tum: Vec<(f64, SE3<f64>)> = rec
        .results
        .iter()
        .map(|r| {
            let t = times.get(r.frame).copied().unwrap_or(r.frame as f64);
            (t, r.cam_from_obj.inverse())
        })
        .collect();
    write_tum(&out.join("trajectory_obj_from_cam.tum"), &tum)?;
    // The poses the final refinement moved (`mapping.final_refine_poses`)
    // replace the ones written online.
    for r in rec
        .results
        .iter()
        .filter(|r| r.online_cam_from_obj.is_some())
    {
        if let Some(name) = seq.frames.get(r.frame) {
            gsgtrack_eval::io::write_pose(
                &out.join("poses").join(format!("{name}.txt")),
                &r.cam_from_obj,
            )?;
        }
    }
    // A converted BOP scene names its scene and object (convert.rs);
    // otherwise scene 0, object 1.
    let bop_ids = crate::convert::BopIds::read(&seq.dir)?;
    let (scene_id, obj_id) = bop_ids.map_or((0, 1), |b| (b.scene_id, b.obj_id));
    let bop: Vec<BopResult> = rec
        .results
        .iter()
        .map(|r| BopResult {
            scene_id,
            im_id: ids.get(r.frame).copied().unwrap_or(r.frame as u32),
            obj_id,
            score: r.iou,
            cam_from_obj: r.cam_from_obj,
            time: r.seconds.total,
        })
        .collect();
    write_bop_csv(&out.join("results_bop.csv"), &bop)?;
    Ok(())
}
