//! The paper's one-at-a-time sensitivity analysis (§2.4, Table 2): λ_min of the nozzle pinch as one parameter
//! moves away from the nominal (Table 1: F_n 180 N, ψ 0°, r_f 0.01 m, r 0.04 m) and the others stay put.

use rayon::prelude::*;
use serde::Serialize;

use crate::error::ScoreError;
use crate::models::Target;
use crate::score::{FingerShape, PinchParams, ScoreOptions, Stability, StabilityClass, evaluate_pinch};

/// A nozzle pinch on a target: where on the wall, and with what.
#[derive(Debug, Clone, PartialEq)]
pub struct PinchSetup {
    /// The target (mass properties and nozzle geometry).
    pub target: Target,
    /// Depth of the contact below the exit plane (m).
    pub depth: f64,
    /// Azimuth of the contact about the nozzle axis (rad).
    pub azimuth: f64,
    /// The pinch's parameters.
    pub params: PinchParams,
    /// Scale on the target's mass and inertia (1 = as modelled).
    pub mass_scale: f64,
}

impl PinchSetup {
    /// Full stability analysis (pinch frame).
    pub fn evaluate(&self, opts: &ScoreOptions) -> Result<Stability, ScoreError> {
        let site = self.target.wall_site(self.depth, self.azimuth);
        evaluate_pinch(&self.target.mass.scaled(self.mass_scale), &site, &self.params, opts)
    }

    /// The setup as a report's `input` object (SI units in the key names; the pinch frame named).
    pub fn describe(&self) -> serde_json::Value {
        let p = &self.params;
        serde_json::json!({
            "target": self.target.name,
            "target_mass_kg": self.target.mass.mass * self.mass_scale,
            "force_n": p.force,
            "finger": p.finger.shape,
            "finger_material": p.finger.material.name,
            "wall_material": p.wall_material.name,
            "nozzle_radius_m": p.hoop_radius,
            "wall_thickness_m": p.wall_thickness,
            "psi_rad": p.psi,
            "depth_m": self.depth,
            "frame": "pinch: origin mid-wall at the contact, x circumferential, y along the wall toward the exit, z radially outward",
        })
    }
}

/// A swept parameter.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Parameter {
    /// Grip force F_n (N).
    Force,
    /// Fingertip sphere radius r_f (m).
    FingerRadius,
    /// Nozzle hoop radius r (m).
    NozzleRadius,
    /// Gripper yaw ψ (degrees).
    Psi,
    /// Target mass (kg), inertia scaled with it.
    Mass,
}

impl Parameter {
    /// All parameters in the paper's order.
    pub const ALL: [Parameter; 5] = [Self::Force, Self::FingerRadius, Self::NozzleRadius, Self::Psi, Self::Mass];

