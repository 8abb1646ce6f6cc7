//! Object meshes: textured triangle meshes read from glTF 2.0 (`.gltf`
//! with its buffers, `.glb`, `data:` URIs, every triangle primitive of the
//! default scene with its node transforms), Wavefront OBJ with its MTL
//! materials, and PLY with faces (vertex colours, BOP's `texture_u`
//! `texture_v` with `comment TextureFile`). Meshes are in the file's
//! units: the tracker and the metrics assume metres, so a BOP model (in
//! millimetres) is read with [`Mesh::scaled`]`(0.001)`.

use std::path::Path;

use crate::EvalError;
use crate::io::image::decode_image;

mod from_gltf;
mod from_obj;
mod from_ply;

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

/// A textured triangle mesh in its object frame.
///
/// A surface point's colour is its triangle's texture sampled at the
/// interpolated `uv`, times the interpolated vertex colour (glTF's
/// `baseColorTexture * COLOR_0`, with the material's factor folded into
/// the texture). [`Mesh::validate`] states the invariants every reader
/// checks.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Mesh {
    /// Vertex positions.
    pub positions: Vec<[f32; 3]>,
    /// Vertex normals (unit).
    pub normals: Vec<[f32; 3]>,
    /// Texture coordinates, `(0, 0)` the texture's top-left corner.
    pub uvs: Vec<[f32; 2]>,
    /// Vertex colours in `[0, 1]`, multiplying the texture (white where
    /// the file has none).
    pub colors: Vec<[f32; 3]>,
    /// Triangles as vertex indices.
    pub triangles: Vec<[u32; 3]>,
    /// Base-colour textures, one per material (a constant texture for a
    /// material without an image).
    pub textures: Vec<Texture>,
    /// Each triangle's texture (an index into `textures`).
    pub triangle_textures: Vec<u32>,
}

/// Mesh file formats [`Mesh::read`] knows, by extension.
pub const MESH_EXTENSIONS: [&str; 4] = ["gltf", "glb", "obj", "ply"];

impl Mesh {
    /// A mesh with one texture for every triangle, white vertex colours.
    pub fn textured(
        positions: Vec<[f32; 3]>,
        normals: Vec<[f32; 3]>,
        uvs: Vec<[f32; 2]>,
        triangles: Vec<[u32; 3]>,
        texture: Texture,
    ) -> Self {
        let (nv, nt) = (positions.len(), triangles.len());
        Self {
            positions,
            normals,
            uvs,
            colors: vec![[1.0; 3]; nv],
            triangles,
            textures: vec![texture],
            triangle_textures: vec![0; nt],
        }
    }

    /// The colour of triangle `t` at texture coordinate `uv` with vertex
    /// colour weights `w` (barycentric, perspective-correct).
    pub fn color(&self, t: usize, uv: [f32; 2], w: [f32; 3]) -> [f32; 3] {
        let tex = &self.textures[self.triangle_textures[t] as usize];
        let mut c = tex.sample(uv[0], uv[1]);
        let [a, b, d] = self.triangles[t].map(|i| self.colors[i as usize]);
        if a == b && a == d {
            // One colour (white for most files): exact, no interpolation.
            return [0, 1, 2].map(|k| c[k] * a[k]);
        }
        for k in 0..3 {
            c[k] *= w[0] * a[k] + w[1] * b[k] + w[2] * d[k];
        }
        c
    }

    /// Checks what every reader guarantees: one normal, uv and colour per
    /// position; triangles naming existing vertices; finite positions; at
    /// least one texture, each with `width * height * 3` values; a valid
    /// texture index per triangle. The message says what is wrong.
    pub fn validate(&self) -> Result<(), String> {
        let n = self.positions.len();
        if self.normals.len() != n || self.uvs.len() != n || self.colors.len() != n {
            return Err(format!(
                "{n} positions but {} normals, {} uvs, {} colours",
                self.normals.len(),
                self.uvs.len(),
                self.colors.len()
            ));
        }
        if self.positions.iter().flatten().any(|v| !v.is_finite()) {
            return Err("a vertex position is NaN or infinite".into());
        }
        if let Some(t) = self
            .triangles
            .iter()
            .find(|t| t.iter().any(|&i| i as usize >= n))
        {
            return Err(format!(
                "triangle {t:?} names a vertex beyond the {n} vertices"
            ));
        }
        if self.textures.is_empty() {
            return Err("no texture".into());
        }
        if let Some(t) = self
            .textures
            .iter()
            .find(|t| t.width == 0 || t.height == 0 || t.rgb.len() != t.width * t.height * 3)
        {
            return Err(format!(
                "a {}x{} texture with {} values",
                t.width,
                t.height,
                t.rgb.len()
            ));
        }
        if self.triangle_textures.len() != self.triangles.len()
            || self
                .triangle_textures
                .iter()
                .any(|&t| t as usize >= self.textures.len())
        {
            return Err("a triangle without a valid texture index".into());
        }
        Ok(())
    }

