//! The reference-tool oracle suite: `cargo test -p gsgtrack-tests --test
//! oracles`.
//!
//! Every check compares with frozen values that another tool computed
//! (`tests/fixtures/<topic>/`, each folder with its generator and a README
//! on where the values come from); no tool runs during the tests. Every
//! `*.json` in `$GSGTRACK_ORACLE_DIR/<kind>/` (the kind in brackets below)
//! is checked too when that variable is set; a set variable naming a
//! missing folder is an error.
//!
//! - `splat` (`splat`): the CPU rasterizer against gsplat (its PyTorch
//!   projection, a float64 compositing loop with its CUDA rules, autograd
//!   gradients), 4 scenes of 12 to 300 Gaussians: the rgb, alpha and depth
//!   images to 1e-4 absolute, every gradient group (means, quaternions,
//!   scales, opacities, colours, pose) to 1e-3 relative L2. The wgpu
//!   backend is held to the same cases by `crates/splat/tests/wgpu.rs`,
//!   which shares `splat_common.rs`;
//! - `edt` (`edt`): the exact distance transform against scipy's
//!   `ndimage.distance_transform_edt`, inside and outside a mask, 2 masks:
//!   every pixel to 1e-6 relative (1e-6 absolute below a distance of 1);
//! - `metrics` (`metrics`): ADD, ADD-S and their AUCs (BundleSDF's VOCap
//!   rule, and the trapezoid rule), APE raw and SE(3)-aligned and RPE
//!   (evo), PSNR and SSIM (scikit-image), Chamfer (scipy's `cKDTree`), 2
//!   seeds, and the masked object-crop PSNR/SSIM (scikit-image), 3 masks:
//!   every figure to 1e-6 relative (exact where the reference is 0);
//! - `pnp` (`geometry`, files `pnp_*`): PnP-RANSAC against OpenCV's
//!   `solvePnPRansac` (SQPnP) + `solvePnPRefineLM`, 3 cases of 500 to 5000
//!   matches with 40-60% outliers: rotation and translation errors against
//!   the truth at most 1.5x OpenCV's (or 0.05 degree, 0.2 mm), outlier
//!   flags wrong no more often than OpenCV's plus 0.5% of the matches;
//! - `umeyama` (`geometry`, files `umeyama*`): Umeyama alignment with and
//!   without scale against scikit-image's `_umeyama`, 3 cases of 50 to
//!   2000 points: every entry of the 4x4 matrix to 1e-9;
//! - `jpeg` (no extra folder): the JPEG decoder against Pillow's
//!   libjpeg-turbo on 4 encodings (baseline 4:2:0 and 4:4:4, progressive,
//!   grey): every sample within 3 grey levels, the mean under 0.1 (12 and
//!   0.6 with 4:2:0 chroma, which the decoders upsample differently).

#![allow(clippy::unwrap_used)] // test code: a panic is the failure report

mod edt;
mod jpeg;
mod metrics;
mod pnp;
mod splat;
mod splat_common;
mod umeyama;
