//! JPEG decoding against Pillow (libjpeg-turbo) on the four encodings of
//! `tests/fixtures/jpeg/` (baseline 4:2:0 and 4:4:4, progressive 4:2:0,
//! greyscale): every sample within 3 grey levels of libjpeg-turbo's decode
//! and the mean absolute difference under 0.1 without chroma subsampling;
//! within 12 and 0.6 with 4:2:0, where the decoders upsample chroma
//! differently.

use std::path::PathBuf;

use gsgtrack_eval::io::image::{image_header, read_image, read_png};

fn fixtures() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("fixtures/jpeg")
}

#[test]
fn jpeg_decodes_as_libjpeg_turbo_does() {
    for name in ["baseline_420", "baseline_444", "progressive_420", "grey"] {
        let jpg = fixtures().join(format!("{name}.jpg"));
        let ours = read_image(&jpg).unwrap();
        let theirs = read_png(&fixtures().join(format!("{name}.decoded.png"))).unwrap();
        assert_eq!(
            (ours.width, ours.height, ours.channels),
            (56, 40, 3),
            "{name}"
        );
        assert_eq!(image_header(&jpg).unwrap(), (56, 40, 3, 8), "{name}");
        assert_eq!(theirs.channels, 3);
        let diffs: Vec<u16> = ours
            .data
            .iter()
            .zip(&theirs.data)
            .map(|(a, b)| a.abs_diff(*b))
            .collect();
        let max = diffs.iter().copied().max().unwrap();
        let mean = diffs.iter().map(|&d| f64::from(d)).sum::<f64>() / diffs.len() as f64;
        println!("{name}: max {max}, mean {mean:.3} grey levels");
        // Chroma upsampling of 4:2:0 differs between decoders (libjpeg-turbo's
        // "fancy" triangle filter): a few levels at colour edges.
        let (max_bound, mean_bound) = if name.ends_with("420") {
            (12, 0.6)
        } else {
            (3, 0.1)
        };
        assert!(
            max <= max_bound && mean < mean_bound,
            "{name}: max {max}, mean {mean:.3}"
        );
    }
}
