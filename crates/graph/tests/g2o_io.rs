//! g2o reading and writing: round trips and errors that name the line.

#![allow(clippy::unwrap_used)] // test code: a panic is the failure report

use gsgtrack_graph::Key;
use gsgtrack_graph::g2o::{G2oGraph, G2oPose, G2oReadOptions};
use gsgtrack_graph::init::chordal_initialization;
use gsgtrack_graph::optimizer::{LevenbergMarquardt, Optimizer};
use gsgtrack_lie::{LieGroup, SE2, SE3};
use nalgebra::{DMatrix, Vector3, Vector6};

fn fixture(name: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(name)
}

#[test]
fn round_trip_preserves_values() {
    // Numbers are written in their shortest exact form; the only change on
    // reading back is the rounding of angle -> (cos, sin) -> angle in SE(2)
    // (a few ulps).
    for f in ["tinyGrid3D.g2o", "intel.g2o", "w100_30.g2o"] {
        let g = G2oGraph::read(fixture(f)).unwrap();
        let back = G2oGraph::parse(&g.to_g2o_string(), "round trip").unwrap();
        assert_eq!(back.vertices.len(), g.vertices.len());
        assert_eq!(back.edges.len(), g.edges.len());
        for ((ia, a), (ib, b)) in g.vertices.iter().zip(&back.vertices) {
            assert_eq!(ia, ib);
            let d = match (a, b) {
                (G2oPose::SE2(a), G2oPose::SE2(b)) => a.local(b).amax(),
                (G2oPose::SE3(a), G2oPose::SE3(b)) => a.local(b).amax(),
                _ => f64::INFINITY,
            };
            assert!(d < 1e-14, "{f}: vertex {ia} moved by {d}");
        }
        for (a, b) in g.edges.iter().zip(&back.edges) {
            assert_eq!(
                (a.from, a.to, &a.information),
                (b.from, b.to, &b.information)
            );
        }
        let (ga, va) = g.to_factor_graph().unwrap();
        let (_, vb) = back.to_factor_graph().unwrap();
        let (ea, eb) = (ga.error(&va).unwrap(), ga.error(&vb).unwrap());
        assert!((ea - eb).abs() <= 1e-12 * ea, "{f}: {ea} vs {eb}");
    }
}

