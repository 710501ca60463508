//! The planner's pull stage: each candidate's resistance to the pull ([`crate::score::pull`]) against the chosen
//! profile, in the grasp's own geometry (contacts, lever arm to the centre of mass, pull direction).

use nalgebra::{Isometry3, Vector3};

use super::{PlanConfig, PullReport};
use crate::grasp::ContactPoint;
use crate::gripper::Gripper;
use crate::models::Target;
use crate::reachability::Pull;
use crate::score::FingerShape;
use crate::score::pull::{ContactPatch, PullContact, PullLoad, pull_resistance};
use crate::segment::Rim;

/// Where the pull goes: the CLI's `--pull-dir`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum PullDirection {
    /// Toward the setup's robot base (or its fixed direction) with a setup, else along the exit axis.
    #[default]
    Default,
    /// Straight back out of the exit, along the motor axis (away from the nozzle), setup or not.
    ExitAxis,
    /// A fixed direction in the camera frame (unit).
    Camera([f64; 3]),
}

impl std::str::FromStr for PullDirection {
    type Err = crate::score::error::ValueError;
    /// `axis`, `default`, or `X,Y,Z` in the camera optical frame (normalised).
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let bad = || {
            crate::score::error::ValueError(format!(
                "expected axis, default or X,Y,Z (camera frame, any length > 0), got '{s}'"
            ))
        };
        match s.trim().to_ascii_lowercase().as_str() {
            "axis" | "exit-axis" => Ok(Self::ExitAxis),
            "default" => Ok(Self::Default),
            other => {
                let v: Vec<f64> =
                    other.split(',').map(|x| x.trim().parse::<f64>()).collect::<Result<_, _>>().map_err(|_| bad())?;
                let d = <[f64; 3]>::try_from(v).map_err(|_| bad())?;
                let n = Vector3::from(d)
                    .try_normalize(1e-12)
                    .filter(|n| n.iter().all(|x| x.is_finite()))
                    .ok_or_else(bad)?;
                Ok(Self::Camera(n.into()))
            }
        }
    }
}

/// The pull resistance of a grasp, once per plan: the friction pair, the rim and target, the profile.
pub(super) struct Pulling<'a> {
    cfg: &'a PlanConfig,
    rim: &'a Rim,
    target: &'a Target,
    force: f64,
    mu: f64,
    finger: crate::score::compliance::Material,
}

impl<'a> Pulling<'a> {
    /// `Err` (the warning to give) when the pair has no friction coefficient.
    pub(super) fn new(cfg: &'a PlanConfig, rim: &'a Rim, target: &'a Target, force: f64) -> Result<Self, String> {
        let g: &Gripper = &cfg.gripper;
        let why = |e: String| format!("no pull resistance, so no pull term in the score: {e}");
        let wall = target
            .nozzle
            .material
            .name
            .ok_or_else(|| why("the wall's material has no name, so no μ: name one of materials.toml".into()))?;
        let mu = crate::models::friction(&g.pad.material, wall).map_err(|e| why(e.to_string()))?;
        let finger = crate::models::material(&g.pad.material).map_err(|e| why(e.to_string()))?;
        Ok(Self { cfg, rim, target, force, mu, finger })
    }

    /// Whether every grasp sees the same pull problem up to a rotation about the rim's axis (the pull along the
    /// axis): then candidates with the same ψ and insertion depth share their pull resistance.
    pub(super) fn axisymmetric(&self) -> bool {
        matches!(
            (self.cfg.pull_direction, &self.cfg.setup),
            (PullDirection::ExitAxis, _) | (PullDirection::Default, None)
        )
    }

    /// The pull direction (unit, camera frame) for a grasp at `tcp`, and where it came from.
    pub(super) fn direction(&self, tcp: &Isometry3<f64>) -> (Vector3<f64>, &'static str) {
        let axis = Vector3::from(self.rim.axis);
        match (self.cfg.pull_direction, &self.cfg.setup) {
            (PullDirection::Camera(d), _) => (Vector3::from(d), "given"),
            (PullDirection::ExitAxis, _) | (PullDirection::Default, None) => (axis, "exit_axis"),
            (PullDirection::Default, Some(st)) => {
                let d = st.camera_to_base.rotation.inverse() * st.pull_direction(&(st.camera_to_base * tcp));
                (d, if matches!(st.pull, Pull::ToBase) { "to_base" } else { "setup" })
            }
        }
    }

