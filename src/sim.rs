//! A pull simulation (rapier3d, the dimforge sibling of parry) that replays the paper's validation experiment on a
//! planned grasp: the target free-floating and weightless with its mass properties, the nozzle wall near the grasp
//! as convex pieces of the wall solid, two fingers (spherical tips or flat pads) closing on it with the grip force
//! through force-limited prismatic joint motors on a kinematic wrist, and the wrist pulled along the pull direction
//! with a trapezoidal velocity profile. It records the paper's slip signals for each finger: the planar distance d
//! the finger has slid over the wall and its pivot angle dθ about the wall normal, both in the target's frame.
//!
//! Everything is expressed in the grasp's TCP frame (y closing from the outer finger toward the inner, z the
//! approach), so that f32 positions stay small. The contact model is rapier's: Coulomb friction per contact point,
//! with μ of the pair; a ball touches the wall at one point, so a spherical tip has none of the Hertz patch's
//! torsional friction that [`crate::score::pull`] counts, while a pad's face touches at several points and so
//! resists moments.

use nalgebra::{Matrix3, SymmetricEigen, UnitQuaternion, Vector3};
use rapier3d::prelude::{
    CoefficientCombineRule, ColliderBuilder, FrictionModel, Group, IntegrationParameters, InteractionGroups,
    InteractionTestMode, MotorModel, PhysicsWorld, PrismaticJointBuilder, RigidBodyBuilder, RigidBodyHandle,
    SpringCoefficients,
};
use serde::Serialize;

use crate::score::MassProperties;
use crate::score::pull::PullProfile;

/// A finger's tip.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum Tip {
    /// A sphere of this radius (m).
    Sphere {
        /// Radius (m).
        radius_m: f64,
    },
    /// A flat pad, its face ⟂ the closing axis: width along TCP x, length along the approach (m).
    Pad {
        /// Width (m).
        width_m: f64,
        /// Length (m).
        length_m: f64,
    },
}

/// One finger: where it touches the wall when closed, the wall's normal there, the way it closes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Finger {
    /// Contact point on the wall face (m, TCP frame).
    pub contact: Vector3<f64>,
    /// Unit normal out of the wall at the contact (toward the finger).
    pub normal: Vector3<f64>,
    /// Unit direction the finger moves to close (against the normal).
    pub closing: Vector3<f64>,
}

/// What is simulated: the target, its wall, the fingers, the grip and the pull.
#[derive(Debug, Clone, PartialEq)]
pub struct PullScene {
    /// Target mass properties, centre of mass and inertia in the TCP frame (kg, m, kg·m²).
    pub mass: MassProperties,
    /// The wall near the grasp as convex pieces, each a point set whose hull is the piece (m, TCP frame).
    pub wall: Vec<Vec<Vector3<f64>>>,
    /// The outer and inner fingers.
    pub fingers: [Finger; 2],
    /// Their tip.
    pub tip: Tip,
    /// Grip force per finger (N): each motor's force limit.
    pub grip_force_n: f64,
    /// Friction coefficient of the finger–wall pair.
    pub mu: f64,
    /// Pull direction (unit, TCP frame).
    pub direction: Vector3<f64>,
}

/// The wrist's motion along the pull: accelerate at `accel`, cruise at `velocity`, decelerate to rest after
/// `distance` (a triangle when the distance is too short to reach the velocity).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PullMotion {
    /// Pull length (m).
    pub distance_m: f64,
    /// Cruise velocity (m/s).
    pub velocity_m_s: f64,
    /// Acceleration and deceleration (m/s²).
    pub accel_m_s2: f64,
}

impl PullMotion {
    /// The paper's profile over 0.3 m: slow (0.02 m/s, 0.1 m/s²), moderate (0.04, 0.5), fast (0.06, 1.0); a
    /// given acceleration keeps the moderate velocity.
    pub fn of(profile: PullProfile) -> Self {
        Self { distance_m: 0.3, velocity_m_s: profile.velocity(), accel_m_s2: profile.acceleration() }
    }

    /// Duration of the motion (s).
    pub fn duration(&self) -> f64 {
        let (v, a, d) = (self.peak_velocity(), self.accel_m_s2, self.distance_m);
        2.0 * v / a + (d - v * v / a) / v
    }

    fn peak_velocity(&self) -> f64 {
        self.velocity_m_s.min((self.distance_m * self.accel_m_s2).sqrt())
    }

    /// Distance (m), velocity (m/s) and acceleration (m/s²) at time `t` (s) from the start.
    pub fn at(&self, t: f64) -> (f64, f64, f64) {
        let (v, a, d) = (self.peak_velocity(), self.accel_m_s2, self.distance_m);
        let ta = v / a;
        let total = self.duration();
        let t = t.clamp(0.0, total);
        if t < ta {
            (0.5 * a * t * t, a * t, a)
        } else if t < total - ta {
            (0.5 * a * ta * ta + v * (t - ta), v, 0.0)
        } else if t < total {
            let r = total - t;
            (d - 0.5 * a * r * r, a * r, -a)
        } else {
            (d, 0.0, 0.0)
        }
    }
}

/// Step size and thresholds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SimOptions {
    /// Time step (s).
    pub dt_s: f64,
    /// Time the fingers get to close and settle before the pull (s).
    pub settle_s: f64,
    /// Time simulated after the wrist stops (s).
    pub after_s: f64,
    /// A finger slid farther than this over the wall has slipped (m).
    pub slip_m: f64,
    /// A finger pivoted more than this about the wall normal has slipped (rad).
    pub pivot_rad: f64,
    /// Keep one sample in this many steps.
    pub record_every: usize,
}

