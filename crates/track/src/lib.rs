//! The GSGTrack tracker: cropping, pair priors, 3DGS initialisation and
//! mapping, pose tracking, keyframes, the structure graph and its
//! geometric optimisation, relocalisation, configuration. Not built yet:
//! see the project's issues.
