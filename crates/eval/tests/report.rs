//! The evaluation of a prediction folder and its report: figures of
//! predictions whose errors are known in closed form, the first-frame
//! alignment, missing frames, renders, the reconstruction, and the report's
//! files.

#![allow(clippy::unwrap_used)] // test code: a panic is the failure report

use std::path::{Path, PathBuf};

use gsgtrack_eval::io::image::{read_png, write_rgb8};
use gsgtrack_eval::io::{Sequence, write_pose};
use gsgtrack_eval::metrics;
use gsgtrack_eval::report::{
    EvalOptions, Prediction, evaluate, model_from_mesh, summary_json, write_report,
};
use gsgtrack_eval::synth::mesh::Mesh;
use gsgtrack_eval::synth::{Preset, SynthParams, Synthesizer};
use gsgtrack_lie::{Action, LieGroup, SE3};
use nalgebra::{Vector3, Vector6};

fn tmp(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("gsg-report-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn mesh() -> Mesh {
    Mesh::read(
        &Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../assets/ycb/010_potted_meat_can_textured.gltf"),
    )
    .unwrap()
}

/// A small ho3d sequence written to `dir/gt`.
fn sequence(dir: &Path, mesh: &Mesh, frames: usize) -> Sequence {
    let mut p = SynthParams::new(Preset::Ho3d, frames, 3);
    p.width = 160;
    p.height = 120;
    p.focal = 614.0 / 4.0;
    Synthesizer::new(mesh, p)
        .unwrap()
        .write(&dir.join("gt"), "010", |_, _| {})
        .unwrap();
    Sequence::open(dir.join("gt")).unwrap()
}

/// The estimate's object frame differs from the ground truth's by `x`
/// (est_obj = gt_obj x), as a tracker whose object frame is its first
/// camera frame: est_i = gt_i x, then the camera-frame offset `d_i`.
fn offset_frame() -> SE3<f64> {
    SE3::exp(&Vector6::new(0.02, -0.01, 0.5, 0.3, -0.2, 0.4))
}

fn write_prediction(
    dir: &Path,
    gt: &Sequence,
    offsets: &[Vector3<f64>],
    skip: &[usize],
) -> PathBuf {
    let pred = dir.join("pred");
    std::fs::create_dir_all(pred.join("poses")).unwrap();
    for (i, g) in gt.poses().unwrap().iter().enumerate() {
        if skip.contains(&i) {
            continue;
        }
        let shift = SE3::from_translation(offsets[i]);
        write_pose(
            &pred.join("poses").join(format!("{}.txt", gt.frames[i])),
            &(shift * *g * offset_frame()),
        )
        .unwrap();
    }
    pred
}

#[test]
fn known_errors_give_known_figures() {
    let dir = tmp("known");
    let m = mesh();
    let gt = sequence(&dir, &m, 8);
    // Frame 0 exact (it anchors the alignment); then growing offsets.
    let offsets: Vec<Vector3<f64>> = (0..8)
        .map(|i| Vector3::new(0.004 * i as f64, -0.002 * i as f64, 0.01 * (i % 3) as f64))
        .collect();
    let pred = Prediction::open(write_prediction(&dir, &gt, &offsets, &[]), &gt.frames).unwrap();
    let model = model_from_mesh(&m, 5000);
    let e = evaluate(&gt, &pred, &model, &EvalOptions::default()).unwrap();

    // A camera-frame translation moves every point by d: ADD = |d|, and the
    // camera position in the object frame moves by |d| as well; the object
    // centre moves by d, split about the true ray through it.
    let centre = model.points.iter().sum::<Vector3<f64>>() / model.points.len() as f64;
    let truth = gt.poses().unwrap();
    let (mut sum_along, mut sum_across) = (0.0, 0.0);
    for ((f, d), g) in e.per_frame.iter().zip(&offsets).zip(&truth) {
        let ray = g.act(&centre).normalize();
        let (along, across) = (d.dot(&ray), (d - ray * d.dot(&ray)).norm());
        assert!(
            (f.depth_error_m.unwrap() - along).abs() < 1e-9,
            "{f:?} vs {along}"
        );
        assert!(
            (f.lateral_error_m.unwrap() - across).abs() < 1e-9,
            "{f:?} vs {across}"
        );
        sum_along += along;
        sum_across += across;
        assert!(
            (f.add_m.unwrap() - d.norm()).abs() < 1e-9,
            "{f:?} vs {}",
            d.norm()
        );
        assert!(f.adds_m.unwrap() <= f.add_m.unwrap() + 1e-12);
        assert!(f.rotation_error_deg.unwrap() < 1e-6);
        assert!((f.translation_error_m.unwrap() - d.norm()).abs() < 1e-9);
    }
    let add: Vec<f64> = offsets.iter().map(|d| d.norm()).collect();
    let s = &e.summary;
    assert_eq!((s.frames, s.tracked_frames), (8, 8));
    // The AUCs of the per-frame errors (the trapezoid rule counts e <= x, so
    // it is compared on the exact per-frame values, not the closed form).
    let per_frame: Vec<f64> = e.per_frame.iter().map(|f| f.add_m.unwrap()).collect();
    assert!((s.add_auc - metrics::auc_vocap(&add, 0.3)).abs() < 1e-6);
    assert!((s.add_auc_trapezoid - metrics::auc_trapezoid(&per_frame, 0.3, 0.001)).abs() < 1e-9);
    let rms = (add.iter().map(|a| a * a).sum::<f64>() / 8.0).sqrt();
    assert!(
        (s.ape_cm - 100.0 * rms).abs() < 1e-7,
        "APE {} vs {}",
        s.ape_cm,
        100.0 * rms
    );
    assert!(s.ape_se3_cm <= s.ape_cm + 1e-9 && s.ape_sim3_cm.unwrap() <= s.ape_se3_cm + 1e-9);
    // RPE of consecutive frames: with est_i = S_i G_i (S_i the offset),
    // the relative-motion error of obj_from_cam is M^-1 S_i M S_j^-1 for
    // M = G_i G_j^-1, whose translation is R_M^T d_i - d_j.
    let g = gt.poses().unwrap();
    let rpe = ((0..7)
        .map(|i| {
            let r = (g[i] * g[i + 1].inverse()).rotation().to_matrix();
            (r.transpose() * offsets[i] - offsets[i + 1]).norm_squared()
        })
        .sum::<f64>()
        / 7.0)
        .sqrt();
    assert!(
        (s.rpe_cm.unwrap() - 100.0 * rpe).abs() < 1e-7,
        "RPE {:?} vs {}",
        s.rpe_cm,
        100.0 * rpe
    );
    assert!((s.mean_add_cm - 100.0 * add.iter().sum::<f64>() / 8.0).abs() < 1e-7);
    assert!((s.mean_depth_error_cm.unwrap() - 100.0 * sum_along / 8.0).abs() < 1e-7);
    assert!((s.mean_lateral_error_cm.unwrap() - 100.0 * sum_across / 8.0).abs() < 1e-7);
    assert!(s.mean_abs_depth_error_cm.unwrap() >= s.mean_depth_error_cm.unwrap().abs() - 1e-9);
    assert_eq!((s.psnr, s.ssim, s.chamfer_cm), (None, None, None));

    // Without the first-frame alignment the object-frame offset counts.
    let raw = evaluate(
        &gt,
        &pred,
        &model,
        &EvalOptions {
            align_first_frame: false,
            ..Default::default()
        },
    )
    .unwrap();
    assert!(
        raw.summary.add_auc < s.add_auc - 10.0,
        "{} vs {}",
        raw.summary.add_auc,
        s.add_auc
    );
    assert!(raw.per_frame[0].rotation_error_deg.unwrap() > 20.0);
}

#[test]
fn missing_frames_count_as_failures() {
    let dir = tmp("missing");
    let m = mesh();
    let gt = sequence(&dir, &m, 6);
    let zero = vec![Vector3::zeros(); 6];
    let model = model_from_mesh(&m, 1000);
    let pred = Prediction::open(write_prediction(&dir, &gt, &zero, &[2, 3]), &gt.frames).unwrap();
    let e = evaluate(&gt, &pred, &model, &EvalOptions::default()).unwrap();
    assert_eq!(e.summary.tracked_frames, 4);
    assert_eq!(e.per_frame[2].add_m, None);
    // Perfect on 4 of 6 frames: recall 2/3 at every threshold.
    assert!(
        (e.summary.add_auc - 100.0 * 4.0 / 6.0).abs() < 1e-9,
        "{}",
        e.summary.add_auc
    );
    assert!(e.summary.ape_cm < 1e-7);
    // RPE pairs need both frames: (0,1) and (4,5) only, both exact.
    assert!(e.summary.rpe_cm.unwrap() < 1e-7);
    assert!(e.est_trajectory[3].is_none() && e.est_trajectory[4].is_some());

    // The first frame anchors the alignment: without it, a clear error.
    let pred = Prediction::open(
        write_prediction(&tmp("nofirst"), &gt, &zero, &[0]),
        &gt.frames,
    )
    .unwrap();
    let err = evaluate(&gt, &pred, &model, &EvalOptions::default())
        .unwrap_err()
        .to_string();
    assert!(err.contains("first frame (000000)"), "{err}");
}

#[test]
fn renders_and_reconstruction_are_scored() {
    let dir = tmp("renders");
    let m = mesh();
    let gt = sequence(&dir, &m, 3);
    let zero = vec![Vector3::zeros(); 3];
    let pred_dir = write_prediction(&dir, &gt, &zero, &[]);
    std::fs::create_dir_all(pred_dir.join("renders")).unwrap();
    // Frame 0: the input itself; frame 1: the input brightened by 0.1 (PSNR
    // 20 dB where nothing clips); frame 2: no render.
    let rgb0 = read_png(&gt.dir.join("rgb/000000.png"))
        .unwrap()
        .to_rgb_f32();
    write_rgb8(
        &pred_dir.join("renders/000000.png"),
        gt.width,
        gt.height,
        &rgb0,
    )
    .unwrap();
    let rgb1: Vec<f32> = gt.rgb(1).unwrap().iter().map(|v| v + 0.1).collect();
    write_rgb8(
        &pred_dir.join("renders/000001.png"),
        gt.width,
        gt.height,
        &rgb1,
    )
    .unwrap();
    // The reconstruction: surface samples in the estimate's object frame.
    let model = model_from_mesh(&m, 20_000);
    let est_from_gt = offset_frame().inverse();
    let cloud: Vec<[f32; 3]> = m
        .sample_surface(20_000, 7)
        .iter()
        .map(|p| {
            let q = est_from_gt.act(&Vector3::new(p[0], p[1], p[2]));
            [q.x as f32, q.y as f32, q.z as f32]
        })
        .collect();
    gsgtrack_splat::ply::write_points(pred_dir.join("points.ply"), &cloud, None).unwrap();

    let pred = Prediction::open(&pred_dir, &gt.frames).unwrap();
    assert!(pred.renders[0].is_some() && pred.renders[2].is_none());
    let e = evaluate(&gt, &pred, &model, &EvalOptions::default()).unwrap();
    assert_eq!(e.per_frame[0].psnr, Some(f64::INFINITY));
    assert!((e.per_frame[0].ssim.unwrap() - 1.0).abs() < 1e-12);
    // Panels of the first, middle and last frame where there is a render:
    // the frame, the render and 3 |render - frame| on the mask, side by side.
    let ids: Vec<&str> = e.panels.iter().map(|p| p.frame.as_str()).collect();
    assert_eq!(ids, ["000000", "000001"]);
    for (k, p) in e.panels.iter().enumerate() {
        let tw = (p.width - 8) / 3;
        assert_eq!(p.width, 3 * tw + 8);
        assert_eq!(p.rgb.len(), 3 * p.width * p.height);
        let px = |t: usize, x: usize, y: usize| {
            let o = 3 * (y * p.width + t * (tw + 4) + x);
            [p.rgb[o], p.rgb[o + 1], p.rgb[o + 2]]
        };
        let (mut on, mut diff_sum) = (0usize, 0.0f64);
        for y in 0..p.height {
            for x in 0..tw {
                let (f, r, d) = (px(0, x, y), px(1, x, y), px(2, x, y));
                for c in 0..3 {
                    let want = if k == 0 {
                        0.0
                    } else {
                        (3.0 * (r[c] - f[c]).abs()).min(1.0)
                    };
                    // Off the mask the difference tile is black.
                    assert!(
                        d[c] == 0.0 || (d[c] - want).abs() < 1e-6,
                        "panel {k} ({x}, {y})"
                    );
                    diff_sum += f64::from(d[c]);
                }
                if k == 0 {
                    assert_eq!(f, r, "frame 0's render is the frame");
                }
                on += usize::from(d.iter().any(|&v| v > 0.0));
            }
        }
        if k == 0 {
            assert_eq!(diff_sum, 0.0);
        } else {
            // The brightened render differs by 0.3 on most mask pixels.
            assert!(on > tw * p.height / 10, "{on} differing pixels");
        }
    }
    let out = dir.join("report");
    write_report(&out, "renders", &e).unwrap();
    let html = std::fs::read_to_string(out.join("index.html")).unwrap();
    for p in &e.panels {
        let img = read_png(&out.join(format!("panel_{}.png", p.frame))).unwrap();
        assert_eq!((img.width, img.height), (p.width, p.height));
        assert!(html.contains(&format!("src=\"panel_{}.png\"", p.frame)));
    }
    let mask = gt.mask(1).unwrap().unwrap();
    let rendered1 = read_png(&pred_dir.join("renders/000001.png"))
        .unwrap()
        .to_rgb_f32();
    let expect = metrics::psnr(&rendered1, &gt.rgb(1).unwrap(), 3, Some(&mask)).unwrap();
    assert!((e.per_frame[1].psnr.unwrap() - expect).abs() < 1e-12);
    assert!(expect > 19.0 && expect < 26.0, "{expect}");
    assert_eq!(e.per_frame[2].psnr, None);
    // Two samplings of one surface, mapped back by the alignment: a
    // Chamfer distance well under the 5 mm voxel; unaligned, centimetres.
    let c = e.summary.chamfer_cm.unwrap();
    assert!(c < 0.25, "aligned Chamfer {c} cm");
    let raw = evaluate(
        &gt,
        &pred,
        &model,
        &EvalOptions {
            align_first_frame: false,
            ..Default::default()
        },
    )
    .unwrap();
    assert!(
        raw.summary.chamfer_cm.unwrap() > 10.0 * c.max(0.05),
        "{:?}",
        raw.summary.chamfer_cm
    );
}

#[test]
fn report_files_are_written_and_decode() {
    let dir = tmp("files");
    let m = mesh();
    let gt = sequence(&dir, &m, 5);
    let offsets: Vec<Vector3<f64>> = (0..5)
        .map(|i| Vector3::new(0.01 * i as f64, 0.0, 0.0))
        .collect();
    let pred = Prediction::open(write_prediction(&dir, &gt, &offsets, &[3]), &gt.frames).unwrap();
    let e = evaluate(
        &gt,
        &pred,
        &model_from_mesh(&m, 1000),
        &EvalOptions::default(),
    )
    .unwrap();
    let out = dir.join("report");
    write_report(&out, "ho3d <test>", &e).unwrap();
    assert!(e.panels.is_empty(), "no model, no renders: no panels");
    for name in ["recall.png", "errors.png", "trajectory.png"] {
        let img = read_png(&out.join(name)).unwrap();
        assert_eq!(
            (img.width, img.height, img.channels),
            (760, 440, 3),
            "{name}"
        );
        // Curves in the estimate's red: some pixels are strongly red.
        let red = img
            .data
            .chunks(3)
            .filter(|p| p[0] > 180 && p[1] < 90 && p[2] < 90)
            .count();
        assert!(red > 100, "{name}: {red} red pixels");
    }
    let html = std::fs::read_to_string(out.join("index.html")).unwrap();
    assert!(html.contains("ho3d &lt;test&gt;") && html.contains("src=\"trajectory.png\""));
    assert!(html.contains(&format!("{:.2}", e.summary.adds_auc)));
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("metrics.json")).unwrap()).unwrap();
    assert_eq!(json["summary"], summary_json(&e));
    assert_eq!(json["summary"]["tracked_frames"], 4);
    assert!(json["summary"]["psnr"].is_null());
    assert_eq!(json["per_frame"].as_array().unwrap().len(), 5);
    assert!(json["per_frame"][3]["add_m"].is_null());
    assert!((json["per_frame"][2]["add_m"].as_f64().unwrap() - 0.02).abs() < 1e-9);
}

