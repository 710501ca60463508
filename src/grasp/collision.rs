//! Collision of the gripper (two finger boxes and a palm box, parry3d cuboids) with the scene at the grasp and along
//! the straight approach from the pre-grasp: against the cloud (what the camera sees: the case, the lab, the far
//! wall) and against the fitted nozzle model as triangles (the side of the wall the camera does not see): a grid of
//! rings and azimuths ([`WallGrid`]), each box tested against the triangles of the rings and azimuth sectors it
//! reaches with parry3d's cuboid–triangle test.
//!
//! At the grasp the fingers are closed on the wall, so the boxes stop `contact_setback` short of the pad faces: the
//! wall under the pads is the contact, not a collision. Along the approach the fingers are open at the pre-grasp
//! width. Cloud points that the fitted wall explains are left to the mesh; the rest count as a collision only in
//! numbers (`min_points`), inside boxes shrunk by the depth noise, so a single noisy point does not veto a grasp.

use kiddo::{ImmutableKdTree, SquaredEuclidean};
use nalgebra::{Isometry3, Point3, Translation3, Vector3};
use parry3d::math::{Pose, Vector as PVec};
use parry3d::shape::{Cuboid, TriMesh, Triangle};
use serde::Serialize;

use super::candidates::{Candidate, box_depth_window, rim_frame};
use crate::cloud::sensor::Sensor;
use crate::cloud::{PointCloud, filter, is_finite};
use crate::gripper::Gripper;
use crate::models::{NozzleProfile, Target};
use crate::segment::Rim;

/// When in the motion a collision happens.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Phase {
    /// At the grasp, fingers closed on the wall.
    Grasp,
    /// Along the straight approach from the pre-grasp, fingers open.
    Approach,
}

/// What a gripper part hits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum Obstacle {
    /// Cloud points the fitted wall does not explain, this many inside the box.
    Cloud {
        /// Points inside the (shrunk) box.
        points: usize,
    },
    /// The nozzle model's unseen side.
    NozzleModel,
}

/// Where a gripper part collides.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Collision {
    /// "inner finger", "outer finger" or "palm".
    pub part: &'static str,
    /// At the grasp or on the approach.
    pub phase: Phase,
    /// What it hits.
    pub with: Obstacle,
}

/// A collision without its point count: the key rejections are counted under.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct CollisionKind {
    /// The gripper part.
    pub part: &'static str,
    /// The phase.
    pub phase: Phase,
    /// The nozzle model (`true`) or the cloud.
    pub nozzle_model: bool,
}

impl Collision {
    /// Its kind, for counting.
    pub fn kind(&self) -> CollisionKind {
        CollisionKind { part: self.part, phase: self.phase, nozzle_model: self.with == Obstacle::NozzleModel }
    }
}

impl std::fmt::Display for Phase {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Phase::Grasp => "grasp",
            Phase::Approach => "approach",
        })
    }
}

impl std::fmt::Display for Collision {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.with {
            Obstacle::Cloud { points } => {
                write!(f, "{} hits the cloud ({points} points) at the {}", self.part, self.phase)
            }
            Obstacle::NozzleModel => write!(f, "{} hits the nozzle model at the {}", self.part, self.phase),
        }
    }
}

impl std::fmt::Display for CollisionKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let with = if self.nozzle_model { "nozzle model" } else { "cloud" };
        write!(f, "{} hits the {with} at the {}", self.part, self.phase)
    }
}

impl Serialize for CollisionKind {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

/// Collision settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CollisionParams {
    /// Voxel size of the obstacle cloud (m).
    pub voxel: f32,
    /// Gap left between the finger boxes and the wall faces at the grasp (m).
    pub contact_setback: f64,
    /// Cloud points inside a box needed for a collision.
    pub min_points: usize,
    /// Pre-grasp offset back along the approach (m).
    pub pregrasp_offset: f64,
}

impl CollisionParams {
    /// The gripper's boxes at the grasp (closed on a wall of thickness `wall`, m) and on the approach (open to
    /// `opening`, m, swept back by the pre-grasp offset) ([`gripper_boxes`]), in that order.
    pub fn phase_boxes(&self, g: &Gripper, wall: f64, opening: f64) -> [[GripperBox; 3]; 2] {
        [
            gripper_boxes(g, wall, self.contact_setback, None, 0.0),
            gripper_boxes(g, wall, self.contact_setback, Some(opening), self.pregrasp_offset),
        ]
    }
}

