//! Reading PLY files: the header's elements with scalar and list
//! properties, ASCII or binary of either endianness. The vertex element's
//! scalars are kept as a table and a `face` element's `vertex_indices`
//! (or `vertex_index`) lists as polygons; every other element and property
//! is read past. Reading stops after the vertex and face elements, so
//! whatever follows them (edges, materials) is never parsed.

use super::err;
use crate::SplatError;

#[derive(Clone, Copy, PartialEq)]
enum Format {
    Ascii,
    Little,
    Big,
}

#[derive(Clone, Copy)]
enum Ty {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Ty {
    fn parse(s: &str) -> Option<Ty> {
        Some(match s {
            "char" | "int8" => Ty::I8,
            "uchar" | "uint8" => Ty::U8,
            "short" | "int16" => Ty::I16,
            "ushort" | "uint16" => Ty::U16,
            "int" | "int32" => Ty::I32,
            "uint" | "uint32" => Ty::U32,
            "float" | "float32" => Ty::F32,
            "double" | "float64" => Ty::F64,
            _ => return None,
        })
    }

    fn size(self) -> usize {
        match self {
            Ty::I8 | Ty::U8 => 1,
            Ty::I16 | Ty::U16 => 2,
            Ty::I32 | Ty::U32 | Ty::F32 => 4,
            Ty::F64 => 8,
        }
    }

