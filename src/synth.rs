//! Synthetic D435 depth frames of a nozzle with ground truth: ray casting of the target model (inner and outer
//! nozzle wall, rim annulus, motor case, optional lab background) through a pinhole with D435 depth intrinsics,
//! then the D435's artefacts: depth noise σ(z) = z²·s/(f·B), 1 mm quantisation, the invalid band left of near
//! objects, drop-outs at grazing incidence and at random, flying pixels at depth edges, and the minimum depth.

use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use crate::cloud::{Intrinsics, PointCloud};
use crate::models::Target;

/// What is behind the target.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Background {
    /// Nothing: empty pixels.
    #[default]
    None,
    /// A wall 1 m behind the rim, facing the camera.
    Wall,
    /// The wall and a floor 0.6 m below the camera.
    Lab,
}

/// Surface labels of the rendered pixels.
pub mod label {
    /// No surface.
    pub const NONE: u8 = 0;
    /// The nozzle's inner (concave) wall.
    pub const INNER: u8 = 1;
    /// The nozzle's outer (convex) wall.
    pub const OUTER: u8 = 2;
    /// The rim annulus at the exit plane.
    pub const RIM: u8 = 3;
    /// The motor case.
    pub const CASE: u8 = 4;
    /// Wall or floor.
    pub const BACKGROUND: u8 = 5;
    /// Names by label value.
    pub const NAMES: [&str; 6] = ["none", "inner_wall", "outer_wall", "rim", "case", "background"];
}

/// D435 sensor constants and artefact switches.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SensorModel {
    /// Stereo baseline B (m).
    pub baseline: f64,
    /// Subpixel disparity accuracy s (px); σ(z) = z² s / (f B).
    pub subpixel: f64,
    /// Depth unit (m).
    pub depth_unit: f64,
    /// Maximum disparity searched (px): the minimum depth is f B / this.
    pub max_disparity: f64,
    /// Incidence (between the ray and the normal) beyond which pixels drop out (rad).
    pub grazing_limit: f64,
    /// Random drop-out rate on the metal nozzle (speckle) and on everything else.
    pub dropout_metal: f64,
    /// Random drop-out rate on non-metal surfaces.
    pub dropout_other: f64,
    /// Specular drop-outs on bare metal: within this angle (rad) of normal incidence, where the projector's pattern
    /// is reflected away from the cameras' view of the texture, a metal pixel is lost with `specular_dropout`.
    pub specular_cone: f64,
    /// Drop-out rate inside the specular cone (0: none, the default).
    pub specular_dropout: f64,
    /// Apply noise and artefacts (false: the clean ray-cast depth, still quantised).
    pub artefacts: bool,
}

impl SensorModel {
    /// Its depth noise model.
    pub fn noise(&self) -> crate::cloud::sensor::DepthNoise {
        crate::cloud::sensor::DepthNoise { baseline: self.baseline, subpixel: self.subpixel }
    }
    /// Depth noise σ(z) = z² s / (f B) (m) at depth `z` (m) for focal length `f` (px).
    pub fn depth_sigma(&self, z: f64, f: f64) -> f64 {
        self.noise().sigma(z, f)
    }
}

impl Default for SensorModel {
    fn default() -> Self {
        Self {
            baseline: 0.05,
            subpixel: 0.08,
            depth_unit: 0.001,
            max_disparity: 126.0,
            grazing_limit: 80f64.to_radians(),
            dropout_metal: 0.02,
            dropout_other: 0.005,
            specular_cone: 8f64.to_radians(),
            specular_dropout: 0.0,
            artefacts: true,
        }
    }
}

/// A dent in the nozzle wall: both faces pushed inward by a Gaussian bump.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Dent {
    /// Azimuth about the nozzle axis, from the nozzle frame's x (rad).
    pub azimuth: f64,
    /// Distance of its centre below the exit plane (m).
    pub below_exit: f64,
    /// Radial depth at its centre (m, inward).
    pub depth: f64,
    /// Gaussian width along the wall (m).
    pub width: f64,
}

impl std::str::FromStr for Dent {
    type Err = crate::error::ValueError;
    /// `AZIMUTH_DEG:BELOW_EXIT_M:DEPTH_M:WIDTH_M`, with below ≥ 0, |depth| < 0.05 m and width > 0.
    fn from_str(d: &str) -> Result<Self, Self::Err> {
        let x: Vec<f64> = d.split(':').filter_map(|x| x.trim().parse().ok()).collect();
        match x[..] {
            [az, below, depth, width] if below >= 0.0 && depth.abs() < 0.05 && width > 0.0 => {
                Ok(Dent { azimuth: az.to_radians(), below_exit: below, depth, width })
            }
            _ => Err(crate::error::ValueError(format!(
                "--dent {d}: expected AZIMUTH_DEG:BELOW_EXIT_M:DEPTH_M:WIDTH_M (below ≥ 0, |depth| < 0.05 m, width > 0)"
            ))),
        }
    }
}

