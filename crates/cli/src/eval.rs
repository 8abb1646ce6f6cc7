//! `gsgtrack eval`.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use gsgtrack_eval::io::Sequence;
use gsgtrack_eval::report::{
    EvalOptions, GroundTruthModel, Prediction, evaluate, summary_json, write_report,
};

/// Arguments of the subcommand (its help text is on `Command` in main.rs).
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Prediction folder (what `gsgtrack run` writes).
    #[arg(long)]
    pred: PathBuf,
    /// Ground-truth sequence folder (rgb/, masks/, cam_K.txt,
    /// annotated_poses/).
    #[arg(long)]
    gt: PathBuf,
    /// Object mesh for ADD/ADD-S and Chamfer: .gltf, .glb, .obj (with its
    /// MTL) or .ply; without it, the sequence's model_points.txt.
    #[arg(long)]
    model: Option<PathBuf>,
    /// Factor on the mesh's coordinates to make them metres: 0.001 for a
    /// model in millimetres (BOP's and YCB-Video's PLY models).
    #[arg(long, default_value_t = 1.0, requires = "model")]
    model_scale: f32,
    /// Report folder (created).
    #[arg(long)]
    out: PathBuf,
    /// Print the summary as one JSON object on stdout.
    #[arg(long)]
    json: bool,
    /// Do not align the estimate by the first frame.
    #[arg(long)]
    no_align: bool,
    /// Upper threshold of the ADD/ADD-S AUCs, metres.
    #[arg(long, default_value_t = 0.3)]
    auc_max: f64,
    /// Frame distance of the RPE pairs.
    #[arg(long, default_value_t = 1)]
    rpe_delta: usize,
    /// Voxel edge of the Chamfer downsampling, metres (0: none).
    #[arg(long, default_value_t = 0.005)]
    chamfer_voxel: f64,
    /// PSNR/SSIM over the whole image instead of inside the mask.
    #[arg(long)]
    unmasked: bool,
}

pub fn run(a: Args) -> Result<()> {
    if !(a.auc_max > 0.0) || a.rpe_delta == 0 || !(a.chamfer_voxel >= 0.0) {
        bail!("--auc-max must be positive, --rpe-delta at least 1, --chamfer-voxel not negative");
    }
    let gt = Sequence::open(&a.gt)?;
    let model = match &a.model {
        Some(m) => GroundTruthModel::from_mesh_file(m, a.model_scale, 50_000)?,
        None => GroundTruthModel::for_sequence(&a.gt, None, 50_000)?,
    };
    let pred = Prediction::open(&a.pred, &gt.frames)?;
    let opts = EvalOptions {
        align_first_frame: !a.no_align,
        auc_max_m: a.auc_max,
        rpe_delta: a.rpe_delta,
        chamfer_voxel_m: a.chamfer_voxel,
        masked_image_metrics: !a.unmasked,
        ..EvalOptions::default()
    };
    let e = evaluate(&gt, &pred, &model, &opts)?;
    let title =
        a.gt.file_name()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| a.gt.display().to_string());
    write_report(&a.out, &title, &e)
        .with_context(|| format!("cannot write the report to {}", a.out.display()))?;
    if a.json {
        println!("{}", summary_json(&e));
    } else {
        println!("{}", e.summary.text());
    }
    eprintln!("report: {}", a.out.join("index.html").display());
    Ok(())
}
