//! Targets: parametric nozzle and case geometry, and mass properties computed from a shell mass model (or given).
//!
//! Target frame: origin at the centre of the nozzle exit plane, z along the motor axis pointing out of the exit
//! (the rim axis convention), metres.

use std::path::Path;

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

use crate::error::InputError;
use crate::score::{MassProperties, Material, WallSite};

/// The nozzle's inner contour.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NozzleProfile {
    /// A straight cone from throat to exit.
    Cone,
    /// A parabolic bell: r(z) quadratic in z, matching the throat and exit radii and the exit contour angle.
    Bell,
}

/// Nozzle geometry (m, rad).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Nozzle {
    /// Inner radius at the exit plane (m).
    pub exit_radius: f64,
    /// Throat radius (m).
    pub throat_radius: f64,
    /// Throat-to-exit length along the axis (m).
    pub length: f64,
    /// Wall thickness (m), normal to the wall.
    pub wall_thickness: f64,
    /// Contour shape.
    pub profile: NozzleProfile,
    /// Contour angle at the exit (rad): the inner wall's angle to the axis there.
    pub exit_half_angle: f64,
    /// Wall material.
    pub material: Material,
}

/// Motor case geometry: a thin capsule (cylinder with hemispherical ends) (m).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Case {
    /// Case diameter (m).
    pub diameter: f64,
    /// Forward pole of the case to the nozzle exit plane (m).
    pub overall_length: f64,
}

/// A target: geometry plus mass properties in the target frame.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Target {
    /// Display name.
    pub name: String,
    /// Nozzle geometry.
    pub nozzle: Nozzle,
    /// Case geometry, when modelled.
    pub case: Option<Case>,
    /// Mass, COM (target frame) and inertia about the COM (target axes).
    pub mass: MassProperties,
    /// `"shell mass model"` or `"given"`.
    pub mass_source: &'static str,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct NozzleFile {
    exit_radius: f64,
    throat_radius: f64,
    length: f64,
    wall_thickness: f64,
    #[serde(default = "default_profile")]
    profile: NozzleProfile,
    exit_half_angle_deg: Option<f64>,
    #[serde(default = "default_material")]
    material: String,
}

