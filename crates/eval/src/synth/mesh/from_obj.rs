//! Wavefront OBJ meshes through `tobj` (triangulated, one index per
//! vertex): every object and group, `v x y z [r g b]` vertex colours,
//! `vt` flipped to the top-left texture origin (OBJ's `v` runs up), and
//! each face's MTL material as a texture: `map_Kd` (PNG or JPEG) times
//! `Kd`, or `Kd` alone. A missing or unreadable MTL file is an error (the
//! mesh would silently lose its colours otherwise). The MTL library is
//! read here, not by `tobj` (whose 4.0 reader panics on a `Kd` line with
//! fewer than three numbers): `newmtl`, `Kd` and `map_Kd` are all a base
//! colour needs; other statements are skipped.

use std::io::BufReader;
use std::path::Path;

use super::{Mesh, Texture, load_texture};
use crate::EvalError;

impl Mesh {
    /// An OBJ file's mesh from its bytes, with `load` giving the bytes of
    /// each file it names (the MTL library, its textures); `path` names the
    /// file in errors.
    pub fn from_obj(
        bytes: &[u8],
        path: &Path,
        load: &dyn Fn(&str) -> Result<Vec<u8>, EvalError>,
    ) -> Result<Self, EvalError> {
        let bad = |m: String| EvalError::io(path, m);
        let opts = tobj::LoadOptions {
            triangulate: true,
            single_index: true,
            ..Default::default()
        };
        let mtl_error = std::cell::RefCell::new(None);
        let (models, materials) = tobj::load_obj_buf(&mut BufReader::new(bytes), &opts, |p| {
            let name = p.to_string_lossy();
            match load(&name) {
                Ok(b) => Ok(parse_mtl(&b)),
                Err(e) => {
                    *mtl_error.borrow_mut() = Some(e);
                    Err(tobj::LoadError::OpenFileFailed)
                }
            }
        })
        .map_err(|e| bad(format!("not a readable OBJ file: {e}")))?;
        if let Some(e) = mtl_error.into_inner() {
            return Err(e);
        }
        let materials = materials.map_err(|e| bad(format!("its MTL library: {e}")))?;
        let mut textures: Vec<Texture> = Vec::with_capacity(materials.len() + 1);
        for m in &materials {
            let kd = m.diffuse.unwrap_or([1.0; 3]);
            textures.push(match &m.diffuse_texture {
                Some(file) => load_texture(&load(file)?, &path.with_file_name(file), kd)?,
                None => Texture::constant(kd),
            });
        }
        // Faces without a material: a neutral grey, as viewers show them.
        let plain = textures.len() as u32;
        textures.push(Texture::constant([0.7; 3]));
        let mut mesh = Mesh::default();
        let mut has_normals = true;
        for model in &models {
            let m = &model.mesh;
            let n = m.positions.len() / 3;
            let base = mesh.positions.len() as u32;
            mesh.positions
                .extend(m.positions.chunks_exact(3).map(|c| [c[0], c[1], c[2]]));
            if m.normals.len() == 3 * n {
                mesh.normals
                    .extend(m.normals.chunks_exact(3).map(|c| [c[0], c[1], c[2]]));
            } else {
                has_normals = false;
                mesh.normals.extend(std::iter::repeat_n([0.0, 0.0, 1.0], n));
            }
            if m.texcoords.len() == 2 * n {
                mesh.uvs
                    .extend(m.texcoords.chunks_exact(2).map(|c| [c[0], 1.0 - c[1]]));
            } else {
                mesh.uvs.extend(std::iter::repeat_n([0.0; 2], n));
            }
            if m.vertex_color.len() == 3 * n {
                mesh.colors
                    .extend(m.vertex_color.chunks_exact(3).map(|c| [c[0], c[1], c[2]]));
            } else {
                mesh.colors.extend(std::iter::repeat_n([1.0; 3], n));
            }
            let tex = match m.material_id {
                Some(id) if id < materials.len() => id as u32,
                _ => plain,
            };
            for t in m.indices.chunks_exact(3) {
                if let Some(&i) = t.iter().find(|&&i| i as usize >= n) {
                    return Err(bad(format!(
                        "object '{}': face index {i} beyond its {n} vertices",
                        model.name
                    )));
                }
                mesh.triangles.push([t[0] + base, t[1] + base, t[2] + base]);
                mesh.triangle_textures.push(tex);
            }
        }
        mesh.textures = textures;
        mesh.finish(has_normals, path)
    }
}

/// The materials of an MTL file: names, `Kd` (a malformed one is ignored,
/// leaving white) and `map_Kd` (its last word, after any options).
fn parse_mtl(
    bytes: &[u8],
) -> (
    Vec<tobj::Material>,
    std::collections::HashMap<String, usize>,
) {
    let text = String::from_utf8_lossy(bytes);
    let mut mats: Vec<tobj::Material> = Vec::new();
    let mut names = std::collections::HashMap::new();
    for line in text.lines() {
        let mut w = line.split_whitespace();
        match (w.next(), mats.last_mut()) {
            (Some("newmtl"), _) => {
                let name = w.collect::<Vec<_>>().join(" ");
                names.insert(name.clone(), mats.len());
                mats.push(tobj::Material {
                    name,
                    ..Default::default()
                });
            }
            (Some("Kd"), Some(m)) => {
                let v: Vec<f32> = w.filter_map(|x| x.parse().ok()).collect();
                if let [r, g, b] = v[..] {
                    m.diffuse = Some([r, g, b]);
                }
            }
            (Some("map_Kd"), Some(m)) => m.diffuse_texture = w.last().map(str::to_string),
            _ => {}
        }
    }
    (mats, names)
}
