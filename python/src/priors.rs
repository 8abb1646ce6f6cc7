//! Pair priors from Python: the built-in ones as callables, and any Python
//! callable as a `PairPrior`.

use std::path::PathBuf;
use std::sync::{Arc, Mutex, PoisonError};

use gsgtrack_eval::io::Sequence;
use gsgtrack_pipeline::PriorChoice;
use gsgtrack_structure::Pinhole;
use gsgtrack_track::crop::Crop;
use gsgtrack_track::frame::View;
use gsgtrack_track::prior::{CheckedPrediction, PairPrediction, PairPrior};
use gsgtrack_track::{TrackError, TrackerConfig};
use pyo3::exceptions::{PyKeyboardInterrupt, PySystemExit, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};

use crate::arrays::{
    float_image, image2_out, image3_out, mask_image, matrix_out, matrix3, points_image, rgb_image,
};
use crate::errors::{PriorError, pipeline_err, track_err};

/// Where a Python prior's exception waits while the tracker unwinds, so
/// that the `PriorError` raised at the end carries it as its `__cause__`.
pub type ErrorSlot = Arc<Mutex<Option<PyErr>>>;

/// `(fx, fy, cx, cy)` of a 3 x 3 `K` in OpenCV's convention (pixel centres
/// at integers), checked: zero skew, last row `0 0 1`, positive focal
/// lengths, finite.
fn opencv_k(k: &Bound<'_, PyAny>, name: &str) -> PyResult<[f64; 4]> {
    let m = matrix3(k, name)?;
    let rows: Vec<String> = m
        .row_iter()
        .map(|r| format!("[{}, {}, {}]", r[0], r[1], r[2]))
        .collect();
    let bad =
        |why: &str| PyValueError::new_err(format!("{name}: {why}, got [{}]", rows.join(", ")));
    if m[(0, 1)] != 0.0 || m[(1, 0)] != 0.0 {
        return Err(bad("K must have zero skew ([0, 1] and [1, 0] = 0)"));
    }
    if m[(2, 0)] != 0.0 || m[(2, 1)] != 0.0 || m[(2, 2)] != 1.0 {
        return Err(bad("K's last row must be [0, 0, 1]"));
    }
    if !(m[(0, 0)] > 0.0 && m[(1, 1)] > 0.0) {
        return Err(bad(
            "the focal lengths K[0, 0] and K[1, 1] must be positive",
        ));
    }
    Ok([m[(0, 0)], m[(1, 1)], m[(0, 2)], m[(1, 2)]])
}

/// A frame's intrinsics from `K` (OpenCV convention) exactly as the
/// sequence reader takes them from `cam_K.txt`: in single precision,
/// shifted by +0.5 to continuous pixel coordinates, so that a `Tracker`
/// given a sequence's `K` repeats `gsgtrack run` to the last bit.
pub fn frame_intrinsics(k: &Bound<'_, PyAny>, name: &str) -> PyResult<Pinhole> {
    let [fx, fy, cx, cy] = opencv_k(k, name)?;
    let p = gsgtrack_splat::Intrinsics::from_opencv(fx as f32, fy as f32, cx as f32, cy as f32);
    p.validate()
        .map_err(|e| PyValueError::new_err(format!("{name}: {e}")))?;
    Ok(p.to_f64())
}

/// A view's intrinsics from its `K` (OpenCV convention, double precision).
fn view_intrinsics(k: &Bound<'_, PyAny>, name: &str) -> PyResult<Pinhole> {
    let [fx, fy, cx, cy] = opencv_k(k, name)?;
    Ok(Pinhole::from_opencv(fx, fy, cx, cy))
}

/// `K` in OpenCV's convention (principal point shifted back by 0.5).
fn k_matrix(p: &Pinhole) -> nalgebra::Matrix3<f64> {
    nalgebra::Matrix3::new(p.fx, 0.0, p.cx - 0.5, 0.0, p.fy, p.cy - 0.5, 0.0, 0.0, 1.0)
}

