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

#[derive(Clone, Copy, PartialEq)]
enum Format {
    Ascii,
    Little,
    Big,
}

#[derive(Clone, Copy)]
enum Ty {
    F32,
    F64,
    U8,
    I32,
    U32,
}

impl Ty {
    fn parse(s: &str) -> Option<Ty> {
        Some(match s {
            "float" | "float32" => Ty::F32,
            "double" | "float64" => Ty::F64,
            "uchar" | "uint8" | "char" | "int8" => Ty::U8,
            "int" | "int32" => Ty::I32,
            "uint" | "uint32" => Ty::U32,
            _ => return None,
        })
    }
    fn size(self) -> usize {
        match self {
            Ty::F32 | Ty::I32 | Ty::U32 => 4,
            Ty::F64 => 8,
            Ty::U8 => 1,
        }
    }
}

/// The vertex element of a PLY file: property names and values (row-major).
#[derive(Clone, Debug, PartialEq)]
pub struct VertexTable {
    /// Property names in file order.
    pub names: Vec<String>,
    /// `rows * names.len()` values.
    pub values: Vec<f64>,
    /// Number of vertices.
    pub rows: usize,
}

impl VertexTable {
    /// Column index of a property.
    pub fn column(&self, name: &str) -> Option<usize> {
        self.names.iter().position(|n| n == name)
    }

    /// Value of property `col` of vertex `row`.
    pub fn get(&self, row: usize, col: usize) -> f64 {
        self.values[row * self.names.len() + col]
    }
}

/// Parses the vertex element of PLY bytes (ASCII or binary, any property
/// order); `origin` names the file in errors.
pub fn read_vertex_table(bytes: &[u8], origin: &str) -> Result<VertexTable, SplatError> {
    // Header: ASCII lines up to "end_header\n".
    let marker = b"end_header";
    let end = bytes
        .windows(marker.len())
        .position(|w| w == marker)
        .ok_or_else(|| err(origin, "not a PLY file: no end_header"))?;
    let mut body = end + marker.len();
    while body < bytes.len() && (bytes[body] == b'\r' || bytes[body] == b' ') {
        body += 1;
    }
    if body < bytes.len() && bytes[body] == b'\n' {
        body += 1;
    }
    let header =
        std::str::from_utf8(&bytes[..end]).map_err(|_| err(origin, "header is not text"))?;
    let mut lines = header.lines();
    if lines.next().map(str::trim) != Some("ply") {
        return Err(err(origin, "not a PLY file: first line is not 'ply'"));
    }
    let mut format = None;
    let mut count: Option<usize> = None;
    let mut props: Vec<(String, Ty)> = Vec::new();
    let mut in_vertex = false;
    for (ln, line) in lines.enumerate() {
        let f: Vec<&str> = line.split_whitespace().collect();
        match f.as_slice() {
            ["format", fmt, _ver] => {
                format = Some(match *fmt {
                    "ascii" => Format::Ascii,
                    "binary_little_endian" => Format::Little,
                    "binary_big_endian" => Format::Big,
                    other => return Err(err(origin, format!("unknown PLY format '{other}'"))),
                })
            }
            ["comment", ..] | ["obj_info", ..] | [] => {}
            ["element", name, n] => {
                if count.is_some() && in_vertex {
                    // A second element after the vertices: ignored (its data follows).
                    in_vertex = false;
                    continue;
                }
                in_vertex = *name == "vertex";
                if !in_vertex {
                    return Err(err(
                        origin,
                        format!(
                            "header line {}: element '{name}' before 'vertex' is not supported",
                            ln + 2
                        ),
                    ));
                }
                count = Some(n.parse().map_err(|_| {
                    err(
                        origin,
                        format!("header line {}: bad vertex count '{n}'", ln + 2),
                    )
                })?);
            }
            ["property", "list", ..] if in_vertex => {
                return Err(err(origin, "list properties on vertices are not supported"));
            }
            ["property", ty, name] => {
                if in_vertex {
                    let t = Ty::parse(ty).ok_or_else(|| {
                        err(
                            origin,
                            format!("header line {}: unknown type '{ty}'", ln + 2),
                        )
                    })?;
                    props.push((name.to_string(), t));
                }
            }
            _ if !in_vertex => {}
            _ => {
                return Err(err(
                    origin,
                    format!("header line {}: cannot read '{line}'", ln + 2),
                ));
            }
        }
    }
    let format = format.ok_or_else(|| err(origin, "no format line"))?;
    let n = count.ok_or_else(|| err(origin, "no vertex element"))?;
    if props.is_empty() && n > 0 {
        // Nothing to read per vertex: a count with no properties is a
        // broken header (and, unchecked, a loop over the count).
        return Err(err(origin, "the vertex element has no properties"));
    }
    let stride: usize = props.iter().map(|(_, t)| t.size()).sum();
    let data = &bytes[body.min(bytes.len())..];
    let ncol = props.len();
    let mut values = Vec::new();
    if format == Format::Ascii {
        let mut tok = std::str::from_utf8(data)
            .map_err(|_| err(origin, "ASCII body is not text"))?
            .split_whitespace();
        for v in 0..n {
            for (name, _) in &props {
                let t = tok
                    .next()
                    .ok_or_else(|| err(origin, format!("truncated ASCII body at vertex {v}")))?;
                values.push(t.parse().map_err(|_| {
                    err(
                        origin,
                        format!("vertex {v}, property {name}: '{t}' is not a number"),
                    )
                })?);
            }
        }
    } else {
        let need = n
            .checked_mul(stride)
            .ok_or_else(|| err(origin, format!("vertex count {n} is too large")))?;
        if data.len() < need {
            return Err(err(
                origin,
                format!(
                    "truncated: {n} vertices of {stride} bytes need {need} bytes, found {}",
                    data.len()
                ),
            ));
        }
        values.reserve(n * ncol);
        let le = format == Format::Little;
        for v in 0..n {
            let mut at = v * stride;
            for (_, t) in &props {
                let b = &data[at..at + t.size()];
                values.push(match t {
                    Ty::F32 => f64::from(f32::from_bits(read_u32(b, le))),
                    Ty::F64 => f64::from_bits(read_u64(b, le)),
                    Ty::U8 => f64::from(b[0]),
                    Ty::I32 => f64::from(read_u32(b, le) as i32),
                    Ty::U32 => f64::from(read_u32(b, le)),
                });
                at += t.size();
            }
        }
    }
    Ok(VertexTable {
        names: props.into_iter().map(|(n, _)| n).collect(),
        values,
        rows: n,
    })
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

fn read_u32(b: &[u8], le: bool) -> u32 {
    let a = [b[0], b[1], b[2], b[3]];
    if le {
        u32::from_le_bytes(a)
    } else {
        u32::from_be_bytes(a)
    }
}

fn read_u64(b: &[u8], le: bool) -> u64 {
    let a = [b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]];
    if le {
        u64::from_le_bytes(a)
    } else {
        u64::from_be_bytes(a)
    }
}

/// Reads a 3DGS PLY file.
pub fn read(path: impl AsRef<Path>) -> Result<GaussianModel, SplatError> {
    let path = path.as_ref();
    let p = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|e| err(&p, e.to_string()))?;
    from_bytes(&bytes, &p)
}