    /// The mesh with every position multiplied by `s` (e.g. `0.001` for a
    /// model in millimetres).
    pub fn scaled(mut self, s: f32) -> Self {
        for p in &mut self.positions {
            *p = p.map(|v| v * s);
        }
        self
    }

    /// Area-weighted vertex normals from the triangles (for files without
    /// normals); a vertex on no triangle gets `+z`.
    pub fn compute_normals(&mut self) {
        let mut acc = vec![[0.0f64; 3]; self.positions.len()];
        for t in &self.triangles {
            let [a, b, c] = t.map(|i| self.positions[i as usize].map(f64::from));
            let u = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
            let v = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
            let n = [
                u[1] * v[2] - u[2] * v[1],
                u[2] * v[0] - u[0] * v[2],
                u[0] * v[1] - u[1] * v[0],
            ];
            for &i in t {
                for k in 0..3 {
                    acc[i as usize][k] += n[k];
                }
            }
        }
        self.normals = acc
            .into_iter()
            .map(|n| {
                let l = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
                if l > 0.0 {
                    [(n[0] / l) as f32, (n[1] / l) as f32, (n[2] / l) as f32]
                } else {
                    [0.0, 0.0, 1.0]
                }
            })
            .collect();
    }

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

    /// Reads a mesh file by its extension: `.gltf` / `.glb`, `.obj` (its
    /// MTL and textures beside it), `.ply` (a texture named by `comment
    /// TextureFile` beside it).
    pub fn read(path: &Path) -> Result<Self, EvalError> {
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase)
            .unwrap_or_default();
        if !MESH_EXTENSIONS.contains(&ext.as_str()) {
            return Err(EvalError::io(
                path,
                format!(
                    "unknown mesh format '.{ext}': expected one of {}",
                    MESH_EXTENSIONS.map(|e| format!(".{e}")).join(", ")
                ),
            ));
        }
        let bytes = std::fs::read(path).map_err(|e| EvalError::io(path, e))?;
        let dir = path.parent().unwrap_or(Path::new(".")).to_path_buf();
        let load = move |uri: &str| {
            let p = dir.join(uri);
            std::fs::read(&p).map_err(|e| EvalError::io(&p, e))
        };
        match ext.as_str() {
            "obj" => Self::from_obj(&bytes, path, &load),
            "ply" => Self::from_ply(&bytes, path, &load),
            _ => Self::from_gltf(&bytes, path, &load),
        }
    }

    /// Reads a glTF file (`.gltf` with its buffers and images beside it, or
    /// `.glb`); the same as [`Self::read`] on such a file.
    pub fn read_gltf(path: &Path) -> Result<Self, EvalError> {
        let bytes = std::fs::read(path).map_err(|e| EvalError::io(path, e))?;
        let dir = path.parent().unwrap_or(Path::new("."));
        Self::from_gltf(&bytes, path, &|uri: &str| {
            let p = dir.join(uri);
            std::fs::read(&p).map_err(|e| EvalError::io(&p, e))
        })
    }

    /// Finishes a reader's mesh: normals from the faces where the file has
    /// none, then [`Self::validate`] (its message naming `path`).
    fn finish(mut self, has_normals: bool, path: &Path) -> Result<Self, EvalError> {
        if !has_normals {
            self.compute_normals();
        }
        self.validate().map_err(|m| EvalError::io(path, m))?;
        if self.triangles.is_empty() {
            return Err(EvalError::io(path, "no triangles"));
        }
        Ok(self)
    }
}

/// Decodes a texture image (PNG or JPEG, by its bytes) into a [`Texture`]
/// whose colours are multiplied by `factor`.
fn load_texture(bytes: &[u8], origin: &Path, factor: [f32; 3]) -> Result<Texture, EvalError> {
    let img = decode_image(bytes, origin)?;
    let mut rgb = img.to_rgb_f32();
    for px in rgb.chunks_exact_mut(3) {
        for k in 0..3 {
            px[k] *= factor[k];
        }
    }
    Ok(Texture {
        width: img.width,
        height: img.height,
        rgb,
    })
}
