//! Pluggable pruners that judge the edges of the structure graph: pose
//! consistency by PnP-RANSAC, geometry similarity by Chamfer distance, and
//! pair-prior confidence. Not built yet: see the project's issues.
