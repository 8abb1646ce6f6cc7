//! Losses: the exact distance transform against a brute-force search and
//! on edge cases, and every loss gradient against central differences.
//! (The distance transform against scipy's frozen cases is in the
//! top-level `oracles` suite, `tests/oracles/edt.rs`.)

#![allow(clippy::unwrap_used)] // test code: a panic is the failure report

use gsgtrack_splat::loss::{self, SilhouetteMaps, SsimWindow, edt};

#[test]
fn edt_brute_force_and_edge_cases() {
    // Random masks against an O(n^2) search.
    let (w, h) = (13, 9);
    let mut s = 12345u64;
    for _ in 0..20 {
        let mask: Vec<bool> = (0..w * h)
            .map(|_| {
                s = s
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                (s >> 60) < 3
            })
            .collect();
        let d = edt::distance_to(&mask, w, h);
        for (p, &dp) in d.iter().enumerate() {
            let (px, py) = ((p % w) as f32, (p / w) as f32);
            let want = (0..w * h)
                .filter(|&q| mask[q])
                .map(|q| (((q % w) as f32 - px).powi(2) + ((q / w) as f32 - py).powi(2)).sqrt())
                .fold(f32::INFINITY, f32::min);
            assert!(
                dp == want || (dp - want).abs() < 1e-5,
                "pixel {p}: {dp} vs {want}"
            );
        }
    }
    // No site at all: infinite; the silhouette maps then use the diagonal.
    assert!(
        edt::distance_to(&[false; 12], 4, 3)
            .iter()
            .all(|v| v.is_infinite())
    );
    let maps = SilhouetteMaps::new(&[true; 12], 4, 3).unwrap();
    assert!(maps.inside.iter().all(|v| *v == 5.0));
    assert!(SilhouetteMaps::new(&[true; 11], 4, 3).is_err());
}

/// Central differences of `f` at `x` along every coordinate.
fn fd_grad(f: &dyn Fn(&[f32]) -> f64, x: &[f32], h: f32) -> Vec<f64> {
    (0..x.len())
        .map(|i| {
            let mut a = x.to_vec();
            let mut b = x.to_vec();
            a[i] += h;
            b[i] -= h;
            (f(&a) - f(&b)) / (2.0 * f64::from(h))
        })
        .collect()
}

fn image(n: usize, seed: f32) -> Vec<f32> {
    (0..n)
        .map(|i| 0.5 + 0.4 * ((i as f32) * 0.731 + seed).sin())
        .collect()
}

