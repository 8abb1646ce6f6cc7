//! Mesh readers: one textured quad pair written as glTF (external buffer,
//! `data:` URI, `.glb`), OBJ with MTL and PLY (ASCII and binary) reads back
//! as the same surface; node transforms, materials, vertex colours and
//! malformed files (each error names the file and what is wrong).

use std::path::{Path, PathBuf};

use base64::Engine;
use gsgtrack_eval::io::image::write_rgb8;
use gsgtrack_eval::synth::mesh::Mesh;

fn tmp(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("gsg-mesh-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}

/// Two triangles of a unit square in the z = 0 plane, one of them
/// moved to z = 1 (two distinct faces), corners with texture
/// coordinates (top-left origin).
const POS: [[f32; 3]; 4] = [
    [0.0, 0.0, 0.0],
    [1.0, 0.0, 0.0],
    [1.0, 1.0, 0.0],
    [0.0, 1.0, 0.0],
];
const UV: [[f32; 2]; 4] = [[0.0, 1.0], [1.0, 1.0], [1.0, 0.0], [0.0, 0.0]];
const TRI: [[u32; 3]; 2] = [[0, 1, 2], [0, 2, 3]];

/// A 2x2 texture: red, green / blue, white.
fn write_texture(path: &Path) {
    let rgb = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 1.0, 1.0, 1.0];
    write_rgb8(path, 2, 2, &rgb).expect("texture");
}

/// The glTF binary buffer: positions, uvs, u16 indices.
fn gltf_buffer() -> Vec<u8> {
    let mut b = Vec::new();
    for p in POS {
        for v in p {
            b.extend(v.to_le_bytes());
        }
    }
    for t in UV {
        for v in t {
            b.extend(v.to_le_bytes());
        }
    }
    for t in TRI {
        for i in t {
            b.extend((i as u16).to_le_bytes());
        }
    }
    b
}

/// glTF JSON with the buffer at `uri` (None: the .glb binary chunk) and
/// `nodes` as given.
fn gltf_json(uri: Option<&str>, image_uri: &str, nodes: &str, roots: &str) -> String {
    let uri = uri.map_or(String::new(), |u| format!(r#""uri": "{u}", "#));
    format!(
        r#"{{
  "asset": {{"version": "2.0"}},
  "scene": 0,
  "scenes": [{{"nodes": {roots}}}],
  "nodes": {nodes},
  "meshes": [{{"primitives": [{{"attributes": {{"POSITION": 0, "TEXCOORD_0": 1}}, "indices": 2, "material": 0}}]}}],
  "materials": [{{"pbrMetallicRoughness": {{"baseColorTexture": {{"index": 0}}, "baseColorFactor": [1, 0.5, 1, 1]}}}}],
  "textures": [{{"source": 0}}],
  "images": [{{"uri": "{image_uri}"}}],
  "buffers": [{{{uri}"byteLength": 92}}],
  "bufferViews": [
    {{"buffer": 0, "byteOffset": 0, "byteLength": 48}},
    {{"buffer": 0, "byteOffset": 48, "byteLength": 32}},
    {{"buffer": 0, "byteOffset": 80, "byteLength": 12}}
  ],
  "accessors": [
    {{"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3", "min": [0, 0, 0], "max": [1, 1, 0]}},
    {{"bufferView": 1, "componentType": 5126, "count": 4, "type": "VEC2"}},
    {{"bufferView": 2, "componentType": 5123, "count": 6, "type": "SCALAR"}}
  ]
}}"#
    )
}

const ONE_NODE: &str = r#"[{"mesh": 0}]"#;

fn glb(json: &str, bin: &[u8]) -> Vec<u8> {
    let mut j = json.as_bytes().to_vec();
    while !j.len().is_multiple_of(4) {
        j.push(b' ');
    }
    let mut b = bin.to_vec();
    while !b.len().is_multiple_of(4) {
        b.push(0);
    }
    let total = 12 + 8 + j.len() + 8 + b.len();
    let mut out = Vec::new();
    out.extend(b"glTF");
    out.extend(2u32.to_le_bytes());
    out.extend((total as u32).to_le_bytes());
    out.extend((j.len() as u32).to_le_bytes());
    out.extend(b"JSON");
    out.extend(j);
    out.extend((b.len() as u32).to_le_bytes());
    out.extend(b"BIN\0");
    out.extend(b);
    out
}

fn assert_quad(m: &Mesh, what: &str) {
    assert_eq!(m.positions, POS.to_vec(), "{what}: positions");
    assert_eq!(m.triangles, TRI.to_vec(), "{what}: triangles");
    for (a, b) in m.uvs.iter().zip(UV) {
        assert!(
            (a[0] - b[0]).abs() < 1e-6 && (a[1] - b[1]).abs() < 1e-6,
            "{what}: uv {a:?} vs {b:?}"
        );
    }
    // The faces lie in z = 0 with counter-clockwise winding: +z normals.
    for n in &m.normals {
        assert!((n[2] - 1.0).abs() < 1e-6, "{what}: normal {n:?}");
    }
    m.validate().expect("valid");
}

#[test]
fn gltf_external_data_uri_and_glb_read_the_same_mesh() {
    let d = tmp("gltf");
    write_texture(&d.join("tex.png"));
    std::fs::write(d.join("quad.bin"), gltf_buffer()).expect("bin");
    std::fs::write(
        d.join("quad.gltf"),
        gltf_json(Some("quad.bin"), "tex.png", ONE_NODE, "[0]"),
    )
    .expect("gltf");
    let external = Mesh::read(&d.join("quad.gltf")).expect("external");
    assert_quad(&external, "external buffer");
    // The texture times the material's factor (1, 0.5, 1): texel (0, 1) is
    // green, so its centre reads half green.
    let c = external.textures[external.triangle_textures[0] as usize].sample(0.75, 0.25);
    assert!((c[1] - 0.5).abs() < 1e-6 && c[0].abs() < 1e-6, "{c:?}");

    let b64 = base64::engine::general_purpose::STANDARD;
    let png = std::fs::read(d.join("tex.png")).expect("png");
    let inline = gltf_json(
        Some(&format!(
            "data:application/octet-stream;base64,{}",
            b64.encode(gltf_buffer())
        )),
        &format!("data:image/png;base64,{}", b64.encode(&png)),
        ONE_NODE,
        "[0]",
    );
    std::fs::write(d.join("inline.gltf"), &inline).expect("inline");
    assert_eq!(
        Mesh::read(&d.join("inline.gltf")).expect("data: URIs"),
        external
    );

    std::fs::write(
        d.join("quad.glb"),
        glb(&gltf_json(None, "tex.png", ONE_NODE, "[0]"), &gltf_buffer()),
    )
    .expect("glb");
    assert_eq!(Mesh::read(&d.join("quad.glb")).expect("glb"), external);
}

#[test]
fn gltf_node_transforms_compose_down_the_hierarchy() {
    let d = tmp("nodes");
    write_texture(&d.join("tex.png"));
    std::fs::write(d.join("quad.bin"), gltf_buffer()).expect("bin");
    // Root: translate x by 1; child: scale 2 and turn 90 degrees about z;
    // a second root instance untransformed.
    let s = std::f32::consts::FRAC_1_SQRT_2;
    let nodes = format!(
        r#"[{{"translation": [1, 0, 0], "children": [1]}},
            {{"mesh": 0, "scale": [2, 2, 2], "rotation": [0, 0, {s}, {s}]}},
            {{"mesh": 0}}]"#
    );
    std::fs::write(
        d.join("tree.gltf"),
        gltf_json(Some("quad.bin"), "tex.png", &nodes, "[0, 2]"),
    )
    .expect("gltf");
    let m = Mesh::read(&d.join("tree.gltf")).expect("read");
    assert_eq!(m.positions.len(), 8);
    assert_eq!(m.triangles.len(), 4);
    // Vertex (1, 1, 0) of the child: turned to (-1, 1), scaled (-2, 2),
    // moved (-1, 2); the plain instance keeps its own.
    let all: Vec<[f32; 3]> = m.positions.clone();
    let near = |p: [f32; 3]| {
        all.iter()
            .any(|q| (0..3).all(|k| (q[k] - p[k]).abs() < 1e-5))
    };
    assert!(near([-1.0, 2.0, 0.0]), "{all:?}");
    assert!(near([1.0, 0.0, 0.0]) && near([1.0, 1.0, 0.0]), "{all:?}");
    // Triangles of the second instance index its own vertices.
    assert!(
        m.triangles[2..].iter().flatten().all(|&i| i >= 4)
            || m.triangles[..2].iter().flatten().all(|&i| i >= 4)
    );
    m.validate().expect("valid");
}

