//! UR-family arm kinematics: forward kinematics, the closed-form inverse (up to 8 solutions; Hawkins 2013,
//! "Analytic Inverse Kinematics for the Universal Robots UR-5/UR-10 Arms"), the geometric Jacobian,
//! manipulability and joint-limit margins. Poses are of the flange (tool0) in the base frame unless a tool is
//! applied; metres and radians.

use std::f64::consts::{FRAC_PI_2, TAU};
use std::path::Path;

use nalgebra::{Isometry3, Matrix4, Matrix6, Quaternion, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use crate::error::InputError;

/// A UR-type 6-R arm: standard DH a = [0, a2, a3, 0, 0, 0], d = [d1, 0, 0, d4, d5, d6],
/// α = [π/2, 0, 0, π/2, −π/2, 0].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Robot {
    /// Display name.
    pub name: String,
    /// d1 (m).
    pub d1: f64,
    /// a2 (m, negative on UR arms).
    pub a2: f64,
    /// a3 (m, negative on UR arms).
    pub a3: f64,
    /// d4 (m).
    pub d4: f64,
    /// d5 (m).
    pub d5: f64,
    /// d6 (m).
    pub d6: f64,
    /// Joint limits [min, max] (rad).
    pub joint_limits: [[f64; 2]; 6],
    /// Joint speed limits (rad/s).
    pub joint_speed_limits: [f64; 6],
    /// Flange → TCP transform.
    #[serde(skip)]
    pub tool: Isometry3<f64>,
}

/// A pose as position + unit quaternion [x, y, z, w], the form the robot files and CLI use.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PoseSpec {
    /// Translation (m).
    pub translation: [f64; 3],
    /// Rotation as a quaternion, x y z w (normalised on reading).
    pub quaternion_xyzw: [f64; 4],
}

impl PoseSpec {
    /// The isometry, or a reason when the quaternion is zero or not finite.
    pub fn to_isometry(&self) -> Result<Isometry3<f64>, crate::error::ValueError> {
        self.isometry_or_reason().map_err(crate::error::ValueError)
    }

    fn isometry_or_reason(&self) -> Result<Isometry3<f64>, String> {
        let [x, y, z, w] = self.quaternion_xyzw;
        let q = Quaternion::new(w, x, y, z);
        let n = q.norm();
        if !(n.is_finite() && n > 1e-9 && self.translation.iter().all(|v| v.is_finite())) {
            return Err("quaternion_xyzw must be a non-zero finite quaternion and translation finite".into());
        }
        Ok(Isometry3::from_parts(
            Translation3::from(Vector3::from(self.translation)),
            UnitQuaternion::from_quaternion(q),
        ))
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RobotFile {
    name: String,
    d1: f64,
    a2: f64,
    a3: f64,
    d4: f64,
    d5: f64,
    d6: f64,
    joint_limits_deg: [[f64; 2]; 6],
    joint_speed_limits_deg_s: [f64; 6],
    tool: Option<PoseSpec>,
}

pub use crate::models::ROBOTS;

/// Why a pose has no (or a degenerate) solution.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Singularity {
    /// The wrist centre lies on the cylinder of radius d4 about the base axis: the two shoulder branches meet.
    Shoulder,
    /// The arm is fully stretched or folded: the two elbow branches meet.
    Elbow,
    /// Joints 4 and 6 are aligned (sin θ5 = 0): only θ4 + θ6 is determined; θ6 is set to the hint.
    Wrist,
}

/// One inverse-kinematics solution.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct IkSolution {
    /// Joint angles (rad), wrapped into the limits as close to the hint as possible.
    pub joints: [f64; 6],
    /// Branch index: bit 0 shoulder, bit 1 wrist, bit 2 elbow.
    pub branch: u8,
    /// ‖position error‖ (m) + ‖rotation error‖ (rad) of FK(joints) against the asked pose.
    pub residual: f64,
    /// √det(J Jᵀ) (m³ for the UR geometry).
    pub manipulability: f64,
    /// A singularity this solution sits on (within tolerance), if any.
    pub singularity: Option<Singularity>,
}