impl Default for CollisionParams {
    fn default() -> Self {
        Self {
            voxel: 0.004,
            contact_setback: 0.003,
            min_points: 3,
            pregrasp_offset: crate::models::defaults::PREGRASP_OFFSET_M,
        }
    }
}

/// One box of the gripper: centre and half-extents in the gripper (TCP) frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GripperBox {
    /// Part name.
    pub part: &'static str,
    /// Centre in the TCP frame (m).
    pub centre: Vector3<f64>,
    /// Half-extents (m).
    pub half: Vector3<f64>,
}

impl GripperBox {
    /// The eight corners at `pose` (TCP frame → world), corner k taking −/+ half-extent along x, y, z from bits 0, 1, 2.
    pub fn corners(&self, pose: &Isometry3<f64>) -> [Vector3<f64>; 8] {
        std::array::from_fn(|k| {
            let s = Vector3::new([-1.0, 1.0][k & 1], [-1.0, 1.0][(k >> 1) & 1], [-1.0, 1.0][k >> 2]);
            (pose * Point3::from(self.centre + self.half.component_mul(&s))).coords
        })
    }
}

/// The gripper's boxes in the TCP frame: at the grasp (`opening = None`: closed on a wall of thickness `wall`,
/// set back from it) or swept along the approach over `sweep` metres with the fingers open at `opening`.
pub fn gripper_boxes(g: &Gripper, wall: f64, setback: f64, opening: Option<f64>, sweep: f64) -> [GripperBox; 3] {
    let tip = 0.5 * g.pad.length;
    let palm_face = -(g.finger.length - tip);
    let (y_in, y_out) = match opening {
        None => (0.5 * wall + setback, 0.5 * wall + g.finger.thickness),
        Some(o) => (0.5 * o, 0.5 * o + g.finger.thickness),
    };
    let wx = 0.5 * g.finger.width.max(g.pad.width);
    let (z0, z1) = (palm_face - sweep, tip);
    let finger = |part, sign: f64| GripperBox {
        part,
        centre: Vector3::new(0.0, sign * 0.5 * (y_in + y_out), 0.5 * (z0 + z1)),
        half: Vector3::new(wx, 0.5 * (y_out - y_in), 0.5 * (z1 - z0)),
    };
    let [px, py, pz] = g.palm;
    [
        finger("inner finger", 1.0),
        finger("outer finger", -1.0),
        GripperBox {
            part: "palm",
            centre: Vector3::new(0.0, 0.0, palm_face - 0.5 * (pz + sweep)),
            half: Vector3::new(0.5 * px, 0.5 * py, 0.5 * (pz + sweep)),
        },
    ]
}

/// The scene's obstacles for one plan.
pub struct Obstacles {
    points: Vec<[f32; 3]>,
    tree: ImmutableKdTree<f32, 3>,
    wall: WallGrid,
    camera_to_target: Isometry3<f64>,
    params: CollisionParams,
    /// The depth noise at the cloud's own focal length.
    sensor: Sensor,
}

fn to_pose(iso: &Isometry3<f64>) -> Pose {
    let t = iso.translation.vector;
    let q = iso.rotation.coords;
    Pose::from_parts(
        PVec::new(t.x as f32, t.y as f32, t.z as f32),
        parry3d::glamx::Quat::from_xyzw(q.x as f32, q.y as f32, q.z as f32, q.w as f32),
    )
}

/// The nozzle wall (inner face, outer face, rim annulus) as a triangle mesh in the target frame, every radius
/// moved by `radial_shift` (m; the fitted rim's radius less the model's, as the candidates are): the triangles of
/// a [`WallGrid`] of `azimuths` × `rings`.
pub fn nozzle_mesh(target: &Target, azimuths: usize, rings: usize, radial_shift: f64) -> TriMesh {
    let grid = WallGrid::new(target, azimuths, rings, radial_shift);
    let mut idx = Vec::new();
    for band in 0..=2 * rings {
        for j in 0..azimuths {
            idx.extend(grid.quad(band, j));
        }
    }
    TriMesh::new(grid.vertices, idx).expect("the nozzle mesh has vertices and valid indices")
}