/// A scene's viewpoint as `synth` picks it when not given: distance (m), tilt (degrees) and tilt azimuth (rad),
/// seeded. Full view: 2.5–5 exit radii away; close-up: 0.3–0.5 m; tilt 5–55°.
pub fn seeded_view(
    target: &Target,
    closeup: bool,
    seed: u64,
    distance: Option<f64>,
    tilt_deg: Option<f64>,
) -> (f64, f64, f64) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5eed);
    let re = target.nozzle.exit_radius;
    let d =
        distance.unwrap_or_else(|| if closeup { rng.random_range(0.3..0.5) } else { re * rng.random_range(2.5..5.0) });
    let tilt = tilt_deg.unwrap_or_else(|| rng.random_range(5.0..55.0));
    (d, tilt, rng.random_range(0.0..std::f64::consts::TAU))
}

/// Departures of the rendered nozzle from a surface of revolution.
#[derive(Debug, Clone, PartialEq, Default, Serialize)]
pub struct Flaws {
    /// Ovality e: the cross-section is an ellipse with semi-axes r(1 + e) along the nozzle frame's x and r(1 − e)
    /// along y (0.01: ±1 %).
    pub ovality: f64,
    /// Dents.
    pub dents: Vec<Dent>,
}

impl Flaws {
    /// The radius on which the rendered wall places a point at (x, y, z) (nozzle frame, z ≤ 0 below the exit): the
    /// elliptical radius, plus the dents, which push the wall inward where they are.
    pub fn effective_radius(&self, x: f64, y: f64, z: f64) -> f64 {
        // The ray marcher calls this at every step: a round, undented nozzle skips the atan2 and the divisions.
        if self.ovality == 0.0 && self.dents.is_empty() {
            return (x * x + y * y).sqrt();
        }
        let e = self.ovality;
        let base = ((x / (1.0 + e)).powi(2) + (y / (1.0 - e)).powi(2)).sqrt();
        let theta = y.atan2(x);
        let dents: f64 = self
            .dents
            .iter()
            .map(|d| {
                let dth =
                    (theta - d.azimuth + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
                let s2 = (base * dth).powi(2) + (-z - d.below_exit).powi(2);
                d.depth * (-0.5 * s2 / (d.width * d.width)).exp()
            })
            .sum();
        base + dents
    }
    /// The oval section's outward unit normal in the plane at the point (x, y) (dents left out).
    pub fn section_normal(&self, x: f64, y: f64) -> Vector3<f64> {
        let e = self.ovality;
        Vector3::new(x / (1.0 + e).powi(2), y / (1.0 - e).powi(2), 0.0).normalize()
    }

    /// The true radius (m) at azimuth `theta` of a wall surface whose nominal radius is `r`, ignoring dents.
    pub fn radius_at(&self, r: f64, theta: f64) -> f64 {
        let e = self.ovality;
        r / ((theta.cos() / (1.0 + e)).powi(2) + (theta.sin() / (1.0 - e)).powi(2)).sqrt()
    }
}

/// What to render.
#[derive(Debug, Clone, PartialEq)]
pub struct SynthParams {
    /// The target (its nozzle profile as wanted).
    pub target: Target,
    /// Distance from the camera to the rim centre (full view) or to the chosen rim point (close-up) (m).
    pub distance: f64,
    /// Angle between the nozzle axis and the direction back toward the camera (rad).
    pub tilt: f64,
    /// Direction of the tilt about the optical axis (rad).
    pub tilt_azimuth: f64,
    /// A wrist-camera close-up of one rim point instead of the whole exit.
    pub closeup: bool,
    /// Background.
    pub background: Background,
    /// Image size (px).
    pub resolution: (usize, usize),
    /// Random seed (noise, drop-outs).
    pub seed: u64,
    /// Sensor model.
    pub sensor: SensorModel,
    /// Ovality and dents of the rendered nozzle (none by default).
    pub flaws: Flaws,
}

/// A scene as `synth` asks for it: every field optional except the target, with the defaults and checks in one
/// place ([`SceneRequest::resolve`]).
#[derive(Debug, Clone, Default)]
pub struct SceneRequest {
    /// The nozzle profile to render; default the target file's.
    pub profile: Option<crate::models::NozzleProfile>,
    /// Wall thickness (m), in (0, 0.1); default the target's.
    pub wall_thickness: Option<f64>,
    /// Exit half-angle (degrees); default the target's.
    pub exit_angle_deg: Option<f64>,
    /// Image size (px): 848×480 or 1280×720 (the D435's modes the intrinsics know).
    pub resolution: (usize, usize),
    /// A close-up of one rim point.
    pub closeup: bool,
    /// Distance (m); default seeded ([`seeded_view`]).
    pub distance: Option<f64>,
    /// Tilt (degrees) in [0, 85]; default seeded.
    pub tilt_deg: Option<f64>,
    /// Background.
    pub background: Background,
    /// Random seed.
    pub seed: u64,
    /// The clean ray cast without noise or artefacts.
    pub clean: bool,
    /// Ovality within ±0.1; default 0.
    pub ovality: Option<f64>,
    /// Specular drop-out rate in [0, 1]; default 0.
    pub specular_dropout: Option<f64>,
    /// Dents.
    pub dents: Vec<Dent>,
}

impl SceneRequest {
    /// The render parameters for `target`, or which value is out of range.
    pub fn resolve(&self, target: &Target) -> Result<SynthParams, crate::error::ValueError> {
        use crate::error::ValueError;
        let mut target = target.clone();
        if let Some(p) = self.profile {
            target = target.with_profile(p).map_err(|e| ValueError(format!("--profile: {e}")))?;
        }
        if self.wall_thickness.is_some_and(|w| !(w > 0.0 && w < 0.1)) {
            return Err(ValueError("--wall-thickness must be in (0, 0.1) m".into()));
        }
        target = target
            .with_contour(self.wall_thickness, self.exit_angle_deg.map(f64::to_radians))
            .map_err(|e| ValueError(format!("--wall-thickness/--exit-angle-deg: {e}")))?;
        if !matches!(self.resolution, (848, 480) | (1280, 720)) {
            let (w, h) = self.resolution;
            return Err(ValueError(format!("--resolution: expected 848x480 or 1280x720, got {w}x{h}")));
        }
        let (distance, tilt, tilt_azimuth) =
            seeded_view(&target, self.closeup, self.seed, self.distance, self.tilt_deg);
        if self.ovality.is_some_and(|e| !(-0.1..0.1).contains(&e))
            || self.specular_dropout.is_some_and(|r| !(0.0..=1.0).contains(&r))
        {
            return Err(ValueError("--ovality must be within ±0.1 and --specular-dropout within [0, 1]".into()));
        }
        if !(distance > 0.0 && distance.is_finite() && (0.0..=85.0).contains(&tilt)) {
            return Err(ValueError("--distance must be positive and --tilt-deg within [0, 85]".into()));
        }
        Ok(SynthParams {
            target,
            distance,
            tilt: tilt.to_radians(),
            tilt_azimuth,
            closeup: self.closeup,
            background: self.background,
            resolution: self.resolution,
            seed: self.seed,
            sensor: SensorModel {
                artefacts: !self.clean,
                specular_dropout: self.specular_dropout.unwrap_or(0.0),
                ..Default::default()
            },
            flaws: Flaws { ovality: self.ovality.unwrap_or(0.0), dents: self.dents.clone() },
        })
    }
}

impl SynthParams {
    /// A full-view scene of `target` in front of the lab wall and floor at `distance` (m), tilted by `tilt` (rad)
    /// toward `tilt_azimuth` (rad): the default sensor, no flaws, 848×480, seed 1.
    pub fn lab(target: &Target, distance: f64, tilt: f64, tilt_azimuth: f64) -> Self {
        SynthParams {
            target: target.clone(),
            distance,
            tilt,
            tilt_azimuth,
            closeup: false,
            background: Background::Lab,
            resolution: (848, 480),
            seed: 1,
            sensor: SensorModel::default(),
            flaws: Flaws::default(),
        }
    }
}

/// What [`write_scene`] wrote.
#[derive(Debug, Clone)]
pub struct Written {
    /// The valid points in `PREFIX.ply`.
    pub points: usize,
    /// The files written.
    pub files: Vec<std::path::PathBuf>,
    /// The truth (a nozzle scene) or `None` (a distractor: `PREFIX.negative.json`).
    pub truth: Option<Truth>,
}

/// Renders `p` (a nozzle, or the distractor `negative`) and writes `PREFIX.ply` with its truth (`PREFIX.truth.json`,
/// or `PREFIX.negative.json` for a distractor), plus the organized `PREFIX.pcd` (`pcd`) and `PREFIX-depth.png` with
/// its intrinsics (`png`; always for a distractor).
pub fn write_scene(
    p: &SynthParams,
    negative: Option<Distractor>,
    prefix: &str,
    pcd: bool,
    png: bool,
) -> Result<Written, crate::error::InputError> {
    use crate::cloud::{filter, io};
    use crate::error::InputError;
    let scene = match negative {
        Some(kind) => render_distractor(kind, p),
        None => render(p),
    };
    let organized = scene.cloud();
    let mut cloud = organized.clone();
    filter::remove_invalid(&mut cloud);
    let mut files = vec![std::path::PathBuf::from(format!("{prefix}.ply"))];
    io::write_ply(&files[0], &cloud, &[])?;
    if pcd && negative.is_none() {
        files.push(format!("{prefix}.pcd").into());
        io::write_pcd(files.last().expect("pushed"), &organized)?;
    }
    if png || negative.is_some() {
        scene.write_depth(prefix)?;
        files.push(format!("{prefix}-depth.png").into());
    }
    let (path, json) = match negative {
        Some(kind) => (
            format!("{prefix}.negative.json"),
            serde_json::to_string_pretty(&serde_json::json!({ "negative": kind, "rim": null,
                "target": p.target.name, "note": "a circular edge but no open nozzle: a planner must find no rim",
                "distance": p.distance, "tilt_deg": p.tilt.to_degrees(), "seed": p.seed,
                "intrinsics": scene.intrinsics })),
        ),
        None => (format!("{prefix}.truth.json"), serde_json::to_string_pretty(&scene.truth)),
    };
    if negative.is_none() {
        // A setup whose robot base sits where the testbed's would for this view (`plan --setup PREFIX-setup.toml`).
        let setup = format!("{prefix}-setup.toml");
        let key = crate::models::target_key(&p.target.name);
        std::fs::write(&setup, crate::reachability::testbed_for_view(scene.truth.rim.center, &key))
            .map_err(|e| InputError::invalid(&setup, format!("cannot write: {e}")))?;
        files.push(setup.into());
    }
    std::fs::write(&path, json.expect("serialisable"))
        .map_err(|e| InputError::invalid(&path, format!("cannot write: {e}")))?;
    files.push(path.into());
    Ok(Written { points: cloud.len(), files, truth: negative.is_none().then_some(scene.truth) })
}

pub use crate::cloud::sensor::d435_intrinsics;

/// Ground truth of a scene (camera optical frame, metres; axis out of the exit).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Truth {
    /// Target name.
    pub target: String,
    /// The rim.
    pub rim: RimTruth,
    /// Nozzle (target) frame to camera: x_cam = R x_nozzle + t.
    pub nozzle_to_camera: PoseTruth,
    /// Intrinsics used.
    pub intrinsics: Intrinsics,
    /// Valid pixels per surface after artefacts.
    pub counts: std::collections::BTreeMap<String, usize>,
    /// Render parameters.
    pub params: ParamsTruth,
}

