//! `gsgtrack.Tracker` and `gsgtrack.Reconstruction`.

use std::path::PathBuf;
use std::sync::{Mutex, MutexGuard, PoisonError};

use gsgtrack_pipeline::MaskPropagator;
use gsgtrack_splat::Renderer;
use gsgtrack_structure::Pinhole;
use gsgtrack_track::masks::PropagationConfig;
use gsgtrack_track::{Frame, FrameResult, TrackError, TrackerConfig};
use numpy::IntoPyArray;
use numpy::PyArray2;
use numpy::ndarray::Array3;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::arrays::{float_image, mask_image, matrix_out, rgb_image, rows_out};
use crate::errors::{GsgtrackError, other_err, pipeline_err};
use crate::priors::{ErrorSlot, frame_intrinsics, prior_from_arg, tracker_error};

type Inner = gsgtrack_track::Tracker<Box<dyn Renderer + Send>>;

/// What a tracker carries between calls.
struct State {
    /// `None` once `finish` has taken it.
    tracker: Option<Inner>,
    /// The last frame's result.
    last: Option<FrameResult>,
    /// Every frame's `cam_from_obj` (kept after `finish`).
    poses: Vec<gsgtrack_lie::SE3<f64>>,
    /// The first frame's colours and mask, until mask propagation has
    /// built the object's colours from them.
    first: Option<(Vec<f32>, Vec<bool>)>,
    /// Masks of frames stepped without one.
    propagator: MaskPropagator,
}

/// Why a step did not happen.
enum StepError {
    Track(TrackError),
    Pipeline(gsgtrack_pipeline::PipelineError),
    Usage(String),
}

impl From<TrackError> for StepError {
    fn from(e: TrackError) -> Self {
        Self::Track(e)
    }
}

/// The online tracker, one frame at a time: `step(rgb, mask)` returns the
/// frame's `cam_from_obj` (4 x 4, float64; object frame = the first
/// camera's, at the scale the configuration's `scale` section sets).
///
/// `K` is the 3 x 3 intrinsics matrix (OpenCV convention, pixel centres
/// at +0.5), `width` x `height` the frames' size, `config` a TOML path
/// (None: the defaults), `overrides` a dict of dotted keys as `--set`
/// (`{"tracking.iterations": 30}`), and `prior` the pair prior:
/// `SimulatedPrior.from_sequence(seq_dir)`, `FilePrior(dir)` or any
/// callable `prior(view_u, view_v) -> (points_u, points_v, conf_u, conf_v)`
/// (see the package's documentation for the view dicts). The GIL is
/// released while a frame is tracked; a Python prior takes it back for its
/// call.
#[pyclass(module = "gsgtrack", frozen)]
pub struct Tracker {
    state: Mutex<State>,
    width: usize,
    height: usize,
    intrinsics: Pinhole,
    config: TrackerConfig,
    error: ErrorSlot,
}

impl Tracker {
    fn lock(&self) -> MutexGuard<'_, State> {
        self.state.lock().unwrap_or_else(PoisonError::into_inner)
    }

    /// `f` on the state, run without the GIL: a thread waiting for the
    /// lock must not hold the GIL, which a step's Python prior needs.
    fn with_state<T: Send>(&self, py: Python<'_>, f: impl FnOnce(&mut State) -> T + Send) -> T {
        py.detach(|| f(&mut self.lock()))
    }

    fn raise(&self, py: Python<'_>, e: StepError) -> PyErr {
        match e {
            StepError::Track(t) => tracker_error(py, t, &self.error),
            StepError::Pipeline(gsgtrack_pipeline::PipelineError::Track(t)) => {
                tracker_error(py, t, &self.error)
            }
            StepError::Pipeline(p) => pipeline_err(p),
            StepError::Usage(m) => PyValueError::new_err(m),
        }
    }
}

/// A frame's result as a dict: `run.json`'s per-frame record, its poses as
/// 4 x 4 arrays.
fn result_dict<'py>(py: Python<'py>, r: &FrameResult) -> PyResult<Bound<'py, PyAny>> {
    let d = crate::functions::json_to_py(py, r)?;
    for (key, pose) in [
        ("cam_from_obj", &r.cam_from_obj),
        ("start_cam_from_obj", &r.start_cam_from_obj),
        ("tracked_cam_from_obj", &r.tracked_cam_from_obj),
    ] {
        d.set_item(key, matrix_out(py, &pose.to_matrix4()))?;
    }
    Ok(d)
}

