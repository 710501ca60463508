//! Normals and principal curvatures on analytic surfaces sampled like a depth camera (one side visible).

use nozzle_grasp::cloud::{Intrinsics, PointCloud};
use nozzle_grasp::geometry::{self, GeometryParams, Neighbourhood};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr_shim::normal;

/// Tiny Box–Muller so the tests need no extra crate.
mod rand_distr_shim {
    use rand::Rng;
    pub fn normal(rng: &mut impl Rng, sigma: f64) -> f64 {
        let u1: f64 = rng.random_range(1e-12..1.0);
        let u2: f64 = rng.random_range(0.0..1.0);
        sigma * (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
}

const F: f64 = 424.0;
const W: usize = 200;
const H: usize = 200;

/// An analytic surface: ray hit distance, and the true (normal toward the camera, k1, k2) at a point.
trait Surface {
    fn hit(&self, d: [f64; 3]) -> Option<f64>;
    /// (normal toward the camera, k_max, k_min) at p, signed as in `geometry`.
    fn truth(&self, p: [f64; 3]) -> ([f64; 3], f64, f64);
}

fn norm(v: [f64; 3]) -> [f64; 3] {
    let l = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    [v[0] / l, v[1] / l, v[2] / l]
}

fn quad(a: f64, b: f64, c: f64) -> Option<(f64, f64)> {
    let disc = b * b - 4.0 * a * c;
    if disc < 0.0 || a.abs() < 1e-15 {
        return None;
    }
    let s = disc.sqrt();
    let (t1, t2) = ((-b - s) / (2.0 * a), (-b + s) / (2.0 * a));
    Some((t1.min(t2), t1.max(t2)))
}

struct Sphere {
    z: f64,
    r: f64,
}
impl Surface for Sphere {
    fn hit(&self, d: [f64; 3]) -> Option<f64> {
        quad(1.0, -2.0 * d[2] * self.z, self.z * self.z - self.r * self.r).map(|t| t.0)
    }
    fn truth(&self, p: [f64; 3]) -> ([f64; 3], f64, f64) {
        (norm([p[0], p[1], p[2] - self.z]), 1.0 / self.r, 1.0 / self.r)
    }
}

/// Cylinder with its axis along y through (0, ·, z); `inside`: the far (concave) wall is seen.
struct Cylinder {
    z: f64,
    r: f64,
    inside: bool,
}
impl Surface for Cylinder {
    fn hit(&self, d: [f64; 3]) -> Option<f64> {
        let (a, b, c) = (d[0] * d[0] + d[2] * d[2], -2.0 * d[2] * self.z, self.z * self.z - self.r * self.r);
        quad(a, b, c).map(|t| if self.inside { t.1 } else { t.0 })
    }
    fn truth(&self, p: [f64; 3]) -> ([f64; 3], f64, f64) {
        let out = norm([p[0], 0.0, p[2] - self.z]);
        if self.inside { ([-out[0], 0.0, -out[2]], 0.0, -1.0 / self.r) } else { (out, 1.0 / self.r, 0.0) }
    }
}

/// Cone with its axis along y through (0, ·, z): radius ρ(y) = rho0 + y tan α.
struct Cone {
    z: f64,
    rho0: f64,
    alpha: f64,
}
impl Surface for Cone {
    fn hit(&self, d: [f64; 3]) -> Option<f64> {
        let ta = self.alpha.tan();
        let a = d[0] * d[0] + d[2] * d[2] - (d[1] * ta).powi(2);
        let b = -2.0 * d[2] * self.z - 2.0 * self.rho0 * d[1] * ta;
        let c = self.z * self.z - self.rho0 * self.rho0;
        quad(a, b, c).map(|t| t.0)
    }
    fn truth(&self, p: [f64; 3]) -> ([f64; 3], f64, f64) {
        let rho = self.rho0 + p[1] * self.alpha.tan();
        let (ca, sa) = (self.alpha.cos(), self.alpha.sin());
        let radial = norm([p[0], 0.0, p[2] - self.z]);
        let n = norm([radial[0] * ca, -sa, radial[2] * ca]);
        (n, ca / rho, 0.0)
    }
}

/// Saddle z = z0 + (x² − y²)/(2R).
struct Saddle {
    z: f64,
    r: f64,
}
impl Surface for Saddle {
    fn hit(&self, d: [f64; 3]) -> Option<f64> {
        // t dz = z0 + t² (dx² − dy²)/(2R)
        let a = (d[0] * d[0] - d[1] * d[1]) / (2.0 * self.r);
        if a.abs() < 1e-12 {
            return Some(self.z / d[2]);
        }
        quad(a, -d[2], self.z).and_then(|t| [t.0, t.1].into_iter().filter(|x| *x > 0.0).reduce(f64::min))
    }
    fn truth(&self, p: [f64; 3]) -> ([f64; 3], f64, f64) {
        let (fx, fy) = (p[0] / self.r, -p[1] / self.r);
        let (fxx, fyy) = (1.0 / self.r, -1.0 / self.r);
        let g = (1.0 + fx * fx + fy * fy).sqrt();
        // Normal toward the camera (−z side): (fx, fy, −1)/g. With respect to it the graph's second form flips sign.
        let n = [fx / g, fy / g, -1.0 / g];
        let e = [[1.0 + fx * fx, fx * fy], [fx * fy, 1.0 + fy * fy]];
        let second = [[fxx / g, 0.0], [0.0, fyy / g]];
        let det = e[0][0] * e[1][1] - e[0][1] * e[1][0];
        let inv = [[e[1][1] / det, -e[0][1] / det], [-e[1][0] / det, e[0][0] / det]];
        let w = [
            [inv[0][0] * second[0][0] + inv[0][1] * second[1][0], inv[0][0] * second[0][1] + inv[0][1] * second[1][1]],
            [inv[1][0] * second[0][0] + inv[1][1] * second[1][0], inv[1][0] * second[0][1] + inv[1][1] * second[1][1]],
        ];
        let tr = w[0][0] + w[1][1];
        let dt = w[0][0] * w[1][1] - w[0][1] * w[1][0];
        let disc = (tr * tr / 4.0 - dt).max(0.0).sqrt();
        // The graph bends toward +z, i.e. away from the camera-side normal where its curvature is positive.
        (n, tr / 2.0 + disc, tr / 2.0 - disc)
    }
}

fn render(s: &dyn Surface, sigma: f64, seed: u64) -> PointCloud {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (cx, cy) = (W as f64 / 2.0, H as f64 / 2.0);
    let mut pos = Vec::with_capacity(W * H);
    for v in 0..H {
        for u in 0..W {
            let d = norm([(u as f64 + 0.5 - cx) / F, (v as f64 + 0.5 - cy) / F, 1.0]);
            match s.hit(d) {
                Some(t) if t > 0.0 => {
                    let t = t + if sigma > 0.0 { normal(&mut rng, sigma) } else { 0.0 };
                    pos.push([(t * d[0]) as f32, (t * d[1]) as f32, (t * d[2]) as f32]);
                }
                _ => pos.push([f32::NAN; 3]),
            }
        }
    }
    PointCloud {
        positions: pos,
        organized: Some((W, H)),
        intrinsics: Some(Intrinsics { fx: F, fy: F, cx, cy, depth_scale: 0.001, width: W, height: H }),
        ..Default::default()
    }
}

struct Stats {
    k1_err: f64,
    k2_err: f64,
    dominant_err: f64,
    sign_ok: f64,
    normal_deg: f64,
    n: usize,
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Errors at points at least `margin` (m) inside the surface's visible extent (the fit needs a full patch),
/// normalised by the larger true |κ|.
fn evaluate(
    s: &dyn Surface,
    cloud: &PointCloud,
    g: &geometry::LocalGeometry,
    interior: &dyn Fn([f64; 3]) -> bool,
) -> Stats {
    let (mut e1, mut e2, mut ed, mut sign, mut ang) = (vec![], vec![], vec![], 0usize, vec![]);
    for (i, p) in cloud.positions.iter().enumerate() {
        let p64 = [p[0] as f64, p[1] as f64, p[2] as f64];
        if !p[0].is_finite() || !interior(p64) || !g.k1[i].is_finite() {
            continue;
        }
        let (n, k1, k2) = s.truth(p64);
        let scale = k1.abs().max(k2.abs());
        e1.push((g.k1[i] as f64 - k1).abs() / scale);
        e2.push((g.k2[i] as f64 - k2).abs() / scale);
        let (dom_t, dom_m) = if k1.abs() >= k2.abs() { (k1, g.k1[i] as f64) } else { (k2, g.k2[i] as f64) };
        ed.push((dom_m - dom_t).abs() / dom_t.abs());
        if dom_m.signum() == dom_t.signum() {
            sign += 1;
        }
        let gn = g.normals[i];
        let dot = (gn[0] as f64 * n[0] + gn[1] as f64 * n[1] + gn[2] as f64 * n[2]).clamp(-1.0, 1.0);
        ang.push(dot.acos().to_degrees());
    }
    let n = e1.len();
    assert!(n > 200, "too few interior points: {n}");
    Stats {
        k1_err: median(e1),
        k2_err: median(e2),
        dominant_err: median(ed),
        sign_ok: sign as f64 / n as f64,
        normal_deg: median(ang),
        n,
    }
}

/// A named surface and the region of it where a full patch is visible.
type Case = (&'static str, Box<dyn Surface>, Box<dyn Fn([f64; 3]) -> bool>);

fn surfaces() -> Vec<Case> {
    vec![
        ("sphere r=0.05", Box::new(Sphere { z: 0.5, r: 0.05 }), Box::new(|p: [f64; 3]| p[0].hypot(p[1]) < 0.025)),
        (
            "cylinder outside r=0.04",
            Box::new(Cylinder { z: 0.5, r: 0.04, inside: false }),
            Box::new(|p: [f64; 3]| p[0].abs() < 0.018 && p[1].abs() < 0.02),
        ),
        (
            "cylinder inside r=0.04",
            Box::new(Cylinder { z: 0.5, r: 0.04, inside: true }),
            Box::new(|p: [f64; 3]| p[0].abs() < 0.018 && p[1].abs() < 0.02),
        ),
        (
            "cone",
            Box::new(Cone { z: 0.5, rho0: 0.04, alpha: 20f64.to_radians() }),
            Box::new(|p: [f64; 3]| p[0].abs() < 0.015 && p[1].abs() < 0.02),
        ),
        (
            "saddle R=0.1",
            Box::new(Saddle { z: 0.5, r: 0.1 }),
            Box::new(|p: [f64; 3]| p[0].abs() < 0.03 && p[1].abs() < 0.03),
        ),
    ]
}

#[test]
fn noise_free_curvatures_normals_and_signs() {
    for (name, s, interior) in surfaces() {
        let cloud = render(s.as_ref(), 0.0, 1);
        for (path, g) in [
            (
                "kd-tree",
                geometry::estimate(
                    &cloud,
                    &GeometryParams { neighbourhood: Neighbourhood::Radius(0.01), ..Default::default() },
                ),
            ),
            (
                "organized",
                geometry::estimate_organized(
                    &cloud,
                    &GeometryParams { neighbourhood: Neighbourhood::Radius(0.01), ..Default::default() },
                ),
            ),
        ] {
            let st = evaluate(s.as_ref(), &cloud, &g, interior.as_ref());
            eprintln!(
                "{name} [{path}]: median k1 err {:.4}, k2 err {:.4}, sign ok {:.3}, normal {:.3}°, n {}",
                st.k1_err, st.k2_err, st.sign_ok, st.normal_deg, st.n
            );
            assert!(st.k1_err <= 0.02 && st.k2_err <= 0.02, "{name} [{path}]: k errors {} {}", st.k1_err, st.k2_err);
            assert_eq!(st.sign_ok, 1.0, "{name} [{path}]: sign wrong somewhere");
            assert!(st.normal_deg <= 0.5, "{name} [{path}]: normal error {}°", st.normal_deg);
        }
    }
}

#[test]
fn one_millimetre_noise_at_twenty_millimetre_patches() {
    for (name, s, interior) in surfaces() {
        if name.starts_with("saddle") {
            continue; // The saddle's |κ| = 10/m is below what σ = 1 mm resolves at this patch size; see README.
        }
        let cloud = render(s.as_ref(), 0.001, 7);
        let g = geometry::estimate(
            &cloud,
            &GeometryParams { neighbourhood: Neighbourhood::Radius(0.02), ..Default::default() },
        );
        // A 20 mm patch needs the interior shrunk accordingly; use the central region only.
        let st = evaluate(s.as_ref(), &cloud, &g, interior.as_ref());
        eprintln!(
            "{name} σ=1mm r=20mm: dominant |κ| median err {:.4}, sign ok {:.3}, n {}",
            st.dominant_err, st.sign_ok, st.n
        );
        assert!(st.dominant_err <= 0.10, "{name}: {}", st.dominant_err);
        assert!(st.sign_ok >= 0.95, "{name}: {}", st.sign_ok);
    }
}

#[test]
fn curvature_sigma_predicts_the_scatter_of_the_estimates() {
    // A sphere (r = 0.1 m at 0.5 m) with 1 mm depth noise; 15 mm patches at 200 points spread over its face: the
    // reported σ of the curvature should match the estimates' spread about the truth (10 1/m) within a factor 2.
    let s = Sphere { z: 0.6, r: 0.1 };
    let cloud = render(&s, 0.001, 5);
    let support: Vec<[f32; 3]> = cloud.positions.iter().filter(|p| p[0].is_finite()).copied().collect();
    let queries: Vec<[f32; 3]> = support.iter().step_by(support.len() / 200).copied().collect();
    let geo = geometry::estimate_at(&support, geometry::Search::Build, &queries, 0.015, [0.0; 3], 20);
    let (mut err2, mut sig, mut n) = (0.0, 0.0, 0);
    for (k, p) in queries.iter().enumerate() {
        if geo.k1[k].is_finite() && (p[0] as f64).hypot(p[1] as f64) < 0.05 {
            err2 += ((geo.k1[k] + geo.k2[k]) as f64 / 2.0 - 10.0).powi(2) * 2.0;
            sig += geo.curvature_sigma[k] as f64;
            n += 1;
        }
    }
    assert!(n > 30, "{n} estimates");
    let (spread, predicted) = ((err2 / n as f64).sqrt(), sig / n as f64);
    eprintln!("curvature spread {spread:.2} 1/m, predicted σ {predicted:.2} 1/m over {n} patches");
    assert!(spread < 2.0 * predicted && predicted < 2.0 * spread, "spread {spread:.2} vs predicted {predicted:.2} 1/m");
}

#[test]
fn a_scan_finds_the_points_a_tree_finds() {
    // The same sphere, 200 queries (cloud points and points off the surface, some with no support near): the scan
    // takes the same neighbours as a built or a given tree (the counts), and the same estimates up to the order of
    // the sums (f64 power sums of f32 points, the results in f32).
    let cloud = render(&Sphere { z: 0.6, r: 0.1 }, 0.001, 5);
    let support: Vec<[f32; 3]> = cloud.positions.iter().filter(|p| p[0].is_finite()).copied().collect();
    let mut queries: Vec<[f32; 3]> = support.iter().step_by(support.len() / 100).copied().collect();
    queries.extend(queries.clone().iter().map(|p| [p[0] * 1.3, p[1] * 1.3, p[2] - 0.004]));
    let tree = kiddo::ImmutableKdTree::new_from_slice(&support);
    let scan = geometry::estimate_at(&support, geometry::Search::Scan, &queries, 0.015, [0.0; 3], 20);
    for search in [geometry::Search::Build, geometry::Search::Tree(&tree)] {
        let t = geometry::estimate_at(&support, search, &queries, 0.015, [0.0; 3], 20);
        assert_eq!(t.neighbours, scan.neighbours);
        assert!(scan.neighbours.contains(&0) && scan.neighbours.iter().filter(|&&c| c >= 20).count() > 100);
        for k in 0..queries.len() {
            for (a, b) in [(t.k1[k], scan.k1[k]), (t.k2[k], scan.k2[k]), (t.normals[k][2], scan.normals[k][2])] {
                assert!(a.is_nan() && b.is_nan() || (a - b).abs() <= 1e-4 * a.abs().max(1.0), "{k}: {a} vs {b}");
            }
        }
    }
}

/// Two frontal planes, z = 0.5 m left of the image centre and 0.56 m right of it.
struct Step;
impl Surface for Step {
    fn hit(&self, d: [f64; 3]) -> Option<f64> {
        Some(if d[0] < 0.0 { 0.5 } else { 0.56 } / d[2])
    }
    fn truth(&self, _: [f64; 3]) -> ([f64; 3], f64, f64) {
        ([0.0, 0.0, -1.0], 0.0, 0.0)
    }
}

#[test]
fn a_depth_step_leaves_each_side_on_its_own_plane() {
    // A 60 mm step, three patch radii: a patch that took points across it would tilt its normal and bend. Both
    // paths, every estimate up to the step: the frontal normal within 0.5° and |κ| under 0.5 1/m.
    let cloud = render(&Step, 0.0, 1);
    let params = GeometryParams { neighbourhood: Neighbourhood::Radius(0.01), ..Default::default() };
    for (path, g) in
        [("kd-tree", geometry::estimate(&cloud, &params)), ("organized", geometry::estimate_organized(&cloud, &params))]
    {
        let mut n = 0;
        for (i, p) in cloud.positions.iter().enumerate() {
            if !p[0].is_finite() || !g.k1[i].is_finite() {
                continue;
            }
            n += 1;
            let angle = (-g.normals[i][2] as f64).clamp(-1.0, 1.0).acos().to_degrees();
            assert!(angle < 0.5, "{path}: normal {angle:.2}° off at {p:?}");
            assert!(g.k1[i].abs() < 0.5 && g.k2[i].abs() < 0.5, "{path}: κ {} {} at {p:?}", g.k1[i], g.k2[i]);
        }
        assert!(n > 30_000, "{path}: {n} estimates");
    }
}

#[test]
fn the_organized_path_agrees_with_the_kd_tree_on_real_frames() {
    // Kinect frames of a bowl and a pot on a table (mOSD; organized, their intrinsics fitted from the points): the
    // image-cell patches and the voxel patches are different approximations of the same 20 mm ball, so on real
    // noise their normals and, where it is strongly curved, the sign of the larger curvature should agree. Measured
    // (2026-12-25, the kd-tree path fitting at seeds 0.7 r wide): normals median 1.7 / 1.9°, p90 5.9 / 7.6°; sign
    // 0.998 / 0.936 (2026-12-18, at every voxel: 1.4 / 1.6°, 5.6 / 7.3°, 0.997 / 0.947; the pot's disagreements are
    // one blob of a grazing patch, the same magnitude with the other sign, as a normal oriented the other way gives).
    const CURVED: f32 = 30.0; // 1/m: radius under 33 mm, the rims and the pot's base corner
    for f in ["mosd/learn34.pcd", "mosd/learn37.pcd"] {
        let path = std::path::Path::new("../shared/real").join(f);
        let cloud = nozzle_grasp::cloud::io::read(&path, None)
            .unwrap_or_else(|e| panic!("{}: {e} (the real scans must be beside the checkout)", path.display()));
        assert!(cloud.intrinsics.is_some(), "{f}: no intrinsics");
        let params = GeometryParams::default();
        let (a, b) = (geometry::estimate(&cloud, &params), geometry::estimate_organized(&cloud, &params));
        let (mut angles, mut signs, mut curved) = (vec![], 0usize, 0usize);
        for i in 0..cloud.len() {
            if !(a.k1[i].is_finite() && b.k1[i].is_finite()) || a.quality[i] < 0.5 || b.quality[i] < 0.5 {
                continue;
            }
            let dot: f32 = (0..3).map(|k| a.normals[i][k] * b.normals[i][k]).sum();
            angles.push((dot.clamp(-1.0, 1.0) as f64).acos().to_degrees());
            let dom = |g: &geometry::LocalGeometry| if g.k1[i].abs() >= g.k2[i].abs() { g.k1[i] } else { g.k2[i] };
            if dom(&a).abs() > CURVED && dom(&b).abs() > CURVED {
                curved += 1;
                signs += (dom(&a).signum() == dom(&b).signum()) as usize;
            }
        }
        let n = angles.len();
        angles.sort_by(f64::total_cmp);
        let (med, p90) = (angles[n / 2], angles[n * 9 / 10]);
        let agree = signs as f64 / curved.max(1) as f64;
        eprintln!(
            "{f}: {n} points both estimated; normals differ by median {med:.2}°, p90 {p90:.2}°; curved {curved}, sign agrees {agree:.3}"
        );
        assert!(n > 100_000, "{f}: {n}");
        assert!(med < 2.0 && p90 < 8.0, "{f}: normals differ by median {med:.2}°, p90 {p90:.2}°");
        assert!(curved > 1000 && agree > 0.9, "{f}: {curved} curved points, sign agrees {agree:.3}");
    }
}

#[test]
fn the_avx2_build_of_the_organized_path_gives_the_portable_build_s_bits() {
    // The organized path's loops run a second build compiled for AVX2 when the CPU has it (`isa`): the same IEEE
    // operations in other encodings, so every output must match the portable build bit for bit (NaNs included),
    // on the shipped lab scene (noise, depth edges, a far wall) and on a real Kinect frame. On a CPU without AVX2
    // both runs take the portable build and the test holds trivially; it says so.
    use nozzle_grasp::isa::Isa;
    if !Isa::Detect.avx2() {
        eprintln!("this CPU has no AVX2: both runs are the portable build");
    }
    for path in ["data/star24c-lab-depth.png", "../shared/real/mosd/learn34.pcd"] {
        let cloud = nozzle_grasp::cloud::io::read(std::path::Path::new(path), None)
            .unwrap_or_else(|e| panic!("{path}: {e} (the real scans must be beside the checkout)"));
        for radius in [0.02, 0.01] {
            let params = GeometryParams { neighbourhood: Neighbourhood::Radius(radius), ..Default::default() };
            let mut portable = geometry::Workspace::new(Isa::Portable);
            let mut detected = geometry::Workspace::default();
            let (a, b) = (portable.estimate_organized(&cloud, &params), detected.estimate_organized(&cloud, &params));
            let bits = |g: &geometry::LocalGeometry| -> Vec<u32> {
                let mut v: Vec<u32> = g.normals.iter().chain(&g.d1).flatten().map(|x| x.to_bits()).collect();
                for s in [&g.k1, &g.k2, &g.quality, &g.curvature_sigma] {
                    v.extend(s.iter().map(|x| x.to_bits()));
                }
                v.extend(&g.neighbours);
                v
            };
            let (ba, bb) = (bits(a), bits(b));
            assert_eq!(ba.len(), bb.len());
            let differ = ba.iter().zip(&bb).filter(|(x, y)| x != y).count();
            assert_eq!(differ, 0, "{path} at r = {radius} m: {differ} output words differ between the builds");
            assert!(a.k1.iter().filter(|k| k.is_finite()).count() > 100_000, "{path}: too few estimates to compare");
        }
    }
}