#[test]
fn bad_prediction_folders_give_clear_errors() {
    let dir = tmp("bad");
    let m = mesh();
    let gt = sequence(&dir, &m, 2);
    std::fs::create_dir_all(dir.join("empty")).unwrap();
    let err = Prediction::open(dir.join("empty"), &gt.frames)
        .unwrap_err()
        .to_string();
    assert!(err.contains("no poses/") && err.contains("empty"), "{err}");
    let err = Prediction::open(dir.join("absent"), &gt.frames)
        .unwrap_err()
        .to_string();
    assert!(err.contains("does not exist"), "{err}");
    std::fs::create_dir_all(dir.join("p/ob_in_cam")).unwrap();
    std::fs::write(
        dir.join("p/ob_in_cam/000001.txt"),
        "1 0 0 0\n0 1 0 0\n0 0 x 0\n0 0 0 1\n",
    )
    .unwrap();
    let err = Prediction::open(dir.join("p"), &gt.frames)
        .unwrap_err()
        .to_string();
    assert!(err.contains("000001.txt:3"), "{err}");
    // A bare pose folder (annotated_poses/ of a sequence) is a prediction:
    // the ground truth scored against itself.
    let own = Prediction::open(gt.dir.join("annotated_poses"), &gt.frames).unwrap();
    assert_eq!(
        own.poses,
        gt.poses()
            .unwrap()
            .into_iter()
            .map(Some)
            .collect::<Vec<_>>()
    );
    assert!(own.model.is_none() && own.renders.iter().all(Option::is_none));
    // A folder of unrelated text files is not.
    std::fs::write(dir.join("empty/notes.txt"), "x").unwrap();
    let err = Prediction::open(dir.join("empty"), &gt.frames)
        .unwrap_err()
        .to_string();
    assert!(err.contains("no NAME.txt pose file"), "{err}");
}