/// The rim's truth.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RimTruth {
    /// Exit-plane centre (m, camera frame).
    pub center: [f64; 3],
    /// Unit axis out of the exit (camera frame).
    pub axis: [f64; 3],
    /// Inner radius at the exit (m).
    pub inner_radius: f64,
    /// Outer radius at the exit (m).
    pub outer_radius: f64,
    /// Wall thickness (m).
    pub wall_thickness: f64,
    /// Inner wall's angle to the axis at the exit (degrees).
    pub exit_half_angle_deg: f64,
}

/// A pose as rotation matrix, translation and quaternion.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PoseTruth {
    /// Rotation (rows).
    pub rotation: [[f64; 3]; 3],
    /// Translation (m).
    pub translation: [f64; 3],
    /// Quaternion x y z w.
    pub quaternion_xyzw: [f64; 4],
}

/// The render parameters, for the truth file.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ParamsTruth {
    /// Profile of the nozzle.
    pub profile: crate::models::NozzleProfile,
    /// Distance (m).
    pub distance: f64,
    /// Tilt (degrees).
    pub tilt_deg: f64,
    /// Close-up.
    pub closeup: bool,
    /// Background.
    pub background: Background,
    /// Seed.
    pub seed: u64,
    /// Sensor model.
    pub sensor: SensorModel,
    /// Ovality and dents.
    pub flaws: Flaws,
}

