//! Pull resistance: the largest acceleration a_max (m/s²) of a rigid, purely translational pull of the grasp along
//! a direction that the contacts can transmit to the free-floating target without slipping.
//!
//! The target follows the gripper without rotating, so the contacts must supply the force m·a·d and, about the
//! grasp origin, the moment m·a·(c × d) of that force acting at the centre of mass c (the COM of a stage is far
//! from its rim, so this moment, not the force, usually sets the limit). Each contact i carries a normal force
//! f_n,i ≥ 0 along its inward normal n_i, a tangential force (f_t1, f_t2) and, for a patch, moments:
//! - Coulomb friction with the torsion of the patch as one elliptic soft-finger cone:
//!   √(f_t1² + f_t2² + (m_n / e)²) ≤ μ f_n, with e = 3π a / 16 for a Hertz patch of radius a (the torsional
//!   friction moment of a Hertzian pressure distribution is (3π/16) μ f_n a), e = L / 4 for a line of length L
//!   under uniform pressure, and no torsion (a point) otherwise;
//! - a line contact (a flat pad on the curved wall) carries a moment about the axis across the line, normal to the
//!   wall, while its centre of pressure stays on the line (|m_b| ≤ f_n L / 2), and none about the line itself;
//! - the gripper is rigid across its jaws: a load along the closing axis moves normal force from one finger to the
//!   other, and the squeeze Σ f_n,i = N F_n stays the actuator's.
//!
//! Maximising a over these forces is a small second-order cone program, solved with Clarabel.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSolver, IPSolver, NonnegativeConeT, SecondOrderConeT, SolverStatus, SupportedConeT,
    ZeroConeT,
};
use nalgebra::Vector3;
use serde::Serialize;

/// The paper's pull profiles (a 0.3 m pull): slow (v 0.02 m/s, a 0.1 m/s²), moderate (0.04, 0.5) and fast
/// (0.06, 1.0), or any acceleration.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum PullProfile {
    /// v 0.02 m/s, a 0.1 m/s².
    Slow,
    /// v 0.04 m/s, a 0.5 m/s² (the default).
    #[default]
    Moderate,
    /// v 0.06 m/s, a 1.0 m/s².
    Fast,
    /// A given peak acceleration (m/s²).
    Acceleration(f64),
}

impl PullProfile {
    /// Cruise velocity of the pull (m/s): the paper's 0.02, 0.04, 0.06; a given acceleration keeps the moderate one.
    pub fn velocity(&self) -> f64 {
        match *self {
            Self::Slow => 0.02,
            Self::Fast => 0.06,
            Self::Moderate | Self::Acceleration(_) => 0.04,
        }
    }

    /// Peak acceleration (m/s²).
    pub fn acceleration(&self) -> f64 {
        match *self {
            Self::Slow => 0.1,
            Self::Moderate => 0.5,
            Self::Fast => 1.0,
            Self::Acceleration(a) => a,
        }
    }
}

impl std::str::FromStr for PullProfile {
    type Err = crate::score::error::ValueError;
    /// `slow`, `moderate`, `fast`, or an acceleration in m/s² (positive).
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.trim().to_ascii_lowercase().as_str() {
            "slow" => Ok(Self::Slow),
            "moderate" => Ok(Self::Moderate),
            "fast" => Ok(Self::Fast),
            other => match other.parse::<f64>() {
                Ok(a) if a > 0.0 && a.is_finite() => Ok(Self::Acceleration(a)),
                _ => Err(crate::score::error::ValueError(format!(
                    "expected slow, moderate, fast or an acceleration in m/s², got '{s}'"
                ))),
            },
        }
    }
}

impl std::fmt::Display for PullProfile {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Slow => f.write_str("slow (0.1 m/s²)"),
            Self::Moderate => f.write_str("moderate (0.5 m/s²)"),
            Self::Fast => f.write_str("fast (1.0 m/s²)"),
            Self::Acceleration(a) => write!(f, "{a} m/s²"),
        }
    }
}