#[test]
fn floaters_are_the_opaque_gaussians_outside_the_visual_hull() {
    let dir = tmp("floaters");
    let m = mesh();
    let gt = sequence(&dir, &m, 3);
    let zero = vec![Vector3::zeros(); 3];
    let pred_dir = write_prediction(&dir, &gt, &zero, &[]);
    let model = model_from_mesh(&m, 20_000);
    let pred = Prediction::open(&pred_dir, &gt.frames).unwrap();
    let e = evaluate(&gt, &pred, &model, &EvalOptions::default()).unwrap();
    assert_eq!(e.summary.floater_pct, None, "no model.ply, no figure");

    // In the estimate's object frame: 80 opaque Gaussians on the surface,
    // 20 opaque ones 12 cm beside the object's centre (the can is at most
    // 5 cm from it), 10 faint ones there (not counted).
    let est_from_gt = offset_frame().inverse();
    let surface = m.sample_surface(80, 3);
    let centre = surface
        .iter()
        .fold(Vector3::zeros(), |a, p| a + Vector3::new(p[0], p[1], p[2]))
        / surface.len() as f64;
    let mut g = gsgtrack_splat::GaussianModel::new(0).unwrap();
    let mut add = |p: Vector3<f64>, opacity: f32| {
        let q = est_from_gt.act(&p);
        g.push(
            [q.x as f32, q.y as f32, q.z as f32],
            [1.0, 0.0, 0.0, 0.0],
            [0.002; 3],
            opacity,
            [0.5; 3],
        );
    };
    for p in &surface {
        add(Vector3::new(p[0], p[1], p[2]), 0.9);
    }
    for i in 0..30 {
        let side = Vector3::new(0.12, 0.002 * i as f64, 0.0);
        add(centre + side, if i < 20 { 0.9 } else { 0.1 });
    }
    gsgtrack_splat::ply::write(&g, pred_dir.join("model.ply")).unwrap();
    let pred = Prediction::open(&pred_dir, &gt.frames).unwrap();
    let e = evaluate(&gt, &pred, &model, &EvalOptions::default()).unwrap();
    let f = e.summary.floater_pct.unwrap();
    assert!((f - 20.0).abs() < 1e-9, "floaters {f}%");
    // A margin wider than the image counts none.
    let wide = EvalOptions {
        floater_margin_px: 1000,
        ..Default::default()
    };
    let e = evaluate(&gt, &pred, &model, &wide).unwrap();
    assert_eq!(e.summary.floater_pct, Some(0.0));
}
