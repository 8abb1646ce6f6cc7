//! `gsgtrack.run`, `solve_g2o`, `evaluate` and the configuration helpers.

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, PoisonError};

use gsgtrack_eval::io::Sequence;
use gsgtrack_eval::report::{
    EvalOptions, GroundTruthModel, Prediction, evaluate as eval_run, summary_json, write_report,
};
use gsgtrack_graph::g2o::G2oReadOptions;
use gsgtrack_graph::g2o_solve::{G2oInit, G2oOptimizer, G2oSolveOptions, solve_g2o_file};
use gsgtrack_pipeline::{Interrupt, PipelineError, PriorChoice, RunOptions, track_sequence};
use gsgtrack_track::TrackerConfig;
use pyo3::exceptions::{PyKeyboardInterrupt, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};

use crate::errors::{eval_err, other_err, pipeline_err, track_err};

/// A Python value as a TOML value (bool, int, float, str, lists of them).
fn toml_value(key: &str, v: &Bound<'_, PyAny>) -> PyResult<toml::Value> {
    if v.is_instance_of::<PyBool>() {
        return Ok(toml::Value::Boolean(v.extract()?));
    }
    if v.is_instance_of::<PyInt>() {
        return Ok(toml::Value::Integer(v.extract()?));
    }
    if v.is_instance_of::<PyFloat>() {
        return Ok(toml::Value::Float(v.extract()?));
    }
    if v.is_instance_of::<PyString>() {
        return Ok(toml::Value::String(v.extract()?));
    }
    if v.is_instance_of::<PyList>() || v.is_instance_of::<PyTuple>() {
        let items: Vec<Bound<'_, PyAny>> = v.extract()?;
        return items
            .iter()
            .map(|x| toml_value(key, x))
            .collect::<PyResult<Vec<_>>>()
            .map(toml::Value::Array);
    }
    Err(PyValueError::new_err(format!(
        "overrides['{key}']: expected a bool, int, float, str or a list of them, got {}",
        crate::arrays::describe(v)
    )))
}

/// `overrides` as `--set` strings, in the dict's order.
fn override_strings(overrides: Option<&Bound<'_, PyDict>>) -> PyResult<Vec<String>> {
    let Some(d) = overrides else {
        return Ok(Vec::new());
    };
    d.iter()
        .map(|(k, v)| {
            let key: String = k
                .extract()
                .map_err(|_| PyValueError::new_err("overrides: keys must be strings"))?;
            Ok(format!("{key}={}", toml_value(&key, &v)?))
        })
        .collect()
}

/// The configuration from a TOML file (or the defaults) with dotted-key
/// overrides, validated.
pub fn load_config(
    path: Option<&Path>,
    overrides: Option<&Bound<'_, PyDict>>,
) -> PyResult<TrackerConfig> {
    let cfg = match path {
        Some(p) => TrackerConfig::load(p).map_err(track_err)?,
        None => TrackerConfig::default(),
    };
    cfg.with_overrides(&override_strings(overrides)?)
        .map_err(track_err)
}

/// The configuration as TOML text: the defaults, or `config` (a TOML path),
/// with `overrides` (dotted keys, as `--set`) applied and checked.
#[pyfunction]
#[pyo3(signature = (config=None, overrides=None))]
pub fn resolve_config(
    config: Option<PathBuf>,
    overrides: Option<&Bound<'_, PyDict>>,
) -> PyResult<String> {
    let cfg = load_config(config.as_deref(), overrides)?;
    toml::to_string(&cfg).map_err(other_err)
}

/// A value as Python objects, through its JSON form (`json.loads`, so
/// exactly what the CLI prints with `--json`).
pub fn json_to_py<'py>(py: Python<'py>, v: &impl serde::Serialize) -> PyResult<Bound<'py, PyAny>> {
    let text = serde_json::to_string(v).map_err(other_err)?;
    py.import("json")?.call_method1("loads", (text,))
}