/// Why a pose is unreachable.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum Unreachable {
    /// The wrist centre is inside the shoulder cylinder (radius d4).
    #[error("the wrist centre is closer to the base axis than d4: no shoulder solution")]
    InsideShoulderCylinder,
    /// The wrist orientation cannot be met for any shoulder branch.
    #[error("the tool orientation cannot be reached from this wrist position (|cos θ5| > 1)")]
    WristOrientation,
    /// Out of reach of the upper arm and forearm.
    #[error("the wrist is beyond the reach of the upper arm and forearm")]
    OutOfReach,
    /// Solutions exist but none within the joint limits.
    #[error("solutions exist but none lies within the joint limits")]
    JointLimits,
}

const SING_TOL: f64 = 1e-9;
/// (sin α, cos α) for α = π/2, 0, −π/2.
const UP: (f64, f64) = (1.0, 0.0);
const FLAT: (f64, f64) = (0.0, 1.0);
const DOWN: (f64, f64) = (-1.0, 0.0);

/// Standard DH transform Rz(θ) Tz(d) Tx(a) Rx(α), with α given by its exact sine and cosine.
fn dh(theta: f64, d: f64, a: f64, alpha: (f64, f64)) -> Matrix4<f64> {
    let (st, ct) = theta.sin_cos();
    dh_sc(st, ct, d, a, alpha)
}

/// [`dh`] from θ's sine and cosine.
fn dh_sc(st: f64, ct: f64, d: f64, a: f64, (sa, ca): (f64, f64)) -> Matrix4<f64> {
    Matrix4::new(ct, -st * ca, st * sa, a * ct, st, ct * ca, -ct * sa, a * st, 0.0, sa, ca, d, 0.0, 0.0, 0.0, 1.0)
}

/// Joint limits in radians from `[min, max]` degrees, checking −360 ≤ min < max ≤ 360.
pub fn joint_limits_from_deg(deg: &[[f64; 2]; 6]) -> Result<[[f64; 2]; 6], crate::error::ValueError> {
    joint_limits_from_deg_message(deg).map_err(crate::error::ValueError)
}

fn joint_limits_from_deg_message(deg: &[[f64; 2]; 6]) -> Result<[[f64; 2]; 6], String> {
    let mut out = [[0.0; 2]; 6];
    for (i, l) in deg.iter().enumerate() {
        if !(l[0] < l[1] && l[0] >= -360.0 && l[1] <= 360.0) {
            return Err(format!("joint_limits_deg[{i}] must satisfy -360 <= min < max <= 360"));
        }
        out[i] = [l[0].to_radians(), l[1].to_radians()];
    }
    Ok(out)
}

/// Wraps `x` to the representative `x + 2πk` closest to `near`.
fn wrap_near(x: f64, near: f64) -> f64 {
    // Rounding by truncation (baseline x86-64 has no rounding instruction: `round` is a library call, and this
    // runs six times per solution); `round` itself for huge or non-finite turns.
    let turns = (x - near) * (1.0 / TAU);
    let k = if turns.abs() < 1e15 { ((turns.abs() + 0.5) as i64 as f64).copysign(turns) } else { turns.round() };
    x - TAU * k
}

impl Robot {
    /// Loads a shipped robot (`ur5`, `ur10`) or a robot TOML file.
    pub fn load(name_or_path: &str) -> Result<Self, InputError> {
        crate::models::load_model(
            "robot",
            "robots",
            ROBOTS,
            name_or_path,
            |n| n.trim().to_ascii_lowercase(),
            Self::from_toml,
        )
    }

    /// Parses a robot TOML (`path` names it in errors).
    pub fn from_toml(text: &str, path: &Path) -> Result<Self, InputError> {
        let f: RobotFile = toml::from_str(text).map_err(|e| InputError::invalid(path, e.to_string()))?;
        let bad = |m: String| InputError::invalid(path, m);
        for (name, v) in [("d1", f.d1), ("d4", f.d4), ("d5", f.d5), ("d6", f.d6)] {
            if !(v.is_finite() && v > 0.0) {
                return Err(bad(format!("{name} must be positive (m)")));
            }
        }
        if !(f.a2.is_finite() && f.a3.is_finite() && f.a2 != 0.0 && f.a3 != 0.0) {
            return Err(bad("a2 and a3 must be finite and non-zero (m)".into()));
        }
        let joint_limits = joint_limits_from_deg(&f.joint_limits_deg).map_err(|e| bad(e.0))?;
        let tool = match f.tool {
            Some(t) => t.to_isometry().map_err(|e| bad(format!("tool: {e}")))?,
            None => Isometry3::identity(),
        };
        Ok(Self {
            name: f.name,
            d1: f.d1,
            a2: f.a2,
            a3: f.a3,
            d4: f.d4,
            d5: f.d5,
            d6: f.d6,
            joint_limits,
            joint_speed_limits: f.joint_speed_limits_deg_s.map(f64::to_radians),
            tool,
        })
    }