impl Default for SimOptions {
    fn default() -> Self {
        Self {
            dt_s: 1.0 / 500.0,
            settle_s: 0.3,
            after_s: 0.2,
            slip_m: 1e-3,
            pivot_rad: 1f64.to_radians(),
            record_every: 5,
        }
    }
}

/// One recorded instant.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Sample {
    /// Time from the start of the pull (s; negative while settling).
    pub t_s: f64,
    /// The wrist's distance along the pull (m), velocity (m/s) and acceleration (m/s²).
    pub wrist: [f64; 3],
    /// Each finger's planar slip d over the wall since the pull began (m), outer then inner.
    pub d_m: [f64; 2],
    /// Each finger's pivot dθ about the wall normal since the pull began (rad).
    pub dtheta_rad: [f64; 2],
    /// The target's distance along the pull (m).
    pub target_m: f64,
    /// The target's rotation since the pull began (rad; the wrist does not rotate): the grasp pivoting as a whole,
    /// which neither finger's slip shows when the tips roll.
    pub tilt_rad: f64,
}

/// The outcome of a simulated pull.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PullRun {
    /// Whether both fingers stayed within the slip and pivot thresholds.
    pub held: bool,
    /// Each finger's largest planar slip (m).
    pub d_max_m: [f64; 2],
    /// Each finger's largest pivot (rad).
    pub dtheta_max_rad: [f64; 2],
    /// The target's largest rotation (rad).
    pub tilt_max_rad: f64,
    /// The target's lag behind the wrist along the pull at the end (m).
    pub lag_m: f64,
    /// The motion simulated.
    pub motion: PullMotion,
    /// The options.
    pub options: SimOptions,
    /// Steps simulated.
    pub steps: usize,
    /// The recorded time signals.
    #[serde(skip)]
    pub samples: Vec<Sample>,
}

/// Why a simulation could not be set up.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimError {
    /// An input outside its domain: which, and why.
    #[error("simulate: {0}")]
    Input(String),
}

fn v(x: &Vector3<f64>) -> rapier3d::math::Vector {
    rapier3d::math::Vector::new(x.x as f32, x.y as f32, x.z as f32)
}

fn n(x: rapier3d::math::Vector) -> Vector3<f64> {
    Vector3::new(x.x as f64, x.y as f64, x.z as f64)
}

fn quat(q: &UnitQuaternion<f64>) -> rapier3d::math::Rotation {
    rapier3d::math::Rotation::from_xyzw(q.i as f32, q.j as f32, q.k as f32, q.w as f32)
}

fn unquat(q: &rapier3d::math::Rotation) -> UnitQuaternion<f64> {
    UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q.w as f64, q.x as f64, q.y as f64, q.z as f64))
}

/// The target as a free-floating rigid body (no colliders yet) with `mass`: its principal axes from the inertia.
pub fn target_body(mass: &MassProperties) -> Result<RigidBodyBuilder, SimError> {
    if !(mass.mass > 0.0 && mass.mass.is_finite()) {
        return Err(SimError::Input(format!("target mass {} kg", mass.mass)));
    }
    let sym = 0.5 * (mass.inertia + mass.inertia.transpose());
    let eig = SymmetricEigen::new(sym);
    if eig.eigenvalues.iter().any(|l| !(*l > 0.0 && l.is_finite())) {
        return Err(SimError::Input("the target's inertia is not positive definite".into()));
    }
    let mut axes: Matrix3<f64> = eig.eigenvectors;
    if axes.determinant() < 0.0 {
        axes.column_mut(2).neg_mut();
    }
    let frame = UnitQuaternion::from_matrix(&axes);
    let props = rapier3d::prelude::MassProperties::with_principal_inertia_frame(
        v(&mass.com),
        mass.mass as f32,
        v(&eig.eigenvalues),
        quat(&frame),
    );
    Ok(RigidBodyBuilder::dynamic()
        .additional_mass_properties(props)
        .linear_damping(0.0)
        .angular_damping(0.0)
        .gravity_scale(0.0)
        .can_sleep(false))
}

/// A world without gravity, with contact tolerances scaled to the millimetre scale of a pinch.
pub fn world(dt_s: f64) -> PhysicsWorld {
    let mut w = PhysicsWorld { gravity: rapier3d::math::Vector::ZERO, ..Default::default() };
    w.integration_parameters = IntegrationParameters {
        dt: dt_s as f32,
        length_unit: 0.01,
        // Rapier's default contacts are springs tuned for stacks (30 Hz, ζ 10): with the finger's mass that is a few
        // kN/m, and a 150 N grip would sink a tip through a 2 mm wall. At 300 Hz, ζ 1, with a 1 kg finger, a
        // contact is ~3.5 MN/m: 0.04 mm under 150 N.
        contact_softness: SpringCoefficients::new(CONTACT_HZ, 1.0),
        // One Coulomb cone per contact point. Rapier's default ("simplified") adds a rotational "twist" constraint
        // per manifold that holds a single-point contact against torsion it cannot carry: with it, a pinch on
        // two points resisted any moment about their line.
        friction_model: FrictionModel::Coulomb,
        num_solver_iterations: 8,
        ..Default::default()
    };
    w
}

