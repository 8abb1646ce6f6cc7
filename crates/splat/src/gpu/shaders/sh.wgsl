// Real spherical harmonics up to degree 3 (src/sh.rs), values and
// gradients with respect to the unit direction.

struct ShBasis { v: array<f32, 16>, g: array<vec3<f32>, 16> }

fn sh_basis(degree: u32, d: vec3<f32>) -> ShBasis {
    var o: ShBasis;
    let x = d.x; let y = d.y; let z = d.z;
    let C1 = 0.48860252;
    if degree >= 1u {
        o.v[1] = -C1 * y; o.g[1] = vec3(0.0, -C1, 0.0);
        o.v[2] = C1 * z;  o.g[2] = vec3(0.0, 0.0, C1);
        o.v[3] = -C1 * x; o.g[3] = vec3(-C1, 0.0, 0.0);
    }
    if degree >= 2u {
        let xx = x * x; let yy = y * y; let zz = z * z;
        let c0 = 1.0925484; let c1 = -1.0925484; let c2 = 0.31539157;
        let c3 = -1.0925484; let c4 = 0.5462742;
        o.v[4] = c0 * x * y; o.g[4] = vec3(c0 * y, c0 * x, 0.0);
        o.v[5] = c1 * y * z; o.g[5] = vec3(0.0, c1 * z, c1 * y);
        o.v[6] = c2 * (2.0 * zz - xx - yy);
        o.g[6] = vec3(-2.0 * c2 * x, -2.0 * c2 * y, 4.0 * c2 * z);
        o.v[7] = c3 * x * z; o.g[7] = vec3(c3 * z, 0.0, c3 * x);
        o.v[8] = c4 * (xx - yy); o.g[8] = vec3(2.0 * c4 * x, -2.0 * c4 * y, 0.0);
        if degree >= 3u {
            let e0 = -0.5900436; let e1 = 2.8906114; let e2 = -0.4570458;
            let e3 = 0.37317633; let e4 = -0.4570458; let e5 = 1.4453057;
            let e6 = -0.5900436;
            o.v[9] = e0 * y * (3.0 * xx - yy);
            o.g[9] = vec3(6.0 * e0 * x * y, e0 * (3.0 * xx - 3.0 * yy), 0.0);
            o.v[10] = e1 * x * y * z;
            o.g[10] = vec3(e1 * y * z, e1 * x * z, e1 * x * y);
            o.v[11] = e2 * y * (4.0 * zz - xx - yy);
            o.g[11] = vec3(-2.0 * e2 * x * y, e2 * (4.0 * zz - xx - 3.0 * yy), 8.0 * e2 * y * z);
            o.v[12] = e3 * z * (2.0 * zz - 3.0 * xx - 3.0 * yy);
            o.g[12] = vec3(-6.0 * e3 * x * z, -6.0 * e3 * y * z, e3 * (6.0 * zz - 3.0 * xx - 3.0 * yy));
            o.v[13] = e4 * x * (4.0 * zz - xx - yy);
            o.g[13] = vec3(e4 * (4.0 * zz - 3.0 * xx - yy), -2.0 * e4 * x * y, 8.0 * e4 * x * z);
            o.v[14] = e5 * z * (xx - yy);
            o.g[14] = vec3(2.0 * e5 * x * z, -2.0 * e5 * y * z, e5 * (xx - yy));
            o.v[15] = e6 * x * (xx - 3.0 * yy);
            o.g[15] = vec3(e6 * (3.0 * xx - 3.0 * yy), -6.0 * e6 * x * y, 0.0);
        }
    }
    return o;
}