#[test]
fn loss_gradients_match_finite_differences() {
    let (w, h) = (14, 11);
    let np = w * h;
    let (x, t) = (image(3 * np, 0.0), image(3 * np, 1.3));
    let mask: Vec<f32> = (0..np)
        .map(|p| if p % 5 == 0 { 0.0 } else { 1.0 })
        .collect();
    // L1, away from its kinks at x = t.
    let f = |v: &[f32]| loss::l1_rgb(v, &t, Some(&mask)).unwrap().0;
    let (_, g) = loss::l1_rgb(&x, &t, Some(&mask)).unwrap();
    for (i, (a, b)) in g.iter().zip(fd_grad(&f, &x, 1e-3)).enumerate() {
        if (x[i] - t[i]).abs() > 2e-3 {
            assert!((f64::from(*a) - b).abs() < 1e-4, "l1: {a} vs {b}");
        }
    }
    // Depth with confidence.
    let (d, dt) = (image(np, 0.2), image(np, 2.0));
    let conf: Vec<f32> = (0..np).map(|p| 1.0 + (p % 7) as f32).collect();
    let f = |v: &[f32]| loss::depth_l1(v, &dt, &conf, None).unwrap().0;
    let (val, g) = loss::depth_l1(&d, &dt, &conf, None).unwrap();
    let want: f64 = (0..np)
        .map(|p| f64::from(conf[p] * (d[p] - dt[p]).abs()))
        .sum::<f64>()
        / conf.iter().map(|&c| f64::from(c)).sum::<f64>();
    assert!((val - want).abs() < 1e-9);
    // A weighted mean: scaling every confidence leaves it unchanged.
    let conf10: Vec<f32> = conf.iter().map(|c| 10.0 * c).collect();
    let (val10, g10) = loss::depth_l1(&d, &dt, &conf10, None).unwrap();
    assert!((val10 - val).abs() < 1e-9);
    assert!(g.iter().zip(&g10).all(|(a, b)| (a - b).abs() < 1e-9));
    for (i, (a, b)) in g.iter().zip(fd_grad(&f, &d, 1e-3)).enumerate() {
        if (d[i] - dt[i]).abs() > 2e-3 {
            assert!((f64::from(*a) - b).abs() < 1e-4, "depth: {a} vs {b}");
        }
    }
    // Silhouette.
    let m: Vec<bool> = (0..np)
        .map(|p| ((p % w) as i32 - 7).pow(2) + ((p / w) as i32 - 5).pow(2) < 12)
        .collect();
    let maps = SilhouetteMaps::new(&m, w, h).unwrap();
    let alpha = image(np, 0.7);
    let f = |v: &[f32]| loss::silhouette(v, &maps).unwrap().0;
    let (_, g) = loss::silhouette(&alpha, &maps).unwrap();
    for (a, b) in g.iter().zip(fd_grad(&f, &alpha, 1e-2)) {
        assert!((f64::from(*a) - b).abs() < 1e-5, "silhouette: {a} vs {b}");
    }
    // A perfect silhouette has zero loss; the complement is penalised.
    let perfect: Vec<f32> = m.iter().map(|&v| if v { 1.0 } else { 0.0 }).collect();
    assert_eq!(loss::silhouette(&perfect, &maps).unwrap().0, 0.0);
    let wrong: Vec<f32> = perfect.iter().map(|v| 1.0 - v).collect();
    assert!(loss::silhouette(&wrong, &maps).unwrap().0 > 0.5);
    // SSIM, both conventions.
    for win in [SsimWindow::gaussian_splatting(), SsimWindow::scikit_image()] {
        let f = |v: &[f32]| loss::ssim_loss(v, &t, w, h, 3, &win).unwrap().0;
        let (val, g) = loss::ssim_loss(&x, &t, w, h, 3, &win).unwrap();
        let s = loss::ssim(&x, &t, w, h, 3, &win, None).unwrap();
        assert!((val - (1.0 - s)).abs() < 1e-12);
        let fd = fd_grad(&f, &x, 1e-3);
        for (i, (a, b)) in g.iter().zip(&fd).enumerate() {
            assert!(
                (f64::from(*a) - b).abs() < 1e-4 + 1e-3 * b.abs(),
                "ssim {win:?} entry {i}: {a} vs {b}"
            );
        }
    }
    // The masked loss: its value is the masked metric's (not the whole
    // image's), its gradient the finite differences'.
    let sm: Vec<f32> = (0..w * h)
        .map(|i| f32::from(u8::from(i % w < w / 2 && i / w > 1)))
        .collect();
    let win = SsimWindow::gaussian_splatting();
    let f = |v: &[f32]| {
        loss::ssim_loss_masked(v, &t, w, h, 3, &win, Some(&sm))
            .unwrap()
            .0
    };
    let (val, g) = loss::ssim_loss_masked(&x, &t, w, h, 3, &win, Some(&sm)).unwrap();
    let s = loss::ssim(&x, &t, w, h, 3, &win, Some(&sm)).unwrap();
    assert!((val - (1.0 - s)).abs() < 1e-12);
    assert!((val - loss::ssim_loss(&x, &t, w, h, 3, &win).unwrap().0).abs() > 1e-6);
    for (i, (a, b)) in g.iter().zip(&fd_grad(&f, &x, 1e-3)).enumerate() {
        assert!(
            (f64::from(*a) - b).abs() < 1e-4 + 1e-3 * b.abs(),
            "masked ssim entry {i}: {a} vs {b}"
        );
    }
    assert!(
        loss::ssim_loss_masked(&x, &t, w, h, 3, &win, Some(&sm[1..])).is_err(),
        "a mask of the wrong size is an error"
    );
    assert!(
        (loss::ssim(&x, &x, w, h, 3, &SsimWindow::scikit_image(), None).unwrap() - 1.0).abs()
            < 1e-12
    );
    assert!(loss::l1_rgb(&x, &t[1..], None).is_err());
}