#[test]
fn written_solution_reads_back() {
    let g = G2oGraph::read(fixture("smallGrid3D.g2o")).unwrap();
    let (mut graph, values) = g.to_factor_graph().unwrap();
    g.add_gtsam_prior(&mut graph, &values).unwrap();
    let (out, report) = LevenbergMarquardt::new().optimize(&graph, values).unwrap();
    let dir = std::env::temp_dir().join(format!("gsg-g2o-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("out.g2o");
    g.with_values(&out).unwrap().write(&path).unwrap();
    assert!(
        !path.with_extension("g2o.tmp").exists(),
        "no temporary file left"
    );
    let back = G2oGraph::read(&path).unwrap();
    let (mut g2, v2) = back.to_factor_graph().unwrap();
    back.add_gtsam_prior(&mut g2, &v2).unwrap();
    assert!((g2.error(&v2).unwrap() - report.final_error).abs() < 1e-9 * report.final_error);
    std::fs::remove_dir_all(&dir).unwrap();
}

fn parse_err(text: &str) -> String {
    G2oGraph::parse(text, "bad.g2o").unwrap_err().to_string()
}

#[test]
fn malformed_input_names_the_line() {
    let v = "VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 1 0 0\n";
    let info = "1 0 0 1 0 1";
    let cases = [
        (
            format!("{v}EDGE_SE2 0 1 1 0 0 {info} 7\n"),
            "bad.g2o:3",
            "takes 9 numbers",
        ),
        (
            format!("{v}EDGE_SE2 0 1 1 0 x {info}\n"),
            "bad.g2o:3",
            "'x' is not a number",
        ),
        (
            format!("{v}EDGE_SE2 0 1 1 0 0 1 2 0 1 0 1\n"),
            "bad.g2o:3",
            "not positive definite",
        ),
        (
            format!("{v}EDGE_SE2 0 1 1 0 0 1 0 0 -1 0 1\n"),
            "bad.g2o:3",
            "must be positive",
        ),
        (
            format!("{v}EDGE_SE2 0 1 1 0 nan {info}\n"),
            "bad.g2o:3",
            "non-finite",
        ),
        (
            format!("{v}VERTEX_SE2 1 2 0 0\n"),
            "bad.g2o:3",
            "defined twice",
        ),
        (
            format!("{v}VERTEX_XY 2 1 1\n"),
            "bad.g2o:3",
            "unsupported element 'VERTEX_XY'",
        ),
        (
            format!("{v}VERTEX_SE3:QUAT 2 0 0 0 0 0 0 1\n"),
            "bad.g2o:3",
            "mixes 2D and 3D",
        ),
        (
            "VERTEX_SE3:QUAT 0 0 0 0 0 0 0 0\n".to_string(),
            "bad.g2o:1",
            "zero norm",
        ),
        (
            format!("{v}FIX 9\n"),
            "bad.g2o:3",
            "vertex 9 is not defined",
        ),
        (
            format!("{v}EDGE_SE2 -1 1 1 0 0 {info}\n"),
            "bad.g2o:3",
            "not a vertex id",
        ),
    ];
    for (text, line, what) in cases {
        let e = parse_err(&text);
        assert!(
            e.starts_with(line) && e.contains(what),
            "expected '{line}: ...{what}...', got '{e}'"
        );
    }
    assert!(parse_err("# only a comment\n\n").contains("no vertices"));
    let e = G2oGraph::read("/nonexistent/file.g2o")
        .unwrap_err()
        .to_string();
    assert!(e.contains("/nonexistent/file.g2o"), "{e}");
}

#[test]
fn legacy_tags_comments_and_fix_are_read() {
    let text = "# w100-style\nVERTEX2 0 0 0 0\nVERTEX2 1 1 0 0.1 # trailing comment\nEDGE2 0 1 1 0 0.1 1 0 0 1 0 1\nFIX 0\n";
    let g = G2oGraph::parse(text, "legacy").unwrap();
    assert_eq!(
        (g.vertices.len(), g.edges.len(), g.fixed.clone()),
        (2, 1, vec![0])
    );
    let (graph, values) = g.to_factor_graph().unwrap();
    assert!(graph.fixed_keys().contains(&Key(0)));
    assert!(graph.error(&values).unwrap() < 1e-20);
}

#[test]
fn information_is_used_in_our_tangent_order() {
    // A 3D edge whose only error is a rotation about z by 0.1 rad, with
    // information 25 on the rotation and 100 on the translation (g2o's
    // [t, q] order): error 0.5 * 25 * 0.1^2, as GTSAM's readG2o gives.
    let z = SE3::<f64>::identity();
    let x1 = SE3::exp(&Vector6::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.1));
    let mut info = DMatrix::<f64>::identity(6, 6) * 100.0;
    for i in 3..6 {
        info[(i, i)] = 25.0;
    }
    let g = G2oGraph {
        vertices: vec![(0, G2oPose::SE3(SE3::identity())), (1, G2oPose::SE3(x1))],
        edges: vec![gsgtrack_graph::g2o::G2oEdge {
            from: 0,
            to: 1,
            measurement: G2oPose::SE3(z),
            information: info,
            line: 0,
        }],
        ..Default::default()
    };
    let g = G2oGraph::parse(&g.to_g2o_string(), "rt").unwrap();
    let (graph, values) = g.to_factor_graph().unwrap();
    assert!((graph.error(&values).unwrap() - 0.5 * 25.0 * 0.01).abs() < 1e-12);
}

#[test]
fn chordal_initialisation_recovers_consistent_graphs_and_helps_lm() {
    // Noise-free graph: the chordal estimate is exact.
    let truth: Vec<SE3<f64>> = (0..12)
        .map(|i| {
            let a = i as f64 * 0.5;
            SE3::exp(&Vector6::new(
                a.cos() * 3.0,
                a.sin() * 3.0,
                0.1 * a,
                0.3 * a.sin(),
                0.2,
                a,
            ))
        })
        .collect();
    let mut g = G2oGraph::default();
    for (i, p) in truth.iter().enumerate() {
        // Deliberately wrong vertex poses: chordal ignores them.
        g.vertices.push((
            i as u64,
            G2oPose::SE3(if i == 0 { *p } else { SE3::identity() }),
        ));
    }
    for i in 0..12usize {
        for j in [(i + 1) % 12, (i + 3) % 12] {
            g.edges.push(gsgtrack_graph::g2o::G2oEdge {
                from: i as u64,
                to: j as u64,
                measurement: G2oPose::SE3(truth[i].between(&truth[j])),
                information: DMatrix::identity(6, 6),
                line: 0,
            });
        }
    }
    let init = chordal_initialization(&g, 0).unwrap();
    for (i, p) in truth.iter().enumerate() {
        let est = init.get::<SE3<f64>>(Key(i as u64)).unwrap();
        assert!(est.local(p).amax() < 1e-9, "pose {i}: {:?}", est.local(p));
    }
    // 2D as well.
    let truth2: Vec<SE2<f64>> = (0..10)
        .map(|i| SE2::new(i as f64, (i as f64).sin(), 0.4 * i as f64))
        .collect();
    let mut g2 = G2oGraph::default();
    for (i, p) in truth2.iter().enumerate() {
        g2.vertices.push((
            i as u64,
            G2oPose::SE2(if i == 0 { *p } else { SE2::identity() }),
        ));
    }
    for i in 0..9usize {
        g2.edges.push(gsgtrack_graph::g2o::G2oEdge {
            from: i as u64,
            to: i as u64 + 1,
            measurement: G2oPose::SE2(truth2[i].between(&truth2[i + 1])),
            information: DMatrix::identity(3, 3),
            line: 0,
        });
    }
    let init2 = chordal_initialization(&g2, 0).unwrap();
    for (i, p) in truth2.iter().enumerate() {
        assert!(
            init2
                .get::<SE2<f64>>(Key(i as u64))
                .unwrap()
                .local(p)
                .amax()
                < 1e-9
        );
    }
    // On smallGrid3D chordal + LM reaches GTSAM's optimum.
    let g = G2oGraph::read(fixture("smallGrid3D.g2o")).unwrap();
    let (mut graph, values) = g.to_factor_graph().unwrap();
    g.add_gtsam_prior(&mut graph, &values).unwrap();
    let init = chordal_initialization(&g, 0).unwrap();
    let (_, r) = LevenbergMarquardt::new().optimize(&graph, init).unwrap();
    assert!(
        (r.final_error - 517.925335).abs() < 1e-6 * 517.925335,
        "{}",
        r.final_error
    );
    let _ = Vector3::<f64>::zeros();
}

#[test]
fn edge_only_files_chain_the_edges_as_gtsam_does() {
    // GTSAM's rule, in file order: a missing source starts at the identity,
    // a missing target at source * measurement. Vertex 2 is defined below
    // the edges that use it: its VERTEX line wins, wherever it stands.
    let info = "100 0 0 100 0 400";
    let text = format!(
        "EDGE_SE2 0 1 1 0.1 0.2 {info}\nEDGE_SE2 1 2 1 -0.1 0.1 {info}\nEDGE_SE2 2 3 0.9 0.2 0.3 {info}\n\
         EDGE_SE2 5 4 0.5 0.5 0.5 {info}\nVERTEX_SE2 2 7 7 0\nFIX 5\n"
    );
    let g = G2oGraph::parse(&text, "edges").unwrap();
    assert_eq!(g.chained, vec![0, 1, 3, 5, 4]);
    assert_eq!(g.fixed, vec![5]);
    let pose = |id: u64| match g.vertices.iter().find(|v| v.0 == id).unwrap().1 {
        G2oPose::SE2(p) => p,
        G2oPose::SE3(_) => unreachable!(),
    };
    let z01 = SE2::new(1.0, 0.1, 0.2);
    assert!(pose(0).log().norm() < 1e-15);
    assert!(pose(1).compose(&z01.inverse()).log().norm() < 1e-12);
    assert!(
        pose(2)
            .compose(&SE2::new(7.0, 7.0, 0.0).inverse())
            .log()
            .norm()
            < 1e-12
    );
    let p3 = SE2::new(7.0, 7.0, 0.0).compose(&SE2::new(0.9, 0.2, 0.3));
    assert!(pose(3).compose(&p3.inverse()).log().norm() < 1e-12);
    assert!(pose(5).log().norm() < 1e-15);
    assert!(
        pose(4)
            .compose(&SE2::new(0.5, 0.5, 0.5).inverse())
            .log()
            .norm()
            < 1e-12
    );
    // The chained start is consistent with the chain: those edges have no
    // error; the factor graph holds every vertex.
    let (graph, values) = g.to_factor_graph().unwrap();
    assert_eq!(values.len(), 6);
    assert!(graph.error(&values).unwrap() > 0.0);

    // 3D: the same rule.
    let info6 = "100 0 0 0 0 0 100 0 0 0 0 100 0 0 0 100 0 0 100 0 100";
    let g3 = G2oGraph::parse(
        &format!("EDGE_SE3:QUAT 0 1 1 0 0 0 0 0.0998334 0.995004 {info6}\n"),
        "3d",
    )
    .unwrap();
    let (graph, values) = g3.to_factor_graph().unwrap();
    assert!(graph.error(&values).unwrap() < 1e-20);
    assert_eq!(g3.chained, vec![0, 1]);
}

#[test]
fn indefinite_information_is_refused_or_replaced_by_the_nearest_pd_matrix() {
    let text = "VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 1 0 0\nEDGE_SE2 0 1 1 0 0 100 200 0 100 0 400\n";
    let e = G2oGraph::parse(text, "ind.g2o").unwrap_err().to_string();
    assert!(
        e.starts_with("ind.g2o:3")
            && e.contains("not positive definite")
            && e.contains("-1.000e2")
            && e.contains("--nearest-pd-information"),
        "{e}"
    );
    let opts = G2oReadOptions {
        nearest_positive_definite: true,
    };
    let g = G2oGraph::parse_with(text, "ind.g2o", &opts).unwrap();
    assert_eq!(g.adjusted, vec![3]);
    // Eigenvalues 300 on (1, 1) / sqrt 2, -100 on (1, -1) / sqrt 2, 400 on
    // z: -100 is raised to 1e-9 * 400.
    let m = &g.edges[0].information;
    let f = 4e-7;
    let want = DMatrix::from_row_slice(
        3,
        3,
        &[
            150.0 + f / 2.0,
            150.0 - f / 2.0,
            0.0,
            150.0 - f / 2.0,
            150.0 + f / 2.0,
            0.0,
            0.0,
            0.0,
            400.0,
        ],
    );
    assert!((m - &want).amax() < 1e-9, "{m}");
    assert_eq!(m, &m.transpose());
    g.to_factor_graph().unwrap();
    // A matrix with no positive eigenvalue cannot be mended.
    let neg = text.replace("100 200 0 100 0 400", "-1 0 0 -1 0 -1");
    let e = G2oGraph::parse_with(&neg, "neg.g2o", &opts)
        .unwrap_err()
        .to_string();
    assert!(
        e.starts_with("neg.g2o:3") && e.contains("no eigenvalue is positive"),
        "{e}"
    );
}