/// What a contact can transmit besides its normal force.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum ContactPatch {
    /// A point: Coulomb friction, no moment.
    Point,
    /// A Hertz patch of radius `radius_m`: torsional friction up to (3π/16) μ f_n a, sharing the cone with the
    /// tangential force.
    Hertz {
        /// Patch radius a (m).
        radius_m: f64,
    },
    /// A line of length `length_m` along `direction` (unit, tangent to the surface): torsional friction up to
    /// μ f_n L / 4, a moment about the in-surface axis across the line up to f_n L / 2, none about the line.
    Line {
        /// Contact length L (m).
        length_m: f64,
        /// The line's direction (unit, ⟂ to the normal).
        direction: [f64; 3],
    },
}

/// One contact of the grasp, in the grasp frame (any frame, as long as the load uses the same).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PullContact {
    /// Contact point (m).
    pub position: [f64; 3],
    /// Unit normal into the target (the direction the finger pushes).
    pub normal: [f64; 3],
    /// Friction coefficient μ of the finger–wall pair.
    pub mu: f64,
    /// What the patch transmits besides forces.
    pub patch: ContactPatch,
}

/// The pull: the target's mass and centre of mass, the pull direction, and the grip force per contact.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PullLoad {
    /// Target mass m (kg).
    pub mass_kg: f64,
    /// Centre of mass (m, grasp frame).
    pub com: [f64; 3],
    /// Pull direction (unit, grasp frame): the way the gripper accelerates.
    pub direction: [f64; 3],
    /// Grip force per contact F_n (N): the squeeze Σ f_n = N F_n.
    pub grip_force_n: f64,
}

/// The pull resistance of a grasp.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PullResistance {
    /// The largest acceleration of the pull that the contacts hold (m/s²).
    pub a_max_m_s2: f64,
    /// Each contact's normal force at a_max (N).
    pub normal_forces_n: Vec<f64>,
    /// Each contact's friction use at a_max: √(f_t² + (m_n/e)²) / (μ f_n), 1 at the cone's edge.
    pub friction_use: Vec<f64>,
}

/// Why a pull resistance could not be computed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PullError {
    /// An input outside its domain: which.
    #[error("pull: {0}")]
    Input(&'static str),
    /// The solver did not reach an optimum: its status.
    #[error("pull: the cone program did not solve ({0})")]
    Solver(String),
}

const VARS: usize = 5; // f_n, f_t1, f_t2, m_n, m_b per contact

fn v3(a: [f64; 3]) -> Vector3<f64> {
    Vector3::from(a)
}

/// An in-surface basis (t1, t2) at a contact: t1 along the line for a line contact.
fn basis(c: &PullContact) -> (Vector3<f64>, Vector3<f64>, Vector3<f64>) {
    let n = v3(c.normal).normalize();
    let t1 = match c.patch {
        ContactPatch::Line { direction, .. } => {
            let d = v3(direction);
            (d - n * d.dot(&n)).normalize()
        }
        _ => {
            let a = if n.x.abs() < 0.9 { Vector3::x() } else { Vector3::y() };
            n.cross(&a).normalize()
        }
    };
    (n, t1, n.cross(&t1))
}