/// A view as the dict a Python prior receives: `frame`, `rgb` (H x W x 3
/// uint8), `rgb_float` (the float32 colours the tracker uses), `mask`
/// (H x W bool), `occluder` (H x W bool or None), `K` (3 x 3, the crop's
/// intrinsics, OpenCV convention: pixel centres at integers) and `crop` (`x0`, `y0`, `scale`, `width`, `height`: the
/// crop's place in the full frame).
pub fn view_dict<'py>(py: Python<'py>, v: &View) -> PyResult<Bound<'py, PyDict>> {
    let (w, h) = (v.width(), v.height());
    let d = PyDict::new(py);
    d.set_item("frame", v.frame)?;
    let bytes: Vec<u8> = v
        .rgb
        .iter()
        .map(|&x| (x * 255.0).round().clamp(0.0, 255.0) as u8)
        .collect();
    d.set_item("rgb", image3_out(py, bytes, (h, w, 3))?)?;
    d.set_item("rgb_float", image3_out(py, v.rgb.clone(), (h, w, 3))?)?;
    d.set_item("mask", image2_out(py, v.mask.clone(), (h, w))?)?;
    match &v.occluder {
        Some(o) => d.set_item("occluder", image2_out(py, o.clone(), (h, w))?)?,
        None => d.set_item("occluder", py.None())?,
    }
    d.set_item("K", matrix_out(py, &k_matrix(&v.intrinsics)))?;
    let crop = PyDict::new(py);
    crop.set_item("x0", v.crop.x0)?;
    crop.set_item("y0", v.crop.y0)?;
    crop.set_item("scale", v.crop.scale)?;
    crop.set_item("width", v.crop.width)?;
    crop.set_item("height", v.crop.height)?;
    d.set_item("crop", crop)?;
    Ok(d)
}

fn item<'py>(d: &Bound<'py, PyDict>, key: &str, name: &str) -> PyResult<Bound<'py, PyAny>> {
    d.get_item(key)?
        .ok_or_else(|| PyValueError::new_err(format!("{name}: the view has no '{key}'")))
}

/// A view back from its dict ([`view_dict`]'s keys; `rgb_float` is used
/// when present, else `rgb`).
pub fn view_from_dict(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<View> {
    let d = obj.cast::<PyDict>().map_err(|_| {
        PyValueError::new_err(format!(
            "{name}: expected a view dict (as a prior receives it)"
        ))
    })?;
    let frame: usize = item(d, "frame", name)?.extract()?;
    let c = item(d, "crop", name)?;
    let c = c
        .cast::<PyDict>()
        .map_err(|_| PyValueError::new_err(format!("{name}: 'crop' must be a dict")))?;
    let crop = Crop {
        x0: item(c, "x0", name)?.extract()?,
        y0: item(c, "y0", name)?.extract()?,
        scale: item(c, "scale", name)?.extract()?,
        width: item(c, "width", name)?.extract()?,
        height: item(c, "height", name)?.extract()?,
    };
    let (w, h) = (crop.width, crop.height);
    let rgb = match d.get_item("rgb_float")? {
        Some(f) if !f.is_none() => rgb_image(&f, w, h, &format!("{name}['rgb_float']"))?,
        _ => rgb_image(&item(d, "rgb", name)?, w, h, &format!("{name}['rgb']"))?,
    };
    let mask = mask_image(&item(d, "mask", name)?, w, h, &format!("{name}['mask']"))?;
    let occluder = match d.get_item("occluder")? {
        Some(o) if !o.is_none() => Some(mask_image(&o, w, h, &format!("{name}['occluder']"))?),
        _ => None,
    };
    Ok(View {
        frame,
        intrinsics: view_intrinsics(&item(d, "K", name)?, &format!("{name}['K']"))?,
        crop,
        rgb,
        mask,
        occluder,
    })
}

/// A prediction as the four arrays a prior returns: `points_u` (H_u x W_u x
/// 3), `points_v` (H_v x W_v x 3), `conf_u` (H_u x W_u), `conf_v`, float32.
pub fn prediction_tuple<'py>(
    py: Python<'py>,
    p: PairPrediction,
    u: &View,
    v: &View,
) -> PyResult<Bound<'py, PyTuple>> {
    let flat = |pts: Vec<[f32; 3]>| pts.into_iter().flatten().collect::<Vec<f32>>();
    let (hu, wu, hv, wv) = (u.height(), u.width(), v.height(), v.width());
    PyTuple::new(
        py,
        [
            image3_out(py, flat(p.points_u), (hu, wu, 3))?.into_any(),
            image3_out(py, flat(p.points_v), (hv, wv, 3))?.into_any(),
            image2_out(py, p.confidence_u, (hu, wu))?.into_any(),
            image2_out(py, p.confidence_v, (hv, wv))?.into_any(),
        ],
    )
}

