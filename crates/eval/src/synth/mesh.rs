//! Textured triangle meshes from glTF 2.0 files (the subset the YCB scans
//! use: one mesh primitive with `POSITION`, `NORMAL`, `TEXCOORD_0`,
//! indices, an external `.bin` buffer and a PNG base-colour texture).

use std::path::Path;

use serde_json::Value;

use crate::EvalError;
use crate::io::image::decode_png;

/// An RGB texture in `[0, 1]`, row-major; `uv = (0, 0)` is the top-left
/// corner (glTF's convention).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Texture {
    /// Width in texels.
    pub width: usize,
    /// Height in texels.
    pub height: usize,
    /// RGB values.
    pub rgb: Vec<f32>,
}

impl Texture {
    /// A constant-colour texture.
    pub fn constant(c: [f32; 3]) -> Self {
        Self {
            width: 1,
            height: 1,
            rgb: c.to_vec(),
        }
    }

    /// Bilinear lookup with wrap-around (glTF's default `REPEAT`).
    pub fn sample(&self, u: f32, v: f32) -> [f32; 3] {
        let (w, h) = (self.width as f32, self.height as f32);
        let x = u * w - 0.5;
        let y = v * h - 0.5;
        let (x0, y0) = (x.floor(), y.floor());
        let (fx, fy) = (x - x0, y - y0);
        let wrap = |i: f32, n: usize| (i as i64).rem_euclid(n as i64) as usize;
        let at = |xi: f32, yi: f32| {
            let p = (wrap(yi, self.height) * self.width + wrap(xi, self.width)) * 3;
            [self.rgb[p], self.rgb[p + 1], self.rgb[p + 2]]
        };
        let (a, b, c, d) = (
            at(x0, y0),
            at(x0 + 1.0, y0),
            at(x0, y0 + 1.0),
            at(x0 + 1.0, y0 + 1.0),
        );
        let mut out = [0.0; 3];
        for k in 0..3 {
            out[k] =
                (a[k] * (1.0 - fx) + b[k] * fx) * (1.0 - fy) + (c[k] * (1.0 - fx) + d[k] * fx) * fy;
        }
        out
    }
}

/// A textured triangle mesh in its object frame (metres).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Mesh {
    /// Vertex positions.
    pub positions: Vec<[f32; 3]>,
    /// Vertex normals (unit).
    pub normals: Vec<[f32; 3]>,
    /// Texture coordinates.
    pub uvs: Vec<[f32; 2]>,
    /// Triangles as vertex indices.
    pub triangles: Vec<[u32; 3]>,
    /// Base-colour texture.
    pub texture: Texture,
}

