//! Chordal initialisation of pose graphs (rotations first).
//!
//! Pose-graph optimisation from odometry can stall in a poor local minimum
//! (GTSAM's LM on `torus3D` and `sphere_bignoise_vertex3`). The chordal
//! relaxation (Martinez-Cantin/Carlone et al.; GTSAM's
//! `InitializePose3`) avoids it: first solve for the rotations as
//! unconstrained matrices by linear least squares on
//! `R_j - R_i R_ij = 0` (each row of `R` is an independent 3-vector
//! problem), project every estimate to the nearest rotation, then solve
//! the translations by linear least squares on
//! `t_j - t_i - R_i t_ij = 0` with the rotations fixed. Both are single
//! sparse linear solves through this crate's solver, with one anchor
//! vertex held at its given pose. The result seeds Gauss-Newton or LM.

use gsgtrack_lie::{SE2, SE3, SO2, SO3};
use nalgebra::{DMatrix, Matrix2, Matrix3, SVector, Vector2, Vector3};

use crate::factor::LinearFactor;
use crate::g2o::{G2oGraph, G2oPose};
use crate::optimizer::{GaussNewton, NonlinearParams, Optimizer};
use crate::{FactorGraph, GraphError, Key, NoiseModel, Values};

/// Solves the linear problem `graph` (vector variables, one anchor fixed)
/// with one Gauss-Newton step from `initial`.
fn solve_linear(graph: &FactorGraph, initial: Values) -> Result<Values, GraphError> {
    let params = NonlinearParams {
        max_iterations: 1,
        ..Default::default()
    };
    let (values, _) = GaussNewton::with_solver(params, crate::linear::SparseCholesky::new())
        .optimize(graph, initial)?;
    Ok(values)
}

/// Nearest rotation in the Frobenius norm (SVD, determinant corrected).
fn project_to_so3(m: &Matrix3<f64>) -> Matrix3<f64> {
    let svd = m.svd(true, true);
    let (u, vt) = (
        svd.u.unwrap_or_else(Matrix3::identity),
        svd.v_t.unwrap_or_else(Matrix3::identity),
    );
    let mut d = Matrix3::identity();
    if (u * vt).determinant() < 0.0 {
        d[(2, 2)] = -1.0;
    }
    u * d * vt
}

/// Isotropic weight of a rotation information block: its mean eigenvalue.
fn rotation_weight(info: &DMatrix<f64>, offset: usize, dim: usize) -> f64 {
    let mut tr = 0.0;
    for i in 0..dim {
        tr += info[(offset + i, offset + i)];
    }
    (tr / dim as f64).max(1e-12)
}

/// Chordal initialisation of every vertex of `g2o`, anchored at the vertex
/// `anchor` (kept at its pose in the file). Only the edges are used; the
/// file's vertex poses other than the anchor's are ignored.
pub fn chordal_initialization(g2o: &G2oGraph, anchor: u64) -> Result<Values, GraphError> {
    let anchor_pose = g2o
        .vertices
        .iter()
        .find(|(id, _)| *id == anchor)
        .map(|(_, p)| *p)
        .ok_or(GraphError::MissingFixed(Key(anchor)))?;
    match anchor_pose {
        G2oPose::SE3(a) => chordal_se3(g2o, anchor, &a),
        G2oPose::SE2(a) => chordal_se2(g2o, anchor, &a),
    }
}

fn chordal_se3(g2o: &G2oGraph, anchor: u64, anchor_pose: &SE3<f64>) -> Result<Values, GraphError> {
    let ra = anchor_pose.rotation().matrix();
    // Rotation stage: for row k, x_j = R_ij^T x_i with x = row k of R.
    let mut rows: Vec<Vec<Vector3<f64>>> = Vec::with_capacity(3);
    let index: std::collections::HashMap<u64, usize> = g2o
        .vertices
        .iter()
        .enumerate()
        .map(|(i, (id, _))| (*id, i))
        .collect();
    for k in 0..3 {
        let mut graph = FactorGraph::new();
        for e in &g2o.edges {
            let G2oPose::SE3(z) = e.measurement else {
                return Err(mixed());
            };
            let rz = z.rotation().matrix();
            let w = rotation_weight(&e.information, 3, 3);
            let noise = NoiseModel::isotropic(3, 1.0 / w.sqrt())?;
            graph.add(LinearFactor::<3>::new(
                vec![
                    (Key(e.from), -rz.transpose()),
                    (Key(e.to), Matrix3::identity()),
                ],
                Vector3::zeros(),
                noise,
            )?);
        }
        graph.fix(Key(anchor));
        let mut init = Values::new();
        for (id, _) in &g2o.vertices {
            let v: Vector3<f64> = if *id == anchor {
                ra.row(k).transpose()
            } else {
                Vector3::zeros()
            };
            init.insert(Key(*id), v);
        }
        let sol = solve_linear(&graph, init)?;
        rows.push(
            g2o.vertices
                .iter()
                .map(|(id, _)| sol.get::<Vector3<f64>>(Key(*id)).copied())
                .collect::<Result<_, _>>()?,
        );
    }
    let rotations: Vec<Matrix3<f64>> = (0..g2o.vertices.len())
        .map(|i| {
            let m = Matrix3::from_rows(&[
                rows[0][i].transpose(),
                rows[1][i].transpose(),
                rows[2][i].transpose(),
            ]);
            project_to_so3(&m)
        })
        .collect();
    // Translation stage: t_j - t_i = R_i t_ij, information rotated to the world frame.
    let mut graph = FactorGraph::new();
    for e in &g2o.edges {
        let G2oPose::SE3(z) = e.measurement else {
            return Err(mixed());
        };
        let ri = rotations[index[&e.from]];
        let info_t: Matrix3<f64> = e.information.fixed_view::<3, 3>(0, 0).into();
        let world_info = ri * info_t * ri.transpose();
        let noise =
            NoiseModel::from_information(&DMatrix::from_column_slice(3, 3, world_info.as_slice()))?;
        graph.add(LinearFactor::<3>::new(
            vec![
                (Key(e.from), -Matrix3::identity()),
                (Key(e.to), Matrix3::identity()),
            ],
            ri * z.translation(),
            noise,
        )?);
    }
    graph.fix(Key(anchor));
    let mut init = Values::new();
    for (id, _) in &g2o.vertices {
        let t = if *id == anchor {
            *anchor_pose.translation()
        } else {
            Vector3::zeros()
        };
        init.insert(Key(*id), t);
    }
    let sol = solve_linear(&graph, init)?;
    let mut out = Values::new();
    for (i, (id, _)) in g2o.vertices.iter().enumerate() {
        let t = *sol.get::<Vector3<f64>>(Key(*id))?;
        let pose = if *id == anchor {
            *anchor_pose
        } else {
            SE3::from_parts(SO3::from_matrix_unchecked(&rotations[i]), t)
        };
        out.insert(Key(*id), pose);
    }
    Ok(out)
}