/// A Python prior's return value as a prediction, every array checked.
fn prediction_from(out: &Bound<'_, PyAny>, u: &View, v: &View) -> PyResult<PairPrediction> {
    let pair = format!("pair ({}, {})", u.frame, v.frame);
    let expected = format!(
        "a tuple (points_u {:?}, points_v {:?}, conf_u {:?}, conf_v {:?}) of float32 arrays",
        (u.height(), u.width(), 3),
        (v.height(), v.width(), 3),
        (u.height(), u.width()),
        (v.height(), v.width())
    );
    let items: Vec<Bound<'_, PyAny>> = match out.extract() {
        Ok(items) => items,
        Err(_) => {
            return Err(PyValueError::new_err(format!(
                "{pair}: the prior returned {}; expected {expected}",
                crate::arrays::describe(out)
            )));
        }
    };
    let [pu, pv, cu, cv] = items.as_slice() else {
        return Err(PyValueError::new_err(format!(
            "{pair}: the prior returned {} values; expected {expected}",
            items.len()
        )));
    };
    let p = PairPrediction {
        points_u: points_image(pu, u.width(), u.height(), &format!("{pair}: points_u"))?,
        points_v: points_image(pv, v.width(), v.height(), &format!("{pair}: points_v"))?,
        confidence_u: float_image(cu, u.width(), u.height(), &format!("{pair}: conf_u"))?,
        confidence_v: float_image(cv, v.width(), v.height(), &format!("{pair}: conf_v"))?,
    };
    Ok(p)
}

/// Any Python callable `prior(view_u, view_v) -> (points_u, points_v,
/// conf_u, conf_v)` as a pair prior.
pub struct CallablePrior {
    f: Py<PyAny>,
    name: String,
    error: ErrorSlot,
}

impl CallablePrior {
    /// Wraps `f` (checked callable); its exceptions go to `error`.
    pub fn new(f: &Bound<'_, PyAny>, error: ErrorSlot) -> PyResult<Self> {
        if !f.is_callable() {
            return Err(PyValueError::new_err(format!(
                "prior: expected SimulatedPrior, FilePrior or a callable prior(view_u, view_v), got {}",
                crate::arrays::describe(f)
            )));
        }
        let name = f
            .getattr("__qualname__")
            .or_else(|_| f.get_type().getattr("__qualname__"))
            .and_then(|n| n.extract::<String>())
            .unwrap_or_else(|_| "callable".into());
        Ok(Self {
            f: f.clone().unbind(),
            name,
            error,
        })
    }
}

impl PairPrior for CallablePrior {
    fn name(&self) -> String {
        format!("python:{}", self.name)
    }

    fn infer(&mut self, u: &View, v: &View) -> Result<PairPrediction, TrackError> {
        Python::attach(|py| {
            let r = view_dict(py, u)
                .and_then(|du| Ok((du, view_dict(py, v)?)))
                .and_then(|(du, dv)| self.f.bind(py).call1((du, dv)))
                .and_then(|out| prediction_from(&out, u, v));
            r.map_err(|e| {
                let msg = format!(
                    "pair ({}, {}): the Python prior failed: {}",
                    u.frame,
                    v.frame,
                    e.value(py)
                );
                *self.error.lock().unwrap_or_else(PoisonError::into_inner) = Some(e);
                TrackError::Prior(msg)
            })
        })
    }
}

/// The exception for a tracker error: a Python prior's own exception when
/// it caused it (Ctrl-C and `SystemExit` as they are, any other as the
/// `__cause__` of a `PriorError`), else the error's own class.
pub fn tracker_error(py: Python<'_>, e: TrackError, slot: &ErrorSlot) -> PyErr {
    let cause = slot.lock().unwrap_or_else(PoisonError::into_inner).take();
    match cause {
        Some(c)
            if c.is_instance_of::<PyKeyboardInterrupt>(py)
                || c.is_instance_of::<PySystemExit>(py) =>
        {
            c
        }
        Some(c) => {
            let err = PriorError::new_err(e.to_string());
            err.set_cause(py, Some(c));
            err
        }
        None => track_err(e),
    }
}

/// The simulated DUSt3R-like prior of a synthetic sequence (from its
/// ground-truth depth and poses), with the configuration's profile and seed.
#[pyclass(module = "gsgtrack", frozen)]
pub struct SimulatedPrior {
    /// The sequence folder.
    pub seq_dir: PathBuf,
    /// The configuration it was made with; `None`: a tracker given it uses
    /// its own.
    pub config: Option<TrackerConfig>,
    built: Mutex<Option<Box<dyn PairPrior>>>,
}

impl SimulatedPrior {
    /// The prior for a tracker running `cfg`.
    pub fn build(&self, cfg: &TrackerConfig) -> PyResult<Box<dyn PairPrior>> {
        let seq = Sequence::open(&self.seq_dir).map_err(crate::errors::eval_err)?;
        PriorChoice::Simulated
            .build(&seq, self.config.as_ref().unwrap_or(cfg))
            .map_err(pipeline_err)
    }
}

