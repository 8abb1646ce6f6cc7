//! Factor graphs and their sparse Gauss-Newton / Levenberg-Marquardt
//! solver (checked against GTSAM), g2o reading and writing, and the
//! GSGTrack geometric structure graph with its confidence-aware geometric
//! optimisation. Not built yet: see the project's issues.
