//! Image metrics, as scikit-image computes them.

use gsgtrack_splat::loss::SsimWindow;

use crate::EvalError;

/// PSNR in dB for images in `[0, 1]` (`skimage.metrics.peak_signal_noise_ratio`
/// with `data_range=1`); with a mask, over the masked pixels' channels only.
pub fn psnr(
    a: &[f32],
    b: &[f32],
    channels: usize,
    mask: Option<&[bool]>,
) -> Result<f64, EvalError> {
    if a.len() != b.len() || channels == 0 || !a.len().is_multiple_of(channels) {
        return Err(EvalError::Invalid(format!(
            "PSNR of images with {} and {} values",
            a.len(),
            b.len()
        )));
    }
    if let Some(m) = mask
        && m.len() * channels != a.len()
    {
        return Err(EvalError::Invalid(format!(
            "PSNR mask has {} pixels, the image {}",
            m.len(),
            a.len() / channels
        )));
    }
    let mut se = 0.0f64;
    let mut n = 0usize;
    for (i, (x, y)) in a.iter().zip(b).enumerate() {
        if mask.is_none_or(|m| m[i / channels]) {
            se += (f64::from(*x) - f64::from(*y)).powi(2);
            n += 1;
        }
    }
    if n == 0 {
        return Err(EvalError::Invalid("PSNR over an empty mask".into()));
    }
    Ok(10.0 * (1.0 / (se / n as f64)).log10())
}

/// Mean SSIM as `skimage.metrics.structural_similarity(gaussian_weights=True,
/// sigma=1.5, use_sample_covariance=False, data_range=1, channel_axis=2)`;
/// with a mask, the SSIM map averaged over the masked pixels.
pub fn ssim(
    a: &[f32],
    b: &[f32],
    width: usize,
    height: usize,
    channels: usize,
    mask: Option<&[bool]>,
) -> Result<f64, EvalError> {
    let m: Option<Vec<f32>> = mask.map(|m| m.iter().map(|&v| if v { 1.0 } else { 0.0 }).collect());
    gsgtrack_splat::loss::ssim(
        a,
        b,
        width,
        height,
        channels,
        &SsimWindow::scikit_image(),
        m.as_deref(),
    )
    .map_err(|e| EvalError::Invalid(e.to_string()))
}

/// Side of scikit-image's Gaussian SSIM window (sigma 1.5, truncate 3.5):
/// an object crop is at least this large.
pub const SSIM_WINDOW: usize = 11;

/// PSNR and SSIM of an object crop, the protocol of the paper's model
/// figures: both images composited on black outside `mask`, cut to the
/// mask's bounding box (grown to at least [`SSIM_WINDOW`] pixels a side,
/// within the image), then PSNR over the mask's pixels and the mean SSIM
/// over the whole crop. Compositing both keeps the SSIM windows at the
/// object's edge from mixing background in; the crop keeps the black
/// surround from dominating the mean. `a` and `b` are interleaved RGB in
/// `[0, 1]`. An empty mask, or an image smaller than the window, is an
/// error.
pub fn masked_crop_psnr_ssim(
    a: &[f32],
    b: &[f32],
    width: usize,
    height: usize,
    mask: &[bool],
) -> Result<(f64, f64), EvalError> {
    let n = width * height;
    if a.len() != 3 * n || b.len() != 3 * n || mask.len() != n {
        return Err(EvalError::Invalid(format!(
            "masked crop metrics of {} and {} values with a mask of {} pixels for {width}x{height}",
            a.len(),
            b.len(),
            mask.len()
        )));
    }
    if width < SSIM_WINDOW || height < SSIM_WINDOW {
        return Err(EvalError::Invalid(format!(
            "masked crop metrics need an image of at least {SSIM_WINDOW}x{SSIM_WINDOW}, got {width}x{height}"
        )));
    }
    let (mut x0, mut y0, mut x1, mut y1) = (usize::MAX, usize::MAX, 0, 0);
    for (i, _) in mask.iter().enumerate().filter(|(_, m)| **m) {
        let (x, y) = (i % width, i / width);
        (x0, y0, x1, y1) = (x0.min(x), y0.min(y), x1.max(x + 1), y1.max(y + 1));
    }
    if x0 == usize::MAX {
        return Err(EvalError::Invalid(
            "masked crop metrics over an empty mask".into(),
        ));
    }
    // Grow each side to the window, centred, kept inside the image.
    let grow = |lo: usize, hi: usize, size: usize| -> (usize, usize) {
        let len = (hi - lo).max(SSIM_WINDOW);
        let lo = lo.saturating_sub((len - (hi - lo)) / 2).min(size - len);
        (lo, lo + len)
    };
    let ((x0, x1), (y0, y1)) = (grow(x0, x1, width), grow(y0, y1, height));
    let (cw, ch) = (x1 - x0, y1 - y0);
    let mut ca = Vec::with_capacity(3 * cw * ch);
    let mut cb = Vec::with_capacity(3 * cw * ch);
    let mut cm = Vec::with_capacity(cw * ch);
    for y in y0..y1 {
        for x in x0..x1 {
            let i = y * width + x;
            let m = mask[i];
            cm.push(m);
            for c in 0..3 {
                ca.push(if m { a[3 * i + c] } else { 0.0 });
                cb.push(if m { b[3 * i + c] } else { 0.0 });
            }
        }
    }
    Ok((
        psnr(&ca, &cb, 3, Some(&cm))?,
        ssim(&ca, &cb, cw, ch, 3, None)?,
    ))
}

/// IoU of the rendered silhouette (`alpha > 0.5`) with `mask`, leaving
/// out the pixels where `ignore` is true (an occluder, where the object
/// may be present but hidden); 1 when both are empty.
pub fn silhouette_iou(alpha: &[f32], mask: &[bool], ignore: Option<&[bool]>) -> f64 {
    let (mut inter, mut union) = (0usize, 0usize);
    for (i, (a, &m)) in alpha.iter().zip(mask).enumerate() {
        if ignore.is_some_and(|g| g.get(i).copied().unwrap_or(false)) && !m {
            continue;
        }
        let r = *a > 0.5;
        inter += usize::from(r && m);
        union += usize::from(r || m);
    }
    if union == 0 {
        1.0
    } else {
        inter as f64 / union as f64
    }
}
