//! glTF 2.0 meshes through the `gltf` crate (parsing and validation):
//! `.gltf` with external or `data:` buffers and images, `.glb` with its
//! binary chunk; every triangle primitive of the default scene (the first
//! scene, or every root node when the file has none; every mesh when it
//! has no nodes) with its node's world transform applied, each
//! primitive's material as a texture.
//!
//! `gltf`'s readers index buffers by the file's declared offsets and
//! lengths and assume the accessor types the specification allows; both
//! are checked here first, so a malformed file is an error, never a panic.

use std::path::Path;

use ::gltf::accessor::{DataType, Dimensions};
use ::gltf::mesh::Mode;
use ::gltf::{Gltf, buffer, image};
use base64::Engine;

use super::{Mesh, Texture, load_texture};
use crate::EvalError;

type Mat4 = [[f32; 4]; 4];

const IDENTITY: Mat4 = [
    [1.0, 0.0, 0.0, 0.0],
    [0.0, 1.0, 0.0, 0.0],
    [0.0, 0.0, 1.0, 0.0],
    [0.0, 0.0, 0.0, 1.0],
];

fn mul(a: &Mat4, b: &Mat4) -> Mat4 {
    // Column-major: m[col][row].
    let mut o = [[0.0; 4]; 4];
    for c in 0..4 {
        for r in 0..4 {
            o[c][r] = (0..4).map(|k| a[k][r] * b[c][k]).sum();
        }
    }
    o
}

/// The inverse transpose of the upper 3x3 (for normals), column-major.
fn normal_matrix(m: &Mat4) -> [[f32; 3]; 3] {
    let a = |r: usize, c: usize| f64::from(m[c][r]);
    let cof = |r: usize, c: usize| {
        let (r1, r2) = ((r + 1) % 3, (r + 2) % 3);
        let (c1, c2) = ((c + 1) % 3, (c + 2) % 3);
        a(r1, c1) * a(r2, c2) - a(r1, c2) * a(r2, c1)
    };
    // inverse = adjugate / det; its transpose = cofactor / det, and the
    // scale does not matter for normals that are renormalised.
    let mut o = [[0.0f32; 3]; 3];
    for (c, col) in o.iter_mut().enumerate() {
        for (r, v) in col.iter_mut().enumerate() {
            *v = cof(r, c) as f32;
        }
    }
    o
}

fn decode_uri(uri: &str) -> String {
    // Percent-decoding of relative file URIs (`my%20model.bin`).
    let b = uri.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        let hex = |c: u8| (c as char).to_digit(16);
        if b[i] == b'%'
            && let (Some(h), Some(l)) = (
                b.get(i + 1).copied().and_then(hex),
                b.get(i + 2).copied().and_then(hex),
            )
        {
            out.push((h * 16 + l) as u8);
            i += 3;
            continue;
        }
        out.push(b[i]);
        i += 1;
    }
    String::from_utf8_lossy(&out).into_owned()
}

/// The bytes a URI names: a base64 `data:` URI decoded, anything else
/// through `load`.
fn uri_bytes(
    uri: &str,
    path: &Path,
    load: &dyn Fn(&str) -> Result<Vec<u8>, EvalError>,
) -> Result<Vec<u8>, EvalError> {
    if let Some(rest) = uri.strip_prefix("data:") {
        let (head, data) = rest
            .split_once(',')
            .ok_or_else(|| EvalError::io(path, "a data: URI without ','"))?;
        if !head.ends_with(";base64") {
            return Err(EvalError::io(path, "a data: URI that is not base64"));
        }
        return base64::engine::general_purpose::STANDARD
            .decode(data.trim())
            .map_err(|e| EvalError::io(path, format!("a data: URI's base64: {e}")));
    }
    load(&decode_uri(uri))
}