fn mixed() -> GraphError {
    GraphError::InvalidNoise("mixed 2D/3D edges".into())
}

/// 2D: rotations as unit complex numbers `z_j = z_i z_ij` (linear in
/// `z_i` as 2-vectors), normalised, then translations as in 3D.
fn chordal_se2(g2o: &G2oGraph, anchor: u64, anchor_pose: &SE2<f64>) -> Result<Values, GraphError> {
    let complex = |c: f64, s: f64| Matrix2::new(c, -s, s, c);
    let index: std::collections::HashMap<u64, usize> = g2o
        .vertices
        .iter()
        .enumerate()
        .map(|(i, (id, _))| (*id, i))
        .collect();
    let mut graph = FactorGraph::new();
    for e in &g2o.edges {
        let G2oPose::SE2(z) = e.measurement else {
            return Err(mixed());
        };
        let (c, s) = z.rotation().cos_sin();
        let w = rotation_weight(&e.information, 2, 1);
        graph.add(LinearFactor::<2>::new(
            vec![
                (Key(e.from), -complex(c, s)),
                (Key(e.to), Matrix2::identity()),
            ],
            Vector2::zeros(),
            NoiseModel::isotropic(2, 1.0 / w.sqrt())?,
        )?);
    }
    graph.fix(Key(anchor));
    let (ca, sa) = anchor_pose.rotation().cos_sin();
    let mut init = Values::new();
    for (id, _) in &g2o.vertices {
        let v = if *id == anchor {
            Vector2::new(ca, sa)
        } else {
            Vector2::zeros()
        };
        init.insert(Key(*id), v);
    }
    let sol = solve_linear(&graph, init)?;
    let rotations: Vec<SO2<f64>> = g2o
        .vertices
        .iter()
        .map(|(id, _)| {
            let v = sol.get::<SVector<f64, 2>>(Key(*id))?;
            SO2::from_cos_sin(v.x, v.y).or_else(|_| Ok(SO2::from_angle(0.0)))
        })
        .collect::<Result<_, GraphError>>()?;
    let mut graph = FactorGraph::new();
    for e in &g2o.edges {
        let G2oPose::SE2(z) = e.measurement else {
            return Err(mixed());
        };
        let ri = rotations[index[&e.from]].matrix();
        let info_t: Matrix2<f64> = e.information.fixed_view::<2, 2>(0, 0).into();
        let world = ri * info_t * ri.transpose();
        graph.add(LinearFactor::<2>::new(
            vec![
                (Key(e.from), -Matrix2::identity()),
                (Key(e.to), Matrix2::identity()),
            ],
            ri * z.translation(),
            NoiseModel::from_information(&DMatrix::from_column_slice(2, 2, world.as_slice()))?,
        )?);
    }
    graph.fix(Key(anchor));
    let mut init = Values::new();
    for (id, _) in &g2o.vertices {
        let t = if *id == anchor {
            *anchor_pose.translation()
        } else {
            Vector2::zeros()
        };
        init.insert(Key(*id), t);
    }
    let sol = solve_linear(&graph, init)?;
    let mut out = Values::new();
    for (i, (id, _)) in g2o.vertices.iter().enumerate() {
        let pose = if *id == anchor {
            *anchor_pose
        } else {
            SE2::from_parts(rotations[i], *sol.get::<Vector2<f64>>(Key(*id))?)
        };
        out.insert(Key(*id), pose);
    }
    Ok(out)
}
