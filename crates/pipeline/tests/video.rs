//! `run --video`: frames decoded by ffmpeg equal the frames encoded
//! (a lossless video of a synthetic sequence), with the video's
//! presentation times; a second decode of the same video is reused; a
//! missing ffmpeg and a file that is not a video are clear errors. Needs
//! ffmpeg (scripts/setup_env.sh installs it; under CI=true its absence is
//! a failure).

#![allow(clippy::unwrap_used)] // test code: a panic is the failure report

use std::path::{Path, PathBuf};
use std::process::Command;

use gsgtrack_eval::io::Sequence;
use gsgtrack_eval::io::image::{decode_png, write_rgb8};
use gsgtrack_eval::io::sequence::TimestampSource;
use gsgtrack_eval::synth::mesh::Mesh;
use gsgtrack_eval::synth::{Preset, SynthParams, Synthesizer};
use gsgtrack_pipeline::video::{VideoOptions, decode_video};

fn tmpdir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("gsg-video-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Four synthetic frames as PNGs and a lossless 10 fps video of them.
fn video(dir: &Path) -> (PathBuf, Vec<PathBuf>, PathBuf) {
    let mesh = Mesh::read(
        &Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../assets/ycb/006_mustard_bottle_textured.gltf"),
    )
    .unwrap();
    let params = SynthParams {
        width: 64,
        height: 48,
        focal: 60.0,
        ..SynthParams::new(Preset::Ho3d, 4, 0)
    };
    let synth = Synthesizer::new(&mesh, params).unwrap();
    let src = dir.join("src");
    std::fs::create_dir_all(&src).unwrap();
    let pngs: Vec<PathBuf> = (0..4)
        .map(|i| {
            let p = src.join(format!("{i:06}.png"));
            write_rgb8(&p, 64, 48, &synth.frame(i).rgb).unwrap();
            p
        })
        .collect();
    let v = dir.join("clip.mkv");
    let out = Command::new("ffmpeg")
        .args(["-nostdin", "-loglevel", "error", "-framerate", "10", "-i"])
        .arg(src.join("%06d.png"))
        .args(["-c:v", "png"])
        .arg(&v)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let k = dir.join("cam_K.txt");
    std::fs::write(&k, "60 0 31.5\n0 60 23.5\n0 0 1\n").unwrap();
    (v, pngs, k)
}

#[test]
fn a_lossless_video_decodes_to_its_frames_and_times() {
    if !gsgtrack_lie::testing::tool_or_skip("ffmpeg") {
        return;
    }
    let dir = tmpdir("ok");
    let (v, pngs, k) = video(&dir);
    let seq_dir = dir.join("input");
    let s = decode_video(&v, &k, &seq_dir, &VideoOptions::default()).unwrap();
    assert_eq!(s.frames, 4);
    let seq = Sequence::open(&seq_dir).unwrap();
    assert_eq!(seq.len(), 4);
    for (i, png) in pngs.iter().enumerate() {
        let a = decode_png(&std::fs::read(png).unwrap(), png).unwrap();
        let b = decode_png(
            &std::fs::read(&seq.rgb_files[i]).unwrap(),
            &seq.rgb_files[i],
        )
        .unwrap();
        assert_eq!((b.width, b.height, b.channels), (64, 48, 3));
        assert_eq!(a.data, b.data, "frame {i}");
    }
    let (t, src) = seq.timestamps();
    assert_eq!(src, TimestampSource::File);
    for (i, ti) in t.iter().enumerate() {
        assert!((ti - 0.1 * i as f64).abs() < 1e-6, "frame {i}: {ti}");
    }
    // The same video again: reused, not decoded anew.
    std::fs::write(seq_dir.join("sentinel"), "").unwrap();
    decode_video(&v, &k, &seq_dir, &VideoOptions::default()).unwrap();
    assert!(seq_dir.join("sentinel").exists());
    // Another frame limit: decoded anew.
    let opts = VideoOptions {
        max_frames: Some(2),
        ..VideoOptions::default()
    };
    assert_eq!(decode_video(&v, &k, &seq_dir, &opts).unwrap().frames, 2);
    assert!(!seq_dir.join("sentinel").exists());
    assert_eq!(Sequence::open(&seq_dir).unwrap().len(), 2);
}

#[test]
fn a_missing_ffmpeg_and_a_bad_video_are_clear_errors() {
    if !gsgtrack_lie::testing::tool_or_skip("ffmpeg") {
        return;
    }
    let dir = tmpdir("bad");
    let k = dir.join("cam_K.txt");
    std::fs::write(&k, "60 0 31.5\n0 60 23.5\n0 0 1\n").unwrap();
    let text = dir.join("notes.mp4");
    std::fs::write(&text, "not a video").unwrap();
    let opts = VideoOptions {
        ffmpeg: "/nonexistent/ffmpeg".into(),
        ..VideoOptions::default()
    };
    let e = decode_video(&text, &k, &dir.join("a"), &opts)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("is not installed") && e.contains("apt-get install ffmpeg"),
        "{e}"
    );
    let e = decode_video(&text, &k, &dir.join("b"), &VideoOptions::default())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("notes.mp4") && e.contains("ffmpeg failed"),
        "{e}"
    );
    let e = decode_video(
        &dir.join("none.mp4"),
        &k,
        &dir.join("c"),
        &VideoOptions::default(),
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("none.mp4") && e.contains("no such video"), "{e}");
}
