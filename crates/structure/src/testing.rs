//! Synthetic structure-graph scenes with known geometry, for tests and
//! benchmarks of the structure graph, the pruners and the tracker: an
//! ellipsoid with three different semi-axes (no continuous symmetry, so
//! every pose is observable; its 180-degree flips about the axes are the
//! symmetric ambiguities a pair prior can fall into).

use gsgtrack_lie::rng::Rng;
use gsgtrack_lie::{Action, LieGroup, SE3, SO3, Sim3};
use nalgebra::{Matrix3, Vector3};

use crate::{Edge, Node, Pinhole, Pointmaps};

/// An ellipsoid `x^2/a^2 + y^2/b^2 + z^2/c^2 = 1` centred at the object
/// origin.
#[derive(Clone, Copy, Debug)]
pub struct Ellipsoid {
    /// Semi-axes `(a, b, c)`, metres.
    pub axes: Vector3<f64>,
}

impl Ellipsoid {
    /// Depth (camera z) of the first surface point along the ray
    /// through pixel position `(u, v)`, if the ray hits.
    pub fn depth(&self, k: &Pinhole, cam_from_obj: &SE3<f64>, u: f64, v: f64) -> Option<f64> {
        let obj_from_cam = cam_from_obj.inverse();
        let o = obj_from_cam.translation().component_div(&self.axes);
        let d = (obj_from_cam.rotation().to_matrix() * k.unproject(u, v, 1.0))
            .component_div(&self.axes);
        let (a, b, c) = (d.dot(&d), 2.0 * o.dot(&d), o.dot(&o) - 1.0);
        let disc = b * b - 4.0 * a * c;
        (disc >= 0.0)
            .then(|| (-b - disc.sqrt()) / (2.0 * a))
            .filter(|t| *t > 0.0)
    }

    /// Largest extent (twice the longest semi-axis).
    pub fn diameter(&self) -> f64 {
        2.0 * self.axes.max()
    }
}

/// `cam_from_obj` of a camera at `eye` (object frame) looking at the
/// origin with image-up roughly along `-up`.
pub fn look_at(eye: Vector3<f64>, up: Vector3<f64>) -> SE3<f64> {
    let z = (-eye).normalize();
    let x = up.cross(&z).normalize();
    let y = z.cross(&x);
    let obj_from_cam_r = Matrix3::from_columns(&[x, y, z]);
    let r = obj_from_cam_r.transpose();
    let rot = SO3::from_matrix(&r).unwrap_or_else(|_| SO3::identity());
    SE3::from_parts(rot, -(r * eye))
}

/// A node with the ellipsoid's exact depth and mask; confidence 1.
pub fn make_node(
    frame: usize,
    cam_from_obj: SE3<f64>,
    k: Pinhole,
    width: usize,
    height: usize,
    e: &Ellipsoid,
) -> Node {
    let mut depth = vec![0.0f32; width * height];
    for (i, d) in depth.iter_mut().enumerate() {
        let (u, v) = ((i % width) as f64 + 0.5, (i / width) as f64 + 0.5);
        *d = e.depth(&k, &cam_from_obj, u, v).unwrap_or(0.0) as f32;
    }
    let mask = depth.iter().map(|&d| d > 0.0).collect();
    Node {
        frame,
        cam_from_obj,
        intrinsics: k,
        width,
        height,
        mask,
        depth,
        confidence: vec![1.0; width * height],
    }
}

/// `node` (an exact [`make_node`]) moved to the wrong pose `start`, as a
/// tracker hands a keyframe to the geometric optimisation: its mask stays
/// the true view's, its depth is the ellipsoid rendered at `start`, inside
/// that mask (0 elsewhere).
pub fn displaced_node(node: &Node, start: SE3<f64>, e: &Ellipsoid) -> Node {
    let rendered = make_node(
        node.frame,
        start,
        node.intrinsics,
        node.width,
        node.height,
        e,
    );
    let mut out = node.clone();
    out.cam_from_obj = start;
    out.depth = rendered
        .depth
        .iter()
        .zip(&node.mask)
        .map(|(&d, &m)| if m { d } else { 0.0 })
        .collect();
    out
}

/// How a simulated pair prediction departs from the truth.
#[derive(Clone, Debug)]
pub struct PredictionNoise {
    /// The edge frame's scale relative to metres (a pair prior has no
    /// metric scale).
    pub scale: f64,
    /// Gaussian noise per coordinate, metres (before scaling).
    pub sigma: f64,
    /// Fraction of object pixels made outliers (moved by up to
    /// `outlier_offset` along random directions) that keep a high
    /// confidence.
    pub outlier_fraction: f64,
    /// Outlier displacement, metres.
    pub outlier_offset: f64,
    /// Confidence of object pixels (background pixels get 1).
    pub confidence: f32,
    /// Seed.
    pub seed: u64,
}

