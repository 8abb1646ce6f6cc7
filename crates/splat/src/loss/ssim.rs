//! Structural similarity (Wang et al. 2004) with a separable Gaussian
//! window, its gradient, and the two conventions in use: scikit-image's
//! `structural_similarity(gaussian_weights=True, sigma=1.5,
//! use_sample_covariance=False)` (reflected borders, a border of 5 pixels
//! left out of the mean) for metrics, and 3DGS's training loss (zero
//! padding, every pixel). Computed in f64.

use crate::SplatError;

/// How the window treats pixels beyond the border.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Boundary {
    /// Zero padding (PyTorch `conv2d(padding=r)`, 3DGS).
    Zero,
    /// Half-sample symmetric reflection `d c b a | a b c d` (scipy
    /// `mode='reflect'`, scikit-image).
    Reflect,
}

/// SSIM window and averaging convention.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SsimWindow {
    /// Gaussian standard deviation in pixels (1.5).
    pub sigma: f64,
    /// Half width: the window has `2 radius + 1` taps (5).
    pub radius: usize,
    /// Border handling.
    pub boundary: Boundary,
    /// Pixels left out of the mean at each border.
    pub crop: usize,
    /// Normalise covariances by `n - 1` with `n = (2r + 1)^2`.
    pub sample_covariance: bool,
}

impl SsimWindow {
    /// scikit-image with `gaussian_weights=True, sigma=1.5,
    /// use_sample_covariance=False, data_range=1` (the metric).
    pub fn scikit_image() -> Self {
        Self {
            sigma: 1.5,
            radius: 5,
            boundary: Boundary::Reflect,
            crop: 5,
            sample_covariance: false,
        }
    }

    /// 3DGS's training loss: 11x11 Gaussian, zero padding, full mean.
    pub fn gaussian_splatting() -> Self {
        Self {
            sigma: 1.5,
            radius: 5,
            boundary: Boundary::Zero,
            crop: 0,
            sample_covariance: false,
        }
    }

    fn kernel(&self) -> Vec<f64> {
        let r = self.radius as isize;
        let w: Vec<f64> = (-r..=r)
            .map(|x| (-0.5 * (x * x) as f64 / (self.sigma * self.sigma)).exp())
            .collect();
        let s: f64 = w.iter().sum();
        w.into_iter().map(|v| v / s).collect()
    }
}

const C1: f64 = 0.01 * 0.01;
const C2: f64 = 0.03 * 0.03;

/// Source index of tap `i + k - r` along an axis of length `n`, or `None`
/// for a zero-padded sample.
#[inline]
fn source(i: isize, n: isize, boundary: Boundary) -> Option<usize> {
    if (0..n).contains(&i) {
        return Some(i as usize);
    }
    match boundary {
        Boundary::Zero => None,
        Boundary::Reflect => {
            let period = 2 * n;
            let mut m = i.rem_euclid(period);
            if m >= n {
                m = period - 1 - m;
            }
            Some(m as usize)
        }
    }
}

/// One separable pass along x (`axis = 0`) or y; `adjoint` applies the
/// transpose of the same linear map.
fn filter_axis(
    src: &[f64],
    w: usize,
    h: usize,
    k: &[f64],
    boundary: Boundary,
    axis: usize,
    adjoint: bool,
) -> Vec<f64> {
    let r = (k.len() / 2) as isize;
    let mut out = vec![0.0; src.len()];
    let (n, stride, lines, line_stride) = if axis == 0 {
        (w, 1, h, w)
    } else {
        (h, w, w, 1)
    };
    for line in 0..lines {
        let base = line * line_stride;
        for i in 0..n {
            for (t, &kv) in k.iter().enumerate() {
                let Some(j) = source(i as isize + t as isize - r, n as isize, boundary) else {
                    continue;
                };
                if adjoint {
                    out[base + j * stride] += kv * src[base + i * stride];
                } else {
                    out[base + i * stride] += kv * src[base + j * stride];
                }
            }
        }
    }
    out
}