fn default_profile() -> NozzleProfile {
    NozzleProfile::Cone
}
fn default_material() -> String {
    "aluminium".into()
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct MassModelFile {
    dry_mass: f64,
    #[serde(default = "default_fraction")]
    nozzle_mass_fraction: f64,
}

fn default_fraction() -> f64 {
    0.3
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct MassPropertiesFile {
    mass: f64,
    com: [f64; 3],
    inertia: [[f64; 3]; 3],
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct TargetFile {
    name: String,
    nozzle: NozzleFile,
    case: Option<Case>,
    mass_model: Option<MassModelFile>,
    mass_properties: Option<MassPropertiesFile>,
}

/// Default exit contour angle of a bell (rad): 8°.
pub const DEFAULT_BELL_EXIT_ANGLE: f64 = 8.0 * std::f64::consts::PI / 180.0;

/// A nozzle's inner contour with its constants taken once ([`Nozzle::contour_at`]).
#[derive(Debug, Clone, Copy)]
pub struct ContourAt {
    profile: NozzleProfile,
    exit_radius: f64,
    throat_radius: f64,
    length: f64,
    exit_half_angle: f64,
    /// tan of the exit half-angle.
    tan: f64,
    /// A bell's parabola coefficient (1/m): r(z) = r_e + tan α_e·z + c·z², z = −d.
    bell_c: f64,
}

impl ContourAt {
    /// Inner radius at depth `d` ≥ 0 below the exit plane (z = −d) (m), clamped to the nozzle's length.
    pub fn inner_radius(&self, depth: f64) -> f64 {
        let (re, rt, l) = (self.exit_radius, self.throat_radius, self.length);
        let d = depth.clamp(0.0, l);
        match self.profile {
            NozzleProfile::Cone => re - (re - rt) * d / l,
            NozzleProfile::Bell => {
                let z = -d;
                re + self.tan * z + self.bell_c * z * z
            }
        }
    }

    /// Contour angle to the axis at depth `d` (rad).
    pub fn half_angle(&self, depth: f64) -> f64 {
        match self.profile {
            NozzleProfile::Cone => self.exit_half_angle,
            NozzleProfile::Bell => {
                let z = -depth.clamp(0.0, self.length);
                (self.tan + 2.0 * self.bell_c * z).atan()
            }
        }
    }
}

impl Nozzle {
    /// Inner radius at depth `d` ≥ 0 below the exit plane (z = −d) (m).
    pub fn inner_radius(&self, depth: f64) -> f64 {
        self.contour_at().inner_radius(depth)
    }

    /// Contour angle to the axis at depth `d` (rad).
    pub fn half_angle(&self, depth: f64) -> f64 {
        self.contour_at().half_angle(depth)
    }

    /// [`Self::inner_radius`] and [`Self::half_angle`] with the contour's constants (a bell's tangents) taken
    /// once, for loops over many depths: the same values, bit for bit.
    pub fn contour_at(&self) -> ContourAt {
        let (re, rt, l) = (self.exit_radius, self.throat_radius, self.length);
        let tan = self.exit_half_angle.tan();
        let bell_c = match self.profile {
            NozzleProfile::Cone => 0.0,
            NozzleProfile::Bell => (rt - re + tan * l) / (l * l),
        };
        ContourAt {
            profile: self.profile,
            exit_radius: re,
            throat_radius: rt,
            length: l,
            exit_half_angle: self.exit_half_angle,
            tan,
            bell_c,
        }
    }

    /// The inner contour as (z, r) points from throat to exit (m).
    pub fn contour(&self, n: usize) -> Vec<(f64, f64)> {
        (0..=n)
            .map(|i| {
                let d = self.length * (1.0 - i as f64 / n as f64);
                (-d, self.inner_radius(d))
            })
            .collect()
    }

    fn validate(&self) -> Result<(), String> {
        let pos = |v: f64, f: &str| -> Result<(), String> {
            if v.is_finite() && v > 0.0 { Ok(()) } else { Err(format!("nozzle.{f} must be positive (m), got {v}")) }
        };
        pos(self.exit_radius, "exit_radius")?;
        pos(self.throat_radius, "throat_radius")?;
        pos(self.length, "length")?;
        pos(self.wall_thickness, "wall_thickness")?;
        if self.throat_radius >= self.exit_radius {
            return Err("nozzle.throat_radius must be smaller than nozzle.exit_radius".into());
        }
        if self.profile == NozzleProfile::Bell {
            let a0 = self.half_angle(self.length);
            if !(self.exit_half_angle > 0.0 && a0 > self.exit_half_angle && a0 < 1.4) {
                return Err(format!(
                    "nozzle.exit_half_angle_deg {:.1}° gives no monotonic bell for these radii and length",
                    self.exit_half_angle.to_degrees()
                ));
            }
        }
        Ok(())
    }
}

/// Ring masses of a thin shell of revolution along a (z, r) polyline, mass spread uniformly over its area.
fn shell_rings(points: &[(f64, f64)], mass: f64, per_segment: usize) -> Vec<(f64, f64, f64)> {
    let mut rings = Vec::new();
    for w in points.windows(2) {
        let ((z0, r0), (z1, r1)) = (w[0], w[1]);
        let len = (z1 - z0).hypot(r1 - r0);
        for i in 0..per_segment {
            let t = (i as f64 + 0.5) / per_segment as f64;
            let (z, r) = (z0 + (z1 - z0) * t, r0 + (r1 - r0) * t);
            rings.push((z, r, r * len / per_segment as f64));
        }
    }
    let area: f64 = rings.iter().map(|r| r.2).sum();
    rings.iter_mut().for_each(|r| r.2 *= mass / area);
    rings
}

/// The case as a capsule profile from its aft pole at z = `z_aft` forward (−z) over `length` (m).
fn capsule_profile(radius: f64, length: f64, z_aft: f64) -> Vec<(f64, f64)> {
    let h = (length - 2.0 * radius).max(0.0);
    let (ca, cf) = (z_aft - radius, z_aft - radius - h);
    let n = 60;
    let mut pts = Vec::with_capacity(2 * n + 2);
    for i in 0..=n {
        let th = std::f64::consts::FRAC_PI_2 * i as f64 / n as f64;
        pts.push((ca + radius * th.cos(), radius * th.sin()));
    }
    for i in 0..=n {
        let th = std::f64::consts::FRAC_PI_2 * (1.0 + i as f64 / n as f64);
        pts.push((cf + radius * th.cos(), radius * th.sin()));
    }
    pts
}

/// Mass properties of thin axisymmetric shells from rings (z, r, m): COM on the axis, inertia about the COM.
fn rings_mass_properties(rings: &[(f64, f64, f64)]) -> MassProperties {
    let m: f64 = rings.iter().map(|r| r.2).sum();
    let zc = rings.iter().map(|r| r.0 * r.2).sum::<f64>() / m;
    let izz: f64 = rings.iter().map(|(_, r, dm)| dm * r * r).sum();
    let ixx: f64 = rings.iter().map(|(z, r, dm)| dm * (0.5 * r * r + (z - zc).powi(2))).sum();
    MassProperties {
        mass: m,
        com: Vector3::new(0.0, 0.0, zc),
        inertia: Matrix3::from_diagonal(&Vector3::new(ixx, ixx, izz)),
    }
}

impl Target {
    /// Parses a target TOML (`path` names it in errors).
    pub fn from_toml(text: &str, path: &Path) -> Result<Self, InputError> {
        let f: TargetFile = toml::from_str(text).map_err(|e| InputError::invalid(path, e.to_string()))?;
        let bad = |m: String| InputError::invalid(path, m);
        let exit_half_angle = match (f.nozzle.profile, f.nozzle.exit_half_angle_deg) {
            (NozzleProfile::Cone, None) => ((f.nozzle.exit_radius - f.nozzle.throat_radius) / f.nozzle.length).atan(),
            (NozzleProfile::Cone, Some(_)) => {
                return Err(
                    bad("nozzle.exit_half_angle_deg applies to a bell; a cone's follows from its radii".into()),
                );
            }
            (NozzleProfile::Bell, a) => a.map(f64::to_radians).unwrap_or(DEFAULT_BELL_EXIT_ANGLE),
        };
        let material = super::material(&f.nozzle.material).map_err(|e| bad(format!("nozzle.material: {e}")))?;
        let nozzle = Nozzle {
            exit_radius: f.nozzle.exit_radius,
            throat_radius: f.nozzle.throat_radius,
            length: f.nozzle.length,
            wall_thickness: f.nozzle.wall_thickness,
            profile: f.nozzle.profile,
            exit_half_angle,
            material,
        };
        nozzle.validate().map_err(bad)?;
        let (mass, mass_source) = match (&f.mass_model, &f.mass_properties, &f.case) {
            (_, Some(mp), _) => {
                if f.mass_model.is_some() {
                    return Err(bad("give either [mass_model] or [mass_properties], not both".into()));
                }
                let i = Matrix3::from_fn(|r, c| mp.inertia[r][c]);
                (MassProperties { mass: mp.mass, com: Vector3::from(mp.com), inertia: i }, "given")
            }
            (Some(mm), None, Some(case)) => {
                if !(mm.dry_mass > 0.0 && mm.nozzle_mass_fraction > 0.0 && mm.nozzle_mass_fraction < 1.0) {
                    return Err(bad("mass_model: dry_mass must be > 0 and nozzle_mass_fraction in (0, 1)".into()));
                }
                if !(case.diameter > 0.0 && case.overall_length > nozzle.length) {
                    return Err(bad("case: diameter must be > 0 and overall_length longer than nozzle.length".into()));
                }
                (Self::shell_model(&nozzle, case, mm.dry_mass, mm.nozzle_mass_fraction), "shell mass model")
            }
            (Some(_), None, None) => return Err(bad("[mass_model] needs a [case] section".into())),
            (None, None, _) => {
                return Err(bad("missing [mass_model] (with [case]) or [mass_properties]".into()));
            }
        };
        mass.validate().map_err(|e| bad(format!("mass_properties: {e}")))?;
        Ok(Self { name: f.name, nozzle, case: f.case, mass, mass_source })
    }

    /// The shell mass model: a thin capsule case shell from the nozzle's throat plane forward, holding
    /// (1 − fraction) of the dry mass, and a thin nozzle shell along the inner contour holding the rest.
    pub fn shell_model(nozzle: &Nozzle, case: &Case, dry_mass: f64, nozzle_fraction: f64) -> MassProperties {
        let case_len = case.overall_length - nozzle.length;
        let mut rings = shell_rings(
            &capsule_profile(case.diameter / 2.0, case_len, -nozzle.length),
            dry_mass * (1.0 - nozzle_fraction),
            20,
        );
        rings.extend(shell_rings(&nozzle.contour(64), dry_mass * nozzle_fraction, 8));
        rings_mass_properties(&rings)
    }

    /// The same target with another nozzle contour (a bell gets the default exit angle).
    pub fn with_profile(&self, profile: NozzleProfile) -> Result<Self, crate::error::ValueError> {
        self.with_profile_message(profile).map_err(crate::error::ValueError)
    }

    fn with_profile_message(&self, profile: NozzleProfile) -> Result<Self, String> {
        let mut t = self.clone();
        if t.nozzle.profile == profile {
            return Ok(t);
        }
        t.nozzle.profile = profile;
        t.nozzle.exit_half_angle = match profile {
            NozzleProfile::Cone => ((t.nozzle.exit_radius - t.nozzle.throat_radius) / t.nozzle.length).atan(),
            NozzleProfile::Bell => DEFAULT_BELL_EXIT_ANGLE,
        };
        t.nozzle.validate()?;
        Ok(t)
    }

    /// The target with another wall thickness (m) and contour angle at the exit (rad): for a cone the throat moves to
    /// give that half-angle, for a bell the exit angle changes. Mass properties are kept. For scenes whose nozzle
    /// departs from its model file.
    pub fn with_contour(
        &self,
        wall_thickness: Option<f64>,
        exit_angle: Option<f64>,
    ) -> Result<Self, crate::error::ValueError> {
        self.with_contour_message(wall_thickness, exit_angle).map_err(crate::error::ValueError)
    }

    fn with_contour_message(&self, wall_thickness: Option<f64>, exit_angle: Option<f64>) -> Result<Self, String> {
        let mut t = self.clone();
        if let Some(w) = wall_thickness {
            t.nozzle.wall_thickness = w;
        }
        if let Some(a) = exit_angle {
            t.nozzle.exit_half_angle = a;
            if t.nozzle.profile == NozzleProfile::Cone {
                t.nozzle.throat_radius = t.nozzle.exit_radius - t.nozzle.length * a.tan();
            }
        }
        t.nozzle.validate()?;
        Ok(t)
    }

    /// The target with its exit geometry replaced by measured values: inner radius `exit_radius` (m), wall
    /// `wall_thickness` (m) and the contour near the exit, ρ(d) = r − tan(α)·d + c·d² (α = `half_angle` in rad, c =
    /// `curvature` in 1/m). A bell of that exit angle and curvature when one fits the model's length (shortened if
    /// needed), else a cone at the angle the contour has 20 mm below the exit. Mass properties are kept.
    pub fn with_exit_geometry(&self, exit_radius: f64, wall_thickness: f64, half_angle: f64, curvature: f64) -> Self {
        let mut t = self.clone();
        t.nozzle.exit_radius = exit_radius;
        t.nozzle.wall_thickness = wall_thickness;
        let tan_a = half_angle.tan();
        let mut l = self.nozzle.length;
        if curvature < 0.0 && half_angle > 0.0 {
            while l > 0.02 {
                let mut b = t.nozzle.clone();
                b.profile = NozzleProfile::Bell;
                b.exit_half_angle = half_angle;
                b.length = l;
                b.throat_radius = curvature * l * l + exit_radius - tan_a * l;
                if b.validate().is_ok() {
                    t.nozzle = b;
                    return t;
                }
                l *= 0.7;
            }
        }
        let a = (tan_a - 2.0 * curvature * 0.02).atan().clamp(-1.2, 1.2);
        // A cone needs a throat inside the exit: a wall that does not contract is kept nearly straight.
        let a = a.max(1e-3);
        let mut l = self.nozzle.length;
        while exit_radius - l * a.tan() <= 0.1 * exit_radius {
            l *= 0.7;
        }
        t.nozzle.profile = NozzleProfile::Cone;
        t.nozzle.length = l;
        t.nozzle.throat_radius = exit_radius - l * a.tan();
        t.nozzle.exit_half_angle = a;
        t
    }

    /// The wall's mid-surface site at `depth` below the exit plane (m) and `azimuth` about the axis (rad, from +x).
    pub fn wall_site(&self, depth: f64, azimuth: f64) -> WallSite {
        let n = &self.nozzle;
        let r_in = n.inner_radius(depth);
        let a = n.half_angle(depth);
        let (sa, ca) = a.sin_cos();
        let e_r = Vector3::new(azimuth.cos(), azimuth.sin(), 0.0);
        let e_t = Vector3::new(-azimuth.sin(), azimuth.cos(), 0.0);
        let generator = e_r * sa + Vector3::z() * ca;
        let normal = e_r * ca - Vector3::z() * sa;
        let point = e_r * r_in - Vector3::z() * depth + normal * (0.5 * n.wall_thickness);
        let r_mid = point.xy().norm();
        WallSite {
            point,
            circumferential: e_t,
            generator,
            normal,
            inner_radius: r_in,
            half_angle: a,
            hoop_radius: r_mid / ca,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shell_model_reproduces_the_inertias_of_ism_section_7() {
        // (name, mass, I_xx, I_zz) from ism.md §7; the model there is the same shell model.
        for (name, m, ixx, izz) in
            [("star13b", 5.8, 0.258, 0.097), ("star24c", 19.7, 2.50, 1.03), ("star48b", 131.0, 65.5, 28.1)]
        {
            let t = crate::models::target(name).unwrap();
            assert!((t.mass.mass - m).abs() < 1e-9 * m);
            let i = t.mass.inertia;
            assert!((i[(0, 0)] / ixx - 1.0).abs() < 0.02, "{name} I_xx {}", i[(0, 0)]);
            assert!((i[(2, 2)] / izz - 1.0).abs() < 0.02, "{name} I_zz {}", i[(2, 2)]);
            assert!(t.mass.com.z < -t.nozzle.length, "{name}: the COM lies inside the case");
        }
    }

    #[test]
    fn nozzle_fraction_moves_inertia_by_about_ten_percent() {
        let t = crate::models::target("star24c").unwrap();
        let case = t.case.unwrap();
        let lo = Target::shell_model(&t.nozzle, &case, 19.7, 0.2).inertia[(0, 0)];
        let hi = Target::shell_model(&t.nozzle, &case, 19.7, 0.4).inertia[(0, 0)];
        let mid = t.mass.inertia[(0, 0)];
        assert!(((hi - lo) / mid).abs() < 0.35 && hi != lo);
    }

    #[test]
    fn wall_site_frame_is_orthonormal_and_on_the_mid_wall() {
        for name in ["star13b", "star48b"] {
            let t = crate::models::target(name).unwrap();
            let s = t.wall_site(0.01, 0.7);
            let r = Matrix3::from_columns(&[s.circumferential, s.generator, s.normal]);
            assert!((r.transpose() * r - Matrix3::identity()).norm() < 1e-12);
            assert!((r.determinant() - 1.0).abs() < 1e-12);
            assert!(s.normal.dot(&s.point.xy().push(0.0)) > 0.0, "normal points away from the axis");
            assert!(s.hoop_radius > s.inner_radius);
        }
    }

    #[test]
    fn bell_contour_matches_its_ends_and_exit_angle() {
        let t = crate::models::target("models/targets/custom-example.toml").unwrap();
        let n = &t.nozzle;
        assert_eq!(n.profile, NozzleProfile::Bell);
        assert!((n.inner_radius(0.0) - n.exit_radius).abs() < 1e-12);
        assert!((n.inner_radius(n.length) - n.throat_radius).abs() < 1e-12);
        assert!((n.half_angle(0.0) - 10f64.to_radians()).abs() < 1e-12);
        assert_eq!(t.mass_source, "given");
    }

    #[test]
    fn malformed_target_files_name_the_problem() {
        let p = Path::new("t.toml");
        let e = Target::from_toml("name = 'x'\n[nozzle]\nexit_radius = 0.1\n", p).unwrap_err().to_string();
        assert!(e.starts_with("t.toml") && e.contains("throat_radius"), "{e}");
        let e = Target::from_toml(
            "name='x'\n[nozzle]\nexit_radius=0.1\nthroat_radius=0.2\nlength=0.1\nwall_thickness=0.002\n[mass_properties]\nmass=1\ncom=[0,0,0]\ninertia=[[1,0,0],[0,1,0],[0,0,1]]\n",
            p,
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("throat_radius must be smaller"), "{e}");
    }
}
