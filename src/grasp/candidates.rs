//! Candidate pinches around the fitted rim: azimuth on the rim × insertion depth below the exit × gripper yaw ψ.
//!
//! Contact positions, normals and curvatures come from the target model placed at the fitted rim (the wall is
//! too thin for a D435 to see both faces, so a method that needs to see both contacts finds none). Where the cloud
//! sees a contact's face, the local curvature measured there is reported beside the model's.

use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, Unit, UnitQuaternion, Vector3};
use serde::Serialize;

use crate::geometry::tangent_basis;
use crate::gripper::Gripper;
use crate::models::{Target, WallSite};
use crate::segment::{Rim, Source};

/// Which face of the wall a finger presses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Side {
    /// The convex outer face.
    Outer,
    /// The concave inner face (inside the bell).
    Inner,
}

/// One finger's contact (camera frame).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ContactPoint {
    /// Face of the wall.
    pub side: Side,
    /// Contact point on the wall face (m).
    pub position: [f64; 3],
    /// Unit surface normal out of the wall material at the contact.
    pub normal: [f64; 3],
    /// Principal curvatures of the wall face from the model (1/m): [hoop, meridian]; concave negative.
    pub curvatures: [f64; 2],
    /// Whether the cloud sees this face at the contact (points within the noise band of it).
    pub observed: bool,
    /// Principal curvatures (k1 ≥ k2, 1/m, positive convex seen from outside the material) measured in the cloud,
    /// when observed and a surface fit succeeded.
    pub measured_curvatures: Option<[f64; 2]>,
    /// 1-σ uncertainty of the measured curvatures (1/m).
    pub measured_curvature_sigma: Option<f64>,
    /// Where each quantity of this contact came from (measured in the frame or the target model).
    pub source: ContactSource,
}

/// Sources of a contact's quantities.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct ContactSource {
    /// The wall's radius and thickness that place the contact.
    pub position: Source,
    /// The contour (half-angle) that gives the normal.
    pub normal: Source,
    /// The radius that gives the hoop curvature used in the stability score.
    pub curvature: Source,
}

impl ContactSource {
    /// The sources of a rim's measured wall.
    pub fn of(rim: &Rim) -> Self {
        let w = &rim.wall;
        let both = if w.radius_source == Source::Measured && w.thickness_source == Source::Measured {
            Source::Measured
        } else {
            Source::Model
        };
        Self { position: both, normal: w.contour_source, curvature: w.radius_source }
    }
}

/// Ranges that span the candidate set.
#[derive(Debug, Clone, PartialEq)]
pub struct CandidateParams {
    /// Gripper yaw range ψ (rad).
    pub psi_range: [f64; 2],
    /// ψ step (rad).
    pub psi_step: f64,
    /// Azimuth step around the rim (rad).
    pub azimuth_step: f64,
    /// Number of insertion depths between the shallowest and deepest the pad allows.
    pub depth_count: usize,
    /// Also place candidates on the part of the rim the camera does not see (flagged `observed: false`).
    pub include_inferred: bool,
    /// Palm-face clearance above the exit plane at the deepest insertion (m).
    pub palm_clearance: f64,
}

impl Default for CandidateParams {
    fn default() -> Self {
        Self {
            psi_range: crate::models::defaults::PSI_RANGE_DEG.map(f64::to_radians),
            psi_step: 10f64.to_radians(),
            azimuth_step: 5f64.to_radians(),
            depth_count: 3,
            include_inferred: false,
            palm_clearance: 0.008,
        }
    }
}

