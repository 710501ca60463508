//! The depth sensor as the real pipeline needs it: the D435's noise model σ(z) = z²·s/(f·B) at the frame's own
//! focal length, and its nominal intrinsics. (The synthetic renderer's artefacts live in `synth`, which builds
//! on this.)

use super::{Intrinsics, PointCloud, is_finite};

/// Stereo depth noise: σ(z) = z² s / (f B) for baseline B and sub-pixel disparity accuracy s.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct DepthNoise {
    /// Stereo baseline B (m).
    pub baseline: f64,
    /// Sub-pixel disparity accuracy s (px).
    pub subpixel: f64,
}

impl DepthNoise {
    /// The D435: B = 50 mm, s = 0.08 px.
    pub const D435: Self = Self { baseline: 0.05, subpixel: 0.08 };

    /// σ (m) at depth `z` (m) for focal length `f` (px).
    pub fn sigma(&self, z: f64, f: f64) -> f64 {
        z * z * self.subpixel / (f * self.baseline)
    }
}

/// D435 depth intrinsics for a resolution: a ≈ 90° horizontal field of view, principal point at the centre.
pub fn d435_intrinsics(width: usize, height: usize) -> Intrinsics {
    let f = width as f64 / 2.0; // tan(45°) = 1
    Intrinsics {
        fx: f,
        fy: f,
        cx: width as f64 / 2.0 - 0.5,
        cy: height as f64 / 2.0 - 0.5,
        depth_scale: 0.001,
        width,
        height,
    }
}

/// The frame's sensor: the depth noise model at its focal length.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sensor {
    /// Focal length (px): the cloud's intrinsics, or estimated from an organized cloud, or the nominal D435's.
    pub fx: f64,
    /// The noise model.
    pub noise: DepthNoise,
}

impl Sensor {
    /// The sensor of a cloud (a D435's noise at the cloud's focal length).
    pub fn of(cloud: &PointCloud) -> Self {
        let fx = cloud.intrinsics.map(|i| i.fx).or_else(|| estimate_fx(cloud)).unwrap_or(d435_intrinsics(848, 480).fx);
        Self { fx, noise: DepthNoise::D435 }
    }
    /// Depth noise σ (m) at depth z (m).
    pub fn sigma(&self, z: f64) -> f64 {
        self.noise.sigma(z, self.fx)
    }
    /// Lateral size of one pixel (m) at depth z (m).
    pub fn pixel(&self, z: f64) -> f64 {
        z / self.fx
    }
}

/// Focal length of an organized cloud without intrinsics: least squares of u = fx·x/z + cx over its valid points.
fn estimate_fx(cloud: &PointCloud) -> Option<f64> {
    let (w, h) = cloud.organized?;
    let (mut s, mut sx, mut sxx, mut su, mut sxu) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for v in (0..h).step_by(7) {
        for u in (0..w).step_by(7) {
            let p = cloud.positions.get(v * w + u)?;
            if is_finite(p) && p[2] > 0.0 {
                let x = p[0] as f64 / p[2] as f64;
                s += 1.0;
                sx += x;
                sxx += x * x;
                su += u as f64;
                sxu += x * u as f64;
            }
        }
    }
    let det = s * sxx - sx * sx;
    if s < 100.0 || det.abs() < 1e-12 {
        return None;
    }
    let fx = (s * sxu - sx * su) / det;
    (fx.is_finite() && fx > 50.0 && fx < 5000.0).then_some(fx)
}
