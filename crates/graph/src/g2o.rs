//! g2o pose-graph files: reading, writing, and conversion to a factor graph.
//!
//! Supported lines (one element per line, whitespace-separated; blank
//! lines and `#` comments are skipped; anything else is an error naming the
//! line):
//!
//! * `VERTEX_SE2 id x y theta` (and the legacy `VERTEX2`)
//! * `EDGE_SE2 i j dx dy dtheta I11 I12 I13 I22 I23 I33` (and `EDGE2`): the
//!   upper triangle of the 3x3 information matrix in `(x, y, theta)` order,
//!   which is also GTSAM's and ours.
//! * `VERTEX_SE3:QUAT id x y z qx qy qz qw`
//! * `EDGE_SE3:QUAT i j x y z qx qy qz qw` + the 21 entries of the upper
//!   triangle of the 6x6 information matrix in g2o's `[t, q]` order.
//! * `FIX id [id ...]`: vertices held constant.
//!
//! **Information order.** g2o orders the 3D information `[t, q]`, where the
//! rotation block refers to the quaternion's vector part. GTSAM's
//! `readG2o` permutes it to its `[omega, v]` tangent order and uses the
//! rotation block for the rotation vector as it is (no factor for
//! `q ~ phi / 2`). Our tangent is `(rho, phi)`, translation first, the same
//! order as g2o's, so the matrix is used unpermuted; like GTSAM we apply the
//! rotation block to `phi` directly, so errors equal GTSAM's.

use std::collections::HashSet;
use std::fmt::Write as _;
use std::path::Path;

use gsgtrack_lie::{SE2, SE3, SO3};
use nalgebra::{DMatrix, Vector3};

use crate::factor::{BetweenFactor, PriorFactor};
use crate::{FactorGraph, GraphError, Key, NoiseModel, Values};

/// Errors reading or converting a g2o file.
#[derive(Debug, thiserror::Error)]
pub enum G2oError {
    /// The file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// A line could not be parsed.
    #[error("{origin}:{line}: {message}")]
    Parse {
        /// File name or other origin.
        origin: String,
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        message: String,
    },
    /// The file has no vertices.
    #[error("{0}: no vertices")]
    Empty(String),
}

/// A pose of a 2D or 3D graph.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum G2oPose {
    /// `VERTEX_SE2` / `EDGE_SE2`.
    SE2(SE2<f64>),
    /// `VERTEX_SE3:QUAT` / `EDGE_SE3:QUAT`.
    SE3(SE3<f64>),
}

/// An edge: a measurement of `pose_from^-1 * pose_to` with its information.
#[derive(Clone, Debug)]
pub struct G2oEdge {
    /// Source vertex id.
    pub from: u64,
    /// Target vertex id.
    pub to: u64,
    /// The relative pose.
    pub measurement: G2oPose,
    /// Information matrix in our tangent order (`[t, phi]`, equal to g2o's).
    pub information: DMatrix<f64>,
    /// 1-based line number in the file it came from (0 if built in code).
    pub line: usize,
}

/// The contents of a g2o file.
#[derive(Clone, Debug, Default)]
pub struct G2oGraph {
    /// Vertices in file order.
    pub vertices: Vec<(u64, G2oPose)>,
    /// Edges in file order.
    pub edges: Vec<G2oEdge>,
    /// Fixed vertex ids, in file order.
    pub fixed: Vec<u64>,
}

struct LineReader<'a> {
    origin: &'a str,
    line: usize,
}