impl Default for PredictionNoise {
    fn default() -> Self {
        Self {
            scale: 1.7,
            sigma: 0.0005,
            outlier_fraction: 0.0,
            outlier_offset: 0.03,
            confidence: 5.0,
            seed: 1,
        }
    }
}

/// The edge a pair prior would predict for the true nodes `u` and `v`,
/// in the frame of camera `u` scaled by `noise.scale`, with its true
/// `world_from_edge`. `v_geometry_pose` is the pose used to place `v`'s
/// points (its true pose; a flipped one simulates a symmetry error).
pub fn make_edge(u: &Node, v: &Node, v_geometry_pose: &SE3<f64>, noise: &PredictionNoise) -> Edge {
    let mut rng = Rng::new(noise.seed);
    let cam_u_from_cam_v = u.cam_from_obj * v_geometry_pose.inverse();
    let mut predict = |n: &Node, to_edge: &SE3<f64>| -> (Vec<[f32; 3]>, Vec<f32>) {
        let mut pts = Vec::with_capacity(n.mask.len());
        let mut conf = Vec::with_capacity(n.mask.len());
        for i in 0..n.mask.len() {
            let (px, py) = ((i % n.width) as f64 + 0.5, (i / n.width) as f64 + 0.5);
            let on = n.mask[i];
            let d = if on { f64::from(n.depth[i]) } else { 1.0 };
            let mut p = to_edge.act(&n.intrinsics.unproject(px, py, d));
            if on {
                p += Vector3::new(rng.normal(), rng.normal(), rng.normal()) * noise.sigma;
                if rng.uniform() < noise.outlier_fraction {
                    let dir = Vector3::new(rng.normal(), rng.normal(), rng.normal()).normalize();
                    p += dir * noise.outlier_offset * (0.5 + 0.5 * rng.uniform());
                }
            }
            let p = p * noise.scale;
            pts.push([p.x as f32, p.y as f32, p.z as f32]);
            conf.push(if on { noise.confidence } else { 1.0 });
        }
        (pts, conf)
    };
    let (points_u, confidence_u) = predict(u, &SE3::identity());
    let (points_v, confidence_v) = predict(v, &cam_u_from_cam_v);
    let obj_from_cam_u = u.cam_from_obj.inverse();
    let world_from_edge = Sim3::new(
        *obj_from_cam_u.rotation(),
        *obj_from_cam_u.translation(),
        1.0 / noise.scale,
    )
    .unwrap_or_else(|_| Sim3::identity());
    Edge {
        maps: Pointmaps {
            points_u,
            points_v,
            confidence_u,
            confidence_v,
        },
        world_from_edge,
        measured_rotation: None,
    }
}

/// The ellipsoid of the crate's test scenes (semi-axes 6 x 4 x 3 cm).
pub fn test_ellipsoid() -> Ellipsoid {
    Ellipsoid {
        axes: Vector3::new(0.06, 0.04, 0.03),
    }
}

/// The camera `deg` degrees around the vertical axis of a ring 0.45 m from
/// the object, a little above it, looking at the origin.
pub fn ring_view(deg: f64) -> SE3<f64> {
    let a = deg.to_radians();
    look_at(
        Vector3::new(0.45 * a.sin(), -0.12, -0.45 * a.cos()),
        Vector3::new(0.0, -1.0, 0.0),
    )
}

