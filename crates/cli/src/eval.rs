//! `gsgtrack eval`.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use gsgtrack_eval::io::Sequence;
use gsgtrack_eval::report::{
    EvalOptions, GroundTruthModel, Prediction, evaluate, model_from_mesh, summary_json,
    write_report,
};
use gsgtrack_eval::synth::mesh::Mesh;
use gsgtrack_eval::synth::read_model_points;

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
    /// Object mesh (glTF) for ADD/ADD-S and Chamfer; without it, the
    /// sequence's model_points.txt.
    #[arg(long)]
    model: Option<PathBuf>,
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
        Some(m) => model_from_mesh(&Mesh::read_gltf(m)?, 50_000),
        None => {
            let p = a.gt.join("model_points.txt");
            if !p.exists() {
                bail!(
                    "{} has no model_points.txt: give the object mesh with --model",
                    a.gt.display()
                );
            }
            GroundTruthModel {
                points: read_model_points(&p)?,
                surface: Vec::new(),
            }
        }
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
    let s = &e.summary;
    if a.json {
        println!("{}", summary_json(&e));
    } else {
        let opt = |v: Option<f64>| v.map_or("-".to_string(), |x| format!("{x:.3}"));
        println!("frames tracked   {} / {}", s.tracked_frames, s.frames);
        println!(
            "ADD-S AUC        {:.2} %   (VOCap, [0, {} m]; trapezoid {:.2})",
            s.adds_auc, s.auc_max_m, s.adds_auc_trapezoid
        );
        println!(
            "ADD AUC          {:.2} %   (trapezoid {:.2})",
            s.add_auc, s.add_auc_trapezoid
        );
        println!(
            "mean ADD-S / ADD {:.2} / {:.2} cm, rotation {:.2} deg",
            s.mean_adds_cm, s.mean_add_cm, s.mean_rotation_error_deg
        );
        println!(
            "APE              {:.3} cm (SE3-aligned {:.3}, Sim3-aligned {})",
            s.ape_cm,
            s.ape_se3_cm,
            opt(s.ape_sim3_cm)
        );
        println!("RPE              {} cm", opt(s.rpe_cm));
        println!("PSNR / SSIM      {} dB / {}", opt(s.psnr), opt(s.ssim));
        println!("Chamfer          {} cm", opt(s.chamfer_cm));
        println!(
            "floaters         {} % of the opaque Gaussians outside the visual hull",
            opt(s.floater_pct)
        );
    }
    eprintln!("report: {}", a.out.join("index.html").display());
    Ok(())
}