impl Mesh {
    /// A glTF 2.0 file's mesh from its bytes (`.gltf` JSON or `.glb`), with
    /// `load` giving the bytes of each external URI it names (buffers,
    /// images); `path` names the file in errors. See the module docs.
    pub fn from_gltf(
        bytes: &[u8],
        path: &Path,
        load: &dyn Fn(&str) -> Result<Vec<u8>, EvalError>,
    ) -> Result<Self, EvalError> {
        let bad = |m: String| EvalError::io(path, m);
        let invalid = |e: ::gltf::Error| bad(format!("not a valid glTF 2.0 file: {e}"));
        // gltf-json 1.4.1's validation indexes the accessors by a
        // primitive's POSITION index before checking it (a panic on a bad
        // index): the attribute indices are checked on the unvalidated
        // document first.
        {
            let raw = Gltf::from_slice_without_validation(bytes).map_err(invalid)?;
            let root = raw.document.as_json();
            for (i, m) in root.meshes.iter().enumerate() {
                for p in &m.primitives {
                    for a in p.attributes.values() {
                        if a.value() >= root.accessors.len() {
                            return Err(bad(format!(
                                "mesh {i} names accessor {} of {}",
                                a.value(),
                                root.accessors.len()
                            )));
                        }
                    }
                }
            }
        }
        let doc = Gltf::from_slice(bytes).map_err(invalid)?;
        let mut buffers: Vec<Vec<u8>> = Vec::new();
        for b in doc.buffers() {
            let data = match b.source() {
                buffer::Source::Bin => doc.blob.clone().ok_or_else(|| {
                    bad(format!(
                        "buffer {} is the .glb binary chunk, which is missing",
                        b.index()
                    ))
                })?,
                buffer::Source::Uri(u) => uri_bytes(u, path, load)?,
            };
            if data.len() < b.length() {
                return Err(bad(format!(
                    "buffer {} holds {} bytes, the file says {}",
                    b.index(),
                    data.len(),
                    b.length()
                )));
            }
            buffers.push(data);
        }
        let view_bytes = |v: &buffer::View| -> Result<&[u8], EvalError> {
            let buf = &buffers[v.buffer().index()];
            v.offset()
                .checked_add(v.length())
                .filter(|&e| e <= v.buffer().length())
                .and_then(|e| buf.get(v.offset()..e))
                .ok_or_else(|| bad(format!("bufferView {} reaches past its buffer", v.index())))
        };
        // The accessor's elements lie inside its view, with the types the
        // reader expects (checked before `gltf` slices or matches on them).
        let check = |a: &::gltf::Accessor, what: &str, dims: &[Dimensions], types: &[DataType]| {
            let fail = |m: &str| bad(format!("accessor {} ({what}): {m}", a.index()));
            if !dims.contains(&a.dimensions()) || !types.contains(&a.data_type()) {
                return Err(fail(&format!(
                    "type {:?} of {:?} is not allowed here",
                    a.dimensions(),
                    a.data_type()
                )));
            }
            if a.sparse().is_some() {
                return Err(fail("sparse accessors are not supported"));
            }
            let view = a.view().ok_or_else(|| fail("no bufferView"))?;
            let data = view_bytes(&view)?;
            let size = a.size();
            let stride = view.stride().unwrap_or(size);
            if stride < size {
                return Err(fail("byteStride is smaller than an element"));
            }
            if a.count() == 0 {
                return Err(fail("count is 0"));
            }
            let end = (a.count() - 1)
                .checked_mul(stride)
                .and_then(|o| o.checked_add(a.offset()))
                .and_then(|o| o.checked_add(size));
            if end.is_none_or(|e| e > data.len()) {
                return Err(fail("its elements reach past the bufferView"));
            }
            Ok(())
        };
        let scene_roots: Vec<::gltf::Node> =
            match doc.default_scene().or_else(|| doc.scenes().next()) {
                Some(s) => s.nodes().collect(),
                None => {
                    let mut child = vec![false; doc.nodes().len()];
                    for n in doc.nodes() {
                        for c in n.children() {
                            child[c.index()] = true;
                        }
                    }
                    doc.nodes().filter(|n| !child[n.index()]).collect()
                }
            };
        let mut mesh = Mesh::default();
        let mut has_normals = true;
        let mut skipped = 0usize;
        let mut textures: Vec<(Option<usize>, Texture)> = Vec::new();
        // Depth-first over the scene; a node is visited once (a node has one
        // parent in valid glTF, and a cycle cannot loop).
        let mut visited = vec![false; doc.nodes().len()];
        let mut stack: Vec<(::gltf::Node, Mat4)> =
            scene_roots.into_iter().map(|n| (n, IDENTITY)).collect();
        // A file without nodes: every mesh as it is.
        let mut loose: Vec<::gltf::Mesh> = if doc.nodes().len() == 0 {
            doc.meshes().collect()
        } else {
            Vec::new()
        };
        loop {
            let (m, world) = if let Some(m) = loose.pop() {
                (m, IDENTITY)
            } else if let Some((node, parent)) = stack.pop() {
                if std::mem::replace(&mut visited[node.index()], true) {
                    continue;
                }
                let world = mul(&parent, &node.transform().matrix());
                for c in node.children() {
                    stack.push((c, world));
                }
                let Some(m) = node.mesh() else { continue };
                (m, world)
            } else {
                break;
            };
            let nm = normal_matrix(&world);
            for prim in m.primitives() {
                if prim.mode() != Mode::Triangles {
                    skipped += 1;
                    continue;
                }
                let pos_acc = prim.get(&::gltf::Semantic::Positions).ok_or_else(|| {
                    bad(format!(
                        "mesh {} has a primitive without POSITION",
                        m.index()
                    ))
                })?;
                check(&pos_acc, "POSITION", &[Dimensions::Vec3], &[DataType::F32])?;
                let n = pos_acc.count();
                let reader = prim.reader(|b| buffers.get(b.index()).map(Vec::as_slice));
                let positions: Vec<[f32; 3]> = reader
                    .read_positions()
                    .ok_or_else(|| bad("cannot read POSITION".into()))?
                    .collect();
                let normals: Option<Vec<[f32; 3]>> = match prim.get(&::gltf::Semantic::Normals) {
                    Some(a) => {
                        check(&a, "NORMAL", &[Dimensions::Vec3], &[DataType::F32])?;
                        reader.read_normals().map(Iterator::collect)
                    }
                    None => None,
                };
                has_normals &= normals.is_some();
                let uvs: Option<Vec<[f32; 2]>> = match prim.get(&::gltf::Semantic::TexCoords(0)) {
                    Some(a) => {
                        check(
                            &a,
                            "TEXCOORD_0",
                            &[Dimensions::Vec2],
                            &[DataType::F32, DataType::U8, DataType::U16],
                        )?;
                        reader.read_tex_coords(0).map(|t| t.into_f32().collect())
                    }
                    None => None,
                };
                let colors: Option<Vec<[f32; 3]>> = match prim.get(&::gltf::Semantic::Colors(0)) {
                    Some(a) => {
                        check(
                            &a,
                            "COLOR_0",
                            &[Dimensions::Vec3, Dimensions::Vec4],
                            &[DataType::F32, DataType::U8, DataType::U16],
                        )?;
                        reader.read_colors(0).map(|c| c.into_rgb_f32().collect())
                    }
                    None => None,
                };
                let indices: Vec<u32> = match prim.indices() {
                    Some(a) => {
                        check(
                            &a,
                            "indices",
                            &[Dimensions::Scalar],
                            &[DataType::U8, DataType::U16, DataType::U32],
                        )?;
                        reader
                            .read_indices()
                            .ok_or_else(|| bad("cannot read indices".into()))?
                            .into_u32()
                            .collect()
                    }
                    None => (0..n as u32).collect(),
                };
                let lens = [
                    positions.len(),
                    normals.as_ref().map_or(n, Vec::len),
                    uvs.as_ref().map_or(n, Vec::len),
                    colors.as_ref().map_or(n, Vec::len),
                ];
                if lens.iter().any(|&l| l != n) {
                    return Err(bad(format!(
                        "mesh {}: attributes of different lengths {lens:?}",
                        m.index()
                    )));
                }
                if let Some(&i) = indices.iter().find(|&&i| i as usize >= n) {
                    return Err(bad(format!(
                        "mesh {}: index {i} beyond its {n} vertices",
                        m.index()
                    )));
                }
                // The material's base colour: texture times factor.
                let pbr = prim.material().pbr_metallic_roughness();
                let f = pbr.base_color_factor();
                let factor = [f[0], f[1], f[2]];
                let key = pbr
                    .base_color_texture()
                    .map(|t| t.texture().source().index());
                let tex_index = match textures
                    .iter()
                    .position(|(k, t)| *k == key && (key.is_some() || t.rgb == factor))
                {
                    Some(i) => i,
                    None => {
                        let tex = match pbr.base_color_texture() {
                            Some(info) => {
                                let img = info.texture().source();
                                let bytes = match img.source() {
                                    image::Source::View { view, .. } => view_bytes(&view)?.to_vec(),
                                    image::Source::Uri { uri, .. } => uri_bytes(uri, path, load)?,
                                };
                                load_texture(
                                    &bytes,
                                    &path.with_file_name(format!("image {}", img.index())),
                                    factor,
                                )?
                            }
                            None => Texture::constant(factor),
                        };
                        textures.push((key, tex));
                        textures.len() - 1
                    }
                };
                let base = mesh.positions.len() as u32;
                let normals = normals.unwrap_or_else(|| vec![[0.0, 0.0, 1.0]; n]);
                if world == IDENTITY {
                    // Untouched (no rounding) for the common single-node file.
                    mesh.positions.extend(positions);
                    mesh.normals.extend(normals);
                } else {
                    for p in positions {
                        let q = [p[0], p[1], p[2], 1.0];
                        mesh.positions
                            .push([0, 1, 2].map(|r| (0..4).map(|k| world[k][r] * q[k]).sum()));
                    }
                    mesh.normals.extend(normals.into_iter().map(|v| {
                        let t: [f32; 3] = [0, 1, 2].map(|r| (0..3).map(|k| nm[k][r] * v[k]).sum());
                        let l = (t[0] * t[0] + t[1] * t[1] + t[2] * t[2]).sqrt();
                        if l > 0.0 {
                            t.map(|x| x / l)
                        } else {
                            [0.0, 0.0, 1.0]
                        }
                    }));
                }
                mesh.uvs.extend(uvs.unwrap_or_else(|| vec![[0.0; 2]; n]));
                mesh.colors
                    .extend(colors.unwrap_or_else(|| vec![[1.0; 3]; n]));
                for t in indices.chunks_exact(3) {
                    mesh.triangles.push([t[0] + base, t[1] + base, t[2] + base]);
                    mesh.triangle_textures.push(tex_index as u32);
                }
            }
        }
        if mesh.triangles.is_empty() {
            return Err(bad(format!(
                "no triangles in the scene ({skipped} primitives of other modes skipped)"
            )));
        }
        mesh.textures = textures.into_iter().map(|(_, t)| t).collect();
        mesh.finish(has_normals, path)
    }
}