/// The nozzle wall's triangles as a grid (target frame, f32 vertices): `rings` + 1 rings from the exit (depth 0)
/// to the throat, on the inner face and then on the outer face, each of `azimuths` vertices at azimuths
/// j·2π/`azimuths`. A band is the quads between two rings: bands 0..`rings` join the inner face's rings, bands
/// `rings`..2·`rings` the outer face's, and band 2·`rings` the exit rings of the two faces (the rim annulus); each
/// quad is two triangles. A box reaches only the bands within its depths and the azimuth sectors it spans
/// ([`box_sectors`]), so [`WallGrid::hits`] tests only those: no bounding-volume tree to build per plan.
#[derive(Debug, Clone)]
pub struct WallGrid {
    azimuths: usize,
    rings: usize,
    /// The nozzle's length (m): ring i lies at depth `length`·i/`rings`.
    length: f64,
    vertices: Vec<PVec>,
}

/// A margin (m) on the depth and box tests of [`WallGrid::hits`], far above the f32 rounding of the vertices and
/// of the box's pose (~1e-7 m at these sizes), so that no triangle parry3d's test could find touching is skipped.
const GRID_MARGIN: f64 = 1e-4;

impl WallGrid {
    /// The grid of `target`'s wall, every radius moved by `radial_shift` (m).
    pub fn new(target: &Target, azimuths: usize, rings: usize, radial_shift: f64) -> Self {
        let n = &target.nozzle;
        let t = n.wall_thickness;
        let unit: Vec<(f64, f64)> =
            (0..azimuths).map(|j| (j as f64 * std::f64::consts::TAU / azimuths as f64).sin_cos()).collect();
        let mut vertices = Vec::with_capacity(2 * (rings + 1) * azimuths);
        for off in [0.0, t] {
            for i in 0..=rings {
                let d = n.length * i as f64 / rings as f64;
                let r = n.inner_radius(d) + off / n.half_angle(d).cos() + radial_shift;
                vertices
                    .extend(unit.iter().map(|&(sin, cos)| PVec::new((r * cos) as f32, (r * sin) as f32, -d as f32)));
            }
        }
        Self { azimuths, rings, length: n.length, vertices }
    }

    /// The two triangles (vertex indices) of `band`'s quad at azimuth step `j` (to step j + 1).
    fn quad(&self, band: usize, j: usize) -> [[u32; 3]; 2] {
        let (a, per_face) = (self.azimuths as u32, self.rings + 1);
        let (r0, r1) = match band {
            b if b < self.rings => (b, b + 1),
            b if b < 2 * self.rings => (b + 1, b + 2),
            _ => (0, per_face),
        };
        let (r0, r1, j) = (r0 as u32, r1 as u32, j as u32);
        let k = (j + 1) % a;
        [[r0 * a + j, r1 * a + j, r1 * a + k], [r0 * a + j, r1 * a + k, r0 * a + k]]
    }

    /// Whether a box of half extents `half` (m) centred at `pose` (target frame) intersects a triangle of the wall,
    /// by parry3d's cuboid–triangle test (as a query against the whole mesh, [`nozzle_mesh`], tests it) on the
    /// triangles of the bands that reach the box's depths and of the sectors it spans; of those, only the ones
    /// that no face of the box separates (by more than [`GRID_MARGIN`]).
    pub fn hits(&self, pose: &Isometry3<f64>, half: &Vector3<f64>) -> bool {
        let corners = GripperBox { part: "", centre: Vector3::zeros(), half: *half }.corners(pose);
        let (z_lo, z_hi) =
            corners.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), q| (lo.min(q.z), hi.max(q.z)));
        let mut sectors = vec![false; self.azimuths];
        box_sectors(&corners, &mut sectors);
        // Ring i's depth; a band between depths a and b reaches the box where [−b, −a] meets [z_lo, z_hi].
        let depth = |i: usize| self.length * i as f64 / self.rings as f64;
        let reaches = |a: f64, b: f64| -b <= z_hi + GRID_MARGIN && -a >= z_lo - GRID_MARGIN;
        let bands = (0..self.rings)
            .filter(|&i| reaches(depth(i), depth(i + 1)))
            .flat_map(|i| [i, self.rings + i])
            .chain(reaches(0.0, 0.0).then_some(2 * self.rings));
        let to_box = pose.inverse();
        let h = half.map(|x| x + GRID_MARGIN);
        let local = |k: u32| {
            let v = self.vertices[k as usize];
            to_box * Point3::new(v.x as f64, v.y as f64, v.z as f64)
        };
        let separated =
            |t: &[Point3<f64>; 3]| (0..3).any(|k| t.iter().all(|q| q[k] > h[k]) || t.iter().all(|q| q[k] < -h[k]));
        // The pose parry3d's mesh query hands each triangle test: the box's pose in the mesh's frame, inverted
        // twice (so the same f32 rounding as a query against the whole mesh).
        let pose12 = to_pose(pose).inv_mul(&Pose::IDENTITY).inverse();
        let cuboid = Cuboid::new(PVec::new(half.x as f32, half.y as f32, half.z as f32));
        for band in bands {
            for j in (0..self.azimuths).filter(|&j| sectors[j]) {
                for tri in self.quad(band, j) {
                    if separated(&tri.map(local)) {
                        continue;
                    }
                    let [a, b, c] = tri.map(|k| self.vertices[k as usize]);
                    if parry3d::query::details::intersection_test_triangle_cuboid(
                        &pose12,
                        &Triangle::new(a, b, c),
                        &cuboid,
                    ) {
                        return true;
                    }
                }
            }
        }
        false
    }
}