/// Tracks the sequence folder `seq_dir` into `out_dir`, as `gsgtrack run
/// --seq SEQ --out OUT` (dataset layouts are converted first), and returns
/// the summary: `frames`, `fps`, `keyframes`, `propagated_mask_iou`,
/// `pruner_scores`, `out_dir`, `run_json`. `prior` is `"simulated"`,
/// `"file:DIR"` or `"worker:COMMAND"`; `frames` stops after that many
/// (keeping a checkpoint), `resume` goes on from one. Ctrl-C stops it
/// between frames with a checkpoint kept (`resume=True` goes on) and raises
/// `KeyboardInterrupt`. The GIL is released while it runs.
#[pyfunction]
#[pyo3(signature = (seq_dir, out_dir, config=None, overrides=None, prior="simulated", frames=None, resume=false, progress=false))]
#[allow(clippy::too_many_arguments)]
pub fn run<'py>(
    py: Python<'py>,
    seq_dir: PathBuf,
    out_dir: PathBuf,
    config: Option<PathBuf>,
    overrides: Option<&Bound<'py, PyDict>>,
    prior: &str,
    frames: Option<usize>,
    resume: bool,
    progress: bool,
) -> PyResult<Bound<'py, PyAny>> {
    let cfg = load_config(config.as_deref(), overrides)?;
    let prior: PriorChoice = prior.parse().map_err(pipeline_err)?;
    let pending: Arc<Mutex<Option<PyErr>>> = Arc::default();
    let slot = pending.clone();
    let interrupt = Interrupt::new(move || {
        Python::attach(|py| match py.check_signals() {
            Ok(()) => false,
            Err(e) => {
                *slot.lock().unwrap_or_else(PoisonError::into_inner) = Some(e);
                true
            }
        })
    });
    let opts = RunOptions {
        prior,
        resume,
        limit: frames,
        progress,
        interrupt: Some(interrupt),
        ..RunOptions::default()
    };
    let r = py.detach(|| {
        let seq = gsgtrack_pipeline::video::input_sequence(Some(&seq_dir), None, &out_dir, frames)?;
        track_sequence(&cfg, &seq, &out_dir, &opts)
    });
    let s = match r {
        Ok(s) => s,
        Err(e @ PipelineError::Interrupted { .. }) => {
            let signal = pending
                .lock()
                .unwrap_or_else(PoisonError::into_inner)
                .take();
            return Err(match signal {
                Some(sig) if sig.is_instance_of::<PyKeyboardInterrupt>(py) => {
                    PyKeyboardInterrupt::new_err(e.to_string())
                }
                Some(sig) => sig,
                None => pipeline_err(e),
            });
        }
        Err(e) => return Err(pipeline_err(e)),
    };
    let v = serde_json::json!({
        "frames": s.frames,
        "fps": s.fps,
        "keyframes": s.keyframes,
        "propagated_mask_iou": s.propagated_mask_iou,
        "pruner_scores": s.pruner_scores,
        "out_dir": out_dir.display().to_string(),
        "run_json": out_dir.join(gsgtrack_pipeline::outputs::RUN_JSON).display().to_string(),
    });
    json_to_py(py, &v)
}