/// A rendered frame.
#[derive(Debug, Clone)]
pub struct Scene {
    /// Depth image in depth units (0 = no depth), row-major.
    pub depth: Vec<u16>,
    /// Surface label per pixel (of the clean ray cast).
    pub labels: Vec<u8>,
    /// Clean ray-cast points (m, camera frame; NaN where nothing was hit), before noise and quantisation.
    pub clean: Vec<[f64; 3]>,
    /// Intrinsics.
    pub intrinsics: Intrinsics,
    /// Ground truth.
    pub truth: Truth,
    /// Nozzle → camera rotation and translation.
    pub rotation: Matrix3<f64>,
    /// Nozzle → camera translation.
    pub translation: Vector3<f64>,
}

impl Scene {
    /// Writes `PREFIX-depth.png` (16-bit, the depth unit) and `PREFIX-intrinsics.json`.
    pub fn write_depth(&self, prefix: &str) -> Result<(), crate::error::InputError> {
        let i = &self.intrinsics;
        crate::cloud::io::write_depth_png(
            std::path::Path::new(&format!("{prefix}-depth.png")),
            &self.depth,
            i.width,
            i.height,
        )?;
        let path = format!("{prefix}-intrinsics.json");
        let intr = serde_json::to_string_pretty(i).expect("serialisable");
        std::fs::write(&path, intr).map_err(|e| crate::error::InputError::invalid(&path, format!("cannot write: {e}")))
    }

    /// The organized point cloud of the (noisy) depth image.
    pub fn cloud(&self) -> PointCloud {
        let i = &self.intrinsics;
        crate::cloud::io::depth_to_cloud(&self.depth, i.width, i.height, i)
    }
}

/// Nozzle-frame geometry for ray casting.
struct Geometry<'a> {
    t: &'a Target,
    flaws: &'a Flaws,
    r_out_exit: f64,
    r_max: f64,
    case_radius: f64,
    case_z: [f64; 2],
}

