//! The TOML configuration: the shipped files hold every hyper-parameter
//! (no key left to a hidden default), `configs/gsgtrack.toml` is exactly
//! `TrackerConfig::default()`, unknown keys and impossible values are
//! errors naming the field, and every ablation file parses.

#![allow(clippy::unwrap_used)] // test code: a panic is the failure report

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use gsgtrack_track::TrackerConfig;

fn configs() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs")
}

/// Every dotted key path of a TOML value (array-of-table entries by index).
fn keys(v: &toml::Value, prefix: &str, out: &mut BTreeSet<String>) {
    match v {
        toml::Value::Table(t) => {
            for (k, x) in t {
                keys(x, &format!("{prefix}{k}."), out);
            }
        }
        toml::Value::Array(a) if a.iter().all(toml::Value::is_table) && !a.is_empty() => {
            for (i, x) in a.iter().enumerate() {
                keys(x, &format!("{prefix}{i}."), out);
            }
        }
        _ => {
            out.insert(prefix.trim_end_matches('.').to_string());
        }
    }
}

#[test]
fn shipped_config_is_the_default_and_lists_every_parameter() {
    let path = configs().join("gsgtrack.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let cfg = TrackerConfig::load(&path).unwrap();
    assert_eq!(
        cfg,
        TrackerConfig::default(),
        "configs/gsgtrack.toml must equal TrackerConfig::default()"
    );
    let mut in_file = BTreeSet::new();
    keys(
        &toml::from_str::<toml::Value>(&text).unwrap(),
        "",
        &mut in_file,
    );
    let mut all = BTreeSet::new();
    keys(
        &toml::Value::try_from(TrackerConfig::default()).unwrap(),
        "",
        &mut all,
    );
    // prior.simulated is written as its profile's name and the values that
    // differ: the file must still list every one of them.
    keys(
        &toml::Value::try_from(gsgtrack_track::prior::SimulatedProfile::default()).unwrap(),
        "prior.simulated.",
        &mut all,
    );
    let missing: Vec<_> = all.difference(&in_file).collect();
    assert!(
        missing.is_empty(),
        "configs/gsgtrack.toml does not list {missing:?}"
    );
    // A serialised configuration reads back to itself.
    let again: TrackerConfig = toml::from_str(&toml::to_string(&cfg).unwrap()).unwrap();
    assert_eq!(again, cfg);
}

#[test]
fn demo_and_ablation_configs_parse_and_differ_where_they_say() {
    let demo = TrackerConfig::load(&configs().join("demo.toml")).unwrap();
    assert!(demo.crop.size[0] <= TrackerConfig::default().crop.size[0]);
    let dir = configs().join("ablations");
    let mut n = 0;
    for e in std::fs::read_dir(&dir).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "toml") {
            let c = TrackerConfig::load(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
            assert_ne!(
                c,
                TrackerConfig::default(),
                "{} changes nothing",
                p.display()
            );
            n += 1;
        }
    }
    assert!(
        n >= 5,
        "expected the paper's five ablations in {}, found {n}",
        dir.display()
    );
    let g = TrackerConfig::load(&dir.join("no_graph.toml")).unwrap();
    assert!(!g.graph.enabled);
    let s = TrackerConfig::load(&dir.join("silhouette.toml")).unwrap();
    assert!(s.tracking.silhouette && s.graph.enabled);
    // The truncated silhouette: the paper's term with the cap, nothing else.
    let t = TrackerConfig::load(&dir.join("silhouette_truncated.toml")).unwrap();
    let mut want = TrackerConfig::default();
    want.tracking.silhouette = true;
    want.tracking.silhouette_truncate_px = 3.0;
    assert_eq!(t, want);
    // The pointwise option: the default chain with the pointwise pruner
    // (at its own defaults) before pose consistency, nothing else changed.
    let p = TrackerConfig::load(&dir.join("with_pointwise_pruner.toml")).unwrap();
    let mut want = TrackerConfig::default();
    want.graph.pruners.pruners.insert(
        2,
        gsgtrack_prune::PrunerConfig::Pointwise(gsgtrack_prune::PointwisePruner::default()),
    );
    assert_eq!(p, want);
    // The pose-consistency options: each file is the default chain with
    // one switch on pose consistency.
    let one_switch = |file: &str, switch: fn(&mut gsgtrack_prune::PoseConsistencyPruner)| {
        let t = TrackerConfig::load(&dir.join(file)).unwrap();
        let mut want = TrackerConfig::default();
        let mut switched = 0;
        for p in &mut want.graph.pruners.pruners {
            if let gsgtrack_prune::PrunerConfig::PoseConsistency(pc) = p {
                switch(pc);
                switched += 1;
            }
        }
        assert_eq!(switched, 1, "{file}");
        assert_eq!(t, want, "{file}");
    };
    one_switch("no_translation_consensus.toml", |pc| {
        pc.translation_consensus = false
    });
    one_switch("with_rotation_explained_translation.toml", |pc| {
        pc.translation_allows_rotation = true
    });
    one_switch("with_lateral_translation.toml", |pc| {
        pc.translation_lateral_only = true
    });
    // The fused first view: the defaults with that one switch.
    let f = TrackerConfig::load(&dir.join("with_fused_first_view.toml")).unwrap();
    let mut want = TrackerConfig::default();
    want.init.fuse_first_view = true;
    assert_eq!(f, want);
    // Without rotation averaging: the defaults with that one switch.
    let r = TrackerConfig::load(&dir.join("no_rotation_averaging.toml")).unwrap();
    let mut want = TrackerConfig::default();
    assert!(want.graph.rotation_averaging.enabled);
    want.graph.rotation_averaging.enabled = false;
    assert_eq!(r, want);
    // Without rotation-only pairs: the defaults with that one switch.
    let o = TrackerConfig::load(&dir.join("no_rotation_only_pairs.toml")).unwrap();
    let mut want = TrackerConfig::default();
    assert!(want.graph.rotation_averaging.dropped_on_translation);
    want.graph.rotation_averaging.dropped_on_translation = false;
    assert_eq!(o, want);
    // The tracked distance kept whole: the defaults with that one value.
    let d = TrackerConfig::load(&dir.join("no_distance_share.toml")).unwrap();
    let mut want = TrackerConfig::default();
    assert!(want.graph.distance_share > 0.0);
    want.graph.distance_share = 0.0;
    assert_eq!(d, want);
    // Pruning as before the surround: the defaults with those two switches.
    let s = TrackerConfig::load(&dir.join("no_surround_pruning.toml")).unwrap();
    let mut want = TrackerConfig::default();
    assert!(want.mapping.prune_surround > 1.0 && want.mapping.prune_majority_of_judged);
    want.mapping.prune_surround = 0.0;
    want.mapping.prune_majority_of_judged = false;
    assert_eq!(s, want);
}

