//! Small text formats: `cam_K.txt`, 4x4 pose files, TUM trajectories and
//! BOP result CSV. Every reader names the file and line of a bad value.

use std::fmt::Write as _;
use std::path::Path;

use gsgtrack_lie::{SE3, SO3};
use gsgtrack_splat::Intrinsics;
use nalgebra::{Matrix3, Matrix4, Vector3};

use crate::EvalError;

fn read(path: &Path) -> Result<String, EvalError> {
    std::fs::read_to_string(path).map_err(|e| EvalError::io(path, e))
}

/// Writes `text` to `path` atomically (temporary file, then rename).
pub fn write_atomic(path: &Path, text: &str) -> Result<(), EvalError> {
    write_atomic_bytes(path, text.as_bytes())
}

/// [`write_atomic`] for bytes (`gsgtrack_geom::io::write_atomic` with the
/// path in the error).
pub fn write_atomic_bytes(path: &Path, bytes: &[u8]) -> Result<(), EvalError> {
    gsgtrack_geom::io::write_atomic(path, bytes).map_err(|e| EvalError::io(path, e))
}

fn parse_err(path: &Path, line: usize, message: impl Into<String>) -> EvalError {
    EvalError::Parse {
        path: path.display().to_string(),
        line,
        message: message.into(),
    }
}

/// The numbers of each non-empty, non-comment line, with line numbers.
fn number_lines(path: &Path, text: &str) -> Result<Vec<(usize, Vec<f64>)>, EvalError> {
    let mut out = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let line = raw.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let vals = line
            .split(|c: char| c.is_whitespace() || c == ',')
            .filter(|s| !s.is_empty())
            .map(|s| {
                s.parse::<f64>()
                    .ok()
                    .filter(|v| v.is_finite())
                    .ok_or_else(|| parse_err(path, i + 1, format!("'{s}' is not a finite number")))
            })
            .collect::<Result<Vec<f64>, _>>()?;
        out.push((i + 1, vals));
    }
    Ok(out)
}

/// A `rows x 4`/`3` matrix file's text (all numbers, row by row).
fn matrix_rows(path: &Path, text: &str, rows: usize, cols: usize) -> Result<Vec<f64>, EvalError> {
    let lines = number_lines(path, text)?;
    let flat: Vec<f64> = lines.iter().flat_map(|(_, v)| v.iter().copied()).collect();
    if flat.len() != rows * cols {
        let line = lines.last().map_or(1, |l| l.0);
        return Err(parse_err(
            path,
            line,
            format!(
                "expected a {rows}x{cols} matrix ({} numbers), found {}",
                rows * cols,
                flat.len()
            ),
        ));
    }
    Ok(flat)
}

/// Reads `cam_K.txt` (3x3, OpenCV convention: the centre of pixel 0 at 0)
/// and returns continuous-coordinate intrinsics (`c += 0.5`). Skew, a
/// non-positive focal length or a last row other than `0 0 1` is an error.
pub fn read_cam_k(path: &Path) -> Result<Intrinsics, EvalError> {
    parse_cam_k(&read(path)?, path)
}

/// [`read_cam_k`] on the file's text (`path` names it in errors).
pub fn parse_cam_k(text: &str, path: &Path) -> Result<Intrinsics, EvalError> {
    let k = matrix_rows(path, text, 3, 3)?;
    let line_of = |row: usize| row + 1;
    if !(k[0] > 0.0 && k[4] > 0.0) {
        return Err(parse_err(
            path,
            line_of(if k[0] > 0.0 { 1 } else { 0 }),
            format!(
                "focal lengths must be positive, got fx = {}, fy = {}",
                k[0], k[4]
            ),
        ));
    }
    if k[1] != 0.0 || k[3] != 0.0 {
        return Err(parse_err(
            path,
            1,
            "skewed intrinsics (K[0][1] or K[1][0] non-zero) are not supported",
        ));
    }
    if (k[6], k[7], k[8]) != (0.0, 0.0, 1.0) {
        return Err(parse_err(
            path,
            3,
            format!("last row must be 0 0 1, got {} {} {}", k[6], k[7], k[8]),
        ));
    }
    Ok(Intrinsics::from_opencv(
        k[0] as f32,
        k[4] as f32,
        k[2] as f32,
        k[5] as f32,
    ))
}

/// Writes intrinsics as `cam_K.txt` (OpenCV convention: `c - 0.5`).
pub fn write_cam_k(path: &Path, k: &Intrinsics) -> Result<(), EvalError> {
    let text = format!(
        "{} 0 {}\n0 {} {}\n0 0 1\n",
        k.fx,
        f64::from(k.cx) - 0.5,
        k.fy,
        f64::from(k.cy) - 0.5
    );
    write_atomic(path, &text)
}

/// Reads a 4x4 rigid transformation (e.g. `cam_from_obj`); NaN or a
/// non-rigid matrix is an error naming the file.
pub fn read_pose(path: &Path) -> Result<SE3<f64>, EvalError> {
    parse_pose(&read(path)?, path)
}

/// [`read_pose`] on the file's text (`path` names it in errors).
pub fn parse_pose(text: &str, path: &Path) -> Result<SE3<f64>, EvalError> {
    let v = matrix_rows(path, text, 4, 4)?;
    SE3::from_matrix4(&Matrix4::from_row_slice(&v)).map_err(|e| parse_err(path, 1, e.to_string()))
}

/// Writes a 4x4 transformation, one row per line, full precision.
pub fn write_pose(path: &Path, t: &SE3<f64>) -> Result<(), EvalError> {
    write_atomic(path, &pose_text(t))
}

