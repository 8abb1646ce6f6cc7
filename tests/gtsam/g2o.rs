//! The g2o sets of `crates/graph/tests/fixtures` against GTSAM 4.3: the
//! frozen initial and final errors and iteration counts (LM and GN,
//! default parameters) of `tests/fixtures/gtsam/g2o_reference.json`, and a
//! live run of `scripts/gtsam_g2o.py --per-factor` comparing the initial,
//! per-factor and final errors and the iteration counts, for LM and GN and
//! with Huber losses.

use std::path::{Path, PathBuf};
use std::process::Command;

use gsgtrack_graph::factor::{BetweenFactor, Noise};
use gsgtrack_graph::g2o::{G2oGraph, G2oPose};
use gsgtrack_graph::g2o_solve::{G2oInit, G2oOptimizer, G2oSolveOptions, solve_g2o_file};
use gsgtrack_graph::optimizer::{GaussNewton, LevenbergMarquardt, Optimizer};
use gsgtrack_graph::robust::Huber;
use gsgtrack_graph::{FactorGraph, Key, NoiseModel, Values};
use gsgtrack_lie::{SE2, SE3};
use serde_json::Value;

fn fixture(name: &str) -> PathBuf {
    gsgtrack_tests::repo()
        .join("crates/graph/tests/fixtures")
        .join(name)
}

/// The g2o file at `path` as GTSAM's examples load it: the graph with the
/// prior on the smallest key, and the file's poses.
fn load(path: &Path) -> (G2oGraph, FactorGraph, Values) {
    let g2o = G2oGraph::read(path).unwrap();
    let (mut graph, values) = g2o.to_factor_graph().unwrap();
    g2o.add_gtsam_prior(&mut graph, &values).unwrap();
    (g2o, graph, values)
}

