//! PLY meshes (ASCII or binary): `x y z`, optional `nx ny nz`, vertex
//! colours `red green blue` (0-255, or 0-1 when no value exceeds 1), and
//! texture coordinates `texture_u texture_v` (also `s t` or `u v`; `v`
//! runs up, as MeshLab and BOP write them) with the image named by
//! `comment TextureFile NAME`; polygons of the `face` element
//! triangulated as fans.

use std::path::Path;

use super::{Mesh, Texture, load_texture};
use crate::EvalError;

impl Mesh {
    /// A PLY file's mesh from its bytes, with `load` giving the bytes of
    /// the texture it names; `path` names the file in errors.
    pub fn from_ply(
        bytes: &[u8],
        path: &Path,
        load: &dyn Fn(&str) -> Result<Vec<u8>, EvalError>,
    ) -> Result<Self, EvalError> {
        let bad = |m: &str| EvalError::io(path, m);
        let ply = gsgtrack_splat::ply::read_ply(bytes, &path.display().to_string())
            .map_err(|e| EvalError::Invalid(e.to_string()))?;
        let t = &ply.vertices;
        let col =
            |names: &[&str]| -> Option<Vec<usize>> { names.iter().map(|n| t.column(n)).collect() };
        let xyz = col(&["x", "y", "z"]).ok_or_else(|| bad("the vertices have no x, y, z"))?;
        let read3 = |c: &[usize]| -> Vec<[f32; 3]> {
            (0..t.rows)
                .map(|v| [0, 1, 2].map(|k| t.get(v, c[k]) as f32))
                .collect()
        };
        let positions = read3(&xyz);
        let normals = col(&["nx", "ny", "nz"]).map(|c| read3(&c));
        let colors = col(&["red", "green", "blue"]).map(|c| {
            let mut rgb = read3(&c);
            if rgb.iter().flatten().any(|&v| v > 1.0) {
                for v in rgb.iter_mut().flatten() {
                    *v /= 255.0;
                }
            }
            rgb
        });
        let uv = col(&["texture_u", "texture_v"])
            .or_else(|| col(&["s", "t"]))
            .or_else(|| col(&["u", "v"]));
        let texture_file = ply
            .comments
            .iter()
            .find_map(|c| c.strip_prefix("TextureFile").map(str::trim))
            .filter(|f| !f.is_empty());
        let n = positions.len();
        let texture = match (texture_file, &uv) {
            (Some(f), Some(_)) => load_texture(&load(f)?, &path.with_file_name(f), [1.0; 3])?,
            // Vertex colours carry the colour; otherwise a neutral grey.
            _ if colors.is_some() => Texture::constant([1.0; 3]),
            _ => Texture::constant([0.7; 3]),
        };
        let uvs = match &uv {
            Some(c) => (0..n)
                .map(|v| [t.get(v, c[0]) as f32, 1.0 - t.get(v, c[1]) as f32])
                .collect(),
            None => vec![[0.0; 2]; n],
        };
        let mut triangles = Vec::new();
        for f in &ply.faces {
            for k in 1..f.len().saturating_sub(1) {
                triangles.push([f[0], f[k], f[k + 1]]);
            }
        }
        if ply.faces.is_empty() {
            return Err(bad("no faces: a point cloud, not a mesh"));
        }
        let has_normals = normals.is_some();
        let mut mesh = Mesh::textured(
            positions,
            normals.unwrap_or_else(|| vec![[0.0, 0.0, 1.0]; n]),
            uvs,
            triangles,
            texture,
        );
        if let Some(c) = colors {
            mesh.colors = c;
        }
        mesh.finish(has_normals, path)
    }
}