    /// (d, a, (sin α, cos α)) per joint; α ∈ {π/2, 0, −π/2} exactly.
    fn dh_params(&self) -> [(f64, f64, (f64, f64)); 6] {
        [
            (self.d1, 0.0, UP),
            (0.0, self.a2, FLAT),
            (0.0, self.a3, FLAT),
            (self.d4, 0.0, UP),
            (self.d5, 0.0, DOWN),
            (self.d6, 0.0, FLAT),
        ]
    }

    /// The frames T_0i, i = 1..6, of the joints (flange last).
    pub fn frames(&self, q: &[f64; 6]) -> [Matrix4<f64>; 6] {
        let mut t = Matrix4::identity();
        let p = self.dh_params();
        std::array::from_fn(|i| {
            t *= dh(q[i], p[i].0, p[i].1, p[i].2);
            t
        })
    }

    /// Forward kinematics: the flange (tool0) pose in the base frame.
    pub fn fk(&self, q: &[f64; 6]) -> Matrix4<f64> {
        self.frames(q)[5]
    }

    /// Forward kinematics as an isometry.
    pub fn fk_isometry(&self, q: &[f64; 6]) -> Isometry3<f64> {
        to_isometry(&self.fk(q))
    }

    /// The geometric Jacobian at the flange, rows (v; ω) in the base frame.
    pub fn jacobian(&self, q: &[f64; 6]) -> Matrix6<f64> {
        let frames = self.frames(q);
        let pe = frames[5].fixed_view::<3, 1>(0, 3).into_owned();
        let mut j = Matrix6::zeros();
        for i in 0..6 {
            let (z, p) = if i == 0 {
                (Vector3::z(), Vector3::zeros())
            } else {
                (
                    frames[i - 1].fixed_view::<3, 1>(0, 2).into_owned(),
                    frames[i - 1].fixed_view::<3, 1>(0, 3).into_owned(),
                )
            };
            let v = z.cross(&(pe - p));
            j.fixed_view_mut::<3, 1>(0, i).copy_from(&v);
            j.fixed_view_mut::<3, 1>(3, i).copy_from(&z);
        }
        j
    }

    /// Manipulability √det(J Jᵀ) = |det J| (Yoshikawa).
    pub fn manipulability(&self, q: &[f64; 6]) -> f64 {
        self.jacobian(q).determinant().abs()
    }

    /// The smallest distance of any joint to its limits (rad); negative when outside.
    pub fn joint_limit_margin(&self, q: &[f64; 6]) -> f64 {
        q.iter().zip(&self.joint_limits).map(|(x, l)| (x - l[0]).min(l[1] - x)).fold(f64::INFINITY, f64::min)
    }

    /// Every closed-form solution for the flange pose `t` (base frame), up to 8, wrapped into the joint limits
    /// as close to `hint` as possible (pass zeros for none), each checked by FK (residual) and with its
    /// manipulability. Solutions outside the limits are dropped.
    pub fn ik(&self, t: &Matrix4<f64>, hint: &[f64; 6]) -> Result<Vec<IkSolution>, Unreachable> {
        let mut sols = self.ik_joints(t, hint)?;
        for s in &mut sols {
            s.residual = pose_residual(&self.fk(&s.joints), t);
            s.manipulability = self.manipulability(&s.joints);
        }
        Ok(sols)
    }