fn blur(src: &[f64], w: usize, h: usize, k: &[f64], b: Boundary) -> Vec<f64> {
    filter_axis(
        &filter_axis(src, w, h, k, b, 0, false),
        w,
        h,
        k,
        b,
        1,
        false,
    )
}

fn blur_adjoint(src: &[f64], w: usize, h: usize, k: &[f64], b: Boundary) -> Vec<f64> {
    filter_axis(&filter_axis(src, w, h, k, b, 1, true), w, h, k, b, 0, true)
}

/// Per-channel SSIM map and the intermediate images the gradient needs.
struct Channel {
    map: Vec<f64>,
    dm: Vec<f64>,
    de: Vec<f64>,
    dc: Vec<f64>,
}

fn channel(x: &[f64], y: &[f64], w: usize, h: usize, win: &SsimWindow, grad: bool) -> Channel {
    let k = win.kernel();
    let b = win.boundary;
    let mx = blur(x, w, h, &k, b);
    let my = blur(y, w, h, &k, b);
    let sq = |v: &[f64], u: &[f64]| v.iter().zip(u).map(|(a, c)| a * c).collect::<Vec<f64>>();
    let exx = blur(&sq(x, x), w, h, &k, b);
    let eyy = blur(&sq(y, y), w, h, &k, b);
    let exy = blur(&sq(x, y), w, h, &k, b);
    let np = ((2 * win.radius + 1) * (2 * win.radius + 1)) as f64;
    let norm = if win.sample_covariance {
        np / (np - 1.0)
    } else {
        1.0
    };
    let n = x.len();
    let mut out = Channel {
        map: vec![0.0; n],
        dm: vec![0.0; if grad { n } else { 0 }],
        de: vec![0.0; if grad { n } else { 0 }],
        dc: vec![0.0; if grad { n } else { 0 }],
    };
    for p in 0..n {
        let (ux, uy) = (mx[p], my[p]);
        let vx = norm * (exx[p] - ux * ux);
        let vy = norm * (eyy[p] - uy * uy);
        let vxy = norm * (exy[p] - ux * uy);
        let a1 = 2.0 * ux * uy + C1;
        let a2 = 2.0 * vxy + C2;
        let b1 = ux * ux + uy * uy + C1;
        let b2 = vx + vy + C2;
        let s = a1 * a2 / (b1 * b2);
        out.map[p] = s;
        if grad {
            // S(m, e, c) with m = mu_x, e = E[x^2], c = E[xy]:
            // a2 = 2 norm (c - m uy) + C2, b2 = norm (e - m^2) + vy + C2.
            let d_a1_dm = 2.0 * uy;
            let d_a2_dm = -2.0 * norm * uy;
            let d_b1_dm = 2.0 * ux;
            let d_b2_dm = -2.0 * norm * ux;
            out.dm[p] =
                (d_a1_dm * a2 + a1 * d_a2_dm) / (b1 * b2) - s * (d_b1_dm / b1 + d_b2_dm / b2);
            out.de[p] = -s * norm / b2;
            out.dc[p] = a1 * 2.0 * norm / (b1 * b2);
        }
    }
    out
}

/// Weights of the mean: `1 / count` inside the crop (and the mask).
fn mean_weights(w: usize, h: usize, win: &SsimWindow, mask: Option<&[f32]>) -> (Vec<f64>, f64) {
    let c = win.crop;
    let mut wts = vec![0.0; w * h];
    let mut total = 0.0;
    for y in c..h.saturating_sub(c) {
        for x in c..w.saturating_sub(c) {
            let m = mask.map_or(1.0, |m| f64::from(m[y * w + x]));
            wts[y * w + x] = m;
            total += m;
        }
    }
    (wts, total)
}

fn split_channels(img: &[f32], np: usize, channels: usize) -> Vec<Vec<f64>> {
    (0..channels)
        .map(|c| (0..np).map(|p| f64::from(img[p * channels + c])).collect())
        .collect()
}

