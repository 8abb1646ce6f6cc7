//! The pinhole camera (projection round trips, its Jacobian against finite
//! differences, the f32 view, OpenCV's pixel centres, validation) and the
//! atomic write (replaces, leaves no temporary file, fails cleanly).

#![allow(clippy::unwrap_used)] // test code: a panic is the failure report

use gsgtrack_geom::io::{remove_temporaries, temporary_path, write_atomic, write_atomic_with};
use gsgtrack_geom::{GeomError, Pinhole, pixel_centre};
use nalgebra::Vector3;
use proptest::prelude::*;

proptest! {
    #[test]
    fn project_unproject_round_trip(
        x in -1.0f64..1.0, y in -1.0f64..1.0, z in 0.1f64..5.0,
        f in 100.0f64..2000.0, cx in 0.0f64..640.0, cy in 0.0f64..480.0,
    ) {
        let k = Pinhole::new(f, 1.1 * f, cx, cy);
        let p = Vector3::new(x, y, z);
        let uv = k.project(&p).unwrap();
        prop_assert!((k.unproject(uv.x, uv.y, z) - p).norm() < 1e-9 * (1.0 + p.norm()));
        let b = k.bearing(uv.x, uv.y);
        prop_assert!((b - p.normalize()).norm() < 1e-9);
    }
}

#[test]
fn jacobian_matches_finite_differences() {
    let k = Pinhole::new(520.0, 515.0, 321.5, 240.5);
    let p = Vector3::new(0.07, -0.04, 0.6);
    let j = k.project_jacobian(&p);
    for c in 0..3 {
        let mut d = Vector3::zeros();
        d[c] = 1e-6;
        let num = (k.project(&(p + d)).unwrap() - k.project(&(p - d)).unwrap()) / 2e-6;
        assert!(
            (j.column(c) - num).norm() < 1e-4,
            "column {c}: {} vs {num}",
            j.column(c)
        );
    }
    assert!(k.project(&Vector3::new(0.0, 0.0, -1.0)).is_none());
    assert!(k.project(&Vector3::new(0.0, 0.0, 0.0)).is_none());
}

#[test]
fn f32_view_opencv_centres_and_scaling() {
    let k = Pinhole::new(600.25, 600.5, 320.0, 240.0);
    let k32: Pinhole<f32> = k.to_f32();
    assert_eq!(
        k32.to_f64(),
        k,
        "values exact in f32 survive the round trip"
    );
    // Pixel (0, 0) of an OpenCV calibration has its centre at (0, 0);
    // here at (0.5, 0.5), so the principal point moves by half a pixel.
    let cv = Pinhole::from_opencv(600.0, 600.0, 319.5, 239.5);
    assert_eq!((cv.cx, cv.cy), (320.0, 240.0));
    let cv32 = Pinhole::<f32>::from_opencv(600.0, 600.0, 319.5, 239.5);
    assert_eq!(cv32.to_f64(), cv);
    // The centre of the top-left pixel projects through the same ray at
    // every resolution: continuous coordinates scale exactly.
    let half = k.scaled(0.5, 0.5);
    let p = k.unproject(0.5, 0.5, 1.0);
    let uv = half.project(&p).unwrap();
    assert!((uv.x - 0.25).abs() < 1e-12 && (uv.y - 0.25).abs() < 1e-12);
    let c = pixel_centre(641, 640);
    assert_eq!((c.x, c.y), (1.5, 1.5));
    assert_eq!(k.unproject_pixel(641, 640, 2.0), k.unproject(1.5, 1.5, 2.0));
}

#[test]
fn validation_names_the_values() {
    assert!(Pinhole::new(500.0, 500.0, 320.0, 240.0).validate().is_ok());
    for bad in [
        Pinhole::new(0.0, 500.0, 320.0, 240.0),
        Pinhole::new(500.0, -1.0, 320.0, 240.0),
        Pinhole::new(500.0, 500.0, f64::NAN, 240.0),
        Pinhole::new(f64::INFINITY, 500.0, 320.0, 240.0),
    ] {
        let GeomError::Invalid(m) = bad.validate().unwrap_err() else {
            panic!("wrong variant");
        };
        assert!(m.contains("fx = ") && m.contains("positive"), "{m}");
    }
    assert!(
        Pinhole::<f32>::new(500.0, 500.0, f32::NAN, 1.0)
            .validate()
            .is_err()
    );
}

#[test]
fn atomic_write_replaces_and_cleans_up() {
    let dir = std::env::temp_dir().join(format!("gsgtrack-geom-io-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("model.ply");
    assert_eq!(temporary_path(&path), dir.join("model.ply.tmp"));
    write_atomic(&path, b"first").unwrap();
    write_atomic(&path, b"second").unwrap();
    assert_eq!(std::fs::read(&path).unwrap(), b"second");
    assert!(!temporary_path(&path).exists());
    // A writer that fails mid-way leaves the old file and no temporary.
    let err = write_atomic_with(&path, |w| {
        use std::io::Write;
        w.write_all(b"half")?;
        Err(std::io::Error::other("encoder failed"))
    })
    .unwrap_err();
    assert_eq!(err.to_string(), "encoder failed");
    assert_eq!(std::fs::read(&path).unwrap(), b"second");
    assert!(!temporary_path(&path).exists());
    // A missing folder is an error, not a panic.
    assert!(write_atomic(&dir.join("missing/x.txt"), b"x").is_err());
    // What a kill between write and rename leaves: the temporary is swept,
    // the targets and other files stay.
    std::fs::write(temporary_path(&path), b"half").unwrap();
    std::fs::write(dir.join("000004.txt.tmp"), b"1 0").unwrap();
    std::fs::write(dir.join(".tmp"), b"not ours").unwrap();
    std::fs::create_dir_all(dir.join("folder.tmp")).unwrap();
    assert_eq!(remove_temporaries(&dir).unwrap(), 2);
    assert!(!temporary_path(&path).exists());
    assert!(!dir.join("000004.txt.tmp").exists());
    assert_eq!(std::fs::read(&path).unwrap(), b"second");
    assert!(dir.join(".tmp").exists() && dir.join("folder.tmp").is_dir());
    assert_eq!(remove_temporaries(&dir.join("missing")).unwrap(), 0);
    std::fs::remove_dir_all(&dir).unwrap();
}