    /// As [`Robot::ik`] without the FK check and manipulability (`residual` and `manipulability` are NaN):
    /// the bare closed-form solve.
    pub fn ik_joints(&self, t: &Matrix4<f64>, hint: &[f64; 6]) -> Result<Vec<IkSolution>, Unreachable> {
        let (d1, a2, a3, d4, d5, d6) = (self.d1, self.a2, self.a3, self.d4, self.d5, self.d6);
        let r = |i: usize, j: usize| t[(i, j)];
        let (px, py) = (r(0, 3), r(1, 3));
        // Wrist centre p05 = p06 − d6 z6.
        let (wx, wy) = (px - d6 * r(0, 2), py - d6 * r(1, 2));
        let rho = (wx * wx + wy * wy).sqrt();
        if rho < d4 * (1.0 - SING_TOL) {
            return Err(Unreachable::InsideShoulderCylinder);
        }
        let c_sh = (d4 / rho).min(1.0);
        let shoulder_singular = 1.0 - c_sh < SING_TOL;
        let phi = wy.atan2(wx);
        let psi = c_sh.acos();
        let mut out = Vec::with_capacity(8);
        let mut any_wrist = false;
        let mut any_reach = false;
        for sh in 0..2u8 {
            if shoulder_singular && sh == 1 {
                continue;
            }
            let q1 = phi + if sh == 0 { psi } else { -psi } + FRAC_PI_2;
            let (s1, c1) = q1.sin_cos();
            let c5 = (px * s1 - py * c1 - d4) / d6;
            if c5.abs() > 1.0 + SING_TOL {
                continue;
            }
            any_wrist = true;
            let c5 = c5.clamp(-1.0, 1.0);
            let q5a = c5.acos();
            // sin(±q5a) = ±√(1 − c5²): one square root instead of a sine per wrist.
            let s5a = (1.0 - c5 * c5).max(0.0).sqrt();
            // Rows 0 and 1 of A1⁻¹ T (A1 = Rz(q1) Tz(d1) Rx(90°)), shared by both wrists of this shoulder: the
            // planar problem below reads no other row.
            let a1t = [[0, 1, 2, 3].map(|k| c1 * r(0, k) + s1 * r(1, k)), [r(2, 0), r(2, 1), r(2, 2), r(2, 3) - d1]];
            for wr in 0..2u8 {
                let (q5, s5) = if wr == 0 { (q5a, s5a) } else { (-q5a, -s5a) };
                let wrist_singular = s5.abs() < 1e-10;
                if wrist_singular && wr == 1 {
                    continue;
                }
                // q6 = atan2(y, x); its sine and cosine are y/h and x/h (h = |(x, y)|), not two more calls.
                let (q6, s6, c6) = {
                    let (y, x) = ((-r(0, 1) * s1 + r(1, 1) * c1) / s5, (r(0, 0) * s1 - r(1, 0) * c1) / s5);
                    let h = (x * x + y * y).sqrt();
                    if wrist_singular {
                        let (s6, c6) = hint[5].sin_cos();
                        (hint[5], s6, c6)
                    } else if h == 0.0 {
                        (0.0, 0.0, 1.0)
                    } else {
                        (y.atan2(x), y / h, x / h)
                    }
                };
                // T14 = A1⁻¹ T (A5 A6)⁻¹, the planar 3-R problem of joints 2–4: only the entries used below.
                // Columns 0, 1 and 3 of (A5 A6)⁻¹ in closed form (A5 = Rz(q5) Tz(d5) Rx(−90°), A6 = Rz(q6) Tz(d6)),
                // t46[j] being column j; column 2 is never read and left zero.
                let t46 = [
                    [c5 * c6, -c5 * s6, -s5, 0.0],
                    [s5 * c6, -s5 * s6, c5, 0.0],
                    [0.0; 4],
                    [s6 * d5, c6 * d5, -d6, 1.0],
                ];
                let t14 = |i: usize, j: usize| (0..4).map(|k| a1t[i][k] * t46[j][k]).sum::<f64>();
                // P13: origin of frame 3 in frame 1 (frame 4's origin minus d4 along its y axis).
                let p13x = t14(0, 3) - d4 * t14(0, 1);
                let p13y = t14(1, 3) - d4 * t14(1, 1);
                let q234 = t14(1, 0).atan2(t14(0, 0));
                let l2 = p13x * p13x + p13y * p13y;
                let c3 = (l2 - a2 * a2 - a3 * a3) / (2.0 * a2 * a3);
                if c3.abs() > 1.0 + SING_TOL {
                    continue;
                }
                any_reach = true;
                let c3 = c3.clamp(-1.0, 1.0);
                let elbow_singular = 1.0 - c3.abs() < SING_TOL;
                let q3a = c3.acos();
                // Shared by both elbows: sin(±q3a) = ±√(1 − c3²), and asin is odd.
                let bearing = -p13y.atan2(-p13x);
                let lean = (a3 * (1.0 - c3 * c3).max(0.0).sqrt() / l2.sqrt()).clamp(-1.0, 1.0).asin();
                for el in 0..2u8 {
                    if elbow_singular && el == 1 {
                        continue;
                    }
                    let (q3, q2) = if el == 0 { (q3a, bearing + lean) } else { (-q3a, bearing - lean) };
                    // Joints 2–4 are parallel: R14 = Rz(θ2 + θ3 + θ4) in frame 1.
                    let q4 = q234 - q2 - q3;
                    let raw = [q1, q2, q3, q4, q5, q6];
                    let Some(joints) = self.wrap_into_limits(&raw, hint) else { continue };
                    let singularity = if wrist_singular {
                        Some(Singularity::Wrist)
                    } else if elbow_singular {
                        Some(Singularity::Elbow)
                    } else if shoulder_singular {
                        Some(Singularity::Shoulder)
                    } else {
                        None
                    };
                    out.push(IkSolution {
                        joints,
                        branch: sh | (wr << 1) | (el << 2),
                        residual: f64::NAN,
                        manipulability: f64::NAN,
                        singularity,
                    });
                }
            }
        }
        if out.is_empty() {
            return Err(if !any_wrist {
                Unreachable::WristOrientation
            } else if !any_reach {
                Unreachable::OutOfReach
            } else {
                Unreachable::JointLimits
            });
        }
        Ok(out)
    }