/// `tests/fixtures/gtsam/g2o_reference.json`: GTSAM 4.3's frozen figures.
fn reference() -> Value {
    serde_json::from_str(include_str!("../fixtures/gtsam/g2o_reference.json")).unwrap()
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

#[test]
fn errors_match_gtsam() {
    let reference = reference();
    for case in reference["cases"].as_array().unwrap() {
        let file = case["file"].as_str().unwrap();
        let (g2o, graph, values) = load(&fixture(file));
        assert_eq!(
            g2o.vertices.len() as u64,
            case["poses"].as_u64().unwrap(),
            "{file}"
        );
        assert_eq!(
            graph.len() as u64,
            case["factors"].as_u64().unwrap(),
            "{file}"
        );
        let e0 = graph.error(&values).unwrap();
        let want0 = case["initial_error"].as_f64().unwrap();
        // The table prints the initial error to 6 significant digits.
        assert!(
            rel(e0, want0) < 5e-6,
            "{file}: initial error {e0} vs GTSAM {want0}"
        );

        // The optimisers through `solve_g2o_file`, the path of
        // `gsgtrack solve-g2o` (file poses, GTSAM's prior, default
        // parameters).
        let solve = |optimizer| {
            solve_g2o_file(
                &fixture(file),
                &G2oSolveOptions {
                    optimizer,
                    ..Default::default()
                },
            )
            .unwrap()
        };
        let lm = solve(G2oOptimizer::Lm);
        assert_eq!(lm.file_error, e0, "{file}");
        assert_eq!((lm.poses, lm.factors), (g2o.vertices.len(), graph.len()));
        let want = case["lm_final"].as_f64().unwrap();
        // The LM figures are printed to 9 significant digits.
        assert!(
            rel(lm.final_error, want) < 1e-6,
            "{file}: LM final {} vs GTSAM {want}",
            lm.final_error
        );
        assert_eq!(
            lm.iterations as u64,
            case["lm_iterations"].as_u64().unwrap(),
            "{file}: LM iterations"
        );

        let gn = solve(G2oOptimizer::Gn);
        let want = case["gn_final"].as_f64().unwrap();
        assert!(
            rel(gn.final_error, want) < 1e-6,
            "{file}: GN final {} vs GTSAM {want}",
            gn.final_error
        );
        assert_eq!(
            gn.iterations as u64,
            case["gn_iterations"].as_u64().unwrap(),
            "{file}: GN iterations"
        );
        eprintln!(
            "{file}: initial {e0:.6} LM {:.9} ({} it) GN {:.12} ({} it)",
            lm.final_error, lm.iterations, gn.final_error, gn.iterations
        );
    }
}

#[test]
fn chordal_start_and_written_result() {
    // From the chordal start LM reaches GTSAM's optimum of the file start,
    // and the written graph, read back, sits at the reported final error.
    let reference = reference();
    let case = &reference["cases"][0];
    let file = case["file"].as_str().unwrap();
    let out = std::env::temp_dir().join(format!("gsgtrack-g2o-{}.g2o", std::process::id()));
    let s = solve_g2o_file(
        &fixture(file),
        &G2oSolveOptions {
            init: G2oInit::Chordal,
            out: Some(out.clone()),
            ..Default::default()
        },
    )
    .unwrap();
    let want = case["lm_final"].as_f64().unwrap();
    assert!(
        rel(s.final_error, want) < 1e-6,
        "{file}: chordal LM {} vs GTSAM {want}",
        s.final_error
    );
    assert!(
        s.initial_error < s.file_error,
        "the chordal start is better"
    );
    let (_, graph, values) = load(&out);
    let e = graph.error(&values).unwrap();
    let _ = std::fs::remove_file(&out);
    // The written poses are rounded to the file's digits.
    assert!(rel(e, s.final_error) < 1e-4, "{e} vs {}", s.final_error);
    let missing = solve_g2o_file(Path::new("/nonexistent/x.g2o"), &G2oSolveOptions::default())
        .unwrap_err()
        .to_string();
    assert!(missing.contains("/nonexistent/x.g2o"), "{missing}");
}

fn python() -> Option<std::ffi::OsString> {
    gsgtrack_lie::testing::python_or_skip("gtsam")
}

fn gtsam(python: &std::ffi::OsStr, file: &Path, extra: &[&str]) -> Value {
    let script = gsgtrack_tests::repo().join("scripts/gtsam_g2o.py");
    let out = Command::new(python)
        .arg(&script)
        .arg(file)
        .args(["--per-factor"])
        .args(extra)
        .output()
        .expect("cannot run the Python interpreter");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("script prints JSON")
}

/// Relative comparison, with an absolute floor of 1e-12 for factors whose
/// error is near zero (there the last digits of the relative pose dominate).
fn close(a: f64, b: f64, rel: f64) -> bool {
    (a - b).abs() <= (rel * b.abs()).max(1e-12)
}

fn compare(what: &str, ours: &[f64], theirs: &Value, rel: f64) {
    let theirs: Vec<f64> = theirs
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    assert_eq!(ours.len(), theirs.len(), "{what}: factor count");
    for (i, (a, b)) in ours.iter().zip(&theirs).enumerate() {
        assert!(
            close(*a, *b, rel),
            "{what}: factor {i}: ours {a} vs GTSAM {b}"
        );
    }
}

/// The fixture's graph with every edge's noise wrapped in `Huber(k)`, plus
/// the plain GTSAM-style prior.
fn robust_graph(g2o: &G2oGraph, k: f64) -> (FactorGraph, Values) {
    let (plain, values) = g2o.to_factor_graph().unwrap();
    drop(plain);
    let mut graph = FactorGraph::new();
    for e in &g2o.edges {
        let noise = Noise::from(NoiseModel::from_information(&e.information).unwrap())
            .with_robust(Huber(k));
        match e.measurement {
            G2oPose::SE2(z) => graph
                .add(BetweenFactor::<SE2<f64>, 3>::new(Key(e.from), Key(e.to), z, noise).unwrap()),
            G2oPose::SE3(z) => graph
                .add(BetweenFactor::<SE3<f64>, 6>::new(Key(e.from), Key(e.to), z, noise).unwrap()),
        };
    }
    g2o.add_gtsam_prior(&mut graph, &values).unwrap();
    (graph, values)
}

#[test]
fn g2o_fixtures_match_live_gtsam() {
    let Some(py) = python() else { return };
    for name in [
        "tinyGrid3D.g2o",
        "smallGrid3D.g2o",
        "w100_30.g2o",
        "intel.g2o",
    ] {
        let file = fixture(name);
        let (_, graph, values) = load(&file);
        for (opt, extra) in [("lm", ["--optimizer", "lm"]), ("gn", ["--optimizer", "gn"])] {
            let g = gtsam(&py, &file, &extra);
            assert_eq!(
                g["factors"].as_u64().unwrap() as usize,
                graph.len(),
                "{name}"
            );
            let e0 = graph.error(&values).unwrap();
            assert!(
                close(e0, g["initial_error"].as_f64().unwrap(), 1e-9),
                "{name}: initial {e0} vs {}",
                g["initial_error"]
            );
            compare(
                &format!("{name} initial"),
                &graph.factor_errors(&values).unwrap(),
                &g["initial_factor_errors"],
                1e-9,
            );
            let (out, report) = if opt == "lm" {
                LevenbergMarquardt::new()
                    .optimize(&graph, values.clone())
                    .unwrap()
            } else {
                GaussNewton::new().optimize(&graph, values.clone()).unwrap()
            };
            let gf = g["final_error"].as_f64().unwrap();
            assert!(
                close(report.final_error, gf, 1e-6),
                "{name} {opt}: final {} vs GTSAM {gf}",
                report.final_error
            );
            assert_eq!(
                report.iterations as u64,
                g["iterations"].as_u64().unwrap(),
                "{name} {opt}: iterations"
            );
            // Per-factor errors at the optimum: absolute 1e-6 of the total
            // (tiny factors are dominated by the solution's last digits).
            let ours = graph.factor_errors(&out).unwrap();
            let theirs: Vec<f64> = g["final_factor_errors"]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_f64().unwrap())
                .collect();
            for (i, (a, b)) in ours.iter().zip(&theirs).enumerate() {
                assert!(
                    (a - b).abs() <= 1e-6 * gf,
                    "{name} {opt}: final factor {i}: {a} vs {b}"
                );
            }
            eprintln!(
                "{name} {opt}: initial {e0:.9} final {:.9} ({} iterations) = GTSAM",
                report.final_error, report.iterations
            );
        }
    }
}

