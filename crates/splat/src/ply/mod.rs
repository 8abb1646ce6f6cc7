//! PLY files in the standard 3DGS layout (as written by the reference
//! implementation and opened by SuperSplat and other viewers):
//!
//! `x y z nx ny nz f_dc_0 f_dc_1 f_dc_2 f_rest_0 .. f_rest_{3(K-1)-1}
//! opacity scale_0 scale_1 scale_2 rot_0 rot_1 rot_2 rot_3`
//!
//! with `f_dc = (rgb - 0.5) / C0`, `f_rest` channel-major
//! (`f_rest[c * (K - 1) + k]` for band coefficient `k` of channel `c`),
//! `opacity` a logit, `scale_*` log-scales and `rot_*` the quaternion
//! `[w, x, y, z]`. Writing is binary little-endian; reading accepts binary
//! (either endianness) and ASCII files with `float` or `double`
//! properties in any order (extra properties are ignored).

use std::io::Write;
use std::path::Path;

use crate::sh::C0;
use crate::{GaussianModel, SplatError};

mod read;
pub use read::{PlyData, VertexTable, read_ply, read_vertex_table};

fn err(path: &str, message: impl Into<String>) -> SplatError {
    SplatError::Ply {
        path: path.to_string(),
        message: message.into(),
    }
}

/// Property names in the order they are written.
fn layout(rest: usize) -> Vec<String> {
    let mut names: Vec<String> = [
        "x", "y", "z", "nx", "ny", "nz", "f_dc_0", "f_dc_1", "f_dc_2",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    names.extend((0..rest).map(|i| format!("f_rest_{i}")));
    names.extend(
        [
            "opacity", "scale_0", "scale_1", "scale_2", "rot_0", "rot_1", "rot_2", "rot_3",
        ]
        .iter()
        .map(|s| s.to_string()),
    );
    names
}

/// The PLY bytes of `model`.
pub fn to_bytes(model: &GaussianModel) -> Vec<u8> {
    let k = model.sh_rest_len();
    let bands = k / 3;
    let names = layout(k);
    let mut out = Vec::with_capacity(64 * names.len() + model.len() * names.len() * 4);
    let _ = writeln!(
        out,
        "ply\nformat binary_little_endian 1.0\ncomment gsgtrack-rs 3DGS model"
    );
    let _ = writeln!(out, "element vertex {}", model.len());
    for n in &names {
        let _ = writeln!(out, "property float {n}");
    }
    let _ = writeln!(out, "end_header");
    for i in 0..model.len() {
        let mut row: Vec<f32> = Vec::with_capacity(names.len());
        row.extend(model.means[i]);
        row.extend([0.0, 0.0, 0.0]);
        row.extend(model.colors[i].map(|c| (c - 0.5) / C0));
        let rest = &model.sh_rest[i * k..(i + 1) * k];
        for c in 0..3 {
            for b in 0..bands {
                row.push(rest[b * 3 + c]);
            }
        }
        row.push(model.opacity_logits[i]);
        row.extend(model.log_scales[i]);
        row.extend(model.rotations[i]);
        for v in row {
            out.extend_from_slice(&v.to_le_bytes());
        }
    }
    out
}

/// Writes `model` to `path` atomically (temporary file, then rename).
pub fn write(model: &GaussianModel, path: impl AsRef<Path>) -> Result<(), SplatError> {
    let path = path.as_ref();
    let p = path.display().to_string();
    model.validate()?;
    gsgtrack_geom::io::write_atomic(path, &to_bytes(model)).map_err(|e| err(&p, e.to_string()))
}

/// Parses a 3DGS PLY; `origin` names the file in errors.
pub fn from_bytes(bytes: &[u8], origin: &str) -> Result<GaussianModel, SplatError> {
    let table = read_vertex_table(bytes, origin)?;
    let required = [
        "x", "y", "z", "f_dc_0", "f_dc_1", "f_dc_2", "opacity", "scale_0", "scale_1", "scale_2",
        "rot_0", "rot_1", "rot_2", "rot_3",
    ];
    let mut idx = Vec::new();
    for r in required {
        idx.push(
            table
                .column(r)
                .ok_or_else(|| err(origin, format!("missing property '{r}' (not a 3DGS PLY?)")))?,
        );
    }
    let rest_n = (0..)
        .take_while(|i| table.column(&format!("f_rest_{i}")).is_some())
        .count();
    let degree = match rest_n {
        0 => 0,
        9 => 1,
        24 => 2,
        45 => 3,
        other => {
            return Err(err(
                origin,
                format!("{other} f_rest properties: expected 0, 9, 24 or 45"),
            ));
        }
    };
    let rest_idx: Vec<usize> = (0..rest_n)
        .filter_map(|i| table.column(&format!("f_rest_{i}")))
        .collect();
    let bands = rest_n / 3;
    let mut model = GaussianModel::new(degree)?;
    for v in 0..table.rows {
        let g = |k: usize| table.get(v, idx[k]) as f32;
        model.means.push([g(0), g(1), g(2)]);
        model.colors.push([g(3), g(4), g(5)].map(|d| 0.5 + C0 * d));
        model.opacity_logits.push(g(6));
        model.log_scales.push([g(7), g(8), g(9)]);
        model.rotations.push([g(10), g(11), g(12), g(13)]);
        for b in 0..bands {
            for c in 0..3 {
                model
                    .sh_rest
                    .push(table.get(v, rest_idx[c * bands + b]) as f32);
            }
        }
    }
    model.validate().map_err(|e| err(origin, e.to_string()))?;
    Ok(model)
}

/// A point cloud read from a PLY file.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PointCloud {
    /// Positions.
    pub points: Vec<[f32; 3]>,
    /// Colours in `[0, 1]`, if the file has `red green blue`.
    pub colors: Option<Vec<[f32; 3]>>,
}