/// Mass of each simulated finger (kg): it carries the motor force and sets, with [`CONTACT_HZ`], the contact
/// stiffness (rapier's contact springs scale with the effective mass).
const FINGER_MASS_KG: f32 = 1.0;
/// Principal inertia of each finger (kg·m²).
const FINGER_INERTIA: f32 = 1e-3;
/// Natural frequency of the contact springs (Hz).
const CONTACT_HZ: f32 = 300.0;
/// Stiffness (N/m) and damping (N·s/m) of the jaw linkage across the closing axis: the 2F-85's fingers are linked
/// and move symmetrically, so a load along the closing axis is carried by the linkage and only moves normal force
/// from one finger to the other while the motor keeps the squeeze (the rigid jaws of [`crate::score::pull`]).
const LINKAGE_N_M: f64 = 1e5;
const LINKAGE_N_S_M: f64 = 900.0;
/// Gap each finger starts from the wall (m).
const START_GAP_M: f64 = 1e-3;
/// Closing speed the motors aim for (m/s); their force limit is the grip force.
const CLOSING_SPEED_M_S: f32 = 0.05;

struct Built {
    world: PhysicsWorld,
    target: RigidBodyHandle,
    wrist: RigidBodyHandle,
    fingers: [RigidBodyHandle; 2],
    /// Each finger's contact point, in its body's frame.
    tips: [Vector3<f64>; 2],
    /// The closing axis (unit, the outer finger's closing direction) and the fingers' midpoint along it, relative
    /// to the wrist, when they start.
    axis: Vector3<f64>,
    mid0: f64,
}

impl Built {
    /// The jaw linkage: a spring-damper on the fingers' midpoint along the closing axis, relative to the wrist,
    /// applied equally to both (so it adds no squeeze).
    fn linkage(&mut self) {
        let w = n(self.world.bodies[self.wrist].translation());
        let wv = n(self.world.bodies[self.wrist].linvel());
        let (mut mid, mut vel) = (0.0, 0.0);
        for h in self.fingers {
            let b = &self.world.bodies[h];
            mid += 0.5 * (n(b.translation()) - w).dot(&self.axis);
            vel += 0.5 * (n(b.linvel()) - wv).dot(&self.axis);
        }
        let force = self.axis * (-LINKAGE_N_M * (mid - self.mid0) - LINKAGE_N_S_M * vel) * 0.5;
        for h in self.fingers {
            let b = &mut self.world.bodies[h];
            b.reset_forces(false);
            b.add_force(v(&force), true);
        }
    }
}

/// A massless collider with Coulomb friction `mu` (the pair's, not combined with the other side's) that touches
/// only the colliders of group `other` (the wall only the fingers, the fingers only the wall).
fn contact_surface(c: ColliderBuilder, mu: f64, own: Group, other: Group) -> ColliderBuilder {
    c.density(0.0)
        .friction(mu as f32)
        .friction_combine_rule(CoefficientCombineRule::Min)
        .collision_groups(InteractionGroups::new(own, other, InteractionTestMode::And))
}

fn build(scene: &PullScene, dt_s: f64) -> Result<Built, SimError> {
    if !(scene.grip_force_n > 0.0 && scene.mu >= 0.0 && scene.direction.norm() > 0.5) {
        return Err(SimError::Input("grip force, μ or pull direction out of range".into()));
    }
    let mut world = world(dt_s);
    let target = world.insert_body(target_body(&scene.mass)?);
    for piece in &scene.wall {
        let pts: Vec<_> = piece.iter().map(v).collect();
        let hull = ColliderBuilder::convex_hull(&pts)
            .ok_or_else(|| SimError::Input("a wall piece has no convex hull".into()))?;
        world.insert_collider(
            contact_surface(hull, scene.mu, Group::GROUP_1, Group::GROUP_2).restitution(0.0),
            Some(target),
        );
    }
    let wrist = world.insert_body(RigidBodyBuilder::kinematic_position_based());
    let mut fingers = Vec::new();
    let mut tips = Vec::new();
    let mut starts = Vec::new();
    for f in &scene.fingers {
        let closing = f.closing.normalize();
        let (collider, centre) = match scene.tip {
            Tip::Sphere { radius_m } => (ColliderBuilder::ball(radius_m as f32), f.contact + f.normal * radius_m),
            Tip::Pad { width_m, length_m } => {
                let thick = 0.002;
                // Box axes: x across (TCP x), y along the closing axis, z along the approach.
                let z = Vector3::z();
                let y = closing;
                let x = y.cross(&z).normalize();
                let z = x.cross(&y);
                let rot = UnitQuaternion::from_matrix(&Matrix3::from_columns(&[x, y, z]));
                let b = ColliderBuilder::cuboid((width_m / 2.0) as f32, thick as f32, (length_m / 2.0) as f32)
                    .rotation(quat(&rot).to_scaled_axis());
                (b, f.contact - closing * thick)
            }
        };
        let start = centre - closing * START_GAP_M;
        let body = RigidBodyBuilder::dynamic()
            .translation(v(&start))
            .additional_mass_properties(rapier3d::prelude::MassProperties::new(
                rapier3d::math::Vector::ZERO,
                FINGER_MASS_KG,
                rapier3d::math::Vector::splat(FINGER_INERTIA),
            ))
            .gravity_scale(0.0)
            .can_sleep(false);
        let h = world.insert_body(body);
        world.insert_collider(contact_surface(collider, scene.mu, Group::GROUP_2, Group::GROUP_1), Some(h));
        let joint = PrismaticJointBuilder::new(v(&closing))
            .local_anchor1(v(&start))
            .local_anchor2(rapier3d::math::Vector::ZERO)
            .motor_model(MotorModel::ForceBased)
            .motor_velocity(CLOSING_SPEED_M_S, 1e5)
            .motor_max_force(scene.grip_force_n as f32)
            .contacts_enabled(false);
        world.insert_impulse_joint(wrist, h, joint);
        fingers.push(h);
        tips.push(f.contact - start);
        starts.push(start);
    }
    let axis = scene.fingers[0].closing.normalize();
    let mid0 = 0.5 * (starts[0] + starts[1]).dot(&axis);
    Ok(Built { world, target, wrist, fingers: [fingers[0], fingers[1]], tips: [tips[0], tips[1]], axis, mid0 })
}