#[test]
fn unknown_keys_and_bad_values_are_errors_naming_the_field() {
    let err = TrackerConfig::from_toml("[tracking]\niteratons = 5\n", "x.toml")
        .unwrap_err()
        .to_string();
    assert!(err.contains("x.toml") && err.contains("iteratons"), "{err}");
    let err = TrackerConfig::from_toml("sede = 1\n", "x.toml")
        .unwrap_err()
        .to_string();
    assert!(err.contains("sede"), "{err}");
    let err = TrackerConfig::from_toml("[crop]\nsize = [8, 8]\n", "x.toml")
        .unwrap_err()
        .to_string();
    assert!(err.contains("crop.size"), "{err}");
    let err = TrackerConfig::from_toml("[tracking]\nlr_translation = -1.0\n", "x.toml")
        .unwrap_err()
        .to_string();
    assert!(err.contains("tracking.lr_translation"), "{err}");
    let err = TrackerConfig::from_toml(
        "[prior.simulated]\ngarbage_rate = 0.8\nflip_rate = 0.5\n",
        "x.toml",
    )
    .unwrap_err()
    .to_string();
    assert!(
        err.contains("prior.simulated") && err.contains("garbage_rate"),
        "{err}"
    );
    let err = TrackerConfig::from_toml("[[graph.pruners.pruners]]\nkind = \"magic\"\n", "x.toml")
        .unwrap_err()
        .to_string();
    assert!(err.contains("magic"), "{err}");
    let err = TrackerConfig::from_toml("[tracking\n", "x.toml")
        .unwrap_err()
        .to_string();
    assert!(err.contains("x.toml"), "{err}");
    let err = TrackerConfig::load(Path::new("/nonexistent/c.toml"))
        .unwrap_err()
        .to_string();
    assert!(err.contains("/nonexistent/c.toml"), "{err}");
    // A partial file takes the defaults for the rest.
    let c = TrackerConfig::from_toml("[tracking]\nsilhouette = false\n", "x.toml").unwrap();
    assert!(!c.tracking.silhouette);
    assert_eq!(c.mapping, TrackerConfig::default().mapping);
}

