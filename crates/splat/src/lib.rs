//! Differentiable 3D Gaussian splatting: the Gaussian model, the
//! `Renderer` trait with CPU and wgpu backends (forward and backward),
//! losses, Adam, density control and PLY I/O. Not built yet: see the
//! project's issues.
