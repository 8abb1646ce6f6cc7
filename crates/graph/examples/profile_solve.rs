//! Times the phases of one LM run on a g2o file (development aid):
//! `cargo run --release -p gsgtrack-graph --example profile_solve FILE`.

use gsgtrack_graph::g2o::G2oGraph;
use gsgtrack_graph::optimizer::{LevenbergMarquardt, Optimizer};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let path = std::env::args().nth(1).ok_or("usage: profile_solve FILE")?;
    let g2o = G2oGraph::read(&path)?;
    let (mut graph, values) = g2o.to_factor_graph()?;
    g2o.add_gtsam_prior(&mut graph, &values)?;
    let (_, report) = LevenbergMarquardt::new().optimize(&graph, values)?;
    let solves: usize = report.history.iter().map(|h| h.solves).sum();
    println!(
        "{path}: final {:.9}, {} iterations, {solves} solves, {} unknowns",
        report.final_error, report.iterations, report.unknowns
    );
    let t = report.timings;
    println!(
        "total {:?}: setup {:?} linearize {:?} solve {:?} ({:?} per solve) error {:?} retract {:?}",
        t.total,
        t.setup,
        t.linearize,
        t.solve,
        t.solve / solves.max(1) as u32,
        t.error,
        t.retract
    );
    Ok(())
}