#[test]
fn overrides_set_typed_values_by_dotted_key() {
    let base = TrackerConfig::default();
    let cfg = base
        .with_overrides(&[
            "tracking.iterations=30",
            "graph.enabled = false",
            "crop.size=[96, 80]",
            "mapping.lr_means=1e-4",
            "renderer=cpu",
            "scale.source=object_diameter",
            "scale.diameter=0.2",
            "mapping.density.max_gaussians=5000",
        ])
        .unwrap();
    assert_eq!(cfg.tracking.iterations, 30);
    assert!(!cfg.graph.enabled);
    assert_eq!(cfg.crop.size, [96, 80]);
    assert_eq!(cfg.mapping.lr_means, 1e-4);
    assert_eq!(cfg.renderer, gsgtrack_splat::Backend::Cpu);
    assert_eq!(
        cfg.scale,
        gsgtrack_track::config::ScaleConfig::ObjectDiameter { diameter: 0.2 }
    );
    assert_eq!(cfg.mapping.density.max_gaussians, Some(5000));
    // Everything else stays; no override is the identity.
    assert_eq!(cfg.keyframe, base.keyframe);
    assert_eq!(base.with_overrides::<&str>(&[]).unwrap(), base);
    // A later override wins.
    let twice = base.with_overrides(&["seed=1", "seed=7"]).unwrap();
    assert_eq!(twice.seed, 7);
}

#[test]
fn bad_overrides_are_refused_naming_the_override() {
    let base = TrackerConfig::default();
    let err = |s: &str| base.with_overrides(&[s]).unwrap_err().to_string();
    let e = err("tracking.iteratons=30");
    assert!(
        e.contains("--set tracking.iteratons=30") && e.contains("iteratons"),
        "{e}"
    );
    let e = err("trackin.iterations=30");
    assert!(e.contains("trackin"), "{e}");
    let e = err("tracking.iterations=fast");
    assert!(e.contains("--set tracking.iterations=fast"), "{e}");
    let e = err("seed.x=1");
    assert!(e.contains("'seed' is a value, not a section"), "{e}");
    let e = err("tracking.iterations");
    assert!(e.contains("expected key=value"), "{e}");
    let e = err("tracking..iterations=3");
    assert!(e.contains("not a dotted key"), "{e}");
    // Well-typed but impossible: validation names the field.
    let e = err("crop.size=[8, 8]");
    assert!(e.contains("crop.size must be at least 16 x 16"), "{e}");
    let e = err("mapping.ssim_weight=1.5");
    assert!(e.contains("mapping.ssim_weight must be in [0, 1]"), "{e}");
    let e = err("tracking.velocity_span=0");
    assert!(
        e.contains("tracking.velocity_span must be at least 1"),
        "{e}"
    );
    let e = err("mapping.final_lr_means_fraction=0");
    assert!(
        e.contains("mapping.final_lr_means_fraction must be in (0, 1]"),
        "{e}"
    );
    let e = err("mapping.prune_surround=-3.0");
    assert!(
        e.contains("mapping.prune_surround must be in [0, 100]"),
        "{e}"
    );
    let e = err("graph.distance_share=1.5");
    assert!(
        e.contains("graph.distance_share must be in [0, 1], got 1.5"),
        "{e}"
    );
    let e = err("tracking.silhouette_truncate_px=-1.0");
    assert!(
        e.contains("tracking.silhouette_truncate_px must be >= 0, got -1"),
        "{e}"
    );
}
