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

/// The pinhole intrinsics of an organized cloud that has none (a Kinect PCD, a ROS `PointCloud2` with rows), fitted
/// to its points by least squares (u = fx·x/z + cx, v = fy·y/z + cy over every valid pixel), when the camera sits at
/// its viewpoint (the origin) and every valid point lies within 0.01 px of the fit: the cloud is then exactly a
/// back-projected depth image, and image cuts ([`PointCloud::view_rect`]) and tracking can work on it. `None` for
/// anything else (fewer than 100 points, another viewpoint, a cloud that is not such an image). The depth unit is
/// set to 1 mm (the cloud holds metres; nothing reads it back).
pub fn fit_intrinsics(cloud: &PointCloud) -> Option<Intrinsics> {
    let (w, h) = cloud.organized?;
    if cloud.viewpoint != [0.0; 3] || cloud.positions.len() != w * h {
        return None;
    }
    let pixels = || {
        cloud.positions.iter().enumerate().filter(|(_, p)| is_finite(p) && p[2] > 0.0).map(move |(k, p)| {
            let (x, y) = (p[0] as f64 / p[2] as f64, p[1] as f64 / p[2] as f64);
            ((k % w) as f64, (k / w) as f64, x, y)
        })
    };
    // Two independent line fits: u against x/z, v against y/z.
    let (mut n, mut sx, mut sxx, mut su, mut sxu, mut sy, mut syy, mut sv, mut syv) =
        (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    for (u, v, x, y) in pixels() {
        n += 1.0;
        (sx, sxx, su, sxu) = (sx + x, sxx + x * x, su + u, sxu + x * u);
        (sy, syy, sv, syv) = (sy + y, syy + y * y, sv + v, syv + y * v);
    }
    let (dx, dy) = (n * sxx - sx * sx, n * syy - sy * sy);
    if n < 100.0 || dx <= 0.0 || dy <= 0.0 {
        return None;
    }
    let (fx, fy) = ((n * sxu - sx * su) / dx, (n * syv - sy * sv) / dy);
    let (cx, cy) = ((su - fx * sx) / n, (sv - fy * sy) / n);
    let plausible = |f: f64| f.is_finite() && f > 50.0 && f < 5000.0;
    if !plausible(fx) || !plausible(fy) {
        return None;
    }
    let exact = pixels().all(|(u, v, x, y)| (fx * x + cx - u).abs() < 0.01 && (fy * y + cy - v).abs() < 0.01);
    exact.then_some(Intrinsics { fx, fy, cx, cy, depth_scale: 0.001, width: w, height: h })
}