/// A finger's contact point in the target's frame, and the finger's orientation relative to the target.
fn relative(b: &Built, k: usize) -> (Vector3<f64>, UnitQuaternion<f64>) {
    let t = &b.world.bodies[b.target];
    let f = &b.world.bodies[b.fingers[k]];
    let (tq, fq) = (unquat(t.rotation()), unquat(f.rotation()));
    let world_tip = n(f.translation()) + fq * b.tips[k];
    (tq.inverse() * (world_tip - n(t.translation())), tq.inverse() * fq)
}

/// The twist angle (rad) of rotation `q` about the unit `axis`.
fn twist_about(q: &UnitQuaternion<f64>, axis: &Vector3<f64>) -> f64 {
    let along = q.imag().dot(axis);
    let a = 2.0 * along.atan2(q.w);
    (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI
}

/// Simulates `motion` on `scene`: the fingers close and settle with the wrist at rest, then the wrist moves.
pub fn simulate(scene: &PullScene, motion: &PullMotion, opts: &SimOptions) -> Result<PullRun, SimError> {
    if !(motion.distance_m > 0.0 && motion.velocity_m_s > 0.0 && motion.accel_m_s2 > 0.0 && opts.dt_s > 0.0) {
        return Err(SimError::Input("pull distance, velocity, acceleration and step must be positive".into()));
    }
    let mut b = build(scene, opts.dt_s)?;
    let dir = scene.direction.normalize();
    let settle = (opts.settle_s / opts.dt_s).ceil() as usize;
    let pull = ((motion.duration() + opts.after_s) / opts.dt_s).ceil() as usize;
    let mut base: Option<[(Vector3<f64>, UnitQuaternion<f64>); 2]> = None;
    let normals = scene.fingers.map(|f| f.normal.normalize());
    let mut samples = Vec::new();
    let (mut d_max, mut th_max) = ([0.0f64; 2], [0.0f64; 2]);
    let mut target0 = Vector3::zeros();
    let mut rot0 = UnitQuaternion::identity();
    let mut tilt_max = 0.0f64;
    let mut last =
        Sample { t_s: 0.0, wrist: [0.0; 3], d_m: [0.0; 2], dtheta_rad: [0.0; 2], target_m: 0.0, tilt_rad: 0.0 };
    for step in 0..settle + pull {
        let t = (step as f64 - settle as f64) * opts.dt_s;
        let wrist = if step >= settle { motion.at(t + opts.dt_s) } else { (0.0, 0.0, 0.0) };
        b.world.bodies[b.wrist].set_next_kinematic_translation(v(&(dir * wrist.0)));
        b.linkage();
        b.world.step();
        if step + 1 == settle {
            base = Some([relative(&b, 0), relative(&b, 1)]);
            target0 = n(b.world.bodies[b.target].center_of_mass());
            rot0 = unquat(b.world.bodies[b.target].rotation());
        }
        let Some(base) = &base else { continue };
        let mut s = Sample { t_s: t + opts.dt_s, wrist: [wrist.0, wrist.1, wrist.2], ..last };
        for k in 0..2 {
            let (p, q) = relative(&b, k);
            let dp = p - base[k].0;
            s.d_m[k] = (dp - normals[k] * dp.dot(&normals[k])).norm();
            s.dtheta_rad[k] = twist_about(&(q * base[k].1.inverse()), &normals[k]).abs();
            d_max[k] = d_max[k].max(s.d_m[k]);
            th_max[k] = th_max[k].max(s.dtheta_rad[k]);
        }
        s.target_m = (n(b.world.bodies[b.target].center_of_mass()) - target0).dot(&dir);
        s.tilt_rad = (unquat(b.world.bodies[b.target].rotation()) * rot0.inverse()).angle();
        tilt_max = tilt_max.max(s.tilt_rad);
        if step % opts.record_every.max(1) == 0 || step + 1 == settle + pull {
            samples.push(s);
        }
        last = s;
    }
    let held = (0..2).all(|k| d_max[k] <= opts.slip_m && th_max[k] <= opts.pivot_rad);
    Ok(PullRun {
        held,
        d_max_m: d_max,
        dtheta_max_rad: th_max,
        tilt_max_rad: tilt_max,
        lag_m: last.wrist[0] - last.target_m,
        motion: *motion,
        options: *opts,
        steps: settle + pull,
        samples,
    })
}

/// A free body's (linear momentum (kg·m/s), angular momentum about its COM (kg·m²/s), kinetic energy (J)).
pub type Motion = (Vector3<f64>, Vector3<f64>, f64);

/// The free-floating target alone for `duration_s`, from linear velocity `v0` (m/s) and angular velocity `w0`
/// (rad/s, world frame): (linear momentum (kg·m/s), angular momentum about the COM (kg·m²/s), kinetic energy (J))
/// at the start and at the end.
pub fn free_flight(
    mass: &MassProperties,
    v0: Vector3<f64>,
    w0: Vector3<f64>,
    duration_s: f64,
    dt_s: f64,
) -> Result<[Motion; 2], SimError> {
    let mut world = world(dt_s);
    let h = world.insert_body(target_body(mass)?.linvel(v(&v0)).angvel(v(&w0)));
    let state = |w: &PhysicsWorld| {
        let b = &w.bodies[h];
        let (lv, av) = (n(b.linvel()), n(b.angvel()));
        let r = unquat(b.rotation()).to_rotation_matrix();
        let inertia = r * mass.inertia * r.transpose();
        let l = inertia * av;
        (lv * mass.mass, l, 0.5 * mass.mass * lv.norm_squared() + 0.5 * av.dot(&l))
    };
    let start = state(&world);
    for _ in 0..(duration_s / dt_s).ceil() as usize {
        world.step();
    }
    Ok([start, state(&world)])
}

/// One profile's simulated pull of a grasp.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ProfileRun {
    /// The profile.
    pub profile: PullProfile,
    /// The planner's margin for it (a_max over the profile's acceleration), when the report has a_max.
    pub model_margin: Option<f64>,
    /// The simulated pull.
    #[serde(flatten)]
    pub run: PullRun,
    /// Wall-clock time of the simulation (s).
    pub elapsed_s: f64,
}