    /// Name as on the command line.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Force => "force",
            Self::FingerRadius => "finger-radius",
            Self::NozzleRadius => "nozzle-radius",
            Self::Psi => "psi",
            Self::Mass => "mass",
        }
    }

    /// Unit of the values.
    pub fn unit(&self) -> &'static str {
        match self {
            Self::Force => "N",
            Self::FingerRadius | Self::NozzleRadius => "m",
            Self::Psi => "deg",
            Self::Mass => "kg",
        }
    }

    /// The default values: the paper's Table 2 values and a wider range around them.
    pub fn default_values(&self) -> Vec<f64> {
        match self {
            Self::Force => vec![20.0, 50.0, 100.0, 140.0, 160.0, 180.0, 200.0, 220.0, 260.0, 300.0],
            Self::FingerRadius => {
                vec![0.002, 0.004, 0.006, 0.008, 0.010, 0.012, 0.016, 0.020, 0.025, 0.030, 0.035, 0.038, 0.039, 0.045]
            }
            Self::NozzleRadius => vec![0.011, 0.015, 0.02, 0.03, 0.035, 0.04, 0.045, 0.05, 0.07, 0.1, 0.15, 0.2],
            Self::Psi => vec![-90.0, -60.0, -30.0, -20.0, -10.0, 0.0, 10.0, 20.0, 30.0, 60.0, 90.0],
            Self::Mass => vec![1.0, 5.8, 10.0, 19.7, 50.0, 100.0, 131.0, 200.0],
        }
    }

    /// The nominal value in this parameter's unit.
    pub fn nominal(&self, s: &PinchSetup) -> f64 {
        match self {
            Self::Force => s.params.force,
            Self::FingerRadius => match s.params.finger.shape {
                FingerShape::Sphere { radius } => radius,
                FingerShape::Planar => f64::INFINITY,
            },
            Self::NozzleRadius => s.params.hoop_radius,
            Self::Psi => s.params.psi.to_degrees(),
            Self::Mass => s.target.mass.mass * s.mass_scale,
        }
    }

    /// `setup` with this parameter set to `value` (in [`Parameter::unit`]).
    pub fn apply(&self, setup: &PinchSetup, value: f64) -> PinchSetup {
        let mut s = setup.clone();
        match self {
            Self::Force => s.params.force = value,
            Self::FingerRadius => s.params.finger.shape = FingerShape::Sphere { radius: value },
            Self::NozzleRadius => s.params.hoop_radius = value,
            Self::Psi => s.params.psi = value.to_radians(),
            Self::Mass => s.mass_scale = value / s.target.mass.mass,
        }
        s
    }
}

/// One row of a sweep.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SweepRow {
    /// The parameter.
    pub parameter: Parameter,
    /// Its value, in `unit`.
    pub value: f64,
    /// Unit of `value`.
    pub unit: &'static str,
    /// `true` for the nominal value.
    pub nominal: bool,
    /// λ_min (s⁻²), when the grasp could be scored.
    pub lambda_min: Option<f64>,
    /// Stability class, when scored.
    pub class: Option<StabilityClass>,
    /// Softest natural frequency (Hz), when stable.
    pub softest_mode_hz: Option<f64>,
    /// Why it could not be scored (an invalid contact, …).
    pub note: Option<String>,
}

/// Sweeps `parameter` over `values` around `nominal` (in parallel; rows in the order of `values`).
pub fn sweep(nominal: &PinchSetup, parameter: Parameter, values: &[f64], opts: &ScoreOptions) -> Vec<SweepRow> {
    let nominal_value = parameter.nominal(nominal);
    values
        .par_iter()
        .map(|&v| {
            let r = parameter.apply(nominal, v).evaluate(opts);
            let (lambda_min, class, softest_mode_hz, note) = match r {
                Ok(s) => (Some(s.lambda_min), Some(s.class), s.softest_mode_hz, None),
                Err(e) => (None, None, None, Some(e.to_string())),
            };
            SweepRow {
                parameter,
                value: v,
                unit: parameter.unit(),
                nominal: (v - nominal_value).abs() <= 1e-12 * nominal_value.abs().max(1.0),
                lambda_min,
                class,
                softest_mode_hz,
                note,
            }
        })
        .collect()
}

/// Writes rows as CSV (header `parameter,value,unit,nominal,lambda_min,class,softest_mode_hz,note`).
pub fn write_csv(rows: &[SweepRow], out: &mut impl std::io::Write) -> std::io::Result<()> {
    writeln!(out, "parameter,value,unit,nominal,lambda_min,class,softest_mode_hz,note")?;
    for r in rows {
        let opt = |x: Option<f64>| x.map(|v| format!("{v:.9e}")).unwrap_or_default();
        let note = r.note.as_deref().unwrap_or("").replace('"', "'");
        writeln!(
            out,
            "{},{},{},{},{},{},{},\"{}\"",
            r.parameter.name(),
            r.value,
            r.unit,
            r.nominal,
            opt(r.lambda_min),
            r.class.map(|c| c.to_string()).unwrap_or_default(),
            opt(r.softest_mode_hz),
            note
        )?;
    }
    Ok(())
}