/// Up to this many candidates, [`Obstacles::new`] reads the cloud about each one's boxes only.
const FEW: usize = 8;

/// The collision mesh's azimuth steps.
const MESH_AZIMUTHS: usize = 96;
/// The collision mesh's rings, exit to throat.
const MESH_RINGS: usize = 24;

/// Marks in `sectors` (one per mesh azimuth step) those that a box with these corners (target frame) can reach
/// into. A box is convex: where it does not hold the axis its azimuths are those of its corners, an arc of less
/// than π about its centroid's azimuth; where they span π or more it may hold the axis, and every sector is
/// marked. One sector more on each side, for rounding.
fn box_sectors(corners: &[Vector3<f64>], sectors: &mut [bool]) {
    use std::f64::consts::{PI, TAU};
    let n = sectors.len();
    let mean = corners.iter().sum::<Vector3<f64>>() / corners.len() as f64;
    let mid = mean.y.atan2(mean.x);
    let (lo, hi) = corners.iter().fold((0.0f64, 0.0f64), |(lo, hi), q| {
        let d = (q.y.atan2(q.x) - mid + PI).rem_euclid(TAU) - PI;
        (lo.min(d), hi.max(d))
    });
    if hi - lo >= PI - 1e-6 || mean.xy().norm() < 1e-9 {
        sectors.fill(true);
        return;
    }
    let step = TAU / n as f64;
    let (j0, j1) = (((mid + lo) / step).floor() as i64 - 1, ((mid + hi) / step).floor() as i64 + 1);
    for j in j0..=j1 {
        sectors[j.rem_euclid(n as i64) as usize] = true;
    }
}