/// Runs a built-in prior on two view dicts: `infer` runs without the GIL
/// (it takes the prior's lock there, so a thread waiting for the lock never
/// holds the GIL that the holder needs back).
fn call_builtin<'py>(
    py: Python<'py>,
    view_u: &Bound<'py, PyAny>,
    view_v: &Bound<'py, PyAny>,
    infer: impl FnOnce(&View, &View) -> PyResult<PairPrediction> + Send,
) -> PyResult<Bound<'py, PyTuple>> {
    let u = view_from_dict(view_u, "view_u")?;
    let v = view_from_dict(view_v, "view_v")?;
    let p = py.detach(|| {
        let p = infer(&u, &v)?;
        p.validate(&u, &v).map_err(track_err)?;
        Ok::<_, PyErr>(p)
    })?;
    prediction_tuple(py, p, &u, &v)
}

#[pymethods]
impl SimulatedPrior {
    /// The simulated prior of the sequence folder `seq_dir` (which must hold
    /// `depth/` and `annotated_poses/`). `config` / `overrides` choose the
    /// profile (`prior.simulated`) and the seed; without them a `Tracker`
    /// given this prior uses its own configuration's, and a direct call the
    /// defaults.
    #[staticmethod]
    #[pyo3(signature = (seq_dir, config=None, overrides=None))]
    fn from_sequence(
        seq_dir: PathBuf,
        config: Option<PathBuf>,
        overrides: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        Sequence::open(&seq_dir).map_err(crate::errors::eval_err)?;
        let config = match (config, overrides) {
            (None, None) => None,
            (c, o) => Some(crate::functions::load_config(c.as_deref(), o)?),
        };
        Ok(Self {
            seq_dir,
            config,
            built: Mutex::new(None),
        })
    }

    /// The pair's prediction: `(points_u, points_v, conf_u, conf_v)`, from
    /// two view dicts as a prior receives them.
    fn __call__<'py>(
        &self,
        py: Python<'py>,
        view_u: &Bound<'py, PyAny>,
        view_v: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyTuple>> {
        call_builtin(py, view_u, view_v, |u, v| {
            let mut built = self.built.lock().unwrap_or_else(PoisonError::into_inner);
            let prior = match &mut *built {
                Some(p) => p,
                slot => slot.insert(self.build(&TrackerConfig::default())?),
            };
            prior.infer(u, v).map_err(track_err)
        })
    }

    fn __repr__(&self) -> String {
        format!("SimulatedPrior.from_sequence({:?})", self.seq_dir)
    }
}

/// Pairs precomputed offline (`scripts/dust3r_pairs.py`), read from
/// `DIR/{u:06}_{v:06}.npz`.
#[pyclass(module = "gsgtrack", frozen)]
pub struct FilePrior {
    /// The folder.
    pub dir: PathBuf,
    prior: Mutex<gsgtrack_track::prior::FilePrior>,
}

#[pymethods]
impl FilePrior {
    /// The pairs in folder `dir` (which must exist).
    #[new]
    fn new(dir: PathBuf) -> PyResult<Self> {
        let prior = gsgtrack_track::prior::FilePrior::new(&dir).map_err(track_err)?;
        Ok(Self {
            dir,
            prior: Mutex::new(prior),
        })
    }

    /// The pair's prediction read from its file: `(points_u, points_v,
    /// conf_u, conf_v)`.
    fn __call__<'py>(
        &self,
        py: Python<'py>,
        view_u: &Bound<'py, PyAny>,
        view_v: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyTuple>> {
        call_builtin(py, view_u, view_v, |u, v| {
            let mut prior = self.prior.lock().unwrap_or_else(PoisonError::into_inner);
            prior.infer(u, v).map_err(track_err)
        })
    }

    fn __repr__(&self) -> String {
        format!("FilePrior({:?})", self.dir)
    }
}

/// The pair prior for a tracker from its `prior=` argument.
pub fn prior_from_arg(
    obj: &Bound<'_, PyAny>,
    cfg: &TrackerConfig,
    slot: &ErrorSlot,
) -> PyResult<Box<dyn PairPrior>> {
    if let Ok(s) = obj.cast::<SimulatedPrior>() {
        return s.get().build(cfg);
    }
    if let Ok(f) = obj.cast::<FilePrior>() {
        let dir = f.get().dir.clone();
        return Ok(Box::new(
            gsgtrack_track::prior::FilePrior::new(&dir).map_err(track_err)?,
        ));
    }
    Ok(Box::new(CallablePrior::new(obj, slot.clone())?))
}