/// Points (and colours, if the file has `red green blue`) of any vertex
/// PLY, e.g. a fused point cloud or a 3DGS model (its means).
pub fn read_points(path: impl AsRef<Path>) -> Result<PointCloud, SplatError> {
    let path = path.as_ref();
    let p = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|e| err(&p, e.to_string()))?;
    let t = read_vertex_table(&bytes, &p)?;
    let (x, y, z) = match (t.column("x"), t.column("y"), t.column("z")) {
        (Some(x), Some(y), Some(z)) => (x, y, z),
        _ => return Err(err(&p, "missing x, y or z")),
    };
    let pts: Vec<[f32; 3]> = (0..t.rows)
        .map(|v| [t.get(v, x) as f32, t.get(v, y) as f32, t.get(v, z) as f32])
        .collect();
    if pts.iter().flatten().any(|v| !v.is_finite()) {
        return Err(err(&p, "a point is NaN or infinite"));
    }
    let colors = match (t.column("red"), t.column("green"), t.column("blue")) {
        (Some(r), Some(g), Some(b)) => Some(
            (0..t.rows)
                .map(|v| {
                    [
                        t.get(v, r) as f32 / 255.0,
                        t.get(v, g) as f32 / 255.0,
                        t.get(v, b) as f32 / 255.0,
                    ]
                })
                .collect(),
        ),
        _ => None,
    };
    Ok(PointCloud {
        points: pts,
        colors,
    })
}

/// Writes a point cloud (binary little-endian, `x y z` floats and
/// `red green blue` bytes), atomically.
pub fn write_points(
    path: impl AsRef<Path>,
    points: &[[f32; 3]],
    colors: Option<&[[f32; 3]]>,
) -> Result<(), SplatError> {
    let path = path.as_ref();
    let p = path.display().to_string();
    let mut out = Vec::new();
    let _ = writeln!(
        out,
        "ply\nformat binary_little_endian 1.0\ncomment gsgtrack-rs point cloud\nelement vertex {}",
        points.len()
    );
    let _ = writeln!(out, "property float x\nproperty float y\nproperty float z");
    if colors.is_some() {
        let _ = writeln!(
            out,
            "property uchar red\nproperty uchar green\nproperty uchar blue"
        );
    }
    let _ = writeln!(out, "end_header");
    for (i, q) in points.iter().enumerate() {
        for v in q {
            out.extend_from_slice(&v.to_le_bytes());
        }
        if let Some(c) = colors {
            let c = c.get(i).copied().unwrap_or([0.5; 3]);
            out.extend(c.map(|v| (v.clamp(0.0, 1.0) * 255.0).round() as u8));
        }
    }
    gsgtrack_geom::io::write_atomic(path, &out).map_err(|e| err(&p, e.to_string()))
}

/// Writes a triangle mesh with vertex colours (binary little-endian:
/// `x y z` floats, `red green blue` bytes, `vertex_indices` as a list of
/// int), atomically; MeshLab, Blender and [`read_ply`] open it.
pub fn write_mesh(
    path: impl AsRef<Path>,
    positions: &[[f32; 3]],
    colors: &[[f32; 3]],
    triangles: &[[u32; 3]],
) -> Result<(), SplatError> {
    let path = path.as_ref();
    let p = path.display().to_string();
    let mut out = Vec::new();
    let _ = writeln!(
        out,
        "ply\nformat binary_little_endian 1.0\ncomment gsgtrack-rs surface mesh\nelement vertex {}",
        positions.len()
    );
    let _ = writeln!(
        out,
        "property float x\nproperty float y\nproperty float z\nproperty uchar red\nproperty uchar green\nproperty uchar blue"
    );
    let _ = writeln!(
        out,
        "element face {}\nproperty list uchar int vertex_indices\nend_header",
        triangles.len()
    );
    for (i, q) in positions.iter().enumerate() {
        for v in q {
            out.extend_from_slice(&v.to_le_bytes());
        }
        let c = colors.get(i).copied().unwrap_or([0.5; 3]);
        out.extend(c.map(|v| (v.clamp(0.0, 1.0) * 255.0).round() as u8));
    }
    for t in triangles {
        out.push(3);
        for v in t {
            out.extend_from_slice(&(*v as i32).to_le_bytes());
        }
    }
    gsgtrack_geom::io::write_atomic(path, &out).map_err(|e| err(&p, e.to_string()))
}

/// Reads a 3DGS PLY file.
pub fn read(path: impl AsRef<Path>) -> Result<GaussianModel, SplatError> {
    let path = path.as_ref();
    let p = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|e| err(&p, e.to_string()))?;
    from_bytes(&bytes, &p)
}