impl Geometry<'_> {
    fn r_in(&self, z: f64) -> f64 {
        self.t.nozzle.inner_radius(-z)
    }
    fn r_out(&self, z: f64) -> f64 {
        self.r_in(z) + self.t.nozzle.wall_thickness / self.t.nozzle.half_angle(-z).cos()
    }
    fn rho(&self, p: &Vector3<f64>) -> f64 {
        self.flaws.effective_radius(p.x, p.y, p.z)
    }
    /// A lower bound on the distance from p (nozzle frame) to the wall solid; 0 inside it.
    fn wall_distance(&self, p: &Vector3<f64>) -> f64 {
        let rho = self.rho(p);
        let l = self.t.nozzle.length;
        let z = p.z.clamp(-l, 0.0);
        let (ri, ro) = (self.r_in(z), self.r_out(z));
        let d_rho = if rho < ri {
            ri - rho
        } else if rho > ro {
            rho - ro
        } else {
            0.0
        };
        // cos of the steepest contour angle bounds the normal distance from the radial one.
        let d_side = d_rho * 0.5;
        let dz = if p.z > 0.0 {
            p.z
        } else if p.z < -l {
            -l - p.z
        } else {
            0.0
        };
        (d_side * d_side + dz * dz).sqrt()
    }
    fn in_wall(&self, p: &Vector3<f64>) -> bool {
        let l = self.t.nozzle.length;
        if p.z > 0.0 || p.z < -l {
            return false;
        }
        let rho = self.rho(p);
        rho >= self.r_in(p.z) && rho <= self.r_out(p.z)
    }
    /// Signed distance to the capsule case (aft pole at z = case_z[0], forward pole at case_z[1]).
    fn case_sdf(&self, p: &Vector3<f64>) -> f64 {
        let r = self.case_radius;
        let (a, b) = (self.case_z[0] - r, self.case_z[1] + r);
        let zc = p.z.clamp(b.min(a), a.max(b));
        (Vector3::new(p.x, p.y, p.z - zc)).norm() - r
    }
    /// The wall surface at a boundary point p: label and outward normal (nozzle frame).
    fn classify(&self, p: &Vector3<f64>) -> (u8, Vector3<f64>) {
        let rho = self.rho(p).max(1e-12);
        let z = p.z.clamp(-self.t.nozzle.length, 0.0);
        let (ri, ro) = (self.r_in(z), self.r_out(z));
        let a = self.t.nozzle.half_angle(-z);
        // The ellipse's outward normal in the plane (the dents' slopes are left out of the normal).
        let e_r = self.flaws.section_normal(p.x, p.y);
        let radial_out = e_r * a.cos() - Vector3::z() * a.sin();
        let candidates = [
            ((rho - ri).abs() * a.cos(), label::INNER, -radial_out),
            ((rho - ro).abs() * a.cos(), label::OUTER, radial_out),
            (p.z.abs(), label::RIM, Vector3::z()),
        ];
        let best = candidates.iter().min_by(|x, y| x.0.total_cmp(&y.0)).expect("three candidates");
        (best.1, best.2)
    }
}

/// Renders a scene.
pub fn render(p: &SynthParams) -> Scene {
    let t = &p.target;
    let case = t.case.unwrap_or(crate::models::target::Case {
        diameter: 2.2 * t.nozzle.exit_radius,
        overall_length: t.nozzle.length + 3.0 * t.nozzle.exit_radius,
    });
    let case_len = (case.overall_length - t.nozzle.length).max(case.diameter);
    let g = Geometry {
        t,
        flaws: &p.flaws,
        r_out_exit: t.nozzle.exit_radius + t.nozzle.wall_thickness / t.nozzle.exit_half_angle.cos(),
        r_max: t.nozzle.exit_radius * 1.5 + t.nozzle.wall_thickness * 4.0,
        case_radius: case.diameter / 2.0,
        case_z: [-t.nozzle.length, -t.nozzle.length - case_len],
    };
    // One rim point (on the side of +x_n, mid-wall) on the optical axis for a close-up.
    let (rot, translation) = pose(p, 0.5 * (t.nozzle.exit_radius + g.r_out_exit));
    let origin_n = rot.transpose() * (-translation);
    let rim = RimTruth {
        center: translation.into(),
        axis: (rot * Vector3::z()).into(),
        inner_radius: t.nozzle.exit_radius,
        outer_radius: g.r_out_exit,
        wall_thickness: t.nozzle.wall_thickness,
        exit_half_angle_deg: t.nozzle.exit_half_angle.to_degrees(),
    };
    trace(p, rot, translation, rim, |d_n, t_max| cast_target(&g, &origin_n, d_n, t_max))
}