impl ProfileRun {
    /// "moderate (0.5 m/s²): holds, slip 0.02 / 0.01 mm, pivot 0.00 / 0.00° (model margin 3.38)".
    pub fn line(&self) -> String {
        let r = &self.run;
        format!(
            "{}: {}, slip outer {:.2} mm / inner {:.2} mm, pivot {:.2}° / {:.2}°, target tilt {:.2}°{}",
            self.profile,
            if r.held { "holds" } else { "SLIPS" },
            r.d_max_m[0] * 1e3,
            r.d_max_m[1] * 1e3,
            r.dtheta_max_rad[0].to_degrees(),
            r.dtheta_max_rad[1].to_degrees(),
            r.tilt_max_rad.to_degrees(),
            self.model_margin
                .map(|m| format!(" (model margin {m:.2}: {})", if m >= 1.0 { "holds" } else { "slips" }))
                .unwrap_or_default()
        )
    }
}

/// Simulates the 0.3 m pull of `grasp` under each profile (in parallel).
pub fn simulate_profiles(
    grasp: &ReportGrasp,
    profiles: &[PullProfile],
    opts: &SimOptions,
) -> Result<Vec<ProfileRun>, SimError> {
    use rayon::prelude::*;
    profiles
        .par_iter()
        .map(|p| {
            let t = std::time::Instant::now();
            let run = simulate(&grasp.scene, &PullMotion::of(*p), opts)?;
            Ok(ProfileRun {
                profile: *p,
                model_margin: grasp.a_max_m_s2.map(|a| a / p.acceleration()),
                run,
                elapsed_s: t.elapsed().as_secs_f64(),
            })
        })
        .collect()
}

/// The time signals of `runs` as CSV: one row per sample, the profile named in the first column.
pub fn csv(runs: &[ProfileRun]) -> String {
    let mut s = String::from(
        "profile,t_s,wrist_m,wrist_m_s,wrist_m_s2,target_m,d_outer_m,d_inner_m,dtheta_outer_rad,dtheta_inner_rad\n",
    );
    for r in runs {
        let name = r.profile.to_string();
        let name = name.split_whitespace().next().unwrap_or("");
        for x in &r.run.samples {
            s.push_str(&format!(
                "{name},{:.4},{:.6e},{:.6e},{:.6e},{:.6e},{:.6e},{:.6e},{:.6e},{:.6e}\n",
                x.t_s,
                x.wrist[0],
                x.wrist[1],
                x.wrist[2],
                x.target_m,
                x.d_m[0],
                x.d_m[1],
                x.dtheta_rad[0],
                x.dtheta_rad[1]
            ));
        }
    }
    s
}

/// A grasp of a `plan` report, ready to simulate.
#[derive(Debug, Clone)]
pub struct ReportGrasp {
    /// The scene.
    pub scene: PullScene,
    /// The grasp's rank in the report.
    pub rank: usize,
    /// The target model (with the report's measured exit geometry).
    pub target: crate::models::Target,
    /// The gripper model.
    pub gripper: crate::gripper::Gripper,
    /// The planner's pull resistance of this grasp (m/s²), if the report has one.
    pub a_max_m_s2: Option<f64>,
}

/// Reads grasp `rank` of the `plan --json` report at `path` (its `target` and `gripper` named as the shipped
/// models name themselves, or given by name or file) into a scene: the wall from the target model with the rim's
/// measured radius, thickness and contour, placed so its mid-surface passes through the grasp's TCP, over
/// ±80 mm of arc and from the exit to 30 mm below the pad.
pub fn scene_from_report(
    path: &std::path::Path,
    rank: usize,
    target: Option<&str>,
    gripper: Option<&str>,
) -> Result<ReportGrasp, crate::error::InputError> {
    use crate::error::InputError;
    let text = std::fs::read_to_string(path).map_err(|source| InputError::Io { path: path.into(), source })?;
    let value = serde_json::from_str(&text).map_err(|e| InputError::invalid(path, format!("not JSON: {e}")))?;
    scene_from_json(value, path, rank, target, gripper)
}

