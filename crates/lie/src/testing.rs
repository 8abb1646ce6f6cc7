//! Reusable checks for groups, actions and Jacobians, in the spirit of
//! GTSAM's `EXPECT_CORRECT_LIE_GROUP` and sophus' test templates.
//!
//! Every group in this crate is checked through these functions, and other
//! crates use them for their own variables and factors: each returns
//! `Err(description)` instead of panicking so that property tests can
//! report the failing input. All checks run in f64.

use std::path::PathBuf;

use nalgebra::{SMatrix, SVector};

use crate::matfun::{expm, phi};
use crate::traits::{Action, LieGroup};

/// Central-difference Jacobian of `f` at `x` with step `h`:
/// column `j` is `(f(x + h e_j) - f(x - h e_j)) / 2h`.
pub fn numerical_jacobian<const M: usize, const N: usize>(
    f: impl Fn(&SVector<f64, N>) -> SVector<f64, M>,
    x: &SVector<f64, N>,
    h: f64,
) -> SMatrix<f64, M, N> {
    let mut j = SMatrix::<f64, M, N>::zeros();
    for k in 0..N {
        let mut xp = *x;
        let mut xm = *x;
        xp[k] += h;
        xm[k] -= h;
        j.set_column(k, &((f(&xp) - f(&xm)) / (2.0 * h)));
    }
    j
}

/// `max |a - b| / max(1, max |b|)`: an error that is absolute for small
/// entries and relative for large ones.
pub fn scaled_error<const R: usize, const C: usize>(
    a: &SMatrix<f64, R, C>,
    b: &SMatrix<f64, R, C>,
) -> f64 {
    let scale = b.amax().max(1.0);
    (a - b).amax() / scale
}

/// Fails with a description when `scaled_error(got, want) > tol`.
pub fn expect_close<const R: usize, const C: usize>(
    what: &str,
    got: &SMatrix<f64, R, C>,
    want: &SMatrix<f64, R, C>,
    tol: f64,
) -> Result<(), String> {
    let err = scaled_error(got, want);
    if err <= tol && err.is_finite() {
        Ok(())
    } else {
        Err(format!(
            "{what}: error {err:.3e} > {tol:.1e}\n got  {got:.12}\n want {want:.12}"
        ))
    }
}

/// Step for the finite differences below.
const H: f64 = 1e-6;
/// Tolerance of a central difference with step `H` (truncation ~H^2,
/// rounding ~eps/H).
const FD_TOL: f64 = 2e-6;
/// Tolerance of identities that hold to rounding.
const EXACT_TOL: f64 = 1e-9;

/// Distance between two elements as the norm of their relative log.
fn distance<G: LieGroup<N, Scalar = f64>, const N: usize>(a: &G, b: &G) -> f64 {
    a.local(b).norm()
}

fn expect_same<G: LieGroup<N, Scalar = f64>, const N: usize>(
    what: &str,
    a: &G,
    b: &G,
) -> Result<(), String> {
    let d = distance(a, b);
    if d <= EXACT_TOL {
        Ok(())
    } else {
        Err(format!(
            "{what}: elements differ by {d:.3e}\n {a:?}\n {b:?}"
        ))
    }
}