#[test]
fn huber_weighting_matches_live_gtsam() {
    let Some(py) = python() else { return };
    for (name, k) in [("smallGrid3D.g2o", 1.0), ("intel.g2o", 0.5)] {
        let file = fixture(name);
        let g2o = G2oGraph::read(&file).unwrap();
        let (graph, values) = robust_graph(&g2o, k);
        let g = gtsam(&py, &file, &["--robust", &format!("huber:{k}")]);
        compare(
            &format!("{name} huber initial"),
            &graph.factor_errors(&values).unwrap(),
            &g["initial_factor_errors"],
            1e-9,
        );
        let (_, report) = LevenbergMarquardt::new().optimize(&graph, values).unwrap();
        let gf = g["final_error"].as_f64().unwrap();
        assert!(
            close(report.final_error, gf, 1e-6),
            "{name} huber: final {} vs GTSAM {gf}",
            report.final_error
        );
        assert_eq!(
            report.iterations as u64,
            g["iterations"].as_u64().unwrap(),
            "{name} huber iterations"
        );
        eprintln!(
            "{name} huber({k}): final {:.9} = GTSAM {gf:.9}",
            report.final_error
        );
    }
}

#[test]
fn edge_only_2d_sets_match_live_gtsam() {
    // The 2D fixtures with their VERTEX lines removed: GTSAM's readG2o
    // chains the edges for initial values; so does our reader, and both
    // solve to the same error.
    let Some(py) = python() else { return };
    let dir = std::env::temp_dir().join(format!("gsg-edge-only-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for name in ["w100_30.g2o", "intel.g2o"] {
        let text = std::fs::read_to_string(fixture(name)).unwrap();
        let edges: String = text
            .lines()
            .filter(|l| !l.starts_with("VERTEX"))
            .map(|l| format!("{l}\n"))
            .collect();
        let file = dir.join(name);
        std::fs::write(&file, edges).unwrap();
        let ours = solve_g2o_file(&file, &G2oSolveOptions::default()).unwrap();
        let g = gtsam(&py, &file, &["--optimizer", "lm"]);
        let full = G2oGraph::read(fixture(name)).unwrap();
        assert_eq!(ours.poses, full.vertices.len(), "{name}");
        assert_eq!(ours.chained_vertices, ours.poses, "{name}");
        assert_eq!(g["poses"].as_u64().unwrap() as usize, ours.poses, "{name}");
        let g0 = g["initial_error"].as_f64().unwrap();
        assert!(
            close(ours.initial_error, g0, 1e-9),
            "{name}: initial {} vs GTSAM {g0}",
            ours.initial_error
        );
        let gf = g["final_error"].as_f64().unwrap();
        assert!(
            close(ours.final_error, gf, 1e-6),
            "{name}: final {} vs GTSAM {gf}",
            ours.final_error
        );
        eprintln!(
            "{name} without vertices: initial {:.9} final {:.9} = GTSAM {g0:.9} / {gf:.9}",
            ours.initial_error, ours.final_error
        );
    }
}
