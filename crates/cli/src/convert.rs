//! `gsgtrack convert`.

use std::path::PathBuf;

use anyhow::Result;
use gsgtrack_pipeline::convert::convert_bop_scene;

/// Source layouts.
#[derive(Clone, Copy, Debug, clap::ValueEnum)]
pub enum From {
    /// A BOP scene folder (scene_camera.json, scene_gt.json, rgb/,
    /// mask_visib/, depth/).
    Bop,
}

/// Arguments of the subcommand (its help text is on `Command` in main.rs).
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The source layout.
    #[arg(long, value_enum)]
    from: From,
    /// The source folder (for BOP: one scene, e.g. ycbv/test/000048).
    #[arg(long = "in")]
    input: PathBuf,
    /// The sequence folder to write (must not exist).
    #[arg(long)]
    out: PathBuf,
    /// The object to track (needed when the scene holds several).
    #[arg(long)]
    obj_id: Option<u32>,
    /// The scene id of results_bop.csv (default: the folder's number).
    #[arg(long)]
    scene_id: Option<u32>,
}

pub fn run(a: Args) -> Result<()> {
    let s = match a.from {
        From::Bop => convert_bop_scene(&a.input, &a.out, a.obj_id, a.scene_id)?,
    };
    println!(
        "wrote {} frames of object {} (scene {}) to {}: {} with poses, {} with depth, {} without the object",
        s.frames,
        s.obj_id,
        s.scene_id,
        a.out.display(),
        s.posed,
        s.depth,
        s.absent
    );
    Ok(())
}