/// [`scene_from_report`] of a report already parsed (`path` names it in errors), e.g.
/// `serde_json::to_value(report::Report { .. })` of a plan in memory.
pub fn scene_from_json(
    value: serde_json::Value,
    path: &std::path::Path,
    rank: usize,
    target: Option<&str>,
    gripper: Option<&str>,
) -> Result<ReportGrasp, crate::error::InputError> {
    use crate::error::InputError;
    let bad = |m: String| InputError::invalid(path, m);
    if let Some(reason) = value.get("error").and_then(|e| e.get("reason")).and_then(|r| r.as_str()) {
        return Err(bad(format!("the plan gave no grasp ({reason}): nothing to simulate")));
    }
    let r: report::Report = serde_json::from_value(value).map_err(|e| bad(format!("not a plan report: {e}")))?;
    let Some(g) = r.grasps.iter().find(|g| g.rank == rank) else {
        let ranks: Vec<String> = r.grasps.iter().map(|g| g.rank.to_string()).collect();
        return Err(bad(format!(
            "no grasp of rank {rank} (the report has {})",
            if ranks.is_empty() { "none".to_string() } else { ranks.join(", ") }
        )));
    };
    let model = match target {
        Some(t) => crate::models::target(t)?,
        None => crate::models::target(&crate::models::target_key(&r.target))
            .ok()
            .filter(|m| m.name == r.target)
            .ok_or_else(|| bad(format!("target '{}' is not a shipped model: pass --target", r.target)))?,
    };
    let gripper = match gripper {
        Some(name) => crate::gripper::Gripper::load(name)?,
        None => report::shipped(crate::models::GRIPPERS, &r.gripper, |n| {
            crate::gripper::Gripper::load(n).map(|m| (m.name.clone(), m))
        })
        .ok_or_else(|| bad(format!("gripper '{}' is not a shipped model: pass --gripper", r.gripper)))??,
    };
    let target = report::measured(&model, &r.rim);
    let scene = report::scene(&r.rim, g, &target, &gripper).map_err(|e| bad(e.to_string()))?;
    Ok(ReportGrasp { scene, rank, target, gripper, a_max_m_s2: g.pull.as_ref().map(|p| p.a_max_m_s2) })
}

/// Half the arc of wall simulated around the grasp (m), and the facet width of its polygon (m).
const ARC_M: f64 = 0.05;
const FACET_SPHERE_M: f64 = 0.001;
const FACET_PAD_M: f64 = 0.005;

/// [`scene_from_report`] of a plan in memory: grasp `rank` of `plan`, made for `input` with `cfg`'s models.
pub fn scene_of_plan(
    plan: &crate::plan::Plan,
    cfg: &crate::plan::PlanConfig,
    input: &str,
    rank: usize,
) -> Result<ReportGrasp, crate::error::InputError> {
    let report = crate::report::Report {
        input: input.into(),
        frame: None,
        target: cfg.target.name.clone(),
        gripper: cfg.gripper.name.clone(),
        plan,
    };
    let value = serde_json::to_value(&report).expect("a report serialises");
    scene_from_json(value, std::path::Path::new(input), rank, None, None)
}

/// The parts of a plan report the simulation reads.
mod report {
    use nalgebra::{Isometry3, Matrix3, Translation3, UnitQuaternion, Vector3};
    use serde::Deserialize;

    use super::{ARC_M, FACET_PAD_M, FACET_SPHERE_M, Finger, PullScene, SimError, Tip};
    use crate::models::Target;

    #[derive(Deserialize)]
    pub(super) struct Report {
        pub(super) target: String,
        pub(super) gripper: String,
        pub(super) rim: Rim,
        pub(super) grasps: Vec<Grasp>,
    }

    #[derive(Deserialize)]
    pub(super) struct Rim {
        center: [f64; 3],
        axis: [f64; 3],
        radius: f64,
        wall_thickness: f64,
        wall: Option<Wall>,
    }

    #[derive(Deserialize)]
    struct Wall {
        contour: Option<crate::segment::measure::ContourFit>,
    }

    #[derive(Deserialize)]
    pub(super) struct Grasp {
        pub(super) rank: usize,
        pose: Pose,
        insertion_depth: f64,
        contacts: Vec<Contact>,
        pub(super) pull: Option<Pull>,
    }

    #[derive(Deserialize)]
    struct Pose {
        position: [f64; 3],
        orientation_xyzw: [f64; 4],
    }

    #[derive(Deserialize)]
    struct Contact {
        side: String,
        position: [f64; 3],
        normal: [f64; 3],
    }

    #[derive(Deserialize)]
    pub(super) struct Pull {
        direction: [f64; 3],
        mu: f64,
        pub(super) a_max_m_s2: f64,
        grip_force_n: Option<f64>,
        normal_forces_n: Vec<f64>,
    }

    /// The shipped model whose display name is `name` (`load` gives (name, model) for a shipped key).
    pub(super) fn shipped<T, E>(
        table: &[(&str, &str)],
        name: &str,
        load: impl Fn(&str) -> Result<(String, T), E>,
    ) -> Option<Result<T, E>> {
        table.iter().find_map(|(key, _)| match load(key) {
            Ok((n, m)) => (n == name).then_some(Ok(m)),
            Err(e) => Some(Err(e)),
        })
    }

    /// The model with the report's measured exit geometry, the contour chosen as the planner chose it.
    pub(super) fn measured(model: &Target, rim: &Rim) -> Target {
        let contour = rim.wall.as_ref().and_then(|w| w.contour.as_ref());
        let (alpha, c) = crate::plan::exit_contour(model, contour);
        model.with_exit_geometry(rim.radius, rim.wall_thickness, alpha, c)
    }