/// The target's pose: its axis points back toward the camera, tilted by `tilt` about a direction at
/// `tilt_azimuth`; the exit centre (or, for a close-up, the rim point at `closeup_radius` on +x) at `distance` on
/// the optical axis. Returns the nozzle-to-camera rotation and translation.
fn pose(p: &SynthParams, closeup_radius: f64) -> (Matrix3<f64>, Vector3<f64>) {
    let tilt_axis = Vector3::new(p.tilt_azimuth.cos(), p.tilt_azimuth.sin(), 0.0);
    let axis_cam = Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(tilt_axis), p.tilt) * -Vector3::z();
    let (x_n, y_n) = crate::geometry::tangent_basis(&axis_cam);
    let rot = Matrix3::from_columns(&[x_n, y_n, axis_cam]);
    let on_axis = Vector3::new(0.0, 0.0, p.distance);
    let translation = if p.closeup { on_axis - rot * Vector3::new(closeup_radius, 0.0, 0.0) } else { on_axis };
    (rot, translation)
}

/// Ray-casts every pixel against the background and `hit(ray in the nozzle frame, nearest t so far)` (which
/// returns t, label and the normal in the nozzle frame), applies the sensor and fills the truth.
fn trace(
    p: &SynthParams,
    rot: Matrix3<f64>,
    translation: Vector3<f64>,
    rim: RimTruth,
    hit: impl Fn(&Vector3<f64>, f64) -> Option<(f64, u8, Vector3<f64>)>,
) -> Scene {
    let (w, h) = p.resolution;
    let intr = d435_intrinsics(w, h);
    let rot_t = rot.transpose();
    let wall_z = translation.z + 1.0;
    let floor_y = 0.6;
    let mut depth_m = vec![f64::NAN; w * h];
    let mut labels = vec![label::NONE; w * h];
    let mut normals = vec![Vector3::zeros(); w * h];
    let mut clean = vec![[f64::NAN; 3]; w * h];
    for v in 0..h {
        for u in 0..w {
            let d_cam = Vector3::new((u as f64 - intr.cx) / intr.fx, (v as f64 - intr.cy) / intr.fy, 1.0).normalize();
            let mut best = (f64::INFINITY, label::NONE, Vector3::zeros());
            // Background planes (camera frame).
            if p.background != Background::None && d_cam.z > 0.0 {
                best = (wall_z / d_cam.z, label::BACKGROUND, -Vector3::z());
            }
            if p.background == Background::Lab && d_cam.y > 0.0 && floor_y / d_cam.y < best.0 {
                best = (floor_y / d_cam.y, label::BACKGROUND, -Vector3::y());
            }
            if let Some(x) = hit(&(rot_t * d_cam), best.0) {
                best = (x.0, x.1, rot * x.2);
            }
            if best.0.is_finite() {
                let i = v * w + u;
                let pt = d_cam * best.0;
                depth_m[i] = pt.z;
                labels[i] = best.1;
                normals[i] = best.2;
                clean[i] = [pt.x, pt.y, pt.z];
            }
        }
    }
    let depth = apply_sensor(&depth_m, &labels, &normals, &intr, &p.sensor, p.seed, w, h);
    let mut counts = std::collections::BTreeMap::new();
    for (i, d) in depth.iter().enumerate() {
        if *d != 0 {
            *counts.entry(label::NAMES[labels[i] as usize].to_string()).or_insert(0) += 1;
        }
    }
    let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(rot));
    let truth = Truth {
        target: p.target.name.clone(),
        rim,
        nozzle_to_camera: PoseTruth {
            rotation: std::array::from_fn(|r| std::array::from_fn(|c| rot[(r, c)])),
            translation: translation.into(),
            quaternion_xyzw: [q.i, q.j, q.k, q.w],
        },
        intrinsics: intr,
        counts,
        params: ParamsTruth {
            profile: p.target.nozzle.profile,
            distance: p.distance,
            tilt_deg: p.tilt.to_degrees(),
            closeup: p.closeup,
            background: p.background,
            seed: p.seed,
            sensor: p.sensor,
            flaws: p.flaws.clone(),
        },
    };
    Scene { depth, labels, clean, intrinsics: intr, truth, rotation: rot, translation }
}

/// First hit of the ray (nozzle frame) on the nozzle wall or the case before `t_max`: (t, label, normal).
fn cast_target(g: &Geometry, o: &Vector3<f64>, d: &Vector3<f64>, t_max: f64) -> Option<(f64, u8, Vector3<f64>)> {
    // Bounding cylinder of the whole target about the axis, radius max(case, nozzle).
    let big = g.r_max.max(g.case_radius) * 1.05;
    let (a, b, c) = (d.x * d.x + d.y * d.y, 2.0 * (o.x * d.x + o.y * d.y), o.x * o.x + o.y * o.y - big * big);
    let (t0, t1) = if a < 1e-15 {
        if c > 0.0 { return None } else { (0.0, t_max.min(1e3)) }
    } else {
        let disc = b * b - 4.0 * a * c;
        if disc < 0.0 {
            return None;
        }
        let s = disc.sqrt();
        ((-b - s) / (2.0 * a), (-b + s) / (2.0 * a))
    };
    let (mut t, t_end) = (t0.max(0.0), t1.min(t_max));
    if t >= t_end {
        return None;
    }
    let min_step = 0.25 * g.t.nozzle.wall_thickness.min(0.002);
    let mut t_prev = t;
    for _ in 0..20_000 {
        if t > t_end {
            return None;
        }
        let p = o + d * t;
        let dc = g.case_sdf(&p);
        if dc <= 1e-7 {
            let n = {
                let r = g.case_radius;
                let (za, zb) = (g.case_z[0] - r, g.case_z[1] + r);
                let zc = p.z.clamp(zb.min(za), za.max(zb));
                Vector3::new(p.x, p.y, p.z - zc).normalize()
            };
            return Some((t, label::CASE, n));
        }
        if g.in_wall(&p) {
            // Bisection between the previous outside point and this one.
            let (mut lo, mut hi) = (t_prev, t);
            for _ in 0..60 {
                let mid = 0.5 * (lo + hi);
                if g.in_wall(&(o + d * mid)) {
                    hi = mid;
                } else {
                    lo = mid;
                }
            }
            let hit = o + d * hi;
            let (lab, n) = g.classify(&hit);
            return Some((hi, lab, n));
        }
        let step = g.wall_distance(&p).min(dc).max(min_step);
        t_prev = t;
        t += step;
    }
    None
}