impl Obstacles {
    /// Obstacles from the cloud (voxel-thinned) and the target model placed at the fitted rim. Only the part of
    /// the cloud that the gripper of some candidate can reach is kept: the cylinder about the rim axis that holds
    /// every candidate's boxes at the grasp and along the approach (all when `candidates` is empty).
    pub fn new(
        cloud: &PointCloud,
        rim: &Rim,
        target: &Target,
        gripper: &Gripper,
        candidates: &[Candidate],
        params: CollisionParams,
    ) -> Self {
        let camera_to_target = rim_frame(rim).inverse();
        let radial_shift = rim.radius - target.nozzle.exit_radius;
        // (lowest and highest axial coordinate, largest distance from the axis) of any box corner, target frame.
        let mut reach = (f64::INFINITY, f64::NEG_INFINITY, 0.0f64);
        let few = !candidates.is_empty() && candidates.len() <= FEW;
        // A few candidates (the last frame's grasps, when tracking): only the points within an axis-aligned box
        // (camera frame; lowest and highest corner) about each one's boxes at the grasp and the pre-grasp (so the
        // straight approach between them) count, grown by a voxel's diagonal plus 5 mm, so that every voxel that
        // can reach into a box is whole and the checks are those against the whole reach.
        let mut bounds: Option<Vec<([f32; 3], [f32; 3])>> = few.then(Vec::new);
        let grow = 3f64.sqrt() * params.voxel as f64 + 0.005;
        for c in candidates {
            let boxes = params.phase_boxes(gripper, target.nozzle.wall_thickness, c.opening_width);
            let pose = camera_to_target * c.tcp;
            for b in boxes.iter().flatten() {
                for q in &b.corners(&pose) {
                    reach = (reach.0.min(q.z), reach.1.max(q.z), reach.2.max(q.xy().norm()));
                }
            }
            if let Some(bounds) = &mut bounds {
                let (lo, hi) = boxes
                    .iter()
                    .flatten()
                    .flat_map(|b| b.corners(&c.tcp))
                    .fold((Vector3::repeat(f64::INFINITY), Vector3::repeat(f64::NEG_INFINITY)), |(lo, hi), q| {
                        (lo.inf(&q), hi.sup(&q))
                    });
                bounds.push((lo.map(|x| (x - grow) as f32).into(), hi.map(|x| (x + grow) as f32).into()));
            }
        }
        // A sphere about the rim's centre (the target frame's origin) that holds the reach cylinder.
        let bound_radius =
            (!candidates.is_empty()).then(|| (reach.0.abs().max(reach.1.abs()) + 0.01).hypot(reach.2 + 0.01) + 0.01);
        let in_bounds = |p: &[f32; 3]| {
            bounds.as_ref().is_none_or(|b| b.iter().any(|(lo, hi)| (0..3).all(|i| p[i] >= lo[i] && p[i] <= hi[i])))
        };
        // Every test below runs for each point in view (most of a frame): no division, square root or
        // trigonometry that a per-frame constant can take, distances compared squared.
        let (z_lo, z_hi, rho2) = (reach.0 - 0.01, reach.1 + 0.01, (reach.2 + 0.01).powi(2));
        let reachable =
            |q: &Point3<f64>| candidates.is_empty() || (q.z > z_lo && q.z < z_hi && q.x * q.x + q.y * q.y < rho2);
        let sensor = Sensor::of(cloud);
        let n = &target.nozzle;
        // σ(z) = σ(1 m)·z² (`DepthNoise`).
        let sigma_1m = sensor.sigma(1.0);
        // Points the fitted wall explains (within its half-thickness plus 2 mm and 3 σ of the depth noise) are the
        // nozzle itself: the mesh stands for them, so noise on the wall under the pads is not a collision.
        // The reach's bounding sphere about the rim centre, camera frame: a cheap f32 test before the transform.
        let (sc, sr2) = match bound_radius {
            Some(r) => (rim.center.map(|x| x as f32), (r * r) as f32),
            None => ([0.0; 3], f32::INFINITY),
        };
        // A cone's contour is a line: its angle's cosine and its radius's slope once per frame.
        let cone = matches!(n.profile, NozzleProfile::Cone)
            .then(|| (n.exit_half_angle.cos(), (n.exit_radius - n.throat_radius) / n.length));
        // A bell's: its tangents once per frame.
        let contour = n.contour_at();
        let explained_or_out = |p: &[f32; 3]| {
            if crate::cloud::dist2(p, &sc) > sr2 || !in_bounds(p) {
                return true;
            }
            let q = camera_to_target * Point3::new(p[0] as f64, p[1] as f64, p[2] as f64);
            if !reachable(&q) {
                return true;
            }
            let depth = -q.z;
            let z = p[2] as f64;
            let band = 0.5 * n.wall_thickness + 0.002 + 3.0 * sigma_1m * z * z;
            if depth < -band || depth > n.length + band {
                return false;
            }
            let d = depth.clamp(0.0, n.length);
            let (cos, inner) = match cone {
                Some((cos, slope)) => (cos, n.exit_radius - slope * d),
                None => (contour.half_angle(d).cos(), contour.inner_radius(d)),
            };
            let mid = inner + 0.5 * n.wall_thickness / cos + radial_shift;
            let radial = (q.x * q.x + q.y * q.y).sqrt() - mid;
            let across = radial * cos;
            // Beyond the exit plane only the rim annulus itself counts.
            let above = (-depth).max(0.0);
            across * across + above * above < band * band
        };
        // Only the pixels that can see the reach (a sphere about the rim's centre that holds the cylinder), or the
        // candidates' boxes.
        let rows = match &bounds {
            Some(b) => cloud.spans_in_view(
                &b.iter()
                    .map(|(lo, hi)| crate::cloud::aabb_view_box(lo.map(f64::from), hi.map(f64::from)))
                    .collect::<Vec<_>>(),
            ),
            None => cloud.rows_in_view(bound_radius.and_then(|r| crate::cloud::sphere_view_box(rim.center, r))),
        };
        // The depths that any of that can have, tested first: most pixels in view see the background beyond them.
        // Those of the sphere and, with candidates, of the box that holds the reach cylinder (target frame: its
        // camera depth is extreme at a corner; on the lab sample half the sphere's pixels lie outside it).
        let (mut z_min, mut z_max) = (sc[2] - sr2.sqrt(), sc[2] + sr2.sqrt());
        if !candidates.is_empty() {
            let [lo, hi] = box_depth_window(rim, rho2.sqrt(), [z_lo, z_hi]);
            (z_min, z_max) = (z_min.max(lo), z_max.min(hi));
        }
        if let Some(b) = &bounds {
            z_min = z_min.max(b.iter().map(|(lo, _)| lo[2]).fold(f32::INFINITY, f32::min));
            z_max = z_max.min(b.iter().map(|(_, hi)| hi[2]).fold(f32::NEG_INFINITY, f32::max));
        }
        let mut c = PointCloud::from_positions(crate::cloud::filter_map_rows(&rows, [z_min, z_max], |p| {
            (is_finite(p) && !explained_or_out(p)).then_some(*p)
        }));
        filter::voxel_grid(&mut c, params.voxel);
        let tree = ImmutableKdTree::new_from_slice(&c.positions);
        Self {
            points: c.positions,
            tree,
            wall: WallGrid::new(target, MESH_AZIMUTHS, MESH_RINGS, radial_shift),
            camera_to_target,
            params,
            sensor,
        }
    }

