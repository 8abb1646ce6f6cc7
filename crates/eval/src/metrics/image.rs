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
