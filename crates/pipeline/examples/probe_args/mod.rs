//! The command line the diagnostic examples (`track_probe`, `depth_probe`,
//! `keyframe_depth_probe`) share: `SEQ CONFIG.toml [FRAMES] [--set
//! KEY=VALUE ...]`.

use std::path::Path;

use gsgtrack_eval::io::Sequence;
use gsgtrack_track::TrackerConfig;

/// The sequence, the configuration with the `--set` overrides applied, and
/// the number of frames to run (FRAMES, or the whole sequence). Errors,
/// with the usage line, when SEQ or CONFIG is missing.
pub fn parse(
    example: &str,
) -> Result<(Sequence, TrackerConfig, usize), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (Some(seq), Some(config)) = (args.first(), args.get(1)) else {
        return Err(
            format!("usage: {example} SEQ CONFIG.toml [FRAMES] [--set KEY=VALUE ...]").into(),
        );
    };
    let seq = Sequence::open(Path::new(seq))?;
    let cfg = TrackerConfig::load(Path::new(config))?;
    let n = args
        .get(2)
        .and_then(|s| s.parse().ok())
        .unwrap_or(seq.len());
    let sets: Vec<&String> = args.iter().skip_while(|a| *a != "--set").skip(1).collect();
    let cfg = cfg.with_overrides(&sets)?;
    Ok((seq, cfg, n))
}