fn check_sizes(
    a: &[f32],
    b: &[f32],
    w: usize,
    h: usize,
    channels: usize,
    mask: Option<&[f32]>,
) -> Result<(), SplatError> {
    if channels == 0 || a.len() != w * h * channels || b.len() != a.len() {
        return Err(SplatError::Size(format!(
            "SSIM of images with {} and {} values, expected {w}x{h}x{channels}",
            a.len(),
            b.len()
        )));
    }
    if let Some(m) = mask
        && m.len() != w * h
    {
        return Err(SplatError::Size(format!(
            "SSIM mask has {} values, the image {}",
            m.len(),
            w * h
        )));
    }
    Ok(())
}

/// Mean SSIM of two images (`channels` interleaved per pixel, values in
/// `[0, 1]`), averaged over channels; with a mask, the mean of the SSIM
/// map over the masked pixels.
pub fn ssim(
    a: &[f32],
    b: &[f32],
    w: usize,
    h: usize,
    channels: usize,
    window: &SsimWindow,
    mask: Option<&[f32]>,
) -> Result<f64, SplatError> {
    check_sizes(a, b, w, h, channels, mask)?;
    let (wts, total) = mean_weights(w, h, window, mask);
    if total <= 0.0 {
        return Err(SplatError::Size(
            "SSIM over no pixels (image smaller than the crop, or empty mask)".into(),
        ));
    }
    let (xa, xb) = (
        split_channels(a, w * h, channels),
        split_channels(b, w * h, channels),
    );
    let mut acc = 0.0;
    for (x, y) in xa.iter().zip(&xb) {
        let c = channel(x, y, w, h, window, false);
        acc += c.map.iter().zip(&wts).map(|(s, m)| s * m).sum::<f64>() / total;
    }
    Ok(acc / channels as f64)
}

/// `1 - SSIM(render, target)` and its gradient with respect to `render`
/// (the training loss; use [`SsimWindow::gaussian_splatting`]).
pub fn ssim_loss(
    render: &[f32],
    target: &[f32],
    w: usize,
    h: usize,
    channels: usize,
    window: &SsimWindow,
) -> Result<(f64, Vec<f32>), SplatError> {
    ssim_loss_masked(render, target, w, h, channels, window, None)
}

/// [`ssim_loss`] with the SSIM map averaged over `mask`'s pixels (weights
/// in `[0, 1]`, one per pixel) instead of all of them: `1 - ` the masked
/// mean SSIM and its gradient with respect to `render`. The windows still
/// read every pixel; a pixel outside the mask gets a gradient only through
/// the windows of masked pixels that reach it.
pub fn ssim_loss_masked(
    render: &[f32],
    target: &[f32],
    w: usize,
    h: usize,
    channels: usize,
    window: &SsimWindow,
    mask: Option<&[f32]>,
) -> Result<(f64, Vec<f32>), SplatError> {
    check_sizes(render, target, w, h, channels, mask)?;
    let (wts, total) = mean_weights(w, h, window, mask);
    if total <= 0.0 {
        return Err(SplatError::Size("SSIM over no pixels".into()));
    }
    let k = window.kernel();
    let (xa, xb) = (
        split_channels(render, w * h, channels),
        split_channels(target, w * h, channels),
    );
    let mut value = 0.0;
    let mut grad = vec![0.0f32; render.len()];
    let scale = 1.0 / (total * channels as f64);
    for (ch, (x, y)) in xa.iter().zip(&xb).enumerate() {
        let c = channel(x, y, w, h, window, true);
        value += c.map.iter().zip(&wts).map(|(s, m)| s * m).sum::<f64>() * scale;
        let weighted = |d: &[f64]| {
            d.iter()
                .zip(&wts)
                .map(|(v, m)| v * m * scale)
                .collect::<Vec<f64>>()
        };
        let gm = blur_adjoint(&weighted(&c.dm), w, h, &k, window.boundary);
        let ge = blur_adjoint(&weighted(&c.de), w, h, &k, window.boundary);
        let gc = blur_adjoint(&weighted(&c.dc), w, h, &k, window.boundary);
        for p in 0..w * h {
            // d(mean SSIM)/dx; the loss is 1 - SSIM.
            let g = gm[p] + 2.0 * x[p] * ge[p] + y[p] * gc[p];
            grad[p * channels + ch] = -g as f32;
        }
    }
    Ok((1.0 - value, grad))
}