    fn v3(a: [f64; 3]) -> Vector3<f64> {
        Vector3::from(a)
    }

    pub(super) fn scene(
        rim: &Rim,
        g: &Grasp,
        target: &Target,
        gripper: &crate::gripper::Gripper,
    ) -> Result<PullScene, SimError> {
        let q = g.pose.orientation_xyzw;
        let rot = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q[3], q[0], q[1], q[2]));
        let tcp = Isometry3::from_parts(Translation3::from(v3(g.pose.position)), rot);
        let to_tcp = |p: Vector3<f64>| tcp.inverse_transform_point(&p.into()).coords;
        let dir_tcp = |d: Vector3<f64>| tcp.rotation.inverse() * d;
        let (c, a) = (v3(rim.center), v3(rim.axis).normalize());
        let rel = tcp.translation.vector - c;
        let radial = rel - a * rel.dot(&a);
        let e_r = radial.try_normalize(1e-9).ok_or_else(|| SimError::Input("the TCP is on the rim's axis".into()))?;
        let e_t = a.cross(&e_r);
        let n = &target.nozzle;
        let t = n.wall_thickness;
        let outer = |d: f64| n.inner_radius(d) + t / n.half_angle(d).cos();
        // The model wall moved radially so that its mid-surface passes through the TCP (as the planner placed it).
        let d_tcp = -rel.dot(&a);
        let shift = radial.norm() - 0.5 * (n.inner_radius(d_tcp) + outer(d_tcp));
        let r_mid = radial.norm();
        // ±50 mm of arc in facets of 1 mm for a sphere: in the concave inner wall it touches one facet, not two (a
        // coarse polygon would give it a spurious second contact, and torsion with it). A pad spans several facets
        // either way; 5 mm ones keep its contact count (and the solver) manageable.
        let facet = match gripper.pad.shape {
            crate::score::FingerShape::Sphere { .. } => FACET_SPHERE_M,
            crate::score::FingerShape::Planar => FACET_PAD_M,
        };
        let half_arc = (ARC_M / r_mid).min(0.6);
        let n_az = ((2.0 * half_arc * r_mid) / facet).ceil().max(2.0) as usize;
        let depth = (g.insertion_depth + gripper.pad.length + 0.03).min(n.length);
        let n_d = (depth / 0.005).ceil().max(1.0) as usize;
        let point = |phi: f64, d: f64, r: f64| to_tcp(c + (e_r * phi.cos() + e_t * phi.sin()) * (r + shift) - a * d);
        let mut wall = Vec::with_capacity(n_az * n_d);
        for i in 0..n_az {
            let (p0, p1) = (
                -half_arc + 2.0 * half_arc * i as f64 / n_az as f64,
                -half_arc + 2.0 * half_arc * (i + 1) as f64 / n_az as f64,
            );
            for j in 0..n_d {
                let (d0, d1) = (depth * j as f64 / n_d as f64, depth * (j + 1) as f64 / n_d as f64);
                let mut piece = Vec::with_capacity(8);
                for phi in [p0, p1] {
                    for d in [d0, d1] {
                        piece.push(point(phi, d, n.inner_radius(d)));
                        piece.push(point(phi, d, outer(d)));
                    }
                }
                wall.push(piece);
            }
        }
        let side = |s: &str| {
            g.contacts
                .iter()
                .find(|k| k.side == s)
                .ok_or_else(|| SimError::Input(format!("the grasp has no {s} contact")))
        };
        let (o, i) = (side("outer")?, side("inner")?);
        let finger = |k: &Contact, closing: Vector3<f64>| Finger {
            contact: to_tcp(v3(k.position)),
            normal: dir_tcp(v3(k.normal)).normalize(),
            closing,
        };
        let fingers = [finger(o, Vector3::y()), finger(i, -Vector3::y())];
        let tip = match gripper.pad.shape {
            crate::score::FingerShape::Sphere { radius } => Tip::Sphere { radius_m: radius },
            crate::score::FingerShape::Planar => Tip::Pad { width_m: gripper.pad.width, length_m: gripper.pad.length },
        };
        let frame = Matrix3::from_columns(&[e_r, e_t, a]);
        let r_tcp = tcp.rotation.to_rotation_matrix().into_inner();
        let inertia = r_tcp.transpose() * frame * target.mass.inertia * frame.transpose() * r_tcp;
        let com = to_tcp(c + a * target.mass.com.z);
        let (direction, mu, force) = match &g.pull {
            Some(p) => (
                dir_tcp(v3(p.direction)),
                p.mu,
                p.grip_force_n.unwrap_or(p.normal_forces_n.iter().sum::<f64>() / p.normal_forces_n.len().max(1) as f64),
            ),
            None => {
                let wall_material = target.nozzle.material.name.ok_or_else(|| {
                    SimError::Input("no pull in the report and the wall's material has no name, so no μ".into())
                })?;
                let mu = crate::models::friction(&gripper.pad.material, wall_material)
                    .map_err(|e| SimError::Input(e.to_string()))?;
                (dir_tcp(a), mu, gripper.force)
            }
        };
        Ok(PullScene {
            mass: crate::score::MassProperties { mass: target.mass.mass, com, inertia },
            wall,
            fingers,
            tip,
            grip_force_n: force,
            mu,
            direction: direction.normalize(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A flat slab wall (thickness `t`, the TCP at its middle), pinched across y, its centre of mass `com_z` behind
    /// the grasp along the approach.
    fn slab(tip: Tip, mass_kg: f64, com_z: f64, force: f64, mu: f64, direction: Vector3<f64>) -> PullScene {
        let t = 0.004;
        let (hx, z0, z1) = (0.04, -0.03, 0.05);
        let mut piece = Vec::new();
        for x in [-hx, hx] {
            for y in [-t / 2.0, t / 2.0] {
                for z in [z0, z1] {
                    piece.push(Vector3::new(x, y, z));
                }
            }
        }
        let i = mass_kg * 0.05;
        PullScene {
            mass: MassProperties {
                mass: mass_kg,
                com: Vector3::new(0.0, 0.0, com_z),
                inertia: Matrix3::from_diagonal(&Vector3::new(i, i, i)),
            },
            wall: vec![piece],
            fingers: [
                Finger { contact: Vector3::new(0.0, -t / 2.0, 0.0), normal: -Vector3::y(), closing: Vector3::y() },
                Finger { contact: Vector3::new(0.0, t / 2.0, 0.0), normal: Vector3::y(), closing: -Vector3::y() },
            ],
            tip,
            grip_force_n: force,
            mu,
            direction,
        }
    }

    const PAD: Tip = Tip::Pad { width_m: 0.02, length_m: 0.03 };

    #[test]
    fn a_stationary_pinch_holds_without_slip() {
        for tip in [PAD, Tip::Sphere { radius_m: 0.01 }] {
            let scene = slab(tip, 20.0, 0.3, 50.0, 0.5, -Vector3::z());
            // A pull of a micrometre: the fingers close, settle and stay.
            let still = PullMotion { distance_m: 1e-6, velocity_m_s: 1e-3, accel_m_s2: 1e-3 };
            let r = simulate(&scene, &still, &SimOptions { after_s: 0.5, ..Default::default() }).unwrap();
            assert!(r.held, "{tip:?}: {r:?}");
            assert!(r.d_max_m.iter().all(|d| *d < 1e-5), "{tip:?}: slip {:?}", r.d_max_m);
            assert!(r.dtheta_max_rad.iter().all(|a| *a < 1e-3), "{tip:?}: pivot {:?}", r.dtheta_max_rad);
        }
    }

    #[test]
    fn a_pull_through_the_centre_of_mass_holds_up_to_two_mu_f_over_m_and_slips_above() {
        // 20 kg, μ 0.5, 50 N per finger: a_max = 2 μ F / m = 2.5 m/s². Constant acceleration over 5 cm (the
        // velocity is never reached), then the same deceleration.
        let (m, mu, f) = (20.0, 0.5, 50.0);
        let a_max = 2.0 * mu * f / m;
        let scene = slab(PAD, m, 0.3, f, mu, -Vector3::z());
        let run = |a: f64| {
            let motion = PullMotion { distance_m: 0.05, velocity_m_s: 10.0, accel_m_s2: a };
            simulate(&scene, &motion, &SimOptions::default()).unwrap()
        };
        let below = run(0.9 * a_max);
        assert!(below.held, "0.9 a_max slipped: {:?}", below.d_max_m);
        let above = run(1.1 * a_max);
        assert!(!above.held, "1.1 a_max held: {:?}", above.d_max_m);
        // Above the limit the slip is what the friction leaves: ½ (a − a_max) t² over the acceleration phase.
        let ta = (0.05 / (1.1 * a_max)).sqrt();
        let want = 0.5 * 0.1 * a_max * ta * ta;
        let got = above.d_max_m[0].max(above.d_max_m[1]);
        assert!((got - want).abs() < 0.3 * want, "slip {got} m, hand calculation {want} m");
    }

    #[test]
    fn free_flight_keeps_momentum_and_energy() {
        let mass = MassProperties {
            mass: 30.0,
            com: Vector3::new(0.1, -0.2, 0.4),
            inertia: Matrix3::from_diagonal(&Vector3::new(2.0, 2.0, 0.8)),
        };
        // Spinning about the symmetry axis (a principal axis, so no gyroscopic precession) while drifting.
        let [start, end] =
            free_flight(&mass, Vector3::new(0.1, 0.0, -0.05), Vector3::new(0.0, 0.0, 0.5), 2.0, 1.0 / 500.0).unwrap();
        assert!((end.0 - start.0).norm() < 1e-4 * start.0.norm(), "momentum {:?} → {:?}", start.0, end.0);
        assert!((end.1 - start.1).norm() < 1e-3 * start.1.norm(), "angular momentum {:?} → {:?}", start.1, end.1);
        assert!((end.2 - start.2).abs() < 1e-3 * start.2, "energy {} → {}", start.2, end.2);
    }

    #[test]
    fn the_motion_is_a_trapezoid_of_the_given_length() {
        let m = PullMotion::of(PullProfile::Slow);
        let (d, v, _) = m.at(m.duration());
        assert!((d - 0.3).abs() < 1e-12 && v.abs() < 1e-12);
        assert!((m.duration() - (0.3 / 0.02 + 0.02 / 0.1)).abs() < 1e-9);
        assert_eq!(m.at(1.0).1, 0.02);
        let tri = PullMotion { distance_m: 0.05, velocity_m_s: 10.0, accel_m_s2: 2.0 };
        assert!((tri.duration() - 2.0 * (0.05f64 / 2.0).sqrt()).abs() < 1e-9);
    }
}
