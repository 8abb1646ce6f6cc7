//! Reading a sequence folder for the tracker: every input checked before
//! anything is tracked or written, and frames loaded one at a time.

use std::path::Path;

use gsgtrack_eval::io::Sequence;
use gsgtrack_track::config::ScaleConfig;
use gsgtrack_track::{Frame, TrackerConfig};

use crate::error::{Context, Result, bail};
use crate::prior::PriorChoice;
use crate::runner::MaskSource;

/// Checks every input file of the first `n` frames before anything is
/// tracked or written, so that a bad sequence stops at once with the file
/// named: PNG headers (readable, one size; depth 16-bit single-channel),
/// every mask present and none covering the whole image, the first mask not
/// empty, and the ground truth the simulated prior, the first-frame scale
/// and `tracking.method = "given"` need (annotated poses parsed: finite
/// and rigid).
pub fn validate_sequence(
    seq: &Sequence,
    n: usize,
    prior: &PriorChoice,
    cfg: &TrackerConfig,
    masks: &MaskSource,
) -> Result<()> {
    use gsgtrack_eval::io::image::image_header;
    let size = (seq.width, seq.height);
    let sized = |p: &Path, what: &str| -> Result<(usize, u8)> {
        let (w, h, c, d) = image_header(p)?;
        if (w, h) != size {
            bail!(
                "{}: {what} is {w}x{h}, the sequence's frames are {}x{} ({})",
                p.display(),
                size.0,
                size.1,
                seq.rgb_files[0].display()
            );
        }
        Ok((c, d))
    };
    let simulated = prior.needs_ground_truth();
    let given = cfg.tracking.method == gsgtrack_track::tracking::TrackingMethod::Given;
    let first_depth = matches!(cfg.scale, ScaleConfig::FirstFrameDepth);
    for (i, name) in seq.frames.iter().enumerate().take(n) {
        let file = |sub: &str, ext: &str| seq.dir.join(sub).join(format!("{name}.{ext}"));
        sized(&seq.rgb_files[i], "the image")?;
        // Propagated masks: later frames' `masks/` files, if any, are only
        // compared with, so they are not required.
        let propagated = matches!(masks, MaskSource::Propagate { .. }) && i > 0;
        let mask_path = match (masks, i) {
            (MaskSource::Propagate { first: Some(p), .. }, 0) => p.clone(),
            _ => file("masks", "png"),
        };
        if !propagated {
            if !mask_path.is_file() {
                bail!(
                    "{} is missing (the tracker needs a mask per frame, or the first frame's with --mask FILE or --propagate-masks; an empty mask marks the object as not visible)",
                    mask_path.display()
                );
            }
            sized(&mask_path, "the mask")?;
            let mask = seq.mask_file(&mask_path)?;
            let on = mask.iter().filter(|&&m| m).count();
            if on == mask.len() {
                bail!(
                    "{}: the mask covers the whole image; expected the object only, non-zero on the object (is it inverted?)",
                    mask_path.display()
                );
            }
            if i == 0 && on == 0 {
                bail!(
                    "{}: the first frame's mask is empty; the object must be visible in the first frame",
                    mask_path.display()
                );
            }
        }
        if simulated || (i == 0 && first_depth) {
            let d = file("depth", "png");
            if !d.is_file() {
                bail!(
                    "{} is missing ({})",
                    d.display(),
                    if simulated {
                        "the simulated prior is made from the sequence's depth and poses; use --prior file:DIR or worker:COMMAND for a sequence without them"
                    } else {
                        "scale.source = \"first_frame_depth\" needs the first frame's depth; or set scale.source = \"object_diameter\""
                    }
                );
            }
            let (c, bits) = sized(&d, "the depth map")?;
            if c != 1 || bits != 16 {
                bail!(
                    "{}: depth must be a 16-bit single-channel PNG (millimetres), got {bits}-bit with {c} channel(s)",
                    d.display()
                );
            }
        }
        if simulated || given {
            let p = file("annotated_poses", "txt");
            if !p.is_file() {
                bail!(
                    "{} is missing ({})",
                    p.display(),
                    if simulated {
                        "the simulated prior needs the ground-truth poses; use --prior file:DIR or worker:COMMAND for a sequence without them"
                    } else {
                        "tracking.method = \"given\" maps every frame at its pose in annotated_poses/"
                    }
                );
            }
            gsgtrack_eval::io::text::read_pose(&p)?;
        }
    }
    Ok(())
}

/// Frame `i` of `seq` for the tracker from its colours `rgb`
/// (`seq.rgb(i)`), with its depth map if `want_depth`, its mask from
/// `masks/` or, when given, `mask`.
pub fn load_frame(
    seq: &Sequence,
    i: usize,
    rgb: Vec<f32>,
    want_depth: bool,
    mask: Option<Vec<bool>>,
) -> Result<Frame> {
    let mask = match mask {
        Some(m) => m,
        None => seq.mask(i)?.with_context(|| format!("{}/masks/{}.png is missing (the tracker needs a mask per frame; an empty mask marks the object as not visible)", seq.dir.display(), seq.frames[i]))?,
    };
    let depth = if want_depth { seq.depth(i)? } else { None };
    Ok(Frame {
        index: i,
        width: seq.width,
        height: seq.height,
        rgb,
        mask,
        occluder: seq.occluder_mask(i)?,
        intrinsics: seq.intrinsics.to_f64(),
        depth,
    })
}
