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
//! **Vertices anywhere, or none.** As GTSAM's `readG2o`, vertices are read
//! before edges wherever they stand in the file, and a vertex that no
//! `VERTEX` line defines gets its initial value by chaining the edges in
//! file order: an edge's missing source starts at the identity, its
//! missing target at `source * measurement` (GTSAM's rule for 2D files;
//! its 3D reader leaves such vertices without a value, so for 3D files the
//! same rule is ours). Edge-only files, the form of many public 2D sets,
//! therefore read as GTSAM reads them. [`G2oGraph::chained`] lists these
//! vertices.
//!
//! **Information that is not positive definite** is refused by default
//! with the line and the option that accepts it
//! ([`G2oReadOptions::nearest_positive_definite`], `solve-g2o
//! --nearest-pd-information`), which replaces the matrix by the nearest
//! positive-definite one in the Frobenius norm: its eigenvalues raised to
//! at least `1e-9` times the largest (listed in [`G2oGraph::adjusted`]).
//! GTSAM 4.3 takes such a matrix as it is and whitens with the factor of
//! Eigen's failed Cholesky decomposition, which is not a square root of it
//! (for `[[100, 200, 0], [200, 100, 0], [0, 0, 400]]` it whitens with
//! `[[10, 20, 0], [0, 100, 0], [0, 0, 400]]`, the unfactored remainder left
//! in place): a figure there would not mean anything to match.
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

use gsgtrack_lie::{LieGroup, SE2, SE3, SO3};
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
    /// The file has neither vertices nor edges.
    #[error("{0}: no vertices and no edges")]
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
    /// Vertices: the file's in file order, then the chained ones in the
    /// order the edges reached them.
    pub vertices: Vec<(u64, G2oPose)>,
    /// Edges in file order.
    pub edges: Vec<G2oEdge>,
    /// Fixed vertex ids, in file order.
    pub fixed: Vec<u64>,
    /// Vertices without a `VERTEX` line, initialised by chaining the edges
    /// (see the module docs), in that order.
    pub chained: Vec<u64>,
    /// Lines whose information matrix was replaced by the nearest
    /// positive-definite one ([`G2oReadOptions::nearest_positive_definite`]).
    pub adjusted: Vec<usize>,
}

/// How [`G2oGraph::parse_with`] reads a file.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct G2oReadOptions {
    /// Accept information matrices that are not positive definite,
    /// replacing each by the nearest positive-definite matrix (eigenvalues
    /// raised to at least `1e-9` times the largest); refused otherwise.
    pub nearest_positive_definite: bool,
}