#[pymethods]
impl Tracker {
    #[new]
    #[pyo3(signature = (K, width, height, config=None, overrides=None, prior=None))]
    #[allow(non_snake_case)]
    fn new(
        py: Python<'_>,
        K: &Bound<'_, PyAny>,
        width: usize,
        height: usize,
        config: Option<PathBuf>,
        overrides: Option<&Bound<'_, PyDict>>,
        prior: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let intrinsics = frame_intrinsics(K, "K")?;
        if width == 0 || height == 0 {
            return Err(PyValueError::new_err(format!(
                "width and height must be positive, got {width} x {height}"
            )));
        }
        let cfg = crate::functions::load_config(config.as_deref(), overrides)?;
        let Some(prior) = prior else {
            return Err(PyValueError::new_err(
                "prior: a pair prior is needed: SimulatedPrior.from_sequence(seq_dir), FilePrior(dir), or a callable prior(view_u, view_v) -> (points_u, points_v, conf_u, conf_v)",
            ));
        };
        let error = ErrorSlot::default();
        let prior = prior_from_arg(prior, &cfg, &error)?;
        let opened = py
            .detach(|| gsgtrack_splat::backend::open(cfg.renderer))
            .map_err(|e| other_err(format!("renderer: {e}")))?;
        let tracker = gsgtrack_track::Tracker::new(cfg.clone(), prior, opened.renderer)
            .map_err(crate::errors::track_err)?;
        Ok(Self {
            state: Mutex::new(State {
                tracker: Some(tracker),
                last: None,
                poses: Vec::new(),
                first: None,
                propagator: MaskPropagator::new(PropagationConfig::default(), None),
            }),
            width,
            height,
            intrinsics,
            config: cfg,
            error,
        })
    }