/// A candidate grasp.
#[derive(Debug, Clone, PartialEq)]
pub struct Candidate {
    /// Azimuth of the contact about the rim axis (rad), from the rim frame's x.
    pub azimuth: f64,
    /// Depth of the contacts below the exit plane, along the axis (m).
    pub insertion_depth: f64,
    /// Gripper yaw ψ (rad).
    pub psi: f64,
    /// On the arc of the rim the camera sees.
    pub observed: bool,
    /// The wall site in the target frame (for the stability model).
    pub site: WallSite,
    /// TCP pose in the camera frame (z approach, y closing).
    pub tcp: Isometry3<f64>,
    /// Outer and inner contacts.
    pub contacts: [ContactPoint; 2],
    /// Opening between the pads before closing (m).
    pub opening_width: f64,
}

/// The target frame at the fitted rim, in the camera frame: origin at the exit centre, z along the axis, x and y
/// from [`tangent_basis`]; azimuth is measured from x toward y.
pub fn rim_frame(rim: &Rim) -> Isometry3<f64> {
    let n = Vector3::from(rim.axis);
    let (u, v) = tangent_basis(&n);
    let r = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[u, v, n]));
    Isometry3::from_parts(Translation3::from(Vector3::from(rim.center)), UnitQuaternion::from_rotation_matrix(&r))
}

/// The camera depths (m) that a point of the box |x|, |y| ≤ `half_width`, z within `z` (m, the target frame at
/// `rim`, [`rim_frame`]) can have, a micrometre outward (for a scan's f32 depth window): a rigid motion's z is
/// extreme over a box at its corners.
pub fn box_depth_window(rim: &Rim, half_width: f64, z: [f64; 2]) -> [f32; 2] {
    let (frame, h) = (rim_frame(rim), half_width);
    let corners = [-h, h].into_iter().flat_map(|x| [-h, h].into_iter().flat_map(move |y| z.map(|z| [x, y, z])));
    let (lo, hi) = corners
        .map(|[x, y, z]| (frame * Point3::new(x, y, z)).z)
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), z| (lo.min(z), hi.max(z)));
    [(lo - 1e-6) as f32, (hi + 1e-6) as f32]
}

/// Insertion depths (m) the pad allows: from the pad fully on the wall (half its length plus 3 mm) to the palm
/// keeping `palm_clearance` above the rim; `count` evenly spaced.
pub fn insertion_depths(gripper: &Gripper, params: &CandidateParams) -> Vec<f64> {
    let lo = 0.5 * gripper.pad.length + 0.003;
    let hi = gripper.max_insertion(params.palm_clearance);
    if hi < lo || params.depth_count == 0 {
        return Vec::new();
    }
    let n = params.depth_count;
    if n == 1 || hi - lo < 1e-6 {
        return vec![0.5 * (lo + hi)];
    }
    (0..n).map(|i| lo + (hi - lo) * i as f64 / (n - 1) as f64).collect()
}

/// ψ values (rad) over the range in steps, always including 0 when it lies in the range.
pub fn psi_values(params: &CandidateParams) -> Vec<f64> {
    let [a, b] = params.psi_range;
    if params.psi_step <= 0.0 || b - a < 1e-9 {
        return vec![0.5 * (a + b)];
    }
    // Steps anchored at 0, so ψ = 0 is tried whenever the range holds it.
    let k0 = (a / params.psi_step - 1e-9).ceil() as i64;
    let k1 = (b / params.psi_step + 1e-9).floor() as i64;
    let mut v: Vec<f64> = (k0..=k1).map(|k| k as f64 * params.psi_step).collect();
    if v.is_empty() {
        v.push(0.5 * (a + b));
    }
    v
}

/// The gripper's TCP pose at a wall site (all in one frame): y = −normal (outer finger toward inner), z = the
/// approach, down the wall generator at ψ = 0 and turned by ψ about the outward normal.
pub fn tcp_pose(site: &WallSite, psi: f64) -> Isometry3<f64> {
    let y = -site.normal;
    let turn = UnitQuaternion::from_axis_angle(&Unit::new_normalize(site.normal), psi);
    let z = turn * -site.generator;
    let x = y.cross(&z);
    let r = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z]));
    Isometry3::from_parts(Translation3::from(site.point), UnitQuaternion::from_rotation_matrix(&r))
}