/// A 4x4 matrix as four lines of numbers.
pub fn pose_text(t: &SE3<f64>) -> String {
    let m = t.to_matrix4();
    let mut s = String::new();
    for r in 0..4 {
        let _ = writeln!(s, "{} {} {} {}", m[(r, 0)], m[(r, 1)], m[(r, 2)], m[(r, 3)]);
    }
    s
}

/// Reads a TUM trajectory: `timestamp tx ty tz qx qy qz qw` per line.
pub fn read_tum(path: &Path) -> Result<Vec<(f64, SE3<f64>)>, EvalError> {
    parse_tum(&read(path)?, path)
}

/// [`read_tum`] on the file's text (`path` names it in errors).
pub fn parse_tum(text: &str, path: &Path) -> Result<Vec<(f64, SE3<f64>)>, EvalError> {
    number_lines(path, text)?
        .into_iter()
        .map(|(line, v)| {
            if v.len() != 8 {
                return Err(parse_err(
                    path,
                    line,
                    format!(
                        "expected 8 numbers (timestamp tx ty tz qx qy qz qw), found {}",
                        v.len()
                    ),
                ));
            }
            let r = SO3::from_quat_xyzw([v[4], v[5], v[6], v[7]])
                .map_err(|e| parse_err(path, line, e.to_string()))?;
            Ok((v[0], SE3::from_parts(r, Vector3::new(v[1], v[2], v[3]))))
        })
        .collect()
}

/// Writes a TUM trajectory.
pub fn write_tum(path: &Path, poses: &[(f64, SE3<f64>)]) -> Result<(), EvalError> {
    let mut s = String::from("# timestamp tx ty tz qx qy qz qw\n");
    for (ts, p) in poses {
        let t = p.translation();
        let [x, y, z, w] = p.rotation().to_quat_xyzw();
        let _ = writeln!(s, "{ts} {} {} {} {x} {y} {z} {w}", t.x, t.y, t.z);
    }
    write_atomic(path, &s)
}

/// One row of a BOP result CSV.
#[derive(Clone, Debug, PartialEq)]
pub struct BopResult {
    /// Scene id.
    pub scene_id: u32,
    /// Image id.
    pub im_id: u32,
    /// Object id.
    pub obj_id: u32,
    /// Confidence.
    pub score: f64,
    /// `cam_from_obj` (BOP writes R row-major and t in millimetres).
    pub cam_from_obj: SE3<f64>,
    /// Seconds spent on the image (-1 if unknown).
    pub time: f64,
}

/// Writes `scene_id,im_id,obj_id,score,R,t,time` (BOP 2019+).
pub fn write_bop_csv(path: &Path, rows: &[BopResult]) -> Result<(), EvalError> {
    let mut s = String::from("scene_id,im_id,obj_id,score,R,t,time\n");
    for r in rows {
        let m = r.cam_from_obj.to_matrix4();
        let rot: Vec<String> = (0..3)
            .flat_map(|i| (0..3).map(move |j| (i, j)))
            .map(|(i, j)| m[(i, j)].to_string())
            .collect();
        let t: Vec<String> = (0..3).map(|i| (m[(i, 3)] * 1000.0).to_string()).collect();
        let _ = writeln!(
            s,
            "{},{},{},{},{},{},{}",
            r.scene_id,
            r.im_id,
            r.obj_id,
            r.score,
            rot.join(" "),
            t.join(" "),
            r.time
        );
    }
    write_atomic(path, &s)
}

/// Reads a BOP result CSV (header line optional).
pub fn read_bop_csv(path: &Path) -> Result<Vec<BopResult>, EvalError> {
    parse_bop_csv(&read(path)?, path)
}

/// [`read_bop_csv`] on the file's text (`path` names it in errors).
pub fn parse_bop_csv(text: &str, path: &Path) -> Result<Vec<BopResult>, EvalError> {
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let ln = i + 1;
        let line = line.trim();
        if line.is_empty() || line.starts_with("scene_id") {
            continue;
        }
        let f: Vec<&str> = line.split(',').collect();
        if f.len() != 7 {
            return Err(parse_err(
                path,
                ln,
                format!("expected 7 comma-separated fields, found {}", f.len()),
            ));
        }
        let int = |s: &str, name: &str| {
            s.trim()
                .parse::<u32>()
                .map_err(|_| parse_err(path, ln, format!("{name} '{s}' is not an integer")))
        };
        let num = |s: &str, name: &str| {
            s.trim()
                .parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| parse_err(path, ln, format!("{name} '{s}' is not a number")))
        };
        let list = |s: &str, n: usize, name: &str| -> Result<Vec<f64>, EvalError> {
            let v: Vec<f64> = s
                .split_whitespace()
                .map(|x| num(x, name))
                .collect::<Result<_, _>>()?;
            if v.len() == n {
                Ok(v)
            } else {
                Err(parse_err(
                    path,
                    ln,
                    format!("{name} has {} numbers, expected {n}", v.len()),
                ))
            }
        };
        let r = list(f[4], 9, "R")?;
        let t = list(f[5], 3, "t")?;
        let rot = SO3::from_matrix(&Matrix3::from_row_slice(&r))
            .map_err(|e| parse_err(path, ln, e.to_string()))?;
        out.push(BopResult {
            scene_id: int(f[0], "scene_id")?,
            im_id: int(f[1], "im_id")?,
            obj_id: int(f[2], "obj_id")?,
            score: num(f[3], "score")?,
            cam_from_obj: SE3::from_parts(rot, Vector3::new(t[0], t[1], t[2]) / 1000.0),
            time: num(f[6], "time")?,
        });
    }
    Ok(out)
}
