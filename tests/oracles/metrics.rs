//! Every figure of the metric oracles (scikit-image, evo, scipy, BundleSDF's
//! AUC; `tests/fixtures/metrics/`) reproduced to 1e-6 relative; plus
//! `$GSGTRACK_ORACLE_DIR/metrics/`.

use gsgtrack_eval::metrics::{self, Alignment};
use gsgtrack_lie::SE3;
use gsgtrack_lie::testing::extra_oracle_files;
use nalgebra::{Matrix4, Vector3};
use serde_json::Value;

fn nums(v: &Value) -> Vec<f64> {
    match v {
        Value::Array(a) => a.iter().flat_map(nums).collect(),
        x => vec![x.as_f64().unwrap()],
    }
}

fn poses(v: &Value) -> Vec<SE3<f64>> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|m| SE3::from_matrix4(&Matrix4::from_row_slice(&nums(m))).unwrap())
        .collect()
}

fn close(name: &str, got: f64, want: f64, fails: &mut Vec<String>) {
    let rel = (got - want).abs() / want.abs().max(1e-12);
    if rel > 1e-6 {
        fails.push(format!("{name}: {got} vs {want} (relative {rel:.2e})"));
    }
}

fn check(text: &str, origin: &str) {
    let d: Value = serde_json::from_str(text).unwrap();
    let mut f = Vec::new();
    let (gt, est) = (poses(&d["poses_gt"]), poses(&d["poses_est"]));
    let pts: Vec<Vector3<f64>> = nums(&d["model_points"])
        .chunks(3)
        .map(|c| Vector3::new(c[0], c[1], c[2]))
        .collect();
    let add: Vec<f64> = gt
        .iter()
        .zip(&est)
        .map(|(g, e)| metrics::add(g, e, &pts))
        .collect();
    let adds: Vec<f64> = gt
        .iter()
        .zip(&est)
        .map(|(g, e)| metrics::adds(g, e, &pts))
        .collect();
    for (i, (a, b)) in add.iter().zip(nums(&d["add_per_frame"])).enumerate() {
        close(&format!("add[{i}]"), *a, b, &mut f);
    }
    for (i, (a, b)) in adds.iter().zip(nums(&d["adds_per_frame"])).enumerate() {
        close(&format!("adds[{i}]"), *a, b, &mut f);
    }
    for (key, errs, max) in [
        ("add_auc_0_0.3", &add, 0.3),
        ("adds_auc_0_0.3", &adds, 0.3),
        ("add_auc_0_0.1", &add, 0.1),
        ("adds_auc_0_0.1", &adds, 0.1),
    ] {
        close(
            key,
            metrics::auc_vocap(errs, max),
            d[key].as_f64().unwrap(),
            &mut f,
        );
    }
    close(
        "add_auc_trapz_0_0.3",
        metrics::auc_trapezoid(&add, 0.3, 0.001),
        d["add_auc_trapz_0_0.3"].as_f64().unwrap(),
        &mut f,
    );
    close(
        "adds_auc_trapz_0_0.3",
        metrics::auc_trapezoid(&adds, 0.3, 0.001),
        d["adds_auc_trapz_0_0.3"].as_f64().unwrap(),
        &mut f,
    );
    for (i, v) in d["auc_vectors"].as_array().unwrap().iter().enumerate() {
        let (e, m) = (nums(&v["errors"]), v["max"].as_f64().unwrap());
        let (vo, tr) = (v["vocap"].as_f64().unwrap(), v["trapz"].as_f64().unwrap());
        let got = metrics::auc_vocap(&e, m);
        if vo == 0.0 {
            if got != 0.0 {
                f.push(format!("auc_vectors[{i}] vocap {got} vs 0"));
            }
        } else {
            close(&format!("auc_vectors[{i}] vocap"), got, vo, &mut f);
        }
        let got = metrics::auc_trapezoid(&e, m, 0.001);
        if tr == 0.0 {
            if got != 0.0 {
                f.push(format!("auc_vectors[{i}] trapz {got} vs 0"));
            }
        } else {
            close(&format!("auc_vectors[{i}] trapz"), got, tr, &mut f);
        }
    }
    close(
        "ape",
        metrics::ape_translation_rmse(&gt, &est, Alignment::None).unwrap(),
        d["ape_translation_rmse"].as_f64().unwrap(),
        &mut f,
    );
    close(
        "ape_se3",
        metrics::ape_translation_rmse(&gt, &est, Alignment::Se3).unwrap(),
        d["ape_translation_rmse_se3_aligned"].as_f64().unwrap(),
        &mut f,
    );
    close(
        "rpe",
        metrics::rpe_translation_rmse(&gt, &est, 1).unwrap(),
        d["rpe_translation_rmse_delta1"].as_f64().unwrap(),
        &mut f,
    );
    let (h, w) = (
        d["image_gt"].as_array().unwrap().len(),
        d["image_gt"][0].as_array().unwrap().len(),
    );
    let a: Vec<f32> = nums(&d["image_gt"]).iter().map(|v| *v as f32).collect();
    let b: Vec<f32> = nums(&d["image_est"]).iter().map(|v| *v as f32).collect();
    close(
        "psnr",
        metrics::psnr(&a, &b, 3, None).unwrap(),
        d["psnr"].as_f64().unwrap(),
        &mut f,
    );
    close(
        "ssim",
        metrics::ssim(&a, &b, w, h, 3, None).unwrap(),
        d["ssim"].as_f64().unwrap(),
        &mut f,
    );
    let cloud =
        |k: &str| -> Vec<[f64; 3]> { nums(&d[k]).chunks(3).map(|c| [c[0], c[1], c[2]]).collect() };
    close(
        "chamfer",
        metrics::chamfer(&cloud("cloud_a"), &cloud("cloud_b")),
        d["chamfer"].as_f64().unwrap(),
        &mut f,
    );
    assert!(f.is_empty(), "{origin}:\n{}", f.join("\n"));
}