#[allow(clippy::too_many_arguments)]
fn apply_sensor(
    depth: &[f64],
    labels: &[u8],
    normals: &[Vector3<f64>],
    intr: &Intrinsics,
    s: &SensorModel,
    seed: u64,
    w: usize,
    h: usize,
) -> Vec<u16> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let f = intr.fx;
    let z_min = f * s.baseline / s.max_disparity;
    let mut z = depth.to_vec();
    if s.artefacts {
        // Grazing incidence and random drop-outs; noise along the ray (as a depth perturbation).
        for v in 0..h {
            for u in 0..w {
                let i = v * w + u;
                if !z[i].is_finite() {
                    continue;
                }
                let ray = Vector3::new((u as f64 - intr.cx) / f, (v as f64 - intr.cy) / intr.fy, 1.0).normalize();
                let cos_inc = (-ray).dot(&normals[i]).abs();
                let metal = matches!(labels[i], label::INNER | label::OUTER | label::RIM | label::CASE);
                let rate = if metal { s.dropout_metal } else { s.dropout_other };
                let specular =
                    metal && cos_inc > s.specular_cone.cos() && rng.random_range(0.0..1.0) < s.specular_dropout;
                if cos_inc < s.grazing_limit.cos() || rng.random_range(0.0..1.0) < rate || specular {
                    z[i] = f64::NAN;
                    continue;
                }
                let sigma = s.depth_sigma(z[i], f);
                z[i] += sigma * gaussian(&mut rng);
            }
        }
        // Flying pixels at depth edges, and the invalid band left of near objects.
        let clean = z.clone();
        for v in 0..h {
            for u in 1..w {
                let (a, b) = (clean[v * w + u - 1], clean[v * w + u]);
                if !(a.is_finite() && b.is_finite()) {
                    continue;
                }
                let (near, far) = (a.min(b), a.max(b));
                if far - near > 0.05 * near {
                    // Flying pixel: the pixel on the far side takes a depth between the two, half the time.
                    let i = if a > b { v * w + u - 1 } else { v * w + u };
                    if rng.random_range(0.0..1.0) < 0.5 {
                        let mix = rng.random_range(0.2..0.8);
                        z[i] = near + mix * (far - near);
                    }
                    if a > b {
                        // Far on the left, near object starting here: the left camera cannot see the band.
                        let band = (s.baseline * f * (1.0 / near - 1.0 / far)).round() as usize;
                        for k in 1..=band.min(u) {
                            z[v * w + u - k] = f64::NAN;
                        }
                    }
                }
            }
        }
    }
    z.iter()
        .map(|&d| {
            if !d.is_finite() || d < z_min { 0 } else { (d / s.depth_unit).round().clamp(0.0, u16::MAX as f64) as u16 }
        })
        .collect()
}

fn gaussian(rng: &mut impl Rng) -> f64 {
    let u1: f64 = rng.random_range(1e-12..1.0);
    let u2: f64 = rng.random_range(0.0..1.0);
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// Scenes with a circular edge but no open nozzle: what a planner that trusts circles would grasp by mistake.
/// Each is sized by the target's exit radius r and wall t and posed like a nozzle (its "exit" facing the camera,
/// tilted), with the same sensor artefacts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Distractor {
    /// A 10 mm plate with a hole of radius r.
    HoleInWall,
    /// A closed can of radius r + t with its lid recessed 3 mm below the rim.
    ClosedCan,
    /// A 5 mm disk of radius r + t.
    Disk,
    /// A torus (ring) of inner radius r, tube radius 0.2 r: a circle with nothing behind it.
    Torus,
    /// An upturned bowl: a dome with a foot ring of radius r on top.
    UpturnedBowl,
    /// Three boxes of the rim's size.
    Boxes,
    /// Boxes, balls and a lying cylinder.
    Clutter,
}

/// Every distractor.
pub const DISTRACTORS: [Distractor; 7] = [
    Distractor::HoleInWall,
    Distractor::ClosedCan,
    Distractor::Disk,
    Distractor::Torus,
    Distractor::UpturnedBowl,
    Distractor::Boxes,
    Distractor::Clutter,
];