/// The largest pull acceleration the `contacts` hold under `load` (see the module's model).
pub fn pull_resistance(contacts: &[PullContact], load: &PullLoad) -> Result<PullResistance, PullError> {
    if contacts.is_empty() {
        return Err(PullError::Input("no contacts"));
    }
    let d = v3(load.direction);
    if !(load.mass_kg > 0.0 && load.mass_kg.is_finite()) {
        return Err(PullError::Input("mass must be positive"));
    }
    if !(load.grip_force_n > 0.0 && load.grip_force_n.is_finite()) {
        return Err(PullError::Input("grip force must be positive"));
    }
    let unit = (d.norm() - 1.0).abs() < 1e-6;
    if !unit || !v3(load.com).iter().all(|x| x.is_finite()) {
        return Err(PullError::Input("the direction must be a unit vector and the COM finite"));
    }
    let valid = |c: &PullContact| c.mu >= 0.0 && c.mu.is_finite() && v3(c.normal).norm() > 0.5;
    if !contacts.iter().all(valid) {
        return Err(PullError::Input("every contact needs μ ≥ 0 and a unit normal"));
    }
    let nc = contacts.len();
    let nx = VARS * nc + 1;
    let ia = nx - 1;
    let m = load.mass_kg;
    let moment = v3(load.com).cross(&d) * m;
    // Rows as (column, value) lists; b per row; cones in order.
    let mut rows: Vec<Vec<(usize, f64)>> = Vec::new();
    let mut b: Vec<f64> = Vec::new();
    let mut cones: Vec<SupportedConeT<f64>> = Vec::new();
    // Equalities: force (3), moment about the origin (3), squeeze (1), unused moments.
    let frames: Vec<_> = contacts.iter().map(basis).collect();
    for k in 0..3 {
        let mut r = vec![(ia, -m * d[k])];
        for (i, (n, t1, t2)) in frames.iter().enumerate() {
            r.extend([(VARS * i, n[k]), (VARS * i + 1, t1[k]), (VARS * i + 2, t2[k])]);
        }
        rows.push(r);
        b.push(0.0);
    }
    for k in 0..3 {
        let mut r = vec![(ia, -moment[k])];
        for (i, ((n, t1, t2), c)) in frames.iter().zip(contacts).enumerate() {
            let p = v3(c.position);
            let (pn, pt1, pt2) = (p.cross(n), p.cross(t1), p.cross(t2));
            r.extend([
                (VARS * i, pn[k]),
                (VARS * i + 1, pt1[k]),
                (VARS * i + 2, pt2[k]),
                (VARS * i + 3, n[k]),
                (VARS * i + 4, t2[k]),
            ]);
        }
        rows.push(r);
        b.push(0.0);
    }
    rows.push((0..nc).map(|i| (VARS * i, 1.0)).collect());
    b.push(nc as f64 * load.grip_force_n);
    let mut zero = 7;
    for (i, c) in contacts.iter().enumerate() {
        let unused: &[usize] = match c.patch {
            ContactPatch::Point => &[3, 4],
            ContactPatch::Hertz { .. } => &[4],
            ContactPatch::Line { .. } => &[],
        };
        for &j in unused {
            rows.push(vec![(VARS * i + j, 1.0)]);
            b.push(0.0);
            zero += 1;
        }
    }
    cones.push(ZeroConeT(zero));
    // Inequalities: f_n ≥ 0, a ≥ 0, and a line's centre of pressure on the line.
    let mut nonneg = 0;
    for i in 0..nc {
        rows.push(vec![(VARS * i, -1.0)]);
        b.push(0.0);
        nonneg += 1;
    }
    rows.push(vec![(ia, -1.0)]);
    b.push(0.0);
    nonneg += 1;
    for (i, c) in contacts.iter().enumerate() {
        if let ContactPatch::Line { length_m, .. } = c.patch {
            if !(length_m > 0.0 && length_m.is_finite()) {
                return Err(PullError::Input("a line contact needs a positive length"));
            }
            // f_n L/2 ∓ m_b ≥ 0.
            for s in [1.0, -1.0] {
                rows.push(vec![(VARS * i, -length_m / 2.0), (VARS * i + 4, s)]);
                b.push(0.0);
                nonneg += 1;
            }
        }
    }
    cones.push(NonnegativeConeT(nonneg));
    // Friction: (μ f_n, f_t1, f_t2[, m_n / e]) in the second-order cone.
    let mut ecc = Vec::with_capacity(nc);
    for (i, c) in contacts.iter().enumerate() {
        let e = match c.patch {
            ContactPatch::Point => None,
            ContactPatch::Hertz { radius_m } if radius_m > 0.0 && radius_m.is_finite() => {
                Some(3.0 * std::f64::consts::PI * radius_m / 16.0)
            }
            ContactPatch::Hertz { .. } => return Err(PullError::Input("a Hertz patch needs a positive radius")),
            ContactPatch::Line { length_m, .. } => Some(length_m / 4.0),
        };
        ecc.push(e);
        rows.push(vec![(VARS * i, -c.mu)]);
        rows.push(vec![(VARS * i + 1, -1.0)]);
        rows.push(vec![(VARS * i + 2, -1.0)]);
        b.extend([0.0, 0.0, 0.0]);
        match e {
            Some(e) => {
                rows.push(vec![(VARS * i + 3, -1.0 / e)]);
                b.push(0.0);
                cones.push(SecondOrderConeT(4));
            }
            None => cones.push(SecondOrderConeT(3)),
        }
    }
    let a_mat = csc(&rows, nx);
    let p_mat = CscMatrix::zeros((nx, nx));
    let mut q = vec![0.0; nx];
    q[ia] = -1.0;
    let settings = DefaultSettings { verbose: false, ..DefaultSettings::default() };
    let mut solver = DefaultSolver::new(&p_mat, &q, &a_mat, &b, &cones, settings)
        .map_err(|e| PullError::Solver(format!("{e:?}")))?;
    solver.solve();
    match solver.solution.status {
        SolverStatus::Solved | SolverStatus::AlmostSolved => {}
        s => return Err(PullError::Solver(format!("{s:?}"))),
    }
    let x = &solver.solution.x;
    let normal_forces_n: Vec<f64> = (0..nc).map(|i| x[VARS * i].max(0.0)).collect();
    let friction_use = (0..nc)
        .map(|i| {
            let (fn_, t1, t2, mn) = (x[VARS * i], x[VARS * i + 1], x[VARS * i + 2], x[VARS * i + 3]);
            let torsion = ecc[i].map_or(0.0, |e| mn / e);
            let cap = contacts[i].mu * fn_;
            if cap > 0.0 { (t1 * t1 + t2 * t2 + torsion * torsion).sqrt() / cap } else { 0.0 }
        })
        .collect();
    let a = x[ia];
    if !a.is_finite() {
        return Err(PullError::Solver("a non-finite optimum".into()));
    }
    Ok(PullResistance { a_max_m_s2: a.max(0.0), normal_forces_n, friction_use })
}

