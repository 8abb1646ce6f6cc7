//! A triangle mesh of a model's outer surface, from its density:
//! `D(x) = sum_i opacity_i exp(-0.5 (x - mu_i)^T Sigma_i^-1 (x - mu_i))`
//! sampled on a voxel grid (each Gaussian splatted within 3 sigma of its
//! largest axis), the exterior flood-filled from the grid's border through
//! voxels with `D < iso`, and the boundary between the exterior and the
//! rest extracted by naive surface nets (one vertex per boundary voxel, at
//! the mean of its edges' iso crossings; one quad, as two triangles, per
//! grid edge crossing the boundary). The flood fill makes a model of
//! surface Gaussians, a shell, come out as one outer surface rather than
//! the shell's two sides. Vertex colours are the density-weighted
//! Gaussian colours at the vertex's voxel.
//!
//! For users who need a mesh (FoundationPose's model-based mode, a
//! simulator); the tracker itself never uses it.

use crate::GaussianModel;

/// A triangle mesh with vertex colours.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SurfaceMesh {
    /// Vertex positions (the model's frame).
    pub positions: Vec<[f32; 3]>,
    /// Vertex colours in `[0, 1]`.
    pub colors: Vec<[f32; 3]>,
    /// Triangles, counter-clockwise seen from outside.
    pub triangles: Vec<[u32; 3]>,
}

impl SurfaceMesh {
    /// The mesh with only its largest connected part (by triangles): drops
    /// the blobs of isolated floaters; vertices renumbered.
    pub fn largest_component(&self) -> Self {
        let n = self.positions.len();
        let mut parent: Vec<usize> = (0..n).collect();
        fn find(p: &mut [usize], mut i: usize) -> usize {
            while p[i] != i {
                p[i] = p[p[i]];
                i = p[i];
            }
            i
        }
        for t in &self.triangles {
            let a = find(&mut parent, t[0] as usize);
            for &v in &t[1..] {
                let b = find(&mut parent, v as usize);
                parent[b] = a;
            }
        }
        let mut count = vec![0usize; n];
        for t in &self.triangles {
            count[find(&mut parent, t[0] as usize)] += 1;
        }
        let Some(best) = (0..n).max_by_key(|&i| count[i]) else {
            return self.clone();
        };
        let mut map = vec![u32::MAX; n];
        let mut out = SurfaceMesh::default();
        for t in &self.triangles {
            if find(&mut parent, t[0] as usize) != best {
                continue;
            }
            let tri = t.map(|v| {
                let v = v as usize;
                if map[v] == u32::MAX {
                    map[v] = out.positions.len() as u32;
                    out.positions.push(self.positions[v]);
                    out.colors.push(self.colors[v]);
                }
                map[v]
            });
            out.triangles.push(tri);
        }
        out
    }
}