/// The candidates at the fitted rim. `observed_bin(azimuth)` tells whether the camera sees the rim there.
pub fn generate(
    rim: &Rim,
    target: &Target,
    gripper: &Gripper,
    params: &CandidateParams,
    observed_bin: impl Fn(f64) -> bool,
) -> Vec<Candidate> {
    generate_where(rim, target, gripper, params, observed_bin, |_, _, _| true)
}

/// The candidates of [`generate`] for which `wanted(azimuth, insertion_depth, psi)` (rad, m, rad) holds, each the
/// same as there and in the same order, without building the others (a tracked frame's held grasps need a few
/// dozen of a frame's ~1,500).
pub fn generate_where(
    rim: &Rim,
    target: &Target,
    gripper: &Gripper,
    params: &CandidateParams,
    observed_bin: impl Fn(f64) -> bool,
    wanted: impl Fn(f64, f64, f64) -> bool,
) -> Vec<Candidate> {
    let frame = rim_frame(rim);
    let t = target.nozzle.wall_thickness;
    // The opening must clear the wall plus twice its measured uncertainty.
    let Some(opening) = gripper.pregrasp_opening(t + 2.0 * rim.wall.thickness_sigma) else { return Vec::new() };
    let source = ContactSource::of(rim);
    let depths = insertion_depths(gripper, params);
    let psis = psi_values(params);
    let radial_shift = rim.radius - target.nozzle.exit_radius;
    let steps = ((std::f64::consts::TAU / params.azimuth_step.max(1e-3)).round() as usize).max(1);
    let mut out = Vec::new();
    for i in 0..steps {
        let azimuth = i as f64 * std::f64::consts::TAU / steps as f64;
        let observed = observed_bin(azimuth);
        if !observed && !params.include_inferred {
            continue;
        }
        for &d in &depths {
            if !psis.iter().any(|&psi| wanted(azimuth, d, psi)) {
                continue;
            }
            // The model wall, moved radially so that its exit edge lies on the fitted rim: on a short arc the fitted
            // centre and radius err together along the arc's bisector, but the fitted circle stays on the points.
            // Where the lip departs from the circle (an oval or dented exit), the wall is followed there.
            let mut site = target.wall_site(d, azimuth);
            site.point += Vector3::new(azimuth.cos(), azimuth.sin(), 0.0) * (radial_shift + rim.lip_offset_at(azimuth));
            let (r1, r2) = (site.hoop_radius + 0.5 * t, site.hoop_radius - 0.5 * t);
            let cam_point = frame * Point3::from(site.point);
            let cam_normal = frame.rotation * site.normal;
            let contacts = [
                ContactPoint {
                    side: Side::Outer,
                    position: (cam_point + cam_normal * (0.5 * t)).coords.into(),
                    normal: cam_normal.into(),
                    curvatures: [1.0 / r1, 0.0],
                    observed: false,
                    measured_curvatures: None,
                    measured_curvature_sigma: None,
                    source,
                },
                ContactPoint {
                    side: Side::Inner,
                    position: (cam_point - cam_normal * (0.5 * t)).coords.into(),
                    normal: (-cam_normal).into(),
                    curvatures: [-1.0 / r2, 0.0],
                    observed: false,
                    measured_curvatures: None,
                    measured_curvature_sigma: None,
                    source,
                },
            ];
            for &psi in psis.iter().filter(|&&psi| wanted(azimuth, d, psi)) {
                out.push(Candidate {
                    azimuth,
                    insertion_depth: d,
                    psi,
                    observed,
                    site,
                    tcp: frame * tcp_pose(&site, psi),
                    contacts: contacts.clone(),
                    opening_width: opening,
                });
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rim() -> Rim {
        Rim::known([0.0, 0.0, 0.6], [0.0, -0.5f64.sin(), -0.5f64.cos()], 0.1885, 0.002)
    }

    #[test]
    fn a_box_s_camera_depths_lie_within_its_corners_window() {
        // Points throughout the box (corners, faces, inside) on a tilted rim: every camera depth inside the window,
        // and the window no wider than the corners' depths and its margin.
        let rim = rim();
        let (h, z) = (0.25, [-0.12, 0.03]);
        let [lo, hi] = box_depth_window(&rim, h, z);
        let frame = rim_frame(&rim);
        let (mut min, mut max) = (f64::INFINITY, f64::NEG_INFINITY);
        for i in 0..=10 {
            for j in 0..=10 {
                for k in 0..=10 {
                    let q = Point3::new(
                        h * (i as f64 / 5.0 - 1.0),
                        h * (j as f64 / 5.0 - 1.0),
                        z[0] + (z[1] - z[0]) * k as f64 / 10.0,
                    );
                    let d = (frame * q).z;
                    assert!(d as f32 >= lo && d as f32 <= hi, "{d} outside {lo}..{hi}");
                    (min, max) = (min.min(d), max.max(d));
                }
            }
        }
        assert!((min - lo as f64).abs() < 1e-5 && (max - hi as f64).abs() < 1e-5, "{min} {max} vs {lo} {hi}");
    }

    #[test]
    fn tcp_frame_follows_the_design_conventions() {
        let t = crate::models::target("star24c").unwrap();
        let site = t.wall_site(0.02, 0.3);
        for psi in [-0.5, 0.0, 0.4] {
            let p = tcp_pose(&site, psi);
            let r = p.rotation.to_rotation_matrix();
            let (x, y, z) = (r * Vector3::x(), r * Vector3::y(), r * Vector3::z());
            assert!((y + site.normal).norm() < 1e-12, "closing points inward");
            assert!((x - y.cross(&z)).norm() < 1e-12);
            assert!(z.dot(&site.normal).abs() < 1e-12, "approach stays in the wall's tangent plane");
            // ψ is the angle from −generator to the approach, right-handed about the outward normal.
            let s = (-site.generator).cross(&z).dot(&site.normal);
            assert!((s.atan2((-site.generator).dot(&z)) - psi).abs() < 1e-12);
        }
    }

    #[test]
    fn contacts_straddle_the_wall_and_the_tcp_sits_between() {
        let t = crate::models::target("star24c").unwrap();
        let g = Gripper::load("robotiq-2f85-sphere10").unwrap();
        let c = generate(&rim(), &t, &g, &CandidateParams::default(), |_| true);
        assert_eq!(c.len(), 72 * 3 * 7);
        for k in &c {
            let [o, i] = [Vector3::from(k.contacts[0].position), Vector3::from(k.contacts[1].position)];
            assert!(((o + i) / 2.0 - k.tcp.translation.vector).norm() < 1e-12);
            assert!(((o - i).norm() - 0.002).abs() < 1e-12);
            let y = k.tcp.rotation * Vector3::y();
            assert!(((i - o).normalize() - y).norm() < 1e-9, "y runs outer → inner");
            // The contacts lie below the exit plane by the insertion depth.
            let h = (k.tcp.translation.vector - Vector3::from(rim().center)).dot(&Vector3::from(rim().axis));
            assert!(h < 0.0);
        }
        let depths = insertion_depths(&g, &CandidateParams::default());
        assert!(depths[0] >= 0.013 - 1e-12 && *depths.last().unwrap() <= 0.06 - 0.01 - 0.008 + 1e-12);
    }

    #[test]
    fn psi_grid_holds_zero_and_stays_in_range() {
        let p = CandidateParams { psi_range: [-0.3, 0.45], psi_step: 0.2, ..Default::default() };
        assert_eq!(psi_values(&p), vec![-0.2, 0.0, 0.2, 0.4]);
        let p = CandidateParams { psi_range: [0.1, 0.1], ..Default::default() };
        assert_eq!(psi_values(&p), vec![0.1]);
    }
}