impl LineReader<'_> {
    fn err(&self, message: impl Into<String>) -> G2oError {
        G2oError::Parse {
            origin: self.origin.to_string(),
            line: self.line,
            message: message.into(),
        }
    }

    fn numbers(&self, tag: &str, fields: &[&str], expected: usize) -> Result<Vec<f64>, G2oError> {
        if fields.len() != expected {
            return Err(self.err(format!(
                "{tag} takes {expected} numbers after the tag, found {}",
                fields.len()
            )));
        }
        fields
            .iter()
            .map(|f| {
                let v: f64 = f
                    .parse()
                    .map_err(|_| self.err(format!("{tag}: '{f}' is not a number")))?;
                if v.is_finite() {
                    Ok(v)
                } else {
                    Err(self.err(format!("{tag}: non-finite value '{f}'")))
                }
            })
            .collect()
    }

    fn id(&self, tag: &str, field: &str) -> Result<u64, G2oError> {
        field.parse().map_err(|_| {
            self.err(format!(
                "{tag}: '{field}' is not a vertex id (a non-negative integer)"
            ))
        })
    }

    fn se3(&self, tag: &str, v: &[f64]) -> Result<SE3<f64>, G2oError> {
        let r = SO3::from_quat_xyzw([v[3], v[4], v[5], v[6]])
            .map_err(|e| self.err(format!("{tag}: {e}")))?;
        Ok(SE3::from_parts(r, Vector3::new(v[0], v[1], v[2])))
    }
}

/// Fills a symmetric matrix from its upper triangle in row order.
fn from_upper(n: usize, upper: &[f64]) -> DMatrix<f64> {
    let mut m = DMatrix::zeros(n, n);
    let mut k = 0;
    for i in 0..n {
        for j in i..n {
            m[(i, j)] = upper[k];
            m[(j, i)] = upper[k];
            k += 1;
        }
    }
    m
}

impl G2oGraph {
    /// Parses g2o text; `origin` names it in errors.
    pub fn parse(text: &str, origin: &str) -> Result<Self, G2oError> {
        let mut g = G2oGraph::default();
        let mut ids = HashSet::new();
        let mut is_3d: Option<bool> = None;
        for (i, raw) in text.lines().enumerate() {
            let r = LineReader {
                origin,
                line: i + 1,
            };
            let line = raw.split('#').next().unwrap_or("").trim();
            if line.is_empty() {
                continue;
            }
            let fields: Vec<&str> = line.split_whitespace().collect();
            let (tag, rest) = (fields[0], &fields[1..]);
            let dim_of_tag = match tag {
                "VERTEX_SE2" | "VERTEX2" | "EDGE_SE2" | "EDGE2" => Some(false),
                "VERTEX_SE3:QUAT" | "EDGE_SE3:QUAT" => Some(true),
                _ => None,
            };
            if let (Some(d), Some(prev)) = (dim_of_tag, is_3d)
                && d != prev
            {
                return Err(r.err(format!("{tag} mixes 2D and 3D elements in one graph")));
            }
            if dim_of_tag.is_some() {
                is_3d = dim_of_tag;
            }
            match tag {
                "VERTEX_SE2" | "VERTEX2" | "VERTEX_SE3:QUAT" => {
                    let Some(first) = rest.first() else {
                        return Err(r.err(format!("{tag} needs a vertex id")));
                    };
                    let id = r.id(tag, first)?;
                    let pose = if tag == "VERTEX_SE3:QUAT" {
                        G2oPose::SE3(r.se3(tag, &r.numbers(tag, &rest[1..], 7)?)?)
                    } else {
                        let v = r.numbers(tag, &rest[1..], 3)?;
                        G2oPose::SE2(SE2::new(v[0], v[1], v[2]))
                    };
                    if !ids.insert(id) {
                        return Err(r.err(format!("vertex {id} is defined twice")));
                    }
                    g.vertices.push((id, pose));
                }
                "EDGE_SE2" | "EDGE2" | "EDGE_SE3:QUAT" => {
                    if rest.len() < 2 {
                        return Err(r.err(format!("{tag} needs two vertex ids")));
                    }
                    let (from, to) = (r.id(tag, rest[0])?, r.id(tag, rest[1])?);
                    for v in [from, to] {
                        if !ids.contains(&v) {
                            return Err(r.err(format!(
                                "{tag} {from} {to}: vertex {v} is not defined above this line"
                            )));
                        }
                    }
                    if from == to {
                        return Err(r.err(format!("{tag} connects vertex {from} to itself")));
                    }
                    let (measurement, information) = if tag == "EDGE_SE3:QUAT" {
                        let v = r.numbers(tag, &rest[2..], 7 + 21)?;
                        (G2oPose::SE3(r.se3(tag, &v[..7])?), from_upper(6, &v[7..]))
                    } else {
                        let v = r.numbers(tag, &rest[2..], 3 + 6)?;
                        (
                            G2oPose::SE2(SE2::new(v[0], v[1], v[2])),
                            from_upper(3, &v[3..]),
                        )
                    };
                    NoiseModel::from_information(&information)
                        .map_err(|e| r.err(format!("{tag} {from} {to}: {e}")))?;
                    g.edges.push(G2oEdge {
                        from,
                        to,
                        measurement,
                        information,
                        line: i + 1,
                    });
                }
                "FIX" => {
                    if rest.is_empty() {
                        return Err(r.err("FIX needs at least one vertex id"));
                    }
                    for f in rest {
                        let id = r.id(tag, f)?;
                        if !ids.contains(&id) {
                            return Err(r.err(format!(
                                "FIX {id}: vertex {id} is not defined above this line"
                            )));
                        }
                        g.fixed.push(id);
                    }
                }
                other => {
                    return Err(r.err(format!(
                        "unsupported element '{other}' (supported: VERTEX_SE2, EDGE_SE2, \
                         VERTEX_SE3:QUAT, EDGE_SE3:QUAT, FIX, VERTEX2, EDGE2)"
                    )));
                }
            }
        }
        if g.vertices.is_empty() {
            return Err(G2oError::Empty(origin.to_string()));
        }
        Ok(g)
    }