    fn decode(self, b: &[u8], le: bool) -> f64 {
        let n = |a: &[u8]| -> [u8; 8] {
            let mut o = [0u8; 8];
            if le {
                o[..a.len()].copy_from_slice(a);
            } else {
                for (i, v) in a.iter().rev().enumerate() {
                    o[i] = *v;
                }
            }
            o
        };
        let x = n(b);
        match self {
            Ty::I8 => f64::from(x[0] as i8),
            Ty::U8 => f64::from(x[0]),
            Ty::I16 => f64::from(i16::from_le_bytes([x[0], x[1]])),
            Ty::U16 => f64::from(u16::from_le_bytes([x[0], x[1]])),
            Ty::I32 => f64::from(i32::from_le_bytes([x[0], x[1], x[2], x[3]])),
            Ty::U32 => f64::from(u32::from_le_bytes([x[0], x[1], x[2], x[3]])),
            Ty::F32 => f64::from(f32::from_le_bytes([x[0], x[1], x[2], x[3]])),
            Ty::F64 => f64::from_le_bytes(x),
        }
    }
}

enum Prop {
    Scalar(String, Ty),
    List(String, Ty, Ty),
}

struct Element {
    name: String,
    count: usize,
    props: Vec<Prop>,
}

/// The vertex element of a PLY file: property names and values (row-major).
#[derive(Clone, Debug, PartialEq)]
pub struct VertexTable {
    /// Scalar property names in file order (list properties are skipped).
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

/// What [`read_ply`] keeps of a PLY file.
#[derive(Clone, Debug, PartialEq)]
pub struct PlyData {
    /// The vertex element.
    pub vertices: VertexTable,
    /// The `face` element's polygons (vertex indices, each checked to name
    /// a vertex); empty when the file has no faces.
    pub faces: Vec<Vec<u32>>,
    /// The header's `comment` lines, without the keyword (BOP's models
    /// name their texture in `comment TextureFile NAME`).
    pub comments: Vec<String>,
}

/// Where the body's values come from.
enum Body<'a> {
    Ascii(std::str::SplitAsciiWhitespace<'a>),
    Binary { data: &'a [u8], at: usize, le: bool },
}

impl Body<'_> {
    fn value(
        &mut self,
        ty: Ty,
        origin: &str,
        what: &dyn Fn() -> String,
    ) -> Result<f64, SplatError> {
        match self {
            Body::Ascii(tok) => {
                let t = tok
                    .next()
                    .ok_or_else(|| err(origin, format!("truncated ASCII body at {}", what())))?;
                t.parse()
                    .map_err(|_| err(origin, format!("{}: '{t}' is not a number", what())))
            }
            Body::Binary { data, at, le } => {
                let b = data
                    .get(*at..*at + ty.size())
                    .ok_or_else(|| err(origin, format!("truncated binary body at {}", what())))?;
                *at += ty.size();
                Ok(ty.decode(b, *le))
            }
        }
    }
}

fn parse_header(
    header: &str,
    origin: &str,
) -> Result<(Format, Vec<Element>, Vec<String>), SplatError> {
    let mut lines = header.lines();
    if lines.next().map(str::trim) != Some("ply") {
        return Err(err(origin, "not a PLY file: first line is not 'ply'"));
    }
    let mut format = None;
    let mut elements: Vec<Element> = Vec::new();
    let mut comments = Vec::new();
    for (ln, line) in lines.enumerate() {
        let at = ln + 2;
        let ty = |s: &str| {
            Ty::parse(s).ok_or_else(|| err(origin, format!("header line {at}: unknown type '{s}'")))
        };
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
            ["comment", rest @ ..] => comments.push(rest.join(" ")),
            ["obj_info", ..] | [] => {}
            ["element", name, n] => elements.push(Element {
                name: name.to_string(),
                count: n.parse().map_err(|_| {
                    err(origin, format!("header line {at}: bad {name} count '{n}'"))
                })?,
                props: Vec::new(),
            }),
            ["property", rest @ ..] if matches!(rest.len(), 2 | 4) => {
                let p = match rest {
                    ["list", count, item, name] => {
                        Prop::List(name.to_string(), ty(count)?, ty(item)?)
                    }
                    [t, name] => Prop::Scalar(name.to_string(), ty(t)?),
                    _ => {
                        return Err(err(
                            origin,
                            format!("header line {at}: cannot read '{line}'"),
                        ));
                    }
                };
                elements
                    .last_mut()
                    .ok_or_else(|| {
                        err(
                            origin,
                            format!("header line {at}: property before any element"),
                        )
                    })?
                    .props
                    .push(p);
            }
            _ => {
                return Err(err(
                    origin,
                    format!("header line {at}: cannot read '{line}'"),
                ));
            }
        }
    }
    let format = format.ok_or_else(|| err(origin, "no format line"))?;
    Ok((format, elements, comments))
}

/// Parses PLY bytes (ASCII or binary, any property order): the vertex
/// element, a `face` element's polygons and the header's comments;
/// `origin` names the file in errors.
pub fn read_ply(bytes: &[u8], origin: &str) -> Result<PlyData, SplatError> {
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
    let (format, elements, comments) = parse_header(header, origin)?;
    let vertex = elements
        .iter()
        .position(|e| e.name == "vertex")
        .ok_or_else(|| err(origin, "no vertex element"))?;
    let face = elements.iter().position(|e| e.name == "face");
    if elements[vertex].props.is_empty() && elements[vertex].count > 0 {
        // Nothing to read per vertex: a count with no properties is a
        // broken header (and, unchecked, a loop over the count).
        return Err(err(origin, "the vertex element has no properties"));
    }
    let data = &bytes[body.min(bytes.len())..];
    let mut src = match format {
        Format::Ascii => Body::Ascii(
            std::str::from_utf8(data)
                .map_err(|_| err(origin, "ASCII body is not text"))?
                .split_ascii_whitespace(),
        ),
        Format::Little | Format::Big => Body::Binary {
            data,
            at: 0,
            le: format == Format::Little,
        },
    };
    let nverts = elements[vertex].count;
    let mut table = VertexTable {
        names: elements[vertex]
            .props
            .iter()
            .filter_map(|p| match p {
                Prop::Scalar(n, _) => Some(n.clone()),
                Prop::List(..) => None,
            })
            .collect(),
        values: Vec::new(),
        rows: nverts,
    };
    let mut faces = Vec::new();
    let last = face.unwrap_or(vertex).max(vertex);
    for el in &elements[..=last] {
        if el.props.is_empty() {
            // Rows without properties take no bytes.
            continue;
        }
        // Each row takes at least one byte per property in binary; a count
        // that the remaining bytes cannot hold is refused before anything
        // is allocated or looped over.
        if let Body::Binary { data, at, .. } = &src {
            let min_row: usize = el
                .props
                .iter()
                .map(|p| match p {
                    Prop::Scalar(_, t) | Prop::List(_, t, _) => t.size(),
                })
                .sum();
            let need = el.count.checked_mul(min_row);
            if need.is_none_or(|n| n > data.len() - *at) {
                return Err(err(
                    origin,
                    format!(
                        "truncated: {} {} elements need at least {} bytes, found {}",
                        el.count,
                        el.name,
                        need.map_or("more".to_string(), |n| n.to_string()),
                        data.len() - *at
                    ),
                ));
            }
            if el.name == "vertex" {
                table.values.reserve(el.count * table.names.len());
            }
        }
        for row in 0..el.count {
            for p in &el.props {
                match p {
                    Prop::Scalar(name, t) => {
                        let v = src.value(*t, origin, &|| {
                            format!("{} {row}, property {name}", el.name)
                        })?;
                        if el.name == "vertex" {
                            table.values.push(v);
                        }
                    }
                    Prop::List(name, ct, it) => {
                        let what = || format!("{} {row}, property {name}", el.name);
                        let n = src.value(*ct, origin, &what)?;
                        if !(n >= 0.0 && n.fract() == 0.0 && n <= 1e6) {
                            return Err(err(origin, format!("{}: bad list length {n}", what())));
                        }
                        let keep = el.name == "face"
                            && (name == "vertex_indices" || name == "vertex_index");
                        let mut poly = Vec::new();
                        for _ in 0..n as usize {
                            let v = src.value(*it, origin, &what)?;
                            if keep {
                                if !(v >= 0.0 && v.fract() == 0.0 && v < nverts as f64) {
                                    return Err(err(
                                        origin,
                                        format!(
                                            "{}: vertex index {v} is not one of the {nverts} vertices",
                                            what()
                                        ),
                                    ));
                                }
                                poly.push(v as u32);
                            }
                        }
                        if keep {
                            faces.push(poly);
                        }
                    }
                }
            }
        }
    }
    Ok(PlyData {
        vertices: table,
        faces,
        comments,
    })
}

/// Parses the vertex element of PLY bytes (ASCII or binary, any property
/// order); `origin` names the file in errors.
pub fn read_vertex_table(bytes: &[u8], origin: &str) -> Result<VertexTable, SplatError> {
    read_ply(bytes, origin).map(|d| d.vertices)
}
