//! The small g2o benchmarks reproduce GTSAM 4.3's initial and final errors
//! (LM and GN, default parameters) from `fixtures/gtsam_reference.json`.

#![allow(clippy::unwrap_used)] // test code: a panic is the failure report

use std::path::Path;

use gsgtrack_graph::g2o::G2oGraph;
use gsgtrack_graph::optimizer::{GaussNewton, LevenbergMarquardt, Optimizer};
use gsgtrack_graph::{FactorGraph, Values};
use serde_json::Value;

fn load(file: &str) -> (G2oGraph, FactorGraph, Values) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(file);
    let g2o = G2oGraph::read(&path).unwrap();
    let (mut graph, values) = g2o.to_factor_graph().unwrap();
    g2o.add_gtsam_prior(&mut graph, &values).unwrap();
    (g2o, graph, values)
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

#[test]
fn errors_match_gtsam() {
    let reference: Value =
        serde_json::from_str(include_str!("fixtures/gtsam_reference.json")).unwrap();
    for case in reference["cases"].as_array().unwrap() {
        let file = case["file"].as_str().unwrap();
        let (g2o, graph, values) = load(file);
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

        let (_, lm) = LevenbergMarquardt::new()
            .optimize(&graph, values.clone())
            .unwrap();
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

        let (_, gn) = GaussNewton::new().optimize(&graph, values).unwrap();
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
