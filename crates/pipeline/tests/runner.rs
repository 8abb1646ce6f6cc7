//! The sequence runner as a library: every output written and read back
//! through its typed form, a run stopped early and resumed gives the same
//! bytes as an uninterrupted one, frames named as ffmpeg names them give
//! the same poses in the right order, and checkpoints round-trip bit for bit and
//! refuse what they are not (other formats, truncation, other inputs).

#![allow(clippy::unwrap_used)] // test code: a panic is the failure report

use std::path::{Path, PathBuf};

use gsgtrack_eval::report::model_from_mesh;
use gsgtrack_eval::synth::{Preset, SynthParams};
use gsgtrack_pipeline::checkpoint::{
    CHECKPOINT_FILE, CHECKPOINT_FORMAT, CHECKPOINT_MAGIC, Checkpoint, resumable,
};
use gsgtrack_pipeline::flow::{asset, standing_still, synthesise, track_and_evaluate};
use gsgtrack_pipeline::outputs::{RUN_JSON, RunReport};
use gsgtrack_pipeline::{PriorChoice, RunOptions, track_sequence};
use gsgtrack_track::TrackerConfig;

fn tmpdir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("gsgtrack-pipeline-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Short schedules at a small working size; the CPU backend, whose reruns
/// are byte-identical.
fn config() -> TrackerConfig {
    TrackerConfig::default()
        .with_overrides(&[
            "checkpoint_every=4",
            "renderer=cpu",
            "crop.size=[48, 48]",
            "init.gaussians=600",
            "init.iterations=40",
            "tracking.iterations=10",
            "mapping.iterations=12",
            "mapping.insert_gaussians=150",
        ])
        .unwrap()
}

fn sequence(dir: &Path, frames: usize) -> (PathBuf, gsgtrack_eval::synth::mesh::Mesh) {
    let seq = dir.join("seq");
    let params = SynthParams {
        width: 200,
        height: 150,
        focal: 192.0,
        ..SynthParams::new(Preset::Ho3d, frames, 5)
    };
    let mesh = synthesise(&asset("006_mustard_bottle_textured.gltf"), params, &seq).unwrap();
    (seq, mesh)
}

fn files(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut out = Vec::new();
    for sub in ["poses", "renders"] {
        let mut names: Vec<_> = std::fs::read_dir(dir.join(sub))
            .unwrap()
            .map(|e| e.unwrap().path())
            .collect();
        names.sort();
        for p in names {
            let name = p.strip_prefix(dir).unwrap().display().to_string();
            out.push((name, std::fs::read(&p).unwrap()));
        }
    }
    // Not results_bop.csv or run.json: they hold timings.
    for f in ["model.ply", "points.ply", "trajectory_obj_from_cam.tum"] {
        out.push((f.to_string(), std::fs::read(dir.join(f)).unwrap()));
    }
    out
}

#[test]
fn a_stopped_and_resumed_run_writes_what_an_uninterrupted_one_does() {
    let dir = tmpdir("resume");
    let (seq, mesh) = sequence(&dir, 10);
    let cfg = config();
    let full = dir.join("full");
    let model = model_from_mesh(&mesh, 5_000);
    let x = track_and_evaluate(&cfg, &seq, &full, &RunOptions::default(), &model).unwrap();
    assert_eq!(x.run.frames, 10);
    assert!(
        !full.join(CHECKPOINT_FILE).exists(),
        "a finished run keeps no checkpoint"
    );
    let report = RunReport::read(&full.join(RUN_JSON)).unwrap();
    assert_eq!(report.frames, 10);
    assert_eq!(report.per_frame.len(), 10);
    assert_eq!(report.resumed_at, 0);
    assert_eq!(report.prior, "simulated");
    assert_eq!(report.config, cfg);
    assert_eq!(report.keyframes, x.run.keyframes);
    assert_eq!(
        report.keyframes,
        report.per_frame.iter().filter(|r| r.keyframe).count()
    );
    // The final refinement ran over the stored keyframes and is recorded.
    let f = report.final_refinement.as_ref().unwrap();
    assert_eq!(f.iterations, cfg.mapping.final_iterations);
    assert!(f.keyframes >= 2 && f.keyframes <= report.keyframes, "{f:?}");
    assert!(
        f.loss.is_finite() && f.loss > 0.0 && f.seconds <= report.seconds,
        "{f:?}"
    );
    // Every judged edge carries what the simulated prior injected, and the
    // report's pruner scores are those of its own records.
    let records: Vec<_> = report
        .per_frame
        .iter()
        .flat_map(|r| r.pruning.iter().cloned())
        .collect();
    assert!(!records.is_empty(), "no edge was judged");
    assert!(records.iter().all(|r| r.injected.is_some()));
    assert_eq!(
        report.pruner_scores,
        gsgtrack_prune::score_pruners(&records)
    );
    let chain = report.pruner_scores.last().unwrap();
    assert_eq!(
        (chain.pruner.as_str(), chain.judged),
        ("chain", records.len())
    );
    // model_mesh.ply: the model's surface, readable as a mesh, about the
    // object's size (the bottle: 0.22 m across).
    let mesh_out = gsgtrack_eval::synth::mesh::Mesh::read(&full.join("model_mesh.ply")).unwrap();
    assert!(
        mesh_out.triangles.len() > 100,
        "{} triangles",
        mesh_out.triangles.len()
    );
    let d = mesh_out.diameter();
    assert!(d > 0.1 && d < 0.5, "mesh diameter {d}");
    // transforms.json: every keyframe, rigid camera-to-object matrices in
    // OpenGL axes (the camera looks down -z: the object lies at negative
    // z in every keyframe's camera), the sequence's intrinsics and files.
    let t: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(full.join("transforms.json")).unwrap())
            .unwrap();
    let frames = t["frames"].as_array().unwrap();
    assert_eq!(frames.len(), report.keyframes);
    let k = gsgtrack_eval::io::text::read_cam_k(&seq.join("cam_K.txt")).unwrap();
    assert_eq!(t["fl_x"].as_f64().unwrap(), f64::from(k.fx));
    for f in frames {
        let m: Vec<Vec<f64>> = serde_json::from_value(f["transform_matrix"].clone()).unwrap();
        let r = nalgebra::Matrix3::from_fn(|i, j| m[i][j]);
        assert!((r.transpose() * r - nalgebra::Matrix3::identity()).amax() < 1e-9);
        assert!((r.determinant() - 1.0).abs() < 1e-9);
        assert_eq!(m[3], vec![0.0, 0.0, 0.0, 1.0]);
        let origin = r.transpose() * -nalgebra::Vector3::new(m[0][3], m[1][3], m[2][3]);
        assert!(origin.z < -0.1, "object at {origin} in the camera");
        assert!(Path::new(f["file_path"].as_str().unwrap()).is_file());
        assert!(Path::new(f["mask_path"].as_str().unwrap()).is_file());
    }
    // The tracker against the do-nothing peer, on a 10-frame sequence:
    // both evaluated the same way; holding the first pose still loses.
    let still = standing_still(&seq, &dir.join("still"), &model).unwrap();
    assert!(
        x.eval.summary.mean_rotation_error_deg < still.summary.mean_rotation_error_deg,
        "tracked {} deg, still {} deg",
        x.eval.summary.mean_rotation_error_deg,
        still.summary.mean_rotation_error_deg
    );

    // Stopped after 6 frames: a checkpoint stays; resumed: the same bytes.
    let split = dir.join("split");
    let first = RunOptions {
        limit: Some(6),
        ..RunOptions::default()
    };
    assert_eq!(
        track_sequence(&cfg, &seq, &split, &first).unwrap().frames,
        6
    );
    let ck = split.join(CHECKPOINT_FILE);
    assert!(ck.is_file());
    let c = Checkpoint::read(&ck).unwrap();
    assert_eq!(c.state.results.len(), 6);
    assert!(c.matches(&cfg, &seq, &PriorChoice::Simulated));
    assert!(resumable(&cfg, &seq, &split, &PriorChoice::Simulated));
    let other = cfg.with_overrides(&["tracking.iterations=11"]).unwrap();
    assert!(!resumable(&other, &seq, &split, &PriorChoice::Simulated));
    assert!(!resumable(
        &cfg,
        &seq,
        &split,
        &PriorChoice::File("pairs".into())
    ));
    let cpu_or_gpu = cfg.with_overrides(&["renderer=auto"]).unwrap();
    assert!(resumable(
        &cpu_or_gpu,
        &seq,
        &split,
        &PriorChoice::Simulated
    ));
    let rest = RunOptions {
        resume: true,
        ..RunOptions::default()
    };
    assert_eq!(
        track_sequence(&cfg, &seq, &split, &rest).unwrap().frames,
        10
    );
    assert!(!ck.exists());
    assert_eq!(
        RunReport::read(&split.join(RUN_JSON)).unwrap().resumed_at,
        6
    );
    let (a, b) = (files(&full), files(&split));
    assert_eq!(a.len(), b.len());
    for ((na, ba), (nb, bb)) in a.iter().zip(&b) {
        assert_eq!(na, nb);
        assert!(ba == bb, "{na} differs after resuming");
    }
    // The same frames named as ffmpeg writes them (1.png ... 10.png, where
    // text order would put 10 before 2): the same poses under the new
    // names, the names' numbers as TUM timestamps and BOP image ids.
    let renamed = dir.join("renamed");
    for sub in ["rgb", "masks", "masks_occluder", "depth", "annotated_poses"] {
        std::fs::create_dir_all(renamed.join(sub)).unwrap();
        for e in std::fs::read_dir(seq.join(sub)).unwrap() {
            let p = e.unwrap().path();
            let n: usize = p.file_stem().unwrap().to_str().unwrap().parse().unwrap();
            let ext = p.extension().unwrap().to_str().unwrap();
            std::fs::copy(&p, renamed.join(sub).join(format!("{}.{ext}", n + 1))).unwrap();
        }
    }
    std::fs::copy(seq.join("cam_K.txt"), renamed.join("cam_K.txt")).unwrap();
    let out_r = dir.join("out-renamed");
    track_sequence(&cfg, &renamed, &out_r, &RunOptions::default()).unwrap();
    for i in 0..10 {
        let ours = std::fs::read(out_r.join(format!("poses/{}.txt", i + 1))).unwrap();
        let theirs = std::fs::read(full.join(format!("poses/{i:06}.txt"))).unwrap();
        assert!(ours == theirs, "frame {} differs under its new name", i + 1);
    }
    let tum = std::fs::read_to_string(out_r.join("trajectory_obj_from_cam.tum")).unwrap();
    let times: Vec<&str> = tum
        .lines()
        .filter(|l| !l.starts_with('#'))
        .map(|l| l.split(' ').next().unwrap())
        .collect();
    assert_eq!(times, ["1", "2", "3", "4", "5", "6", "7", "8", "9", "10"]);
    let bop = std::fs::read_to_string(out_r.join("results_bop.csv")).unwrap();
    let ids: Vec<&str> = bop
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(1).unwrap())
        .collect();
    assert_eq!(ids, ["1", "2", "3", "4", "5", "6", "7", "8", "9", "10"]);

    // A mismatched checkpoint is refused by name, not silently restarted.
    track_sequence(&cfg, &seq, &split, &first).unwrap();
    let e = track_sequence(&other, &seq, &split, &rest)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("another configuration") && e.contains(CHECKPOINT_FILE),
        "{e}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn checkpoints_round_trip_and_refuse_other_bytes() {
    let dir = tmpdir("ckpt");
    let (seq, _) = sequence(&dir, 5);
    let cfg = config();
    let out = dir.join("out");
    let opts = RunOptions {
        limit: Some(4),
        ..RunOptions::default()
    };
    track_sequence(&cfg, &seq, &out, &opts).unwrap();
    let path = out.join(CHECKPOINT_FILE);
    let bytes = std::fs::read(&path).unwrap();
    assert_eq!(&bytes[..8], CHECKPOINT_MAGIC);
    let c = Checkpoint::from_bytes(&bytes, "ck").unwrap();
    // Bit for bit: encoding the decoded checkpoint gives the same bytes.
    assert_eq!(c.to_bytes().unwrap(), bytes);
    assert_eq!(c.config, cfg);
    assert_eq!(c.sequence, seq.display().to_string());
    assert_eq!(c.state.results.len(), 4);
    assert_eq!(c.state.tags.len(), c.state.model.len());
    let err = |b: &[u8]| Checkpoint::from_bytes(b, "ck").unwrap_err().to_string();
    let e = err(b"{\"format\": 1, \"config\": {}}");
    assert!(e.contains("not a gsgtrack checkpoint"), "{e}");
    // The version this build writes, then a newer one it refuses by name.
    assert_eq!(bytes[8..12], CHECKPOINT_FORMAT.to_le_bytes());
    let newer = CHECKPOINT_FORMAT + 1;
    let mut other = bytes.clone();
    other[8..12].copy_from_slice(&newer.to_le_bytes());
    let e = err(&other);
    assert!(
        e.contains(&format!("format {newer}"))
            && e.contains(&format!("reads format {CHECKPOINT_FORMAT}")),
        "{e}"
    );
    let e = err(&bytes[..bytes.len() / 2]);
    assert!(e.contains("truncated or corrupt"), "{e}");
    let e = err(&bytes[..5]);
    assert!(e.contains("not a gsgtrack checkpoint"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_sequences_are_refused_before_anything_is_written() {
    let dir = tmpdir("bad");
    let cfg = config();
    let out = dir.join("out");
    let e = track_sequence(&cfg, &dir.join("nowhere"), &out, &RunOptions::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("nowhere"), "{e}");
    assert!(!out.exists());
    let (seq, _) = sequence(&dir, 3);
    std::fs::remove_file(seq.join("depth/000001.png")).unwrap();
    let e = track_sequence(&cfg, &seq, &out, &RunOptions::default())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("000001.png is missing") && e.contains("--prior file:DIR"),
        "{e}"
    );
    assert!(!out.exists());
    assert!("file:pairs".parse::<PriorChoice>().unwrap() == PriorChoice::File("pairs".into()));
    let e = "dust3r".parse::<PriorChoice>().unwrap_err().to_string();
    assert!(
        e.contains("'simulated', 'file:DIR' or 'worker:COMMAND'"),
        "{e}"
    );
    assert!(
        "worker:python w.py --x".parse::<PriorChoice>().unwrap()
            == PriorChoice::Worker("python w.py --x".into())
    );
    assert!("worker: ".parse::<PriorChoice>().is_err());
    let _ = std::fs::remove_dir_all(&dir);
}

/// Masks propagated from the first one: close to the sequence's own, written
/// to `OUT/masks/`, and a run stopped and resumed propagates the same masks
/// and poses as an uninterrupted one (the background colours travel in the
/// checkpoint); a checkpoint of another mask source is refused.
#[test]
fn propagated_masks_follow_the_object_and_resume_exactly() {
    use gsgtrack_pipeline::MaskSource;
    use gsgtrack_track::masks::PropagationConfig;
    let dir = tmpdir("propagate");
    let (seq, _) = sequence(&dir, 10);
    let cfg = config();
    let masks = MaskSource::Propagate {
        first: Some(seq.join("masks/000000.png")),
        config: PropagationConfig::default(),
    };
    let opts = RunOptions {
        masks: masks.clone(),
        ..RunOptions::default()
    };
    let full = dir.join("full");
    let s = track_sequence(&cfg, &seq, &full, &opts).unwrap();
    let iou = s.propagated_mask_iou.unwrap();
    assert!(iou > 0.8, "propagated masks IoU {iou}");
    let report = RunReport::read(&full.join(RUN_JSON)).unwrap();
    assert_eq!(report.propagated_mask_iou, Some(iou));
    assert_eq!(std::fs::read_dir(full.join("masks")).unwrap().count(), 9);

    let split = dir.join("split");
    let first = RunOptions {
        limit: Some(6),
        ..opts.clone()
    };
    track_sequence(&cfg, &seq, &split, &first).unwrap();
    let c = Checkpoint::read(&split.join(CHECKPOINT_FILE)).unwrap();
    assert_eq!(c.masks, masks.spelling());
    assert!(c.mask_background.is_some());
    let per_frame = RunOptions {
        resume: true,
        ..RunOptions::default()
    };
    let e = track_sequence(&cfg, &seq, &split, &per_frame)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("masks from propagate:") && e.contains("per_frame"),
        "{e}"
    );
    let rest = RunOptions {
        resume: true,
        ..opts
    };
    track_sequence(&cfg, &seq, &split, &rest).unwrap();
    for sub in ["poses", "masks"] {
        let mut names: Vec<_> = std::fs::read_dir(full.join(sub))
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        names.sort();
        for n in names {
            let a = std::fs::read(full.join(sub).join(&n)).unwrap();
            let b = std::fs::read(split.join(sub).join(&n)).unwrap();
            assert!(a == b, "{sub}/{n:?} differs after resuming");
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// `tracking.method = "given"`: the run maps every frame at its pose in
/// `annotated_poses/` and writes those poses back (the mapping's upper
/// bound; the figures of README "Where it departs" were measured so).
#[test]
fn given_poses_are_written_back_as_read() {
    let dir = tmpdir("given");
    let (seq, _) = sequence(&dir, 4);
    let cfg = config()
        .with_overrides(&["tracking.method=\"given\"", "checkpoint_every=0"])
        .unwrap();
    let out = dir.join("out");
    track_sequence(&cfg, &seq, &out, &RunOptions::default()).unwrap();
    for i in 0..4 {
        let name = format!("{i:06}.txt");
        let want =
            gsgtrack_eval::io::text::read_pose(&seq.join("annotated_poses").join(&name)).unwrap();
        let got = gsgtrack_eval::io::text::read_pose(&out.join("poses").join(&name)).unwrap();
        let d = (want.to_matrix4() - got.to_matrix4()).abs().max();
        assert!(d < 1e-9, "frame {i}: {d}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