    /// Tracks the next frame and returns its `cam_from_obj` (4 x 4 float64).
    ///
    /// `rgb`: H x W x 3 uint8 (or float32 in [0, 1]). `mask`: H x W bool,
    /// the object's visible part; required on the first frame, and when
    /// None later it is propagated from the model at the predicted pose and
    /// the frame's colours (as `gsgtrack run --mask FIRST.png`); an empty
    /// mask marks the object as not visible. `depth`: H x W metres, the
    /// scale source when `scale.source = "first_frame_depth"` (only the
    /// first frame's is used). `occluder`: H x W bool, a hand or tool that
    /// may hide the object (no loss claims the object absent there).
    #[pyo3(signature = (rgb, mask=None, depth=None, occluder=None))]
    fn step<'py>(
        &self,
        py: Python<'py>,
        rgb: &Bound<'py, PyAny>,
        mask: Option<&Bound<'py, PyAny>>,
        depth: Option<&Bound<'py, PyAny>>,
        occluder: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let (w, h) = (self.width, self.height);
        let rgb = rgb_image(rgb, w, h, "rgb")?;
        let mask = mask.map(|m| mask_image(m, w, h, "mask")).transpose()?;
        let depth = depth.map(|d| float_image(d, w, h, "depth")).transpose()?;
        let occluder = occluder
            .map(|o| mask_image(o, w, h, "occluder"))
            .transpose()?;
        let intrinsics = self.intrinsics;
        let r = py.detach(|| -> Result<FrameResult, StepError> {
            let mut guard = self.lock();
            let st = &mut *guard;
            let tracker = st.tracker.as_mut().ok_or_else(|| {
                StepError::Usage("this tracker has finished; make a new one".into())
            })?;
            let index = tracker.frames_done();
            let mask = match mask {
                Some(m) => m,
                None if index == 0 => {
                    return Err(StepError::Usage(
                        "mask: the first frame needs the object's mask".into(),
                    ));
                }
                None => {
                    // Asked for once, when the object's colours are first
                    // needed: taken, not copied, and not kept after.
                    let first = &mut st.first;
                    st.propagator
                        .propagate(
                            tracker,
                            intrinsics.to_f32(),
                            (&rgb, w, h),
                            || {
                                first.take().ok_or_else(|| {
                                    gsgtrack_pipeline::PipelineError::Invalid(
                                        "the first frame's colours are not kept".into(),
                                    )
                                })
                            },
                        )
                        .map_err(StepError::Pipeline)?
                        .ok_or_else(|| {
                            StepError::Usage(format!(
                                "mask: frame {index} has no mask and none can be propagated (no pose to predict from)"
                            ))
                        })?
                }
            };
            if index == 0 {
                st.first = Some((rgb.clone(), mask.clone()));
            }
            let frame = Frame {
                index,
                width: w,
                height: h,
                rgb,
                mask,
                occluder,
                intrinsics,
                depth,
            };
            let r = tracker.step(&frame)?;
            st.poses.push(r.cam_from_obj);
            st.last = Some(r.clone());
            Ok(r)
        });
        let r = r.map_err(|e| self.raise(py, e))?;
        py.check_signals()?;
        Ok(matrix_out(py, &r.cam_from_obj.to_matrix4()))
    }

    /// The last frame's record (a dict: `frame`, `status`, `keyframe`,
    /// `seconds` (per stage), `pruning` (each edge's pruner verdicts),
    /// `gaussians`, the poses as 4 x 4 arrays, ...), or None before the
    /// first step.
    #[getter]
    fn last<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyAny>>> {
        let last = self.with_state(py, |st| st.last.clone());
        last.as_ref().map(|r| result_dict(py, r)).transpose()
    }

    /// Frames tracked so far.
    #[getter]
    fn frames(&self, py: Python<'_>) -> usize {
        self.with_state(py, |st| st.poses.len())
    }

    /// Every frame's `cam_from_obj` so far, an N x 4 x 4 array.
    #[getter]
    fn poses<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let poses = self.with_state(py, |st| st.poses.clone());
        poses_array(py, &poses)
    }

    /// Renders the model through the full camera (`K`, `width` x `height`)
    /// at `cam_from_obj` (4 x 4; None: the last frame's pose) and returns a
    /// dict: `rgb` (H x W x 3 float32, over black), `alpha` (H x W, the
    /// accumulated opacity) and `depth` (H x W, metres, `sum w_i z_i`: not
    /// divided by alpha). For overlays and for comparing the model with a
    /// frame.
    #[pyo3(signature = (cam_from_obj=None))]
    fn render<'py>(
        &self,
        py: Python<'py>,
        cam_from_obj: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let pose = match cam_from_obj {
            Some(m) => Some(
                gsgtrack_lie::SE3::from_matrix4(&crate::arrays::matrix4(m, "cam_from_obj")?)
                    .map_err(|e| PyValueError::new_err(format!("cam_from_obj: {e}")))?,
            ),
            None => None,
        };
        let (w, h, k) = (self.width, self.height, self.intrinsics.to_f32());
        let out = self.with_state(py, |st| -> Result<_, StepError> {
            let pose = pose.or_else(|| st.poses.last().copied()).ok_or_else(|| {
                StepError::Usage("cam_from_obj: no frame tracked yet; give a pose".into())
            })?;
            let tracker = st.tracker.as_mut().ok_or_else(|| {
                StepError::Usage(
                    "this tracker has finished; render the Reconstruction's model in a viewer"
                        .into(),
                )
            })?;
            let cam = gsgtrack_splat::Camera::new(k, w, h, pose.cast())
                .map_err(|e| StepError::Track(e.into()))?;
            Ok(tracker.render(&cam)?)
        });
        let out = out.map_err(|e| self.raise(py, e))?;
        let d = PyDict::new(py);
        d.set_item("rgb", crate::arrays::image3_out(py, out.rgb, (h, w, 3))?)?;
        d.set_item("alpha", crate::arrays::image2_out(py, out.alpha, (h, w))?)?;
        d.set_item("depth", crate::arrays::image2_out(py, out.depth, (h, w))?)?;
        Ok(d)
    }

    /// The configuration in use, as TOML text.
    #[getter]
    fn config(&self) -> PyResult<String> {
        toml::to_string(&self.config).map_err(other_err)
    }

    /// Ends tracking: runs the final refinement over every keyframe when
    /// `refine` (as `gsgtrack run` does; the poses change only under
    /// `mapping.final_refine_poses`, and then the `Reconstruction`'s poses
    /// are the refined ones) and returns the `Reconstruction`. The tracker
    /// cannot step afterwards.
    #[pyo3(signature = (refine=true))]
    fn finish(&self, py: Python<'_>, refine: bool) -> PyResult<Reconstruction> {
        let rec = self.with_state(py, |st| -> Result<_, StepError> {
            let mut t = st
                .tracker
                .take()
                .ok_or_else(|| StepError::Usage("this tracker has already finished".into()))?;
            if refine {
                t.refine_final()?;
            }
            Ok(t.finish())
        });
        let rec = rec.map_err(|e| self.raise(py, e))?;
        Ok(Reconstruction { rec })
    }

    fn __repr__(&self, py: Python<'_>) -> String {
        format!(
            "Tracker({} x {}, {} frames tracked)",
            self.width,
            self.height,
            self.frames(py)
        )
    }
}