#[test]
fn obj_with_mtl_reads_as_the_gltf() {
    let d = tmp("obj");
    write_texture(&d.join("tex.png"));
    // OBJ's texture v runs up: the reader flips it to the top-left origin.
    let mut obj = String::from("mtllib quad.mtl\no quad\n");
    for p in POS {
        obj += &format!("v {} {} {}\n", p[0], p[1], p[2]);
    }
    for t in UV {
        obj += &format!("vt {} {}\n", t[0], 1.0 - t[1]);
    }
    obj += "usemtl tex\nf 1/1 2/2 3/3\nf 1/1 3/3 4/4\n";
    std::fs::write(d.join("quad.obj"), &obj).expect("obj");
    std::fs::write(
        d.join("quad.mtl"),
        "newmtl tex\nKd 1 0.5 1\nmap_Kd tex.png\n",
    )
    .expect("mtl");
    let m = Mesh::read(&d.join("quad.obj")).expect("obj");
    assert_quad(&m, "obj");
    std::fs::write(d.join("quad.bin"), gltf_buffer()).expect("bin");
    std::fs::write(
        d.join("quad.gltf"),
        gltf_json(Some("quad.bin"), "tex.png", ONE_NODE, "[0]"),
    )
    .expect("gltf");
    let g = Mesh::read(&d.join("quad.gltf")).expect("gltf");
    for (uv, w) in [
        ([0.25, 0.25], [1.0, 0.0, 0.0]),
        ([0.9, 0.8], [0.2, 0.3, 0.5]),
    ] {
        assert_eq!(m.color(0, uv, w), g.color(0, uv, w), "colour at {uv:?}");
    }

    // Without the MTL file: an error naming it, not a grey mesh.
    std::fs::remove_file(d.join("quad.mtl")).expect("rm");
    let e = Mesh::read(&d.join("quad.obj"))
        .expect_err("missing mtl")
        .to_string();
    assert!(e.contains("quad.mtl"), "{e}");
}