#[test]
fn fixtures_match_the_reference_tools() {
    check(
        include_str!("../fixtures/metrics/metrics_seed1.json"),
        "metrics_seed1",
    );
    check(
        include_str!("../fixtures/metrics/metrics_seed2.json"),
        "metrics_seed2",
    );
    for p in extra_oracle_files("metrics").unwrap_or_else(|e| panic!("{e}")) {
        check(
            &std::fs::read_to_string(&p).unwrap(),
            &p.display().to_string(),
        );
    }
}

/// The masked object-crop PSNR/SSIM against scikit-image on the same crop
/// (`tests/fixtures/metrics/gen_masked.py`): a disc, a small mask in a
/// corner (the crop grows inwards to the 11-pixel window), a ring with a
/// gap; outside each mask the two images differ at random, which the
/// protocol must not see.
#[test]
fn masked_crop_metrics_match_scikit_image() {
    let d: Value =
        serde_json::from_str(include_str!("../fixtures/metrics/masked_crop.json")).unwrap();
    let mut f = Vec::new();
    for c in d["cases"].as_array().unwrap() {
        let (w, h) = (
            c["width"].as_u64().unwrap() as usize,
            c["height"].as_u64().unwrap() as usize,
        );
        let a: Vec<f32> = nums(&c["a"]).iter().map(|v| *v as f32).collect();
        let b: Vec<f32> = nums(&c["b"]).iter().map(|v| *v as f32).collect();
        let m: Vec<bool> = nums(&c["mask"]).iter().map(|v| *v > 0.5).collect();
        let (p, s) = metrics::masked_crop_psnr_ssim(&a, &b, w, h, &m).unwrap();
        let kind = c["kind"].as_str().unwrap();
        close(
            &format!("{kind} psnr"),
            p,
            c["psnr"].as_f64().unwrap(),
            &mut f,
        );
        close(
            &format!("{kind} ssim"),
            s,
            c["ssim"].as_f64().unwrap(),
            &mut f,
        );
        // Changing the images outside the mask changes nothing.
        let mut b2 = b.clone();
        for (i, _) in m.iter().enumerate().filter(|(_, m)| !**m) {
            b2[3 * i] = 1.0 - b2[3 * i];
        }
        assert_eq!(
            metrics::masked_crop_psnr_ssim(&a, &b2, w, h, &m).unwrap(),
            (p, s)
        );
    }
    assert!(f.is_empty(), "{}", f.join("\n"));
    let err = metrics::masked_crop_psnr_ssim(&[0.0; 300], &[0.0; 300], 10, 10, &[true; 100])
        .unwrap_err()
        .to_string();
    assert!(err.contains("at least 11x11"), "{err}");
    let err = metrics::masked_crop_psnr_ssim(&[0.0; 432], &[0.0; 432], 12, 12, &[false; 144])
        .unwrap_err()
        .to_string();
    assert!(err.contains("empty mask"), "{err}");
}