/// Checks the group axioms, `exp`/`log`, the adjoints and every Jacobian of
/// `G` at the element `g` and the tangent `xi`, against finite differences
/// and the series `Jr = phi(-ad xi)`.
///
/// `xi` must have a rotation angle below pi (then `log(exp(xi)) = xi`).
/// The finite-difference check of the inverse Jacobians is skipped where
/// the logarithm is discontinuous (rotation angle within `1e-5` of pi);
/// there `Jr^-1 Jr = I` is still checked.
pub fn check_group<G: LieGroup<N, Scalar = f64>, const N: usize>(
    g: &G,
    xi: &SVector<f64, N>,
) -> Result<(), String> {
    let id = G::identity();
    let x = G::exp(xi);
    // Axioms.
    expect_same("g * identity", &g.compose(&id), g)?;
    expect_same("identity * g", &id.compose(g), g)?;
    expect_same("g * g^-1", &g.compose(&g.inverse()), &id)?;
    expect_same("g^-1 * g", &g.inverse().compose(g), &id)?;
    expect_same(
        "associativity",
        &g.compose(&x).compose(&g.inverse()),
        &g.compose(&x.compose(&g.inverse())),
    )?;
    if !x.is_finite() || !g.is_finite() {
        return Err(format!("non-finite element: {x:?} {g:?}"));
    }
    // exp / log.
    expect_close("log(exp(xi))", &x.log(), xi, EXACT_TOL)?;
    expect_same("exp(log(g))", &G::exp(&g.log()), g)?;
    expect_same("retract(local)", &g.retract(&g.local(&x)), &x)?;
    expect_same("interpolate(0)", &g.interpolate(&x, 0.0), g)?;
    expect_same("interpolate(1)", &g.interpolate(&x, 1.0), &x)?;
    let mid = g.interpolate(&x, 0.5);
    let (d0, d1) = (distance(g, &mid), distance(&mid, &x));
    if (d0 - d1).abs() > 1e-7 * (1.0 + d0) {
        return Err(format!(
            "interpolate(0.5) is not the midpoint: {d0} vs {d1}"
        ));
    }
    // Adjoint: g exp(d) g^-1 = exp(Ad d), checked by its derivative.
    let ad_fd = numerical_jacobian(
        |d| g.compose(&G::exp(d)).compose(&g.inverse()).log(),
        &SVector::zeros(),
        H,
    );
    expect_close("Ad(g) vs finite differences", &g.adjoint(), &ad_fd, FD_TOL)?;
    let d_small = SVector::<f64, N>::from_fn(|i, _| 0.05 * (1.0 + i as f64).sin());
    expect_same(
        "g exp(d) g^-1 = exp(Ad d)",
        &g.compose(&G::exp(&d_small)).compose(&g.inverse()),
        &G::exp(&(g.adjoint() * d_small)),
    )?;
    expect_close(
        "Ad(g^-1) = Ad(g)^-1",
        &(g.inverse().adjoint() * g.adjoint()),
        &SMatrix::identity(),
        EXACT_TOL,
    )?;
    // ad(a) b = d/dt Ad(exp(t a)) b at t = 0.
    let b = SVector::<f64, N>::from_fn(|i, _| (0.3 + i as f64).cos());
    let ad_b_fd = numerical_jacobian(
        |t: &SVector<f64, 1>| G::exp(&(xi * t[0])).adjoint() * b,
        &SVector::zeros(),
        H,
    );
    expect_close(
        "ad(xi) b",
        &(G::ad(xi) * b),
        &ad_b_fd.column(0).into(),
        FD_TOL,
    )?;
    // Jacobians of exp.
    let jr = G::right_jacobian(xi);
    let jl = G::left_jacobian(xi);
    let jr_fd = numerical_jacobian(|d| x.local(&G::exp(&(xi + d))), &SVector::zeros(), H);
    expect_close("Jr vs finite differences", &jr, &jr_fd, FD_TOL)?;
    let jl_fd = numerical_jacobian(
        |d| G::exp(&(xi + d)).compose(&x.inverse()).log(),
        &SVector::zeros(),
        H,
    );
    expect_close("Jl vs finite differences", &jl, &jl_fd, FD_TOL)?;
    expect_close("Jr vs phi(-ad xi)", &jr, &phi(&(-G::ad(xi))), 1e-8)?;
    expect_close("Jl = Ad(exp xi) Jr", &jl, &(x.adjoint() * jr), 1e-8)?;
    let jri = G::right_jacobian_inverse(xi);
    let jli = G::left_jacobian_inverse(xi);
    expect_close("Jr^-1 Jr", &(jri * jr), &SMatrix::identity(), 1e-8)?;
    expect_close("Jl^-1 Jl", &(jli * jl), &SMatrix::identity(), 1e-8)?;
    // d log(exp(xi) exp(d)) / dd = Jr^-1 where log is continuous.
    let cut = (0..2 * N).any(|k| {
        let mut e = SVector::<f64, N>::zeros();
        e[k / 2] = if k % 2 == 0 { 1e-5 } else { -1e-5 };
        (x.compose(&G::exp(&e)).log() - xi).norm() > 1e-3
    });
    if !cut {
        let jri_fd = numerical_jacobian(|d| x.compose(&G::exp(d)).log(), &SVector::zeros(), H);
        expect_close("Jr^-1 vs finite differences", &jri, &jri_fd, 10.0 * FD_TOL)?;
    }
    Ok(())
}

/// Checks `hat`, `vee` and `exp(xi) = expm(hat(xi))` for a group whose
/// matrix form is `M x M`.
pub fn check_matrix_form<G, const N: usize, const M: usize>(
    xi: &SVector<f64, N>,
) -> Result<(), String>
where
    G: LieGroup<N, Scalar = f64, Matrix = SMatrix<f64, M, M>>,
{
    expect_close("vee(hat(xi))", &G::vee(&G::hat(xi)), xi, EXACT_TOL)?;
    expect_close(
        "exp(xi) vs expm(hat(xi))",
        &G::exp(xi).to_matrix(),
        &expm(&G::hat(xi)),
        1e-10,
    )?;
    // [hat a, hat b] = hat(ad(a) b).
    let b = SVector::<f64, N>::from_fn(|i, _| 0.7 - 0.2 * i as f64);
    let (ha, hb) = (G::hat(xi), G::hat(&b));
    expect_close(
        "Lie bracket vs ad",
        &(ha * hb - hb * ha),
        &G::hat(&(G::ad(xi) * b)),
        EXACT_TOL,
    )
}