    /// Number of obstacle points (after thinning).
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// Whether there are no obstacle points.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// Cloud points inside a box at `pose` (camera frame), shrunk by the depth noise there.
    pub fn points_in_box(&self, pose: &Isometry3<f64>, b: &GripperBox) -> usize {
        let centre = pose * Point3::from(b.centre);
        let sigma = self.sensor.sigma(centre.z.max(0.1));
        let shrink = (0.001 + sigma).min(0.4 * b.half.min());
        let half = (b.half - Vector3::repeat(shrink)).map(|h| h as f32);
        let cuboid = Cuboid::new(PVec::new(half.x, half.y, half.z));
        let box_pose = to_pose(&(pose * Translation3::from(b.centre)));
        // Query spheres along the box's longest axis, each covering a near-cubic slab.
        let long = if b.half.z >= b.half.x.max(b.half.y) {
            2
        } else if b.half.y >= b.half.x {
            1
        } else {
            0
        };
        let short = (0..3).filter(|&i| i != long).map(|i| b.half[i]).fold(0.0, f64::max);
        let slabs = (b.half[long] / short.max(0.005)).ceil().max(1.0) as usize;
        let mut count = 0;
        let mut seen = std::collections::HashSet::new();
        for s in 0..slabs {
            let mut offset = Vector3::zeros();
            offset[long] = -b.half[long] + b.half[long] * (2 * s + 1) as f64 / slabs as f64;
            let c = pose * Point3::from(b.centre + offset);
            let mut ext = b.half;
            ext[long] = b.half[long] / slabs as f64;
            let r2 = ext.norm_squared() as f32;
            for nb in self.tree.within_unsorted::<SquaredEuclidean>(&[c.x as f32, c.y as f32, c.z as f32], r2) {
                let p = self.points[nb.item as usize];
                if parry3d::query::PointQuery::contains_point(&cuboid, &box_pose, PVec::new(p[0], p[1], p[2]))
                    && seen.insert(nb.item)
                {
                    count += 1;
                }
            }
        }
        count
    }

    /// Whether a box at `pose` (camera frame) intersects the nozzle model.
    pub fn hits_model(&self, pose: &Isometry3<f64>, b: &GripperBox) -> bool {
        self.wall.hits(&(self.camera_to_target * pose * Translation3::from(b.centre)), &b.half)
    }

    /// The first collision of a candidate's gripper at the grasp or along its approach, if any.
    pub fn check(&self, c: &Candidate, g: &Gripper, wall: f64) -> Option<Collision> {
        self.check_pose(&c.tcp, c.opening_width, g, wall)
    }

