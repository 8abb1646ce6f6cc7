//! `gsgtrack`: the command-line front end of gsgtrack-rs (6-DoF object
//! tracking from RGB video with 3D Gaussians and a geometric structure
//! graph). Subcommands join as the crates under them are built.

use clap::Parser;

/// Track the 6-DoF pose of an unknown object through an RGB video while
/// reconstructing it as 3D Gaussians (after GSGTrack, CVPR 2025).
#[derive(Parser)]
#[command(name = "gsgtrack", version, about, long_about = None)]
struct Cli {}

fn main() {
    let Cli {} = Cli::parse();
}