fn sdf_box(p: &Vector3<f64>, c: Vector3<f64>, h: Vector3<f64>) -> f64 {
    let q = (p - c).abs() - h;
    q.map(|x| x.max(0.0)).norm() + q.max().min(0.0)
}

/// A capped cylinder about z: radius r, z in [z0, z1].
fn sdf_cyl(p: &Vector3<f64>, r: f64, z0: f64, z1: f64) -> f64 {
    let d = [p.xy().norm() - r, (p.z - 0.5 * (z0 + z1)).abs() - 0.5 * (z1 - z0)];
    d[0].max(d[1]).min(0.0) + (d[0].max(0.0).hypot(d[1].max(0.0)))
}

fn distractor_sdf(kind: Distractor, r: f64, t: f64, p: &Vector3<f64>) -> f64 {
    match kind {
        Distractor::HoleInWall => {
            sdf_box(p, Vector3::new(0.0, 0.0, -0.005), Vector3::new(3.0 * r, 3.0 * r, 0.005)).max(r - p.xy().norm())
        }
        Distractor::ClosedCan => sdf_cyl(p, r + t, -1.5 * r, 0.0).max(-sdf_cyl(p, r, -0.003, 0.01)),
        Distractor::Disk => sdf_cyl(p, r + t, -0.005, 0.0),
        Distractor::Torus => {
            let a = 0.2 * r;
            (p.xy().norm() - (r + a)).hypot(p.z + a) - a
        }
        Distractor::UpturnedBowl => {
            let rs = 2.0 * r;
            let foot = sdf_cyl(p, r + t, -0.008, 0.0).max(-sdf_cyl(p, r, -0.02, 0.01));
            let dome = ((p - Vector3::new(0.0, 0.0, -0.008 - rs)).norm() - rs).max(-0.008 - 0.5 * rs - p.z);
            foot.min(dome)
        }
        Distractor::Boxes => [(-1.2, 0.0, 0.0), (0.3, 0.8, -0.4), (0.9, -0.7, -0.2)]
            .iter()
            .map(|&(x, y, z)| sdf_box(p, Vector3::new(x * r, y * r, z * r - 0.4 * r), Vector3::repeat(0.4 * r)))
            .fold(f64::INFINITY, f64::min),
        Distractor::Clutter => {
            let b = sdf_box(p, Vector3::new(-r, 0.3 * r, -0.5 * r), Vector3::new(0.5 * r, 0.3 * r, 0.5 * r));
            let s1 = (p - Vector3::new(0.6 * r, -0.6 * r, -0.4 * r)).norm() - 0.4 * r;
            let s2 = (p - Vector3::new(0.2 * r, 0.9 * r, -0.3 * r)).norm() - 0.3 * r;
            // A cylinder lying on its side (axis along x): its round end faces sideways.
            let q = Vector3::new(p.y - 0.0, p.z + 0.9 * r, p.x - 0.4 * r);
            let c = sdf_cyl(&q, 0.35 * r, -0.8 * r, 0.8 * r);
            b.min(s1).min(s2).min(c)
        }
    }
}

/// Renders a distractor scene posed as `p` would pose the target (its exit plane where the rim would be). The
/// truth's `rim` records where a rim of the target's size would be; there is none.
pub fn render_distractor(kind: Distractor, p: &SynthParams) -> Scene {
    let (r, wt) = (p.target.nozzle.exit_radius, p.target.nozzle.wall_thickness);
    let (rot, translation) = pose(p, r + 0.5 * wt);
    let origin = rot.transpose() * (-translation);
    let reach = 6.0 * r + 0.1;
    let sdf = |q: &Vector3<f64>| distractor_sdf(kind, r, wt, q);
    let rim = RimTruth {
        center: translation.into(),
        axis: (rot * Vector3::z()).into(),
        inner_radius: r,
        outer_radius: r + wt,
        wall_thickness: wt,
        exit_half_angle_deg: 0.0,
    };
    trace(p, rot, translation, rim, |d_n, t_max| {
        // Sphere tracing from where the ray enters the ball of `reach` about the object.
        let oc = origin.dot(d_n);
        let disc = oc * oc - (origin.norm_squared() - reach * reach);
        if disc <= 0.0 {
            return None;
        }
        let (mut s, s_end) = ((-oc - disc.sqrt()).max(0.0), (-oc + disc.sqrt()).min(t_max));
        for _ in 0..400 {
            if s > s_end {
                return None;
            }
            let q = origin + d_n * s;
            let f = sdf(&q);
            if f < 1e-5 {
                let g = |dx: Vector3<f64>| sdf(&(q + dx * 1e-5)) - sdf(&(q - dx * 1e-5));
                return Some((
                    s,
                    label::CASE,
                    Vector3::new(g(Vector3::x()), g(Vector3::y()), g(Vector3::z())).normalize(),
                ));
            }
            s += f.max(2e-5);
        }
        None
    })
}