    /// [`Obstacles::check`] for a TCP pose (camera frame) and pre-grasp opening.
    pub fn check_pose(&self, tcp: &Isometry3<f64>, opening: f64, g: &Gripper, wall: f64) -> Option<Collision> {
        let p = &self.params;
        let [grasp, approach] = p.phase_boxes(g, wall, opening);
        for (phase, boxes) in [(Phase::Grasp, &grasp), (Phase::Approach, &approach)] {
            for b in boxes.iter() {
                if self.hits_model(tcp, b) {
                    return Some(Collision { part: b.part, phase, with: Obstacle::NozzleModel });
                }
                let n = self.points_in_box(tcp, b);
                if n >= p.min_points {
                    return Some(Collision { part: b.part, phase, with: Obstacle::Cloud { points: n } });
                }
            }
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grasp::candidates::{CandidateParams, generate};
    use crate::segment::Rim;

    fn rim() -> Rim {
        Rim::known([0.0, 0.0, 0.6], [0.0, 0.0, -1.0], 0.1885, 0.002)
    }

    #[test]
    fn a_pinch_on_the_bare_model_is_free_and_one_through_the_wall_is_not() {
        let t = crate::models::target("star24c").unwrap();
        let g = Gripper::load("robotiq-2f85").unwrap();
        let obs = Obstacles::new(&PointCloud::from_positions(vec![]), &rim(), &t, &g, &[], CollisionParams::default());
        let cands = generate(&rim(), &t, &g, &CandidateParams::default(), |_| true);
        // Straight pinches are free at every depth; turned ones tilt the palm onto the rim at depth (the paper's
        // "rotate without hitting the nozzle edge with the wrist"): the shallowest survives ±20°, none ±30°.
        for c in &cands {
            let hit = obs.check(c, &g, 0.002);
            if c.psi.abs() < 1e-9 || (c.psi.abs() < 0.35 && c.insertion_depth < 0.025) {
                assert!(hit.is_none(), "psi {} d {}: {hit:?}", c.psi, c.insertion_depth);
            }
            if c.psi.abs() > 0.5 {
                assert_eq!(hit.map(|h| h.part), Some("palm"));
            }
        }
        // The same pinch pushed 10 mm into the wall hits the model.
        let mut c = cands.iter().find(|c| c.psi == 0.0).unwrap().clone();
        let y = c.tcp.rotation * Vector3::y();
        c.tcp.translation.vector += y * 0.01;
        assert!(obs.check(&c, &g, 0.002).is_some_and(|k| k.with == Obstacle::NozzleModel));
    }

    #[test]
    fn a_boxs_sectors_hold_every_point_of_it() {
        // Boxes at random about a rim (some holding the axis): every point inside lies in a marked sector.
        let mut seed = 0x2545_f491_4f6c_dd1du64;
        let mut rnd = move || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        let step = std::f64::consts::TAU / MESH_AZIMUTHS as f64;
        let (mut partial, mut whole) = (0, 0);
        for _ in 0..300 {
            let (rho, phi) = (0.3 * rnd(), std::f64::consts::TAU * rnd());
            let axis = Vector3::new(rnd() - 0.5, rnd() - 0.5, rnd() - 0.5).normalize();
            let pose = Isometry3::from_parts(
                Translation3::new(rho * phi.cos(), rho * phi.sin(), 0.1 * (rnd() - 0.5)),
                nalgebra::UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_normalize(axis), 3.0 * rnd()),
            );
            let b = GripperBox {
                part: "box",
                centre: Vector3::zeros(),
                half: Vector3::new(0.003 + 0.08 * rnd(), 0.003 + 0.08 * rnd(), 0.003 + 0.1 * rnd()),
            };
            let mut marked = vec![false; MESH_AZIMUTHS];
            box_sectors(&b.corners(&pose), &mut marked);
            if marked.iter().all(|&m| m) {
                whole += 1;
            } else {
                partial += 1;
            }
            for _ in 0..2000 {
                let s = Vector3::new(2.0 * rnd() - 1.0, 2.0 * rnd() - 1.0, 2.0 * rnd() - 1.0);
                let q = pose * Point3::from(b.half.component_mul(&s));
                let j = (q.y.atan2(q.x).rem_euclid(std::f64::consts::TAU) / step) as usize % MESH_AZIMUTHS;
                assert!(marked[j], "a point at azimuth {:.4} rad outside the marked sectors", q.y.atan2(q.x));
            }
        }
        assert!(partial > 100 && whole > 0, "{partial} partial, {whole} whole");
    }

    #[test]
    fn the_grid_finds_the_boxes_that_a_query_of_the_whole_mesh_finds() {
        // Boxes of every size (half extents 1 to 30 mm) and turn about the wall: across the inner and outer faces,
        // the rim annulus, above the exit, at the throat and across azimuth 0/2π; and large ones holding the axis.
        // Each tested by the grid and by parry3d's query of the whole mesh (its BVH), on two cones, a bell and a
        // measured wall (a bell of another radius and thickness) with radial shifts.
        use rand::{Rng, SeedableRng};
        use std::f64::consts::{PI, TAU};
        let star24c = crate::models::target("star24c").unwrap();
        let walls = [
            (star24c.clone(), 0.0),
            (crate::models::target("star13b").unwrap(), 0.003),
            (crate::models::target("models/targets/custom-example.toml").unwrap(), -0.002),
            (star24c.with_exit_geometry(0.19, 0.004, 0.25, -0.4), 0.001),
        ];
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(14);
        for (t, shift) in &walls {
            let n = &t.nozzle;
            let grid = WallGrid::new(t, MESH_AZIMUTHS, MESH_RINGS, *shift);
            let mesh = nozzle_mesh(t, MESH_AZIMUTHS, MESH_RINGS, *shift);
            let (mut hits, mut total) = (0, 0);
            for k in 0..4000 {
                let d: f64 = rng.random_range(-0.03..n.length + 0.03);
                let (rho, phi) = if k % 10 == 0 {
                    (rng.random_range(0.0..0.02), rng.random_range(0.0..TAU))
                } else {
                    let r = n.inner_radius(d) + shift + rng.random_range(-0.03..n.wall_thickness + 0.03);
                    (r, if k % 10 == 1 { rng.random_range(-0.05..0.05) } else { rng.random_range(0.0..TAU) })
                };
                let axis = Vector3::new(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0), rng.random::<f64>());
                let pose = Isometry3::from_parts(
                    Translation3::new(rho * phi.cos(), rho * phi.sin(), -d),
                    nalgebra::UnitQuaternion::from_axis_angle(
                        &nalgebra::Unit::new_normalize(axis),
                        rng.random_range(0.0..PI),
                    ),
                );
                let scale = if k % 10 == 0 { -1.0..-0.5 } else { -3.0..-1.5 };
                let half = Vector3::from_fn(|_, _| 10f64.powf(rng.random_range(scale.clone())));
                let cuboid = Cuboid::new(PVec::new(half.x as f32, half.y as f32, half.z as f32));
                let want = parry3d::query::intersection_test(&to_pose(&pose), &cuboid, &Pose::IDENTITY, &mesh)
                    .map(|r| r.intersecting)
                    .unwrap_or(true);
                assert_eq!(grid.hits(&pose, &half), want, "{}: box {k} at {pose:?}, half {half:?}", t.name);
                hits += usize::from(want);
                total += 1;
            }
            assert!(hits > total / 4 && hits < total * 3 / 4, "{}: {hits} of {total} hit", t.name);
        }
    }