/// Optimises a g2o pose graph as `gsgtrack solve-g2o --json` does and
/// returns its summary (`initial_error`, `final_error`, `iterations`,
/// `solve_seconds`, ...; errors are GTSAM's `graph.error`). `optimizer` is
/// `"lm"` or `"gn"`, `init` `"file"` or `"chordal"`; `gtsam_prior` adds the
/// prior GTSAM's g2o examples use; `out` writes the optimised graph. The
/// GIL is released while it runs.
#[pyfunction]
#[allow(clippy::too_many_arguments)]
#[pyo3(signature = (path, optimizer="lm", init="file", max_iterations=100, gtsam_prior=true, out=None, nearest_pd_information=false))]
pub fn solve_g2o<'py>(
    py: Python<'py>,
    path: PathBuf,
    optimizer: &str,
    init: &str,
    max_iterations: usize,
    gtsam_prior: bool,
    out: Option<PathBuf>,
    nearest_pd_information: bool,
) -> PyResult<Bound<'py, PyAny>> {
    let optimizer = match optimizer {
        "lm" => G2oOptimizer::Lm,
        "gn" => G2oOptimizer::Gn,
        o => {
            return Err(PyValueError::new_err(format!(
                "optimizer must be 'lm' or 'gn', got '{o}'"
            )));
        }
    };
    let init = match init {
        "file" => G2oInit::File,
        "chordal" => G2oInit::Chordal,
        i => {
            return Err(PyValueError::new_err(format!(
                "init must be 'file' or 'chordal', got '{i}'"
            )));
        }
    };
    let opts = G2oSolveOptions {
        optimizer,
        init,
        max_iterations,
        gtsam_prior,
        threads: rayon_threads(),
        out,
        read: G2oReadOptions {
            nearest_positive_definite: nearest_pd_information,
        },
    };
    if !path.is_file() {
        return Err(pyo3::exceptions::PyFileNotFoundError::new_err(format!(
            "{}: no such file",
            path.display()
        )));
    }
    let s = py
        .detach(|| solve_g2o_file(&path, &opts))
        .map_err(|e| PyValueError::new_err(e.to_string()))?;
    json_to_py(py, &s)
}

/// The worker threads the solver's linearisation and factorisation use
/// (rayon's global pool, as the CLI's).
fn rayon_threads() -> usize {
    rayon::current_num_threads()
}

/// Evaluates the poses (and model) in `pred_dir` against the sequence
/// `gt_dir`, as `gsgtrack eval --json`, and returns the same summary dict
/// (`adds_auc_10cm`, `mean_rotation_error_deg`, `psnr`, ...). `model` is
/// the object's mesh (.gltf, .glb, .obj, .ply; None: the sequence's own);
/// `out` writes the HTML report there too. The GIL is released while it
/// runs.
#[pyfunction]
#[pyo3(signature = (pred_dir, gt_dir, model=None, model_scale=1.0, out=None, align=true, auc_max=0.3, masked=true))]
#[allow(clippy::too_many_arguments)]
pub fn evaluate<'py>(
    py: Python<'py>,
    pred_dir: PathBuf,
    gt_dir: PathBuf,
    model: Option<PathBuf>,
    model_scale: f32,
    out: Option<PathBuf>,
    align: bool,
    auc_max: f64,
    masked: bool,
) -> PyResult<Bound<'py, PyAny>> {
    if !(auc_max > 0.0) || !(model_scale > 0.0) {
        return Err(PyValueError::new_err(
            "auc_max and model_scale must be positive",
        ));
    }
    let summary = py.detach(|| -> Result<serde_json::Value, gsgtrack_eval::EvalError> {
        let gt = Sequence::open(&gt_dir)?;
        let m = match &model {
            Some(m) => GroundTruthModel::from_mesh_file(m, model_scale, 50_000)?,
            None => GroundTruthModel::for_sequence(&gt_dir, None, 50_000)?,
        };
        let pred = Prediction::open(&pred_dir, &gt.frames)?;
        let opts = EvalOptions {
            align_first_frame: align,
            auc_max_m: auc_max,
            masked_image_metrics: masked,
            ..EvalOptions::default()
        };
        let e = eval_run(&gt, &pred, &m, &opts)?;
        if let Some(out) = &out {
            let title = gt_dir
                .file_name()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_else(|| gt_dir.display().to_string());
            write_report(out, &title, &e)?;
        }
        Ok(summary_json(&e))
    });
    let summary = summary.map_err(eval_err)?;
    json_to_py(py, &summary)
}