    /// Reads a g2o file.
    pub fn read(path: impl AsRef<Path>) -> Result<Self, G2oError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| G2oError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Self::parse(&text, &path.display().to_string())
    }

    /// Whether the graph is 3D.
    pub fn is_3d(&self) -> bool {
        matches!(self.vertices.first(), Some((_, G2oPose::SE3(_))))
    }

    /// g2o text: vertices, edges, then `FIX` lines, with numbers printed in
    /// their shortest exact form (reading it back gives the same values).
    pub fn to_g2o_string(&self) -> String {
        let mut s = String::new();
        for (id, pose) in &self.vertices {
            match pose {
                G2oPose::SE2(p) => {
                    let t = p.translation();
                    let _ = writeln!(s, "VERTEX_SE2 {id} {} {} {}", t.x, t.y, p.angle());
                }
                G2oPose::SE3(p) => {
                    let _ = writeln!(s, "VERTEX_SE3:QUAT {id} {}", se3_fields(p));
                }
            }
        }
        for e in &self.edges {
            let info = upper_fields(&e.information);
            match e.measurement {
                G2oPose::SE2(p) => {
                    let t = p.translation();
                    let _ = writeln!(
                        s,
                        "EDGE_SE2 {} {} {} {} {} {info}",
                        e.from,
                        e.to,
                        t.x,
                        t.y,
                        p.angle()
                    );
                }
                G2oPose::SE3(p) => {
                    let _ = writeln!(
                        s,
                        "EDGE_SE3:QUAT {} {} {} {info}",
                        e.from,
                        e.to,
                        se3_fields(&p)
                    );
                }
            }
        }
        for id in &self.fixed {
            let _ = writeln!(s, "FIX {id}");
        }
        s
    }

    /// Writes the graph to `path` atomically (temporary file, then rename).
    pub fn write(&self, path: impl AsRef<Path>) -> Result<(), G2oError> {
        let path = path.as_ref();
        let io = |source| G2oError::Io {
            path: path.display().to_string(),
            source,
        };
        gsgtrack_geom::io::write_atomic(path, self.to_g2o_string().as_bytes()).map_err(io)
    }

    /// The same graph with vertex poses taken from `values` (edges and
    /// fixed vertices unchanged).
    pub fn with_values(&self, values: &Values) -> Result<Self, GraphError> {
        let mut out = self.clone();
        for (id, pose) in &mut out.vertices {
            *pose = match pose {
                G2oPose::SE2(_) => G2oPose::SE2(*values.get::<SE2<f64>>(Key(*id))?),
                G2oPose::SE3(_) => G2oPose::SE3(*values.get::<SE3<f64>>(Key(*id))?),
            };
        }
        Ok(out)
    }

    /// A factor graph with one between factor per edge (Gaussian noise from
    /// the edge information, in file order) and the vertices as initial
    /// values (key = vertex id); `FIX` vertices are held constant.
    pub fn to_factor_graph(&self) -> Result<(FactorGraph, Values), G2oError> {
        let mut values = Values::new();
        for (id, pose) in &self.vertices {
            match pose {
                G2oPose::SE2(p) => values.insert(Key(*id), *p),
                G2oPose::SE3(p) => values.insert(Key(*id), *p),
            };
        }
        let mut graph = FactorGraph::new();
        for e in &self.edges {
            let wrap = |err: GraphError| G2oError::Parse {
                origin: "edge".into(),
                line: e.line,
                message: err.to_string(),
            };
            let noise = NoiseModel::from_information(&e.information).map_err(wrap)?;
            let (i, j) = (Key(e.from), Key(e.to));
            match e.measurement {
                G2oPose::SE2(z) => {
                    graph.add(BetweenFactor::<SE2<f64>, 3>::new(i, j, z, noise).map_err(wrap)?)
                }
                G2oPose::SE3(z) => {
                    graph.add(BetweenFactor::<SE3<f64>, 6>::new(i, j, z, noise).map_err(wrap)?)
                }
            };
        }
        for id in &self.fixed {
            graph.fix(Key(*id));
        }
        Ok((graph, values))
    }

    /// Adds the prior that GTSAM's g2o examples and this project's solver
    /// benchmark (`scripts/gtsam_g2o.py`) use: on the smallest vertex id, at its
    /// initial value, with variances `1e-6` (rotation) and `1e-4`
    /// (translation) in 3D, `[1e-6, 1e-6, 1e-8]` for `(x, y, theta)` in 2D.
    /// Returns the key it anchors.
    pub fn add_gtsam_prior(
        &self,
        graph: &mut FactorGraph,
        values: &Values,
    ) -> Result<Key, GraphError> {
        let key = self
            .vertices
            .iter()
            .map(|(id, _)| *id)
            .min()
            .map(Key)
            .ok_or(GraphError::InvalidNoise("graph has no vertices".into()))?;
        if self.is_3d() {
            // Our order (rho, phi): translation variances first.
            let noise = NoiseModel::diagonal_variances(&[1e-4, 1e-4, 1e-4, 1e-6, 1e-6, 1e-6])?;
            graph.add(PriorFactor::<SE3<f64>, 6>::new(
                key,
                *values.get::<SE3<f64>>(key)?,
                noise,
            )?);
        } else {
            let noise = NoiseModel::diagonal_variances(&[1e-6, 1e-6, 1e-8])?;
            graph.add(PriorFactor::<SE2<f64>, 3>::new(
                key,
                *values.get::<SE2<f64>>(key)?,
                noise,
            )?);
        }
        Ok(key)
    }
}

fn se3_fields(p: &SE3<f64>) -> String {
    let t = p.translation();
    let [x, y, z, w] = p.rotation().to_quat_xyzw();
    format!("{} {} {} {x} {y} {z} {w}", t.x, t.y, t.z)
}

fn upper_fields(m: &DMatrix<f64>) -> String {
    let n = m.nrows();
    let mut parts = Vec::with_capacity(n * (n + 1) / 2);
    for i in 0..n {
        for j in i..n {
            parts.push(m[(i, j)].to_string());
        }
    }
    parts.join(" ")
}
