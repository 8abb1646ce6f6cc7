//! Readers and writers: PNG images, the BundleSDF / FoundationPose sequence
//! layout, BOP scenes and result CSV, TUM trajectories, 4x4 pose files and
//! `cam_K.txt`. Outputs are written atomically (temporary file, rename).

pub mod image;
pub mod sequence;
pub mod text;

pub use sequence::{
    BopFrame, Sequence, SequenceWriter, TIMESTAMPS_FILE, parse_bop_scene, read_bop_scene,
    write_bop_scene,
};
pub use text::{
    BopResult, read_bop_csv, read_cam_k, read_pose, read_tum, write_bop_csv, write_cam_k,
    write_pose, write_tum,
};