    /// Each angle moved by multiples of 2π to the representative nearest `hint` that lies within the limits.
    fn wrap_into_limits(&self, q: &[f64; 6], hint: &[f64; 6]) -> Option<[f64; 6]> {
        let mut out = [0.0; 6];
        for i in 0..6 {
            let [lo, hi] = self.joint_limits[i];
            let inside = |c: f64| c >= lo - 1e-12 && c <= hi + 1e-12;
            let x = wrap_near(q[i], hint[i]);
            // x is within π of the hint; the next candidates are one turn either side, nearer side first.
            let (a, b) = if x >= hint[i] { (x - TAU, x + TAU) } else { (x + TAU, x - TAU) };
            out[i] = if inside(x) {
                x
            } else if inside(a) {
                a
            } else if inside(b) {
                b
            } else {
                return None;
            };
        }
        Some(out)
    }
}

/// Position error (m) + rotation angle error (rad) between two homogeneous poses.
pub fn pose_residual(a: &Matrix4<f64>, b: &Matrix4<f64>) -> f64 {
    let dp = (a.fixed_view::<3, 1>(0, 3) - b.fixed_view::<3, 1>(0, 3)).norm();
    let ra = a.fixed_view::<3, 3>(0, 0);
    let rb = b.fixed_view::<3, 3>(0, 0);
    let rel = ra.transpose() * rb;
    let c = ((rel.trace() - 1.0) / 2.0).clamp(-1.0, 1.0);
    // acos loses precision near 0: use the skew part for small angles.
    let s = Vector3::new(rel[(2, 1)] - rel[(1, 2)], rel[(0, 2)] - rel[(2, 0)], rel[(1, 0)] - rel[(0, 1)]).norm() / 2.0;
    dp + s.atan2(c)
}

/// A homogeneous matrix from an isometry.
pub fn to_matrix(iso: &Isometry3<f64>) -> Matrix4<f64> {
    iso.to_homogeneous()
}

/// An isometry from a homogeneous rigid matrix.
pub fn to_isometry(m: &Matrix4<f64>) -> Isometry3<f64> {
    let r = nalgebra::Rotation3::from_matrix_unchecked(m.fixed_view::<3, 3>(0, 0).into_owned());
    Isometry3::from_parts(Translation3::new(m[(0, 3)], m[(1, 3)], m[(2, 3)]), UnitQuaternion::from_rotation_matrix(&r))
}