fn ply_header(format: &str, colour: bool) -> String {
    let c = if colour {
        "property uchar red\nproperty uchar green\nproperty uchar blue\n"
    } else {
        ""
    };
    format!(
        "ply\nformat {format} 1.0\ncomment TextureFile tex.png\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\n{c}property float texture_u\nproperty float texture_v\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n"
    )
}

#[test]
fn ply_ascii_and_binary_with_a_quad_face() {
    let d = tmp("ply");
    write_texture(&d.join("tex.png"));
    let mut ascii = ply_header("ascii", true);
    let mut bin = ply_header("binary_little_endian", true).into_bytes();
    for (p, t) in POS.iter().zip(UV) {
        ascii += &format!(
            "{} {} {} 255 128 0 {} {}\n",
            p[0],
            p[1],
            p[2],
            t[0],
            1.0 - t[1]
        );
        for v in p {
            bin.extend(v.to_le_bytes());
        }
        bin.extend([255u8, 128, 0]);
        bin.extend(t[0].to_le_bytes());
        bin.extend((1.0 - t[1]).to_le_bytes());
    }
    // One quad: fan-triangulated into the two triangles.
    ascii += "4 0 1 2 3\n";
    bin.push(4);
    for i in [0i32, 1, 2, 3] {
        bin.extend(i.to_le_bytes());
    }
    std::fs::write(d.join("a.ply"), &ascii).expect("ascii");
    std::fs::write(d.join("b.ply"), &bin).expect("binary");
    let a = Mesh::read(&d.join("a.ply")).expect("ascii ply");
    assert_quad(&a, "ascii ply");
    assert_eq!(a.colors[0], [1.0, 128.0 / 255.0, 0.0]);
    assert_eq!(Mesh::read(&d.join("b.ply")).expect("binary ply"), a);

    // Malformed: a face naming vertex 7 of 4; a point cloud; truncated.
    let e = Mesh::read(&write(
        &d,
        "bad.ply",
        ascii.replace("4 0 1 2 3", "4 0 1 2 7").as_bytes(),
    ))
    .expect_err("bad index")
    .to_string();
    assert!(e.contains("bad.ply") && e.contains("vertex index 7"), "{e}");
    let cloud = ascii
        .replace(
            "element face 1\nproperty list uchar int vertex_indices\n",
            "",
        )
        .replace("4 0 1 2 3\n", "");
    let e = Mesh::read(&write(&d, "cloud.ply", cloud.as_bytes()))
        .expect_err("no faces")
        .to_string();
    assert!(e.contains("cloud.ply") && e.contains("no faces"), "{e}");
    let e = Mesh::read(&write(&d, "short.ply", &bin[..bin.len() - 3]))
        .expect_err("truncated")
        .to_string();
    assert!(e.contains("short.ply") && e.contains("truncated"), "{e}");
}

