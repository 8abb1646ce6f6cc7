//! Evaluation: ADD/ADD-S and their AUCs, PSNR/SSIM, Chamfer, APE/RPE,
//! synthetic YCB sequences with ground truth, dataset readers and writers,
//! and reports. Not built yet: see the project's issues.
