//! Metrics, each reproducing a reference implementation (the oracles of
//! the top-level `tests/oracles/metrics.rs`, values in
//! `tests/fixtures/metrics/`): ADD/ADD-S and their AUCs (BundleSDF /
//! PoseCNN), PSNR and SSIM (scikit-image), Chamfer (scipy cKDTree), APE and
//! RPE (evo).

mod cloud;
mod image;
mod pose;
mod trajectory;

pub use cloud::{chamfer, voxel_downsample};
pub use image::{SSIM_WINDOW, masked_crop_psnr_ssim, psnr, silhouette_iou, ssim};
pub use pose::{PointTree, add, adds, align_first_frame, auc_trapezoid, auc_vocap, ray_errors};
pub use trajectory::{Alignment, ape_translation_rmse, rpe_translation_rmse};