/// A compressed-column matrix of `rows` (each a list of (column, value)) with `ncols` columns.
fn csc(rows: &[Vec<(usize, f64)>], ncols: usize) -> CscMatrix<f64> {
    let mut cols: Vec<Vec<(usize, f64)>> = vec![Vec::new(); ncols];
    for (r, row) in rows.iter().enumerate() {
        for &(c, v) in row {
            if v != 0.0 {
                cols[c].push((r, v));
            }
        }
    }
    let mut colptr = vec![0];
    let (mut rowval, mut nzval) = (Vec::new(), Vec::new());
    for col in &mut cols {
        col.sort_by_key(|e| e.0);
        for &(r, v) in col.iter() {
            rowval.push(r);
            nzval.push(v);
        }
        colptr.push(rowval.len());
    }
    CscMatrix::new(rows.len(), ncols, colptr, rowval, nzval)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two opposed contacts at x = ±w/2 pinching along x.
    fn pinch(w: f64, mu: f64, patch: ContactPatch) -> [PullContact; 2] {
        [
            PullContact { position: [-w / 2.0, 0.0, 0.0], normal: [1.0, 0.0, 0.0], mu, patch },
            PullContact { position: [w / 2.0, 0.0, 0.0], normal: [-1.0, 0.0, 0.0], mu, patch },
        ]
    }

    #[test]
    fn an_axial_pull_through_the_com_holds_up_to_two_mu_f_over_m() {
        // Pull along z with the COM on the z axis: no moment; a_max = 2 μ F_n / m whatever the patch.
        for patch in [ContactPatch::Point, ContactPatch::Hertz { radius_m: 0.002 }] {
            let load =
                PullLoad { mass_kg: 50.0, com: [0.0, 0.0, -1.2], direction: [0.0, 0.0, 1.0], grip_force_n: 150.0 };
            let r = pull_resistance(&pinch(0.004, 1.6, patch), &load).unwrap();
            let exact = 2.0 * 1.6 * 150.0 / 50.0;
            assert!((r.a_max_m_s2 - exact).abs() < 1e-5 * exact, "{patch:?}: {} vs {exact}", r.a_max_m_s2);
            assert!(r.normal_forces_n.iter().all(|f| (f - 150.0).abs() < 1e-3), "{:?}", r.normal_forces_n);
            assert!(r.friction_use.iter().all(|u| (u - 1.0).abs() < 1e-4), "both at the cone's edge");
        }
    }

    #[test]
    fn a_pull_off_the_com_is_limited_by_the_torsion_the_patches_hold() {
        // COM at y = h beside the closing axis, pull along z: the moment m a h about the closing axis x can only be
        // carried by torsion (tangential forces at x = ±w/2 have no moment about x). Per finger the elliptic cone
        // gives (m a / 2)² + (m a h / (2 e))² = (μ F)², so a = 2 μ F / (m √(1 + (h/e)²)), e = 3π a_c / 16.
        let (m, mu, f, h, ac) = (50.0, 0.5, 100.0, 0.3, 0.003);
        let e = 3.0 * std::f64::consts::PI * ac / 16.0;
        let load = PullLoad { mass_kg: m, com: [0.0, h, 0.0], direction: [0.0, 0.0, 1.0], grip_force_n: f };
        let r = pull_resistance(&pinch(0.004, mu, ContactPatch::Hertz { radius_m: ac }), &load).unwrap();
        let exact = 2.0 * mu * f / (m * (1.0 + (h / e).powi(2)).sqrt());
        assert!((r.a_max_m_s2 - exact).abs() < 1e-4 * exact, "{} vs {exact}", r.a_max_m_s2);
        // Point contacts cannot hold any such moment.
        let r = pull_resistance(&pinch(0.004, mu, ContactPatch::Point), &load).unwrap();
        assert!(r.a_max_m_s2 < 1e-6, "{}", r.a_max_m_s2);
    }

    #[test]
    fn a_line_contact_holds_a_moment_along_its_length_by_its_pressure() {
        // Lines along y on both faces (normals ±x), COM at x = c beside them, pull along y: the moment m a c about z
        // is carried by each line's centre of pressure (|m_b| ≤ f_n L/2 about the axis across the line, here ±z)
        // and by the tangential forces' small lever w/2. Pushing the friction to its edge on one finger:
        // m a c ≤ F L + (w/2)(2 μ F − m a), so a = F (L + w μ) / (m (c + w/2)), below the friction limit 2 μ F / m.
        let (m, mu, f, c, w, l) = (10.0, 0.5, 100.0, 0.5, 0.004, 0.02);
        let line = |l: f64| ContactPatch::Line { length_m: l, direction: [0.0, 1.0, 0.0] };
        let load = PullLoad { mass_kg: m, com: [c, 0.0, 0.0], direction: [0.0, 1.0, 0.0], grip_force_n: f };
        let short = pull_resistance(&pinch(w, mu, line(l)), &load).unwrap();
        let exact = f * (l + w * mu) / (m * (c + w / 2.0));
        assert!((short.a_max_m_s2 - exact).abs() < 1e-4 * exact, "{} vs {exact}", short.a_max_m_s2);
        // A long enough line leaves the friction limit.
        let long = pull_resistance(&pinch(w, mu, line(10.0)), &load).unwrap();
        assert!((long.a_max_m_s2 - 2.0 * mu * f / m).abs() < 1e-4, "{}", long.a_max_m_s2);
    }

    #[test]
    fn a_pull_along_the_closing_axis_shifts_the_squeeze_to_one_finger() {
        // Along +x (the first finger's normal): it pushes with up to 2 F, the other goes slack; no friction needed.
        let load = PullLoad { mass_kg: 20.0, com: [0.0, 0.0, 0.0], direction: [1.0, 0.0, 0.0], grip_force_n: 100.0 };
        let r = pull_resistance(&pinch(0.004, 0.3, ContactPatch::Point), &load).unwrap();
        assert!((r.a_max_m_s2 - 10.0).abs() < 1e-3, "{}", r.a_max_m_s2);
        assert!((r.normal_forces_n[0] - 200.0).abs() < 1e-2 && r.normal_forces_n[1] < 1e-2);
        let bad = PullLoad { mass_kg: 0.0, ..load };
        assert!(matches!(pull_resistance(&pinch(0.004, 0.3, ContactPatch::Point), &bad), Err(PullError::Input(_))));
    }
}