    #[test]
    fn cloud_points_in_the_fingers_path_are_a_collision() {
        let t = crate::models::target("star24c").unwrap();
        let g = Gripper::load("robotiq-2f85").unwrap();
        let cands = generate(&rim(), &t, &g, &CandidateParams::default(), |_| true);
        let c = cands.iter().find(|c| c.psi == 0.0).unwrap();
        let empty =
            Obstacles::new(&PointCloud::from_positions(vec![]), &rim(), &t, &g, &[], CollisionParams::default());
        assert!(empty.check(c, &g, 0.002).is_none());
        // A 6 mm cluster of points 0.25 m back along the approach (behind the palm at the grasp), where the open inner finger passes.
        let y = c.tcp.rotation * Vector3::y();
        let z = c.tcp.rotation * Vector3::z();
        let at = c.tcp.translation.vector - z * 0.25 + y * (0.5 * c.opening_width + 0.006);
        let pts: Vec<[f32; 3]> = (0..27)
            .map(|i| {
                let d = Vector3::new((i % 3) as f64 - 1.0, ((i / 3) % 3) as f64 - 1.0, (i / 9) as f64 - 1.0) * 0.003;
                let p = at + d;
                [p.x as f32, p.y as f32, p.z as f32]
            })
            .collect();
        let obs = Obstacles::new(&PointCloud::from_positions(pts), &rim(), &t, &g, &cands, CollisionParams::default());
        let hit = obs.check(c, &g, 0.002).expect("collides");
        assert_eq!((hit.part, hit.phase), ("inner finger", Phase::Approach), "{hit}");
    }
}
