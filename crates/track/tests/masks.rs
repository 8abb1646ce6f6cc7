//! Mask propagation on images with a known object: a textured disc on a
//! background of other colours, predicted a few pixels off and too small
//! (the object moved and turned), with a hand of background colours over
//! it. The propagated mask must beat the prediction it started from.

#![allow(clippy::unwrap_used)] // test code: a panic is the failure report

use gsgtrack_track::masks::{ColourModel, PropagationConfig, mask_iou, propagate_mask};

const W: usize = 120;
const H: usize = 100;

fn disc(cx: f64, cy: f64, r: f64) -> Vec<bool> {
    (0..W * H)
        .map(|i| {
            let (x, y) = ((i % W) as f64 + 0.5, (i / W) as f64 + 0.5);
            (x - cx).powi(2) + (y - cy).powi(2) <= r * r
        })
        .collect()
}

/// Object: reds and oranges in stripes; background: greens and blues in
/// blotches; hand: a skin-free blue-grey bar over the object's left part.
fn scene(object: &[bool], hand: &[bool]) -> Vec<f32> {
    let mut rgb = vec![0.0f32; 3 * W * H];
    for i in 0..W * H {
        let (x, y) = ((i % W) as f32, (i / W) as f32);
        let c = if hand[i] {
            [0.35, 0.45, 0.6]
        } else if object[i] {
            if ((x + y) / 6.0).floor() as i32 % 2 == 0 {
                [0.85, 0.2, 0.1]
            } else {
                [0.95, 0.6, 0.15]
            }
        } else if ((x / 11.0).sin() * (y / 9.0).cos()) > 0.0 {
            [0.2, 0.55, 0.3]
        } else {
            [0.3, 0.4, 0.65]
        };
        rgb[3 * i..3 * i + 3].copy_from_slice(&c);
    }
    rgb
}

#[test]
fn propagation_recovers_the_object_from_an_offset_prediction() {
    let truth = disc(62.0, 50.0, 26.0);
    let hand: Vec<bool> = (0..W * H)
        .map(|i| {
            let (x, y) = (i % W, i / W);
            (20..45).contains(&x) && (40..56).contains(&y)
        })
        .collect();
    let visible: Vec<bool> = truth.iter().zip(&hand).map(|(t, h)| *t && !h).collect();
    let image = scene(&truth, &hand);
    // The object's colours from a first frame where it stood elsewhere,
    // unoccluded.
    let first = disc(50.0, 45.0, 26.0);
    let object = ColourModel::from_masked(&scene(&first, &vec![false; W * H]), &first, 16);
    // The model, rendered 3 px off and 2 px too small (within the band).
    let predicted = disc(59.5, 51.5, 24.0);
    let alpha: Vec<f32> = predicted
        .iter()
        .map(|&p| if p { 0.95 } else { 0.0 })
        .collect();
    let cfg = PropagationConfig::default();
    let p = propagate_mask(
        &image,
        &alpha,
        W,
        H,
        &object,
        &mut ColourModel::new(16),
        &cfg,
    );
    let before = mask_iou(&predicted, &visible);
    let after = mask_iou(&p.mask, &visible);
    assert!(before < 0.8, "the test's prediction is too good: {before}");
    assert!(after > 0.95, "IoU {before:.3} -> {after:.3}");
    assert!(p.band_px >= cfg.min_band_px);
    assert!(!p.fallback);
    // The hand is left out (but for its rim), though the prediction covers
    // part of it.
    let count = |m: &[bool]| m.iter().zip(&hand).filter(|(m, h)| **m && **h).count();
    let (kept, predicted_on_hand) = (count(&p.mask), count(&predicted));
    assert!(
        predicted_on_hand > 100 && kept * 20 < predicted_on_hand,
        "{kept} of the {predicted_on_hand} hand pixels predicted kept"
    );

    // A prediction on pure background (the pose far off): the colours
    // reject it all, so the frame has no mask (and is lost); with the
    // optional fallback the prediction stands in.
    let elsewhere = disc(25.0, 25.0, 12.0);
    let far: Vec<f32> = elsewhere
        .iter()
        .map(|&p| if p { 0.95 } else { 0.0 })
        .collect();
    let bg_only = scene(&vec![false; W * H], &vec![false; W * H]);
    let mut fresh = ColourModel::new(16);
    let q = propagate_mask(&bg_only, &far, W, H, &object, &mut fresh, &cfg);
    assert!(!q.fallback && q.mask.iter().all(|&m| !m));
    let with_fallback = PropagationConfig {
        min_kept: 0.2,
        ..cfg.clone()
    };
    let mut fresh = ColourModel::new(16);
    let q = propagate_mask(&bg_only, &far, W, H, &object, &mut fresh, &with_fallback);
    assert!(q.fallback);
    assert_eq!(q.mask, elsewhere);

    // Nothing predicted: nothing propagated (the frame is lost).
    let mut bg = ColourModel::new(16);
    let none = propagate_mask(&image, &vec![0.0; W * H], W, H, &object, &mut bg, &cfg);
    assert_eq!(bg.total(), 0.0, "nothing learnt from a lost frame");
    assert!(none.mask.iter().all(|&m| !m));
    assert_eq!(none.predicted_pixels, 0);
    // Wrong sizes: an empty mask, no panic.
    let bad = propagate_mask(&image[..30], &alpha, W, H, &object, &mut bg, &cfg);
    assert!(bad.mask.iter().all(|&m| !m));
}

#[test]
fn an_object_of_the_backgrounds_colours_keeps_the_prediction_core() {
    // Object and background alike: the colour models cannot tell them
    // apart, and the mask stays within the prediction dilated by the band.
    let truth = disc(60.0, 50.0, 25.0);
    let image = scene(&vec![false; W * H], &vec![false; W * H]);
    let object = ColourModel::from_masked(&image, &truth, 16);
    let alpha: Vec<f32> = truth.iter().map(|&p| if p { 1.0 } else { 0.0 }).collect();
    let cfg = PropagationConfig::default();
    let p = propagate_mask(
        &image,
        &alpha,
        W,
        H,
        &object,
        &mut ColourModel::new(16),
        &cfg,
    );
    let grown = disc(60.0, 50.0, 25.0 + p.band_px + 1.5);
    assert!(p.mask.iter().zip(&grown).all(|(m, g)| !*m || *g));
    assert_eq!(mask_iou(&[], &[]), 1.0);
}