/// Checks an action and its three Jacobians at `g`, `p`.
pub fn check_action<G, const N: usize, const P: usize>(
    g: &G,
    p: &SVector<f64, P>,
) -> Result<(), String>
where
    G: Action<N, P, Scalar = f64>,
{
    let back = g.inverse().act(&g.act(p));
    expect_close("g^-1 (g p)", &back, p, EXACT_TOL)?;
    let h = G::exp(&SVector::from_fn(|i, _| 0.1 + 0.05 * i as f64));
    expect_close(
        "(g h) p = g (h p)",
        &g.compose(&h).act(p),
        &g.act(&h.act(p)),
        EXACT_TOL,
    )?;
    let jp = numerical_jacobian(|q| g.act(q), p, H);
    expect_close("d act / d point", &g.act_jacobian_point(p), &jp, FD_TOL)?;
    let jr = numerical_jacobian(|d| g.compose(&G::exp(d)).act(p), &SVector::zeros(), H);
    expect_close(
        "d act / d right perturbation",
        &g.act_jacobian_right(p),
        &jr,
        FD_TOL,
    )?;
    let jl = numerical_jacobian(|d| G::exp(d).compose(g).act(p), &SVector::zeros(), H);
    expect_close(
        "d act / d left perturbation",
        &g.act_jacobian_left(p),
        &jl,
        FD_TOL,
    )
}

/// Whether tests that need an external tool (Python `gtsam`, a Vulkan
/// adapter) must fail instead of skipping: true when `CI=true`.
pub fn external_required() -> bool {
    std::env::var("CI").is_ok_and(|v| v.eq_ignore_ascii_case("true") || v == "1")
}

/// Whether the program `program` runs (`program -version` succeeds); when
/// it does not, a "skipped" line naming it.
///
/// # Panics
/// When it does not run under `CI=true` ([`external_required`]):
/// scripts/setup_env.sh installs the tools the tests need.
pub fn tool_or_skip(program: &str) -> bool {
    let ok = std::process::Command::new(program)
        .arg("-version")
        .output()
        .is_ok_and(|o| o.status.success());
    assert!(
        ok || !external_required(),
        "CI=true but {program} is not installed (scripts/setup_env.sh installs it)"
    );
    if !ok {
        eprintln!("skipped: {program} is not installed");
    }
    ok
}

/// The Python of the cross-check tests, `$GSGTRACK_PYTHON` (scripts/test.sh
/// sets it); `None` with a "skipped" line naming `needs` when unset.
///
/// # Panics
/// When unset under `CI=true` ([`external_required`]): a cross-check that
/// must run in CI may not skip silently.
pub fn python_or_skip(needs: &str) -> Option<std::ffi::OsString> {
    let p = std::env::var_os("GSGTRACK_PYTHON");
    if p.is_none() {
        assert!(
            !external_required(),
            "CI=true but GSGTRACK_PYTHON is not set: the tests needing {needs} must run in CI"
        );
        eprintln!("skipped: set GSGTRACK_PYTHON to a Python with {needs} (scripts/test.sh does)");
    }
    p
}

/// The `*.json` files in `$GSGTRACK_ORACLE_DIR/<kind>/`, sorted; empty when
/// the variable is unset. A variable naming a missing folder is an error,
/// so a typo cannot silently skip the extra cases.
pub fn extra_oracle_files(kind: &str) -> Result<Vec<PathBuf>, String> {
    let Some(dir) = std::env::var_os("GSGTRACK_ORACLE_DIR") else {
        return Ok(Vec::new());
    };
    let dir = PathBuf::from(dir).join(kind);
    let entries = std::fs::read_dir(&dir).map_err(|e| {
        format!(
            "GSGTRACK_ORACLE_DIR is set but {} cannot be read: {e}",
            dir.display()
        )
    })?;
    let mut files: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "json"))
        .collect();
    files.sort();
    Ok(files)
}

/// `seed` with byte-level edits applied in order, for robustness tests of
/// parsers (the same edits libFuzzer's mutators make): each `(position,
/// kind, byte)` overwrites (`kind % 4 == 0`), inserts (1) or deletes (2) the
/// byte at `position % len`, or truncates there (3). Property tests feed
/// the result to a parser, which must return `Ok` or an error, never panic.
pub fn mutate(seed: &[u8], edits: &[(usize, u8, u8)]) -> Vec<u8> {
    let mut v = seed.to_vec();
    for &(pos, kind, byte) in edits {
        if v.is_empty() {
            v.push(byte);
            continue;
        }
        let at = pos % v.len();
        match kind % 4 {
            0 => v[at] = byte,
            1 => v.insert(at, byte),
            2 => {
                v.remove(at);
            }
            _ => v.truncate(at),
        }
    }
    v
}

/// The files of the fuzzing seed corpus `fuzz/seeds/<target>/` (valid
/// inputs of each parser, shared by the property tests and
/// `scripts/fuzz.sh`), sorted; an error if the folder is missing or empty.
pub fn fuzz_seeds(target: &str) -> Result<Vec<(String, Vec<u8>)>, String> {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../fuzz/seeds")
        .join(target);
    let rd = std::fs::read_dir(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let mut out = Vec::new();
    for e in rd {
        let p = e.map_err(|e| e.to_string())?.path();
        let bytes = std::fs::read(&p).map_err(|e| format!("{}: {e}", p.display()))?;
        out.push((
            p.file_name()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default(),
            bytes,
        ));
    }
    out.sort();
    if out.is_empty() {
        return Err(format!("{}: no seed files", dir.display()));
    }
    Ok(out)
}