fn write(d: &Path, name: &str, bytes: &[u8]) -> PathBuf {
    let p = d.join(name);
    std::fs::write(&p, bytes).expect("write");
    p
}

#[test]
fn malformed_gltf_and_unknown_formats_are_named_errors() {
    let d = tmp("bad");
    write_texture(&d.join("tex.png"));
    let json = gltf_json(None, "tex.png", ONE_NODE, "[0]");
    // The binary chunk shorter than the buffer says.
    let e = Mesh::read(&write(&d, "short.glb", &glb(&json, &gltf_buffer()[..40])))
        .expect_err("short")
        .to_string();
    assert!(
        e.contains("short.glb") && e.contains("buffer 0 holds"),
        "{e}"
    );
    // POSITION declared as VEC2: refused before the reader would misread.
    let vec2 = json.replacen(
        r#""count": 4, "type": "VEC3""#,
        r#""count": 4, "type": "VEC2""#,
        1,
    );
    let e = Mesh::read(&write(&d, "vec2.glb", &glb(&vec2, &gltf_buffer())))
        .expect_err("vec2")
        .to_string();
    assert!(e.contains("vec2.glb") && e.contains("POSITION"), "{e}");
    // An accessor reaching past its view.
    let long = json.replacen(r#""count": 6"#, r#""count": 600"#, 1);
    let e = Mesh::read(&write(&d, "long.glb", &glb(&long, &gltf_buffer())))
        .expect_err("long")
        .to_string();
    assert!(
        e.contains("long.glb") && e.contains("past the bufferView"),
        "{e}"
    );
    let e = Mesh::read(&write(&d, "m.stl", b"solid"))
        .expect_err("stl")
        .to_string();
    assert!(
        e.contains("m.stl") && e.contains(".gltf, .glb, .obj, .ply"),
        "{e}"
    );
    let e = Mesh::read(&write(&d, "x.gltf", b"{ not json"))
        .expect_err("json")
        .to_string();
    assert!(
        e.contains("x.gltf") && e.contains("not a valid glTF"),
        "{e}"
    );
}

#[test]
fn ycb_gltf_asset_reads_by_extension_and_scales() {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../assets/ycb/006_mustard_bottle_textured.gltf");
    let m = Mesh::read(&p).expect("ycb");
    assert_eq!(m, Mesh::read_gltf(&p).expect("ycb"));
    assert_eq!(m.textures.len(), 1);
    let mm = m.clone().scaled(1000.0);
    assert!((mm.diameter() / m.diameter() - 1000.0).abs() < 1e-2);
}

#[test]
fn the_surface_of_a_sphere_of_gaussians_is_one_closed_outer_sphere() {
    use gsgtrack_splat::GaussianModel;
    use gsgtrack_splat::surface::extract_surface;
    // 2,000 flat-ish Gaussians on a sphere of radius 0.1 (a shell, as the
    // tracker's surface Gaussians are), red on top, blue below.
    let mut model = GaussianModel::new(0).unwrap();
    let n = 2000;
    let golden = std::f32::consts::PI * (3.0 - 5f32.sqrt());
    for i in 0..n {
        let z = 1.0 - 2.0 * (i as f32 + 0.5) / n as f32;
        let r = (1.0 - z * z).sqrt();
        let p = [
            r * (golden * i as f32).cos(),
            r * (golden * i as f32).sin(),
            z,
        ];
        let colour = if z > 0.0 {
            [1.0, 0.0, 0.0]
        } else {
            [0.0, 0.0, 1.0]
        };
        model.push(
            p.map(|v| 0.1 * v),
            [1.0, 0.0, 0.0, 0.0],
            [0.006; 3],
            0.9,
            colour,
        );
    }
    // A floater 5 cm off the sphere: its own blob, dropped with the
    // largest component.
    model.push(
        [0.0, 0.0, 0.15],
        [1.0, 0.0, 0.0, 0.0],
        [0.008; 3],
        0.9,
        [0.0, 1.0, 0.0],
    );
    let all = extract_surface(&model, 0.004, 0.5, 256);
    let s = all.largest_component();
    assert!(s.triangles.len() > 1000, "{} triangles", s.triangles.len());
    assert!(all.positions.iter().any(|p| p[2] > 0.14) && all.triangles.len() > s.triangles.len());
    // One outer surface: vertices at the shell's outside (radius 0.1 plus
    // under two sigma), none on its inner side.
    for p in &s.positions {
        let r = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
        assert!(r > 0.1 && r < 0.115, "vertex at radius {r}");
    }
    // Closed and outward: every edge in exactly two triangles, opposite
    // ways; the signed volume that of the sphere.
    let mut edges = std::collections::HashMap::new();
    let mut volume = 0.0f64;
    for t in &s.triangles {
        for k in 0..3 {
            *edges.entry((t[k], t[(k + 1) % 3])).or_insert(0) += 1;
        }
        let [a, b, c] = t.map(|i| s.positions[i as usize].map(f64::from));
        volume += (a[0] * (b[1] * c[2] - b[2] * c[1]) - a[1] * (b[0] * c[2] - b[2] * c[0])
            + a[2] * (b[0] * c[1] - b[1] * c[0]))
            / 6.0;
    }
    for (&(a, b), &k) in &edges {
        assert_eq!((k, edges.get(&(b, a))), (1, Some(&1)), "edge {a}-{b}");
    }
    let sphere = |r: f64| 4.0 / 3.0 * std::f64::consts::PI * r.powi(3);
    assert!(
        volume > sphere(0.1) && volume < sphere(0.115),
        "volume {volume}"
    );
    // Colours follow the Gaussians'; the PLY reads back as a mesh.
    for (p, c) in s.positions.iter().zip(&s.colors) {
        if p[2] > 0.03 {
            assert!(c[0] > 0.9 && c[2] < 0.1, "{c:?} at {p:?}");
        }
    }
    let d = tmp("surface");
    gsgtrack_splat::ply::write_mesh(d.join("s.ply"), &s.positions, &s.colors, &s.triangles)
        .unwrap();
    let m = Mesh::read(&d.join("s.ply")).unwrap();
    assert_eq!(
        (m.positions, m.triangles),
        (s.positions.clone(), s.triangles.clone())
    );
}