fn poses_array<'py>(
    py: Python<'py>,
    poses: &[gsgtrack_lie::SE3<f64>],
) -> PyResult<Bound<'py, PyAny>> {
    let mut a = Array3::<f64>::zeros((poses.len(), 4, 4));
    for (i, p) in poses.iter().enumerate() {
        let m = p.to_matrix4();
        for row in 0..4 {
            for col in 0..4 {
                a[(i, row, col)] = m[(row, col)];
            }
        }
    }
    Ok(a.into_pyarray(py).into_any())
}

/// What tracking built: the 3DGS model (object frame), every frame's
/// result, and the fused point cloud of the keyframes' optimised depths.
#[pyclass(module = "gsgtrack", frozen)]
pub struct Reconstruction {
    rec: gsgtrack_track::Reconstruction,
}

#[pymethods]
impl Reconstruction {
    /// Writes the 3DGS model as a PLY (the layout 3DGS viewers read:
    /// `x y z`, `f_dc_*`, `f_rest_*`, `opacity`, `scale_*`, `rot_*`).
    fn save_ply(&self, py: Python<'_>, path: PathBuf) -> PyResult<()> {
        py.detach(|| gsgtrack_splat::ply::write(&self.rec.model, &path))
            .map_err(|e| GsgtrackError::new_err(format!("{}: {e}", path.display())))
    }

    /// Writes the fused point cloud as a PLY (`x y z`, object frame).
    fn save_points_ply(&self, py: Python<'_>, path: PathBuf) -> PyResult<()> {
        let pts: Vec<[f32; 3]> = self
            .rec
            .fused_points
            .iter()
            .map(|p| [p[0] as f32, p[1] as f32, p[2] as f32])
            .collect();
        py.detach(|| gsgtrack_splat::ply::write_points(&path, &pts, None))
            .map_err(|e| GsgtrackError::new_err(format!("{}: {e}", path.display())))
    }

    /// The fused point cloud (N x 3 float64, object frame, metres).
    #[getter]
    fn points<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        Ok(rows_out(py, &self.rec.fused_points)?.into_any())
    }

    /// The Gaussians' centres (N x 3 float32, object frame).
    #[getter]
    fn means<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        Ok(rows_out(py, &self.rec.model.means)?.into_any())
    }

    /// The number of Gaussians.
    #[getter]
    fn gaussians(&self) -> usize {
        self.rec.model.len()
    }

    /// The object's diameter estimate, metres.
    #[getter]
    fn diameter(&self) -> f64 {
        self.rec.diameter
    }

    /// Every frame's `cam_from_obj`, an N x 4 x 4 array: the run's answer,
    /// what `gsgtrack run` writes to `poses/` (refined by the final
    /// refinement under `mapping.final_refine_poses`, the default).
    #[getter]
    fn poses<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let poses: Vec<_> = self.rec.results.iter().map(|r| r.cam_from_obj).collect();
        poses_array(py, &poses)
    }

    /// Every frame's pose as `Tracker.step` returned it online, before the
    /// final refinement moved it (N x 4 x 4; equal to `poses` when it did
    /// not).
    #[getter]
    fn online_poses<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let poses: Vec<_> = self
            .rec
            .results
            .iter()
            .map(|r| r.online_cam_from_obj.unwrap_or(r.cam_from_obj))
            .collect();
        poses_array(py, &poses)
    }

    /// Every frame's record (dicts, as `Tracker.last`).
    #[getter]
    fn results<'py>(&self, py: Python<'py>) -> PyResult<Vec<Bound<'py, PyAny>>> {
        self.rec
            .results
            .iter()
            .map(|r| result_dict(py, r))
            .collect()
    }

    fn __repr__(&self) -> String {
        format!(
            "Reconstruction({} frames, {} Gaussians, diameter {:.3} m)",
            self.rec.results.len(),
            self.rec.model.len(),
            self.rec.diameter
        )
    }
}