impl Mesh {
    /// Axis-aligned bounds `(min, max)`.
    pub fn bounds(&self) -> ([f32; 3], [f32; 3]) {
        let mut lo = [f32::INFINITY; 3];
        let mut hi = [f32::NEG_INFINITY; 3];
        for p in &self.positions {
            for k in 0..3 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        (lo, hi)
    }

    /// Centre of the bounding box.
    pub fn center(&self) -> [f32; 3] {
        let (lo, hi) = self.bounds();
        [
            0.5 * (lo[0] + hi[0]),
            0.5 * (lo[1] + hi[1]),
            0.5 * (lo[2] + hi[2]),
        ]
    }

    /// Diameter of the bounding box.
    pub fn diameter(&self) -> f32 {
        let (lo, hi) = self.bounds();
        ((hi[0] - lo[0]).powi(2) + (hi[1] - lo[1]).powi(2) + (hi[2] - lo[2]).powi(2)).sqrt()
    }

    /// `n` points drawn uniformly over the surface (triangles chosen with
    /// probability proportional to their area, uniform barycentric
    /// coordinates), deterministic for a seed: the dense ground-truth cloud
    /// for Chamfer distances.
    pub fn sample_surface(&self, n: usize, seed: u64) -> Vec<[f64; 3]> {
        let vertex = |i: u32| {
            self.positions
                .get(i as usize)
                .map(|p| [f64::from(p[0]), f64::from(p[1]), f64::from(p[2])])
        };
        let tris: Vec<[[f64; 3]; 3]> = self
            .triangles
            .iter()
            .filter_map(|t| Some([vertex(t[0])?, vertex(t[1])?, vertex(t[2])?]))
            .collect();
        let mut cumulative = Vec::with_capacity(tris.len());
        let mut total = 0.0;
        for [a, b, c] in &tris {
            let u = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
            let v = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
            let cross = [
                u[1] * v[2] - u[2] * v[1],
                u[2] * v[0] - u[0] * v[2],
                u[0] * v[1] - u[1] * v[0],
            ];
            total += 0.5 * (cross[0] * cross[0] + cross[1] * cross[1] + cross[2] * cross[2]).sqrt();
            cumulative.push(total);
        }
        if !(total > 0.0) {
            return Vec::new();
        }
        let mut rng = gsgtrack_splat::rng::Rng::new(seed);
        (0..n)
            .map(|_| {
                let target = rng.uniform() * total;
                let k = cumulative
                    .partition_point(|&c| c < target)
                    .min(tris.len() - 1);
                let [a, b, c] = tris[k];
                let r1 = rng.uniform().sqrt();
                let r2 = rng.uniform();
                let (wa, wb, wc) = (1.0 - r1, r1 * (1.0 - r2), r1 * r2);
                [0, 1, 2].map(|j| wa * a[j] + wb * b[j] + wc * c[j])
            })
            .collect()
    }

    /// Reads a glTF file (`.gltf` with its `.bin` and PNG beside it).
    pub fn read_gltf(path: &Path) -> Result<Self, EvalError> {
        let text = std::fs::read_to_string(path).map_err(|e| EvalError::io(path, e))?;
        let dir = path.parent().unwrap_or(Path::new("."));
        Self::from_gltf(&text, path, &|uri: &str| {
            let p = dir.join(uri);
            std::fs::read(&p).map_err(|e| EvalError::io(&p, e))
        })
    }

    /// [`Self::read_gltf`] on the glTF's JSON text, with `load` giving the
    /// bytes of each URI it names (buffers, the texture PNG); `path` names
    /// the file in errors.
    pub fn from_gltf(
        text: &str,
        path: &Path,
        load: &dyn Fn(&str) -> Result<Vec<u8>, EvalError>,
    ) -> Result<Self, EvalError> {
        let doc: Value = serde_json::from_str(text).map_err(|e| EvalError::Parse {
            path: path.display().to_string(),
            line: e.line(),
            message: e.to_string(),
        })?;
        let bad = |m: &str| EvalError::io(path, m.to_string());
        let buffers: Vec<Vec<u8>> = doc["buffers"]
            .as_array()
            .ok_or_else(|| bad("no buffers"))?
            .iter()
            .map(|b| {
                let uri = b["uri"].as_str().ok_or_else(|| {
                    bad("buffer without uri (embedded .glb data is not supported)")
                })?;
                if uri.starts_with("data:") {
                    return Err(bad("data: URIs are not supported; use an external .bin"));
                }
                load(uri)
            })
            .collect::<Result<_, _>>()?;
        let accessor = |idx: &Value| -> Result<(Vec<f32>, usize), EvalError> {
            let i = idx.as_u64().ok_or_else(|| bad("missing accessor index"))? as usize;
            let a = &doc["accessors"][i];
            let count = a["count"]
                .as_u64()
                .ok_or_else(|| bad("accessor without count"))? as usize;
            let comps = match a["type"].as_str() {
                Some("SCALAR") => 1,
                Some("VEC2") => 2,
                Some("VEC3") => 3,
                Some("VEC4") => 4,
                _ => return Err(bad("unsupported accessor type")),
            };
            let ctype = a["componentType"]
                .as_u64()
                .ok_or_else(|| bad("accessor without componentType"))?;
            let size = match ctype {
                5126 | 5125 => 4,
                5123 => 2,
                5121 => 1,
                _ => return Err(bad(&format!("unsupported componentType {ctype}"))),
            };
            let bv = &doc["bufferViews"][a["bufferView"]
                .as_u64()
                .ok_or_else(|| bad("sparse accessors are not supported"))?
                as usize];
            let buf = usize::try_from(bv["buffer"].as_u64().unwrap_or(0))
                .ok()
                .and_then(|b| buffers.get(b))
                .ok_or_else(|| bad("bufferView names a buffer that does not exist"))?;
            let past_end = || bad("accessor reads past the end of its buffer");
            let start = (bv["byteOffset"].as_u64().unwrap_or(0))
                .checked_add(a["byteOffset"].as_u64().unwrap_or(0))
                .and_then(|s| usize::try_from(s).ok())
                .ok_or_else(past_end)?;
            let stride = bv["byteStride"]
                .as_u64()
                .map_or(Some(comps * size), |s| usize::try_from(s).ok())
                .ok_or_else(past_end)?;
            // The last element must lie inside the buffer (checked before any
            // allocation, so a huge count cannot exhaust memory).
            if count > 0 {
                let end = (count - 1)
                    .checked_mul(stride)
                    .and_then(|o| o.checked_add(start))
                    .and_then(|o| o.checked_add(comps * size))
                    .ok_or_else(past_end)?;
                if end > buf.len() {
                    return Err(past_end());
                }
            }
            let mut out = Vec::with_capacity(count * comps);
            for e in 0..count {
                for c in 0..comps {
                    let o = start + e * stride + c * size;
                    let b = buf.get(o..o + size).ok_or_else(past_end)?;
                    out.push(match ctype {
                        5126 => f32::from_le_bytes([b[0], b[1], b[2], b[3]]),
                        5125 => u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f32,
                        5123 => f32::from(u16::from_le_bytes([b[0], b[1]])),
                        _ => f32::from(b[0]),
                    });
                }
            }
            Ok((out, comps))
        };
        let prim = &doc["meshes"][0]["primitives"][0];
        if prim.is_null() {
            return Err(bad("no mesh primitive"));
        }
        let attrs = &prim["attributes"];
        let (pos, _) = accessor(&attrs["POSITION"])?;
        let positions: Vec<[f32; 3]> = pos.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
        let normals: Vec<[f32; 3]> = if attrs["NORMAL"].is_null() {
            vec![[0.0, 0.0, 1.0]; positions.len()]
        } else {
            accessor(&attrs["NORMAL"])?
                .0
                .chunks_exact(3)
                .map(|c| [c[0], c[1], c[2]])
                .collect()
        };
        let uvs: Vec<[f32; 2]> = if attrs["TEXCOORD_0"].is_null() {
            vec![[0.0, 0.0]; positions.len()]
        } else {
            accessor(&attrs["TEXCOORD_0"])?
                .0
                .chunks_exact(2)
                .map(|c| [c[0], c[1]])
                .collect()
        };
        let idx: Vec<u32> = if prim["indices"].is_null() {
            (0..positions.len() as u32).collect()
        } else {
            accessor(&prim["indices"])?
                .0
                .iter()
                .map(|&v| v as u32)
                .collect()
        };
        if idx.iter().any(|&i| i as usize >= positions.len())
            || normals.len() != positions.len()
            || uvs.len() != positions.len()
        {
            return Err(bad("indices or attributes out of range"));
        }
        let triangles = idx.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
        // Base-colour texture: material -> texture -> image (PNG).
        let tex_index = prim["material"].as_u64().and_then(|m| {
            doc["materials"][m as usize]["pbrMetallicRoughness"]["baseColorTexture"]["index"]
                .as_u64()
        });
        let texture = match tex_index.and_then(|t| doc["textures"][t as usize]["source"].as_u64()) {
            Some(src) => {
                let uri = doc["images"][src as usize]["uri"]
                    .as_str()
                    .ok_or_else(|| bad("texture image without uri"))?;
                let img = decode_png(&load(uri)?, &path.with_file_name(uri))?;
                Texture {
                    width: img.width,
                    height: img.height,
                    rgb: img.to_rgb_f32(),
                }
            }
            None => Texture::constant([0.7, 0.7, 0.7]),
        };
        Ok(Self {
            positions,
            normals,
            uvs,
            triangles,
            texture,
        })
    }
}