/// The scene of `gsgtrack bench structure`: node 100 (the current one, at
/// `width x height`) starts 3 degrees and 1 cm off its true pose, with the
/// depth of that wrong pose's render, and joins `edges` reference nodes
/// (0, 1, ... at +-20, +-40, +-60 degrees around it) by noisy predictions
/// (0.3 mm, 5% outliers), each edge aligned to its reference.
pub fn bench_scene(
    edges: usize,
    width: usize,
    height: usize,
) -> Result<crate::StructureGraph, crate::StructureError> {
    let e = test_ellipsoid();
    let f = 280.0 * width as f64 / 128.0;
    let k = Pinhole::new(f, f, width as f64 / 2.0, height as f64 / 2.0);
    let cur = make_node(100, ring_view(0.0), k, width, height, &e);
    let mut g = crate::StructureGraph::new();
    let start = SE3::from_translation(Vector3::new(0.006, -0.004, 0.007))
        * cur.cam_from_obj
        * SE3::from_parts(SO3::exp(&Vector3::new(0.03, -0.03, 0.02)), Vector3::zeros());
    g.add_node(displaced_node(&cur, start, &e))?;
    for i in 0..edges {
        let deg = [-20.0, 20.0, -40.0, 40.0, 60.0, -60.0][i % 6];
        let r = make_node(i, ring_view(deg), k, width, height, &e);
        g.add_node(r.clone())?;
        let noise = PredictionNoise {
            sigma: 0.0003,
            outlier_fraction: 0.05,
            seed: i as u64,
            ..Default::default()
        };
        g.add_edge(i, 100, make_edge(&r, &cur, &cur.cam_from_obj, &noise))?;
        let s = crate::align_edge(&g, i, 100, 2.0, Some(100))?;
        if let Some(edge) = g.edge_mut(i, 100) {
            edge.world_from_edge = s;
        }
    }
    Ok(g)
}

/// What [`time_geometric_solvers`] measures.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SolverTiming {
    /// Residuals of the problem.
    pub residuals: usize,
    /// Depth variables of the problem.
    pub depth_variables: usize,
    /// Median time with the Schur complement, milliseconds.
    pub schur_ms: f64,
    /// Median time with the plain sparse Cholesky, milliseconds.
    pub sparse_ms: f64,
}

/// `gsgtrack bench structure`'s case: the geometric optimisation of
/// [`bench_scene`]`(edges, width, height)` (depth stride 2, exactly
/// `iterations` Gauss-Newton steps so that both solvers do the same work),
/// with the Schur complement and with a plain sparse Cholesky, each the
/// median of `repeat` (at least 1) runs on a fresh copy.
pub fn time_geometric_solvers(
    edges: usize,
    width: usize,
    height: usize,
    iterations: usize,
    repeat: usize,
) -> Result<SolverTiming, crate::StructureError> {
    use crate::{GeometricParams, GeometricSolver, optimize_current};
    let base = bench_scene(edges, width, height)?;
    let mut ms = [0.0; 2];
    let mut last = None;
    for (k, solver) in [GeometricSolver::Schur, GeometricSolver::Sparse]
        .into_iter()
        .enumerate()
    {
        let params = GeometricParams {
            depth_stride: 2,
            max_iterations: iterations,
            relative_error_tol: 0.0,
            linear_solver: solver,
            ..Default::default()
        };
        let mut times = Vec::new();
        for _ in 0..repeat.max(1) {
            let mut g = base.clone();
            let t0 = std::time::Instant::now();
            last = Some(optimize_current(&mut g, 100, &params)?);
            times.push(t0.elapsed().as_secs_f64() * 1e3);
        }
        times.sort_by(f64::total_cmp);
        ms[k] = times[times.len() / 2];
    }
    let r = last.ok_or(crate::StructureError::UnknownFrame(100))?;
    Ok(SolverTiming {
        residuals: r.residuals,
        depth_variables: r.depth_variables,
        schur_ms: ms[0],
        sparse_ms: ms[1],
    })
}

/// `gsgtrack bench structure`'s table: [`time_geometric_solvers`] for
/// every depth resolution (`(width, height)` of the depth grid, stride 2)
/// and edge count, as Markdown rows with the Schur / sparse time ratio
/// measured in the same run. An edge count of 0 is an error.
pub fn geometric_bench_table(
    edges: &[usize],
    resolutions: &[(usize, usize)],
    iterations: usize,
    repeat: usize,
) -> Result<String, crate::StructureError> {
    // Checked before anything is timed.
    if edges.contains(&0) {
        return Err(crate::StructureError::Size(
            "a benchmark case needs at least 1 edge".into(),
        ));
    }
    let mut t = String::from(
        "| edges | depth resolution | residuals | depth variables | Schur ms | plain sparse ms | Schur / sparse |\n|---|---|---|---|---|---|---|\n",
    );
    for &(dw, dh) in resolutions {
        for &n in edges {
            let r = time_geometric_solvers(n, dw * 2, dh * 2, iterations, repeat)?;
            t += &format!(
                "| {n} | {dw}x{dh} | {} | {} | {:.1} | {:.1} | {:.2} |\n",
                r.residuals,
                r.depth_variables,
                r.schur_ms,
                r.sparse_ms,
                r.schur_ms / r.sparse_ms
            );
        }
    }
    Ok(t)
}
