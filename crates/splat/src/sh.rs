//! Real spherical harmonics up to degree 3 (the 3DGS basis and constants),
//! with their gradients, for view-dependent colour.

/// `Y_0^0`.
pub const C0: f32 = 0.282_094_8;
const C1: f32 = 0.488_602_52;
const C2: [f32; 5] = [
    1.092_548_4,
    -1.092_548_4,
    0.315_391_57,
    -1.092_548_4,
    0.546_274_2,
];
const C3: [f32; 7] = [
    -0.590_043_6,
    2.890_611_4,
    -0.457_045_8,
    0.373_176_33,
    -0.457_045_8,
    1.445_305_7,
    -0.590_043_6,
];

/// Values `Y_k(d)` for `k = 1..16` (index 0 unused: the degree-0 term is
/// the stored RGB colour) and their gradients with respect to the unit
/// direction `d = (x, y, z)`, for bands up to `degree`.
pub fn basis(degree: usize, d: [f32; 3]) -> ([f32; 16], [[f32; 3]; 16]) {
    let mut v = [0.0; 16];
    let mut g = [[0.0; 3]; 16];
    eval(degree, d, &mut v, Some(&mut g));
    (v, g)
}

/// The values of [`basis`] alone (what a forward render needs).
pub fn values(degree: usize, d: [f32; 3]) -> [f32; 16] {
    let mut v = [0.0; 16];
    eval(degree, d, &mut v, None);
    v
}

/// Writes the basis values into `v` and, when asked for, their gradients
/// into `g`.
#[inline(always)]
fn eval(degree: usize, d: [f32; 3], v: &mut [f32; 16], mut g: Option<&mut [[f32; 3]; 16]>) {
    let [x, y, z] = d;
    // `set!(k, value, gradient)`: the gradient is only computed when wanted.
    macro_rules! set {
        ($k:expr, $value:expr, $grad:expr) => {{
            v[$k] = $value;
            if let Some(g) = g.as_deref_mut() {
                g[$k] = $grad;
            }
        }};
    }
    if degree >= 1 {
        set!(1, -C1 * y, [0.0, -C1, 0.0]);
        set!(2, C1 * z, [0.0, 0.0, C1]);
        set!(3, -C1 * x, [-C1, 0.0, 0.0]);
    }
    if degree >= 2 {
        let (xx, yy, zz) = (x * x, y * y, z * z);
        set!(4, C2[0] * x * y, [C2[0] * y, C2[0] * x, 0.0]);
        set!(5, C2[1] * y * z, [0.0, C2[1] * z, C2[1] * y]);
        set!(6, C2[2] * (2.0 * zz - xx - yy), {
            [-2.0 * C2[2] * x, -2.0 * C2[2] * y, 4.0 * C2[2] * z]
        });
        set!(7, C2[3] * x * z, [C2[3] * z, 0.0, C2[3] * x]);
        set!(
            8,
            C2[4] * (xx - yy),
            [2.0 * C2[4] * x, -2.0 * C2[4] * y, 0.0]
        );
        if degree >= 3 {
            set!(9, C3[0] * y * (3.0 * xx - yy), {
                [6.0 * C3[0] * x * y, C3[0] * (3.0 * xx - 3.0 * yy), 0.0]
            });
            set!(10, C3[1] * x * y * z, {
                [C3[1] * y * z, C3[1] * x * z, C3[1] * x * y]
            });
            set!(11, C3[2] * y * (4.0 * zz - xx - yy), {
                [
                    -2.0 * C3[2] * x * y,
                    C3[2] * (4.0 * zz - xx - 3.0 * yy),
                    8.0 * C3[2] * y * z,
                ]
            });
            set!(12, C3[3] * z * (2.0 * zz - 3.0 * xx - 3.0 * yy), {
                [
                    -6.0 * C3[3] * x * z,
                    -6.0 * C3[3] * y * z,
                    C3[3] * (6.0 * zz - 3.0 * xx - 3.0 * yy),
                ]
            });
            set!(13, C3[4] * x * (4.0 * zz - xx - yy), {
                [
                    C3[4] * (4.0 * zz - 3.0 * xx - yy),
                    -2.0 * C3[4] * x * y,
                    8.0 * C3[4] * x * z,
                ]
            });
            set!(14, C3[5] * z * (xx - yy), {
                [2.0 * C3[5] * x * z, -2.0 * C3[5] * y * z, C3[5] * (xx - yy)]
            });
            set!(15, C3[6] * x * (xx - 3.0 * yy), {
                [C3[6] * (3.0 * xx - 3.0 * yy), -6.0 * C3[6] * x * y, 0.0]
            });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gradients_match_finite_differences() {
        let d = [0.3f32, -0.5, 0.81];
        let (v, g) = basis(3, d);
        assert_eq!(values(3, d), v, "values() and basis() disagree");
        for k in 1..16 {
            for a in 0..3 {
                let h = 1e-3f32;
                let mut p = d;
                let mut m = d;
                p[a] += h;
                m[a] -= h;
                let fd = (basis(3, p).0[k] - basis(3, m).0[k]) / (2.0 * h);
                assert!(
                    (fd - g[k][a]).abs() < 1e-3,
                    "k {k} axis {a}: {fd} vs {}",
                    g[k][a]
                );
            }
        }
        // Orthonormality spot check: integral of Y_k^2 over the sphere is 1
        // (Monte Carlo on a Fibonacci sphere).
        let n = 20000;
        let mut acc = [0.0f64; 16];
        for i in 0..n {
            let zc = 1.0 - 2.0 * (i as f64 + 0.5) / n as f64;
            let r = (1.0 - zc * zc).sqrt();
            let phi = i as f64 * 2.399_963_229_728_653;
            let dir = [(r * phi.cos()) as f32, (r * phi.sin()) as f32, zc as f32];
            let (v, _) = basis(3, dir);
            for k in 1..16 {
                acc[k] += (v[k] as f64).powi(2) * 4.0 * std::f64::consts::PI / n as f64;
            }
        }
        for (k, a) in acc.iter().enumerate().skip(1) {
            assert!((a - 1.0).abs() < 2e-3, "band {k}: {a}");
        }
    }
}
