//! Step 6: the keyframe test (rotation geodesic distance to every stored
//! keyframe, or a frame interval) and the keyframe store with its bound.

use gsgtrack_lie::SE3;
use serde::{Deserialize, Serialize};

use crate::frame::{Surround, View};

/// A stored keyframe: its crop, pose and depth target.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Keyframe {
    /// The crop.
    pub view: View,
    /// Pose.
    pub cam_from_obj: SE3<f64>,
    /// Depth target (crop pixels, 0 = none), fixed when the keyframe is
    /// mapped. Its graph node's depth starts equal and then follows the
    /// later geometric optimisations; mapping keeps this one
    /// (`docs/ARCHITECTURE.md`, "Decisions").
    pub depth: Vec<f32>,
    /// Its confidence.
    pub confidence: Vec<f32>,
    /// The masks around its crop, for mask-based pruning beyond it
    /// (`mapping.prune_surround`; `None` when off).
    pub surround: Option<Surround>,
}

/// The keyframes in the order they were added (frame order).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct KeyframeStore {
    frames: Vec<Keyframe>,
}

impl KeyframeStore {
    /// An empty store.
    pub fn new() -> Self {
        Self::default()
    }

    /// A store holding `frames` (a checkpoint), in their order.
    pub fn from_vec(frames: Vec<Keyframe>) -> Self {
        Self { frames }
    }

    /// The keyframes, oldest first.
    pub fn as_slice(&self) -> &[Keyframe] {
        &self.frames
    }

    /// How many.
    pub fn len(&self) -> usize {
        self.frames.len()
    }

    /// None yet.
    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }

    /// The newest.
    pub fn last(&self) -> Option<&Keyframe> {
        self.frames.last()
    }

    /// The keyframe of frame `frame`.
    pub fn find(&self, frame: usize) -> Option<&Keyframe> {
        self.frames.iter().find(|k| k.view.frame == frame)
    }

    /// Sets the pose of stored keyframe `frame` (a refinement moved it);
    /// `false` if it is not stored.
    pub fn set_pose(&mut self, frame: usize, cam_from_obj: SE3<f64>) -> bool {
        match self.frames.iter_mut().find(|k| k.view.frame == frame) {
            Some(k) => {
                k.cam_from_obj = cam_from_obj;
                true
            }
            None => false,
        }
    }

    /// The stored keyframe of frame `frame`, mutably.
    pub fn find_mut(&mut self, frame: usize) -> Option<&mut Keyframe> {
        self.frames.iter_mut().find(|k| k.view.frame == frame)
    }

    /// Step 6's test for frame `frame` at `cam_from_obj`: a keyframe when
    /// its rotation geodesic distance to every stored keyframe exceeds
    /// `rotation_threshold_deg`, or when `max_interval` (if positive)
    /// frames passed since the newest keyframe.
    pub fn is_keyframe(&self, frame: usize, cam_from_obj: &SE3<f64>, cfg: &KeyframeConfig) -> bool {
        cfg.is_keyframe_among(
            frame,
            cam_from_obj,
            self.frames.iter().map(|k| (k.view.frame, &k.cam_from_obj)),
        )
    }

    /// Adds `keyframe`; past `max` keyframes (0: no bound; at least 3 are
    /// always kept) drops the most redundant ones (see
    /// [`KeyframeConfig::max_keyframes`]). Returns the frames dropped.
    pub fn push(&mut self, keyframe: Keyframe, max: usize) -> Vec<usize> {
        self.frames.push(keyframe);
        let mut dropped = Vec::new();
        while max > 0 && self.frames.len() > max.max(3) {
            match self.most_redundant() {
                Some(victim) => dropped.push(self.frames.remove(victim).view.frame),
                None => break,
            }
        }
        dropped
    }

    /// The keyframe, other than the first (it fixes the object frame) and
    /// the newest, whose rotation is nearest to another's; on a tie the
    /// oldest.
    fn most_redundant(&self) -> Option<usize> {
        let n = self.frames.len();
        let nearest = |i: usize| {
            (0..n)
                .filter(|&j| j != i)
                .map(|j| {
                    self.frames[i]
                        .cam_from_obj
                        .rotation_distance(&self.frames[j].cam_from_obj)
                })
                .fold(f64::INFINITY, f64::min)
        };
        (1..n.saturating_sub(1)).min_by(|&a, &b| nearest(a).total_cmp(&nearest(b)))
    }

    /// The store's keyframes (a checkpoint).
    pub fn into_vec(self) -> Vec<Keyframe> {
        self.frames
    }
}

/// Keyframe selection (step 6).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct KeyframeConfig {
    /// A frame is a keyframe when its rotation geodesic distance to every
    /// node exceeds this, degrees (ours).
    pub rotation_threshold_deg: f64,
    /// Also a keyframe when this many frames passed since the last one
    /// (ours; 0: never). Photometric tracking underestimates rotation about
    /// the object's own axis (a one-view model gives rotation about a point
    /// of its surface almost the image motion of a shift), so a keyframe
    /// test on the estimated rotation alone can wait forever.
    pub max_interval: usize,
    /// Keyframes kept, with their structure-graph nodes and edges (ours;
    /// 0: all). Past it, the most redundant one is dropped: the keyframe,
    /// other than the first and the newest, whose rotation is nearest to
    /// another kept keyframe's. This bounds memory and the per-keyframe
    /// cost over long sequences (a keyframe with its edges holds about
    /// 1 MB at the 128 x 128 working size) while keeping the viewpoints
    /// spread out for relocalisation and graph connections.
    pub max_keyframes: usize,
    /// A keyframe's correction (the graph's and mapping's pose over the
    /// tracked one) is carried back over the frames tracked since the
    /// previous keyframe, each by its share of the way from there
    /// ([`crate::carry_back_correction`]; ours). Tracking's drift grows
    /// from keyframe to keyframe, so the frames just before a keyframe
    /// were the worst (docs/RESULTS.md "The keyframe's correction, carried
    /// back"). The pose `step` returned stays in `online_cam_from_obj`.
    pub carry_back_correction: bool,
}

impl KeyframeConfig {
    /// [`KeyframeStore::is_keyframe`] against the keyframes `earlier`,
    /// given as `(frame, cam_from_obj)` in frame order (the last is the
    /// newest).
    pub fn is_keyframe_among<'a>(
        &self,
        frame: usize,
        cam_from_obj: &SE3<f64>,
        earlier: impl IntoIterator<Item = (usize, &'a SE3<f64>)>,
    ) -> bool {
        let threshold = self.rotation_threshold_deg.to_radians();
        let (mut far, mut newest) = (true, None);
        for (f, p) in earlier {
            far &= p.rotation_distance(cam_from_obj) > threshold;
            newest = Some(f);
        }
        let since = newest.map_or(usize::MAX, |k| frame.saturating_sub(k));
        far || (self.max_interval > 0 && since >= self.max_interval)
    }
}

impl Default for KeyframeConfig {
    fn default() -> Self {
        Self {
            rotation_threshold_deg: 10.0,
            max_interval: 3,
            max_keyframes: 64,
            carry_back_correction: true,
        }
    }
}