/// The mesh of `model`'s outer surface at density `iso` on voxels of
/// `voxel` (model units); the grid is capped at `max_cells` per side (the
/// voxel grows to fit). Empty for an empty model.
pub fn extract_surface(
    model: &GaussianModel,
    voxel: f32,
    iso: f32,
    max_cells: usize,
) -> SurfaceMesh {
    let n = model.len();
    if n == 0 || !(voxel > 0.0) || !(iso > 0.0) {
        return SurfaceMesh::default();
    }
    // Bounds: the Gaussians' 3-sigma boxes, plus a voxel of air.
    let mut lo = [f32::INFINITY; 3];
    let mut hi = [f32::NEG_INFINITY; 3];
    let reach: Vec<f32> = (0..n)
        .map(|i| 3.0 * model.scale(i).iter().fold(0.0f32, |a, &s| a.max(s)))
        .collect();
    for i in 0..n {
        for k in 0..3 {
            lo[k] = lo[k].min(model.means[i][k] - reach[i]);
            hi[k] = hi[k].max(model.means[i][k] + reach[i]);
        }
    }
    let extent = (0..3).fold(0.0f32, |a, k| a.max(hi[k] - lo[k]));
    let voxel = voxel.max(extent / (max_cells.max(4) - 3) as f32);
    for k in 0..3 {
        lo[k] -= 1.5 * voxel;
    }
    let dims: [usize; 3] =
        [0, 1, 2].map(|k| ((hi[k] + 1.5 * voxel - lo[k]) / voxel).ceil() as usize + 1);
    let idx = |x: usize, y: usize, z: usize| (z * dims[1] + y) * dims[0] + x;
    let total = dims[0] * dims[1] * dims[2];
    // Samples at voxel centres. Memory: the density and one flag byte per
    // voxel; colours only for the voxels next to the surface (a second
    // pass), vertices only for the surface's cells.
    let centre = |i: usize, k: usize| lo[k] + (i as f32 + 0.5) * voxel;
    // Calls `f(voxel, weight)` for every voxel within 3 sigma of Gaussian
    // `g` (weight = opacity * the Gaussian's value there).
    let splat = |g: usize, f: &mut dyn FnMut(usize, f32)| {
        let a = model.opacity(g);
        if a < 1e-3 {
            return;
        }
        let [w, x, y, z] = model.rotations[g];
        let q = (w * w + x * x + y * y + z * z).sqrt();
        let (w, x, y, z) = (w / q, x / q, y / q, z / q);
        let r = crate::cpu::rotmat([w, x, y, z]);
        let s = model.scale(g);
        let inv = s.map(|v| 1.0 / (v * v).max(1e-12));
        let m = model.means[g];
        let range = |k: usize| {
            let a = (((m[k] - reach[g] - lo[k]) / voxel).floor().max(0.0)) as usize;
            let b = (((m[k] + reach[g] - lo[k]) / voxel).ceil() as usize).min(dims[k] - 1);
            a..=b
        };
        for zi in range(2) {
            for yi in range(1) {
                for xi in range(0) {
                    let d = [
                        centre(xi, 0) - m[0],
                        centre(yi, 1) - m[1],
                        centre(zi, 2) - m[2],
                    ];
                    // Mahalanobis distance in the Gaussian's axes (R^T d).
                    let mut e = 0.0;
                    for c in 0..3 {
                        let l = r[0][c] * d[0] + r[1][c] * d[1] + r[2][c] * d[2];
                        e += l * l * inv[c];
                    }
                    if e <= 9.0 {
                        f(idx(xi, yi, zi), a * (-0.5 * e).exp());
                    }
                }
            }
        }
    };
    let mut density = vec![0.0f32; total];
    for g in 0..n {
        splat(g, &mut |i, v| density[i] += v);
    }
    // The exterior: flood from the border through voxels below iso,
    // breadth first (the queue holds a front, not the whole exterior).
    let mut outside = vec![false; total];
    let mut stack = std::collections::VecDeque::new();
    for z in 0..dims[2] {
        for y in 0..dims[1] {
            for x in 0..dims[0] {
                let border = x == 0
                    || y == 0
                    || z == 0
                    || x + 1 == dims[0]
                    || y + 1 == dims[1]
                    || z + 1 == dims[2];
                if border && density[idx(x, y, z)] < iso {
                    outside[idx(x, y, z)] = true;
                    stack.push_back(idx(x, y, z) as u32);
                }
            }
        }
    }
    while let Some(i) = stack.pop_front() {
        let i = i as usize;
        let (x, y, z) = (
            i % dims[0],
            (i / dims[0]) % dims[1],
            i / (dims[0] * dims[1]),
        );
        let mut visit = |x: usize, y: usize, z: usize| {
            let i = idx(x, y, z);
            if !outside[i] && density[i] < iso {
                outside[i] = true;
                stack.push_back(i as u32);
            }
        };
        if x > 0 {
            visit(x - 1, y, z);
        }
        if y > 0 {
            visit(x, y - 1, z);
        }
        if z > 0 {
            visit(x, y, z - 1);
        }
        if x + 1 < dims[0] {
            visit(x + 1, y, z);
        }
        if y + 1 < dims[1] {
            visit(x, y + 1, z);
        }
        if z + 1 < dims[2] {
            visit(x, y, z + 1);
        }
    }
    // Colours of the inside voxels next to the exterior (26-neighbours):
    // the corners that colour the surface's vertices.
    let inside = |x: usize, y: usize, z: usize| !outside[idx(x, y, z)];
    let mut color: std::collections::HashMap<usize, [f32; 3]> = std::collections::HashMap::new();
    for z in 0..dims[2] {
        for y in 0..dims[1] {
            for x in 0..dims[0] {
                if !inside(x, y, z) {
                    continue;
                }
                let near = (z.saturating_sub(1)..(z + 2).min(dims[2])).any(|zz| {
                    (y.saturating_sub(1)..(y + 2).min(dims[1])).any(|yy| {
                        (x.saturating_sub(1)..(x + 2).min(dims[0])).any(|xx| !inside(xx, yy, zz))
                    })
                });
                if near {
                    color.insert(idx(x, y, z), [0.0; 3]);
                }
            }
        }
    }
    for g in 0..n {
        splat(g, &mut |i, v| {
            if let Some(c) = color.get_mut(&i) {
                for (k, ck) in c.iter_mut().enumerate() {
                    *ck += v * model.colors[g][k];
                }
            }
        });
    }
    // Surface nets on the dual grid: a "cell" joins 8 voxel centres; it
    // gets a vertex when its corners are neither all outside nor all in.
    let cdims = [dims[0] - 1, dims[1] - 1, dims[2] - 1];
    let cidx = |x: usize, y: usize, z: usize| (z * cdims[1] + y) * cdims[0] + x;
    let mut vertex: std::collections::HashMap<usize, u32> = std::collections::HashMap::new();
    let mut out = SurfaceMesh::default();
    const CORNERS: [[usize; 3]; 8] = [
        [0, 0, 0],
        [1, 0, 0],
        [0, 1, 0],
        [1, 1, 0],
        [0, 0, 1],
        [1, 0, 1],
        [0, 1, 1],
        [1, 1, 1],
    ];
    const EDGES: [[usize; 2]; 12] = [
        [0, 1],
        [2, 3],
        [4, 5],
        [6, 7],
        [0, 2],
        [1, 3],
        [4, 6],
        [5, 7],
        [0, 4],
        [1, 5],
        [2, 6],
        [3, 7],
    ];
    for z in 0..cdims[2] {
        for y in 0..cdims[1] {
            for x in 0..cdims[0] {
                let c: Vec<[usize; 3]> = CORNERS
                    .iter()
                    .map(|o| [x + o[0], y + o[1], z + o[2]])
                    .collect();
                let ins: Vec<bool> = c.iter().map(|p| inside(p[0], p[1], p[2])).collect();
                if ins.iter().all(|&b| b) || ins.iter().all(|&b| !b) {
                    continue;
                }
                let mut sum = [0.0f32; 3];
                let mut k = 0.0f32;
                for [a, b] in EDGES {
                    if ins[a] == ins[b] {
                        continue;
                    }
                    let (da, db) = (
                        density[idx(c[a][0], c[a][1], c[a][2])],
                        density[idx(c[b][0], c[b][1], c[b][2])],
                    );
                    // Where D crosses iso along the edge (the midpoint when
                    // the inside corner is a hollow one below iso).
                    let t = if (db - da).abs() > 1e-12 {
                        ((iso - da) / (db - da)).clamp(0.0, 1.0)
                    } else {
                        0.5
                    };
                    let t = if (ins[a] && da < iso) || (ins[b] && db < iso) {
                        0.5
                    } else {
                        t
                    };
                    for q in 0..3 {
                        let pa = centre(c[a][q], q);
                        let pb = centre(c[b][q], q);
                        sum[q] += pa + t * (pb - pa);
                    }
                    k += 1.0;
                }
                // The colour: the inside corners' density-weighted colours.
                let (mut col, mut wsum) = ([0.0f32; 3], 0.0f32);
                for (p, &i) in c.iter().zip(&ins) {
                    if i {
                        let j = idx(p[0], p[1], p[2]);
                        for q in 0..3 {
                            col[q] += color.get(&j).map_or(0.0, |c| c[q]);
                        }
                        wsum += density[j];
                    }
                }
                vertex.insert(cidx(x, y, z), out.positions.len() as u32);
                out.positions.push(sum.map(|v| v / k));
                out.colors.push(col.map(|v| {
                    if wsum > 0.0 {
                        (v / wsum).clamp(0.0, 1.0)
                    } else {
                        0.5
                    }
                }));
            }
        }
    }
    // Quads: each voxel-centre edge between an inside and an outside voxel
    // is shared by four cells; their vertices make a quad, wound so the
    // normal points from inside to outside.
    for z in 1..dims[2] - 1 {
        for y in 1..dims[1] - 1 {
            for x in 1..dims[0] - 1 {
                let here = inside(x, y, z);
                for axis in 0..3 {
                    let (nx, ny, nz) = match axis {
                        0 => (x + 1, y, z),
                        1 => (x, y + 1, z),
                        _ => (x, y, z + 1),
                    };
                    if nx >= dims[0] || ny >= dims[1] || nz >= dims[2] || here == inside(nx, ny, nz)
                    {
                        continue;
                    }
                    // The four cells around the edge (x,y,z)-(nx,ny,nz): the
                    // cells' lower corners offset in the two other axes.
                    let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
                    let cell = |du: usize, dv: usize| {
                        let mut p = [x, y, z];
                        p[u] -= du;
                        p[v] -= dv;
                        vertex
                            .get(&cidx(p[0], p[1], p[2]))
                            .copied()
                            .unwrap_or(u32::MAX)
                    };
                    let q = [cell(1, 1), cell(0, 1), cell(0, 0), cell(1, 0)];
                    if q.contains(&u32::MAX) {
                        continue;
                    }
                    // Inside at the lower end: the normal points up the axis.
                    let [a, b, c, d] = if here { q } else { [q[0], q[3], q[2], q[1]] };
                    out.triangles.push([a, b, c]);
                    out.triangles.push([a, c, d]);
                }
            }
        }
    }
    out
}