/// The nearest positive-definite matrix to the symmetric `m` (Frobenius
/// norm, eigenvalues floored at `1e-9` times the largest), and its
/// smallest eigenvalue before; `None` when no eigenvalue is positive.
fn nearest_positive_definite(m: &DMatrix<f64>) -> Option<(DMatrix<f64>, f64)> {
    let eig = nalgebra::SymmetricEigen::new(m.clone());
    let max = eig.eigenvalues.max();
    if !(max > 0.0) {
        return None;
    }
    let min = eig.eigenvalues.min();
    let floor = 1e-9 * max;
    let d = DMatrix::from_diagonal(&eig.eigenvalues.map(|l| l.max(floor)));
    let out = &eig.eigenvectors * d * eig.eigenvectors.transpose();
    // Exactly symmetric (the product is only up to rounding).
    Some(((&out + out.transpose()) * 0.5, min))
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
    /// Parses g2o text; `origin` names it in errors. Information matrices
    /// that are not positive definite are refused; see
    /// [`Self::parse_with`].
    pub fn parse(text: &str, origin: &str) -> Result<Self, G2oError> {
        Self::parse_with(text, origin, &G2oReadOptions::default())
    }

    /// Parses g2o text under `opts`; `origin` names it in errors.
    pub fn parse_with(text: &str, origin: &str, opts: &G2oReadOptions) -> Result<Self, G2oError> {
        let mut g = G2oGraph::default();
        let mut ids = HashSet::new();
        let mut is_3d: Option<bool> = None;
        // FIX lines are checked once every vertex is known.
        let mut fixes: Vec<(u64, usize)> = Vec::new();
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
                    if from == to {
                        return Err(r.err(format!("{tag} connects vertex {from} to itself")));
                    }
                    let (measurement, mut information) = if tag == "EDGE_SE3:QUAT" {
                        let v = r.numbers(tag, &rest[2..], 7 + 21)?;
                        (G2oPose::SE3(r.se3(tag, &v[..7])?), from_upper(6, &v[7..]))
                    } else {
                        let v = r.numbers(tag, &rest[2..], 3 + 6)?;
                        (
                            G2oPose::SE2(SE2::new(v[0], v[1], v[2])),
                            from_upper(3, &v[3..]),
                        )
                    };
                    if let Err(e) = NoiseModel::from_information(&information) {
                        let nearest = nearest_positive_definite(&information);
                        match nearest {
                            Some((m, _)) if opts.nearest_positive_definite => {
                                information = m;
                                g.adjusted.push(i + 1);
                            }
                            Some((_, min)) => {
                                return Err(r.err(format!(
                                    "{tag} {from} {to}: {e} (smallest eigenvalue {min:.3e}); \
                                     `solve-g2o --nearest-pd-information` \
                                     (G2oReadOptions::nearest_positive_definite) uses the \
                                     nearest positive-definite matrix instead"
                                )));
                            }
                            None => {
                                return Err(r.err(format!(
                                    "{tag} {from} {to}: {e}; no eigenvalue is positive"
                                )));
                            }
                        }
                    }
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
                        fixes.push((r.id(tag, f)?, i + 1));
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
        if g.vertices.is_empty() && g.edges.is_empty() {
            return Err(G2oError::Empty(origin.to_string()));
        }
        g.chain_missing_vertices(&mut ids);
        for (id, line) in fixes {
            if !ids.contains(&id) {
                return Err(G2oError::Parse {
                    origin: origin.to_string(),
                    line,
                    message: format!("FIX {id}: vertex {id} is not defined and no edge reaches it"),
                });
            }
            g.fixed.push(id);
        }
        Ok(g)
    }

    /// Gives every vertex that no `VERTEX` line defines a value by chaining
    /// the edges in file order (see the module docs).
    fn chain_missing_vertices(&mut self, ids: &mut HashSet<u64>) {
        let mut poses: std::collections::HashMap<u64, G2oPose> =
            self.vertices.iter().copied().collect();
        for e in &self.edges {
            for (id, is_target) in [(e.from, false), (e.to, true)] {
                if ids.contains(&id) {
                    continue;
                }
                let pose = match (is_target, e.measurement, poses.get(&e.from)) {
                    (true, G2oPose::SE2(z), Some(G2oPose::SE2(p))) => G2oPose::SE2(p.compose(&z)),
                    (true, G2oPose::SE3(z), Some(G2oPose::SE3(p))) => G2oPose::SE3(p.compose(&z)),
                    (_, G2oPose::SE2(_), _) => G2oPose::SE2(SE2::identity()),
                    (_, G2oPose::SE3(_), _) => G2oPose::SE3(SE3::identity()),
                };
                ids.insert(id);
                poses.insert(id, pose);
                self.vertices.push((id, pose));
                self.chained.push(id);
            }
        }
    }

    /// Reads a g2o file (information that is not positive definite
    /// refused).
    pub fn read(path: impl AsRef<Path>) -> Result<Self, G2oError> {
        Self::read_with(path, &G2oReadOptions::default())
    }

    /// Reads a g2o file under `opts`.
    pub fn read_with(path: impl AsRef<Path>, opts: &G2oReadOptions) -> Result<Self, G2oError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| G2oError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Self::parse_with(&text, &path.display().to_string(), opts)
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