    /// The resistance of the grasp at `tcp` with `contacts` (their normals out of the wall, curvatures as scored),
    /// inserted `insertion_depth` (m) below the exit.
    pub(super) fn report(
        &self,
        tcp: &Isometry3<f64>,
        contacts: &[ContactPoint],
        insertion_depth: f64,
    ) -> Result<PullReport, crate::score::pull::PullError> {
        let g = &self.cfg.gripper;
        let origin = tcp.translation.vector;
        let (direction, direction_source) = self.direction(tcp);
        let approach = tcp.rotation * Vector3::z();
        let contact_model = match g.pad.shape {
            FingerShape::Sphere { .. } => "hertz_patch",
            FingerShape::Planar => "line",
        };
        let patch_of = |c: &ContactPoint| match g.pad.shape {
            FingerShape::Sphere { radius } => {
                let kappa = [1.0 / radius + c.curvatures[0], 1.0 / radius + c.curvatures[1]];
                let hz = crate::score::compliance::hertz(kappa, self.force, &self.finger, &self.target.nozzle.material);
                match hz.contact_radius {
                    Some(a) if kappa.iter().all(|k| *k > 0.0) && a > 0.0 => ContactPatch::Hertz { radius_m: a },
                    _ => ContactPatch::Point,
                }
            }
            // The pad bears on the wall along the approach, over the part of it below the exit.
            FingerShape::Planar => ContactPatch::Line {
                length_m: g.pad.length.min(2.0 * insertion_depth).max(1e-3),
                direction: approach.into(),
            },
        };
        let pull_contacts: Vec<PullContact> = contacts
            .iter()
            .map(|c| PullContact {
                position: (Vector3::from(c.position) - origin).into(),
                // The finger pushes into the wall: against the normal out of the wall material.
                normal: (-Vector3::from(c.normal)).into(),
                mu: self.mu,
                patch: patch_of(c),
            })
            .collect();
        let com = Vector3::from(self.rim.center) + Vector3::from(self.rim.axis) * self.target.mass.com.z - origin;
        let direction = direction.normalize();
        let load = PullLoad {
            mass_kg: self.target.mass.mass,
            com: com.into(),
            direction: direction.into(),
            grip_force_n: self.force,
        };
        let resistance = pull_resistance(&pull_contacts, &load)?;
        let profile_m_s2 = self.cfg.profile.acceleration();
        let margin = resistance.a_max_m_s2 / profile_m_s2;
        Ok(PullReport {
            direction: direction.into(),
            direction_source,
            mu: self.mu,
            grip_force_n: self.force,
            contact_model,
            resistance,
            profile_m_s2,
            margin,
        })
    }
}

/// The pull term of the combined score: margin / (1 + margin), 0 without resistance, ½ exactly at the profile's
/// acceleration, toward 1 with a large margin.
pub fn pull_term(margin: f64) -> f64 {
    if margin.is_finite() && margin > 0.0 {
        margin / (1.0 + margin)
    } else if margin == f64::INFINITY {
        1.0
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_pull_term_is_half_at_the_profile_and_monotone_in_the_margin() {
        assert_eq!(pull_term(1.0), 0.5);
        assert!((pull_term(2.0) - 2.0 / 3.0).abs() < 1e-15);
        assert_eq!(
            (pull_term(0.0), pull_term(-1.0), pull_term(f64::NAN), pull_term(f64::INFINITY)),
            (0.0, 0.0, 0.0, 1.0)
        );
        let t: Vec<f64> = [0.1, 0.5, 1.0, 3.0, 30.0].iter().map(|m| pull_term(*m)).collect();
        assert!(t.windows(2).all(|w| w[0] < w[1] && w[1] < 1.0));
    }
}
