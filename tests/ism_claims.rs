//! The claims of ism.md §6 and the paper, checked against this implementation's numbers.

#![allow(clippy::needless_range_loop)]

use nalgebra::{Matrix6, SymmetricEigen, Vector2, Vector3};
use nozzle_grasp::error::{ContactError, ScoreError};
use nozzle_grasp::models;
use nozzle_grasp::score::{
    self, Contact, FingerShape, Fingertip, Grasp, MassProperties, Material, PinchParams, PinchScorer, ScoreOptions,
    StabilityClass, StiffnessOverride, evaluate, evaluate_pinch, pinch_grasp,
};

const F: f64 = 180.0;
const RF: f64 = 0.01;
const R: f64 = 0.04;

fn al() -> Material {
    Material::new("al", 70e9, 0.33)
}

fn params(rf: f64, r: f64, t: f64, force: f64, psi: f64) -> PinchParams {
    PinchParams {
        hoop_radius: r,
        wall_thickness: t,
        force,
        psi,
        finger: Fingertip {
            shape: FingerShape::Sphere { radius: rf },
            material: al(),
            stiffness: StiffnessOverride::default(),
        },
        wall_material: al(),
    }
}

fn star24c() -> models::Target {
    models::target("star24c").unwrap()
}

fn lambda_min(p: &PinchParams) -> f64 {
    let t = star24c();
    evaluate_pinch(&t.mass, &t.wall_site(0.01, 0.0), p, &ScoreOptions::default()).unwrap().lambda_min
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-300)
}

/// Symmetric eigenvalues are computed to ~ε·max|λ| absolute (Weyl); with λ_max/λ_min ≈ 2e7 here that is ~1e-9
/// of λ_min. Compare spectra against that scale.
fn assert_same_spectrum(a: &[f64], b: &[f64], what: &str) {
    let scale = b.iter().filter(|x| x.is_finite()).fold(0.0f64, |m, x| m.max(x.abs()));
    for (x, y) in a.iter().zip(b) {
        assert!((x - y).abs() <= 1e-12 * scale || x == y, "{what}: {a:?} vs {b:?}");
    }
}

/// A body for the closed-form tests: a point-symmetric inertia away from the contacts.
fn body() -> MassProperties {
    MassProperties {
        mass: 19.7,
        com: Vector3::new(0.0, -0.52, -0.19),
        inertia: nalgebra::Matrix3::from_diagonal(&Vector3::new(1.94, 1.04, 1.94)),
    }
}

/// The §6 pinch with given stiffness, t = 0 or not, about the mid-wall point.
fn closed_form_grasp(t: f64, kn: f64, kt: f64, kth: f64, f1: f64, f2: f64) -> Grasp {
    let (r1, r2) = (R + t / 2.0, R - t / 2.0);
    let c = |z: f64, n: f64, kb: f64, f: f64| Contact {
        position: Vector3::new(0.0, 0.0, z),
        object_normal: Vector3::new(0.0, 0.0, n),
        object_direction: Vector3::x(),
        object_curvatures: [kb, 0.0],
        finger_curvatures: [1.0 / RF, 1.0 / RF],
        psi: 0.0,
        normal_force: f,
        tangential_force: Vector2::zeros(),
        torsional_moment: 0.0,
        finger_material: None,
        object_material: None,
        stiffness: StiffnessOverride::full(kn, kt, kth),
    };
    Grasp {
        contacts: vec![c(t / 2.0, 1.0, 1.0 / r1, f1), c(-t / 2.0, -1.0, -1.0 / r2, f2)],
        body: body(),
        reference_point: Vector3::zeros(),
        gravity: Vector3::zeros(),
    }
}

#[test]
fn closed_form_entries_at_zero_thickness() {
    let (kn, kt, kth) = (2.5e7, 2.0e7, 2.5);
    let s = evaluate(&closed_form_grasp(0.0, kn, kt, kth, F, F), &ScoreOptions::default()).unwrap();
    let k = s.stiffness_matrix;
    let (r1, r2) = (R, R);
    let kf = 1.0 / RF;
    let q1 = kf / (kf + 1.0 / r1);
    let q2 = kf / (kf - 1.0 / r2);
    let expect = [
        ((0, 0), 2.0 * kt - F / (RF + r1) + F / (r2 - RF)),
        ((1, 1), 2.0 * kt),
        ((2, 2), 2.0 * kn),
        ((3, 3), 2.0 * F * RF),
        ((5, 5), 2.0 * kth),
        ((4, 4), F * RF * r1 / (RF + r1) + F * RF * r2 / (r2 - RF)),
        ((0, 4), F * (q1 - q2)),
        ((4, 0), F * (q1 - q2)),
    ];
    for ((i, j), v) in expect {
        assert!((k[i][j] - v).abs() <= 1e-9 * v.abs().max(1.0), "K[{i},{j}] = {} vs closed form {v}", k[i][j]);
    }
    // Every other entry is zero.
    for i in 0..6 {
        for j in 0..6 {
            if !expect.iter().any(|((a, b), _)| (*a, *b) == (i, j)) {
                assert!(k[i][j].abs() < 1e-9, "K[{i},{j}] = {}", k[i][j]);
            }
        }
    }
}

#[test]
fn wall_thickness_adds_kt_t_squared_over_two_to_rolling() {
    let (kn, kt, kth) = (2.5e7, 2.0e7, 2.5);
    let t = 0.002;
    let k0 = evaluate(&closed_form_grasp(0.0, kn, kt, kth, F, F), &ScoreOptions::default()).unwrap().stiffness_matrix;
    let k1 = evaluate(&closed_form_grasp(t, kn, kt, kth, F, F), &ScoreOptions::default()).unwrap().stiffness_matrix;
    for i in [3, 4] {
        let added = k1[i][i] - k0[i][i];
        // The lever-arm term dominates; the curvature terms move by O(F_n t) ≪ k_t t²/2 = 40 N·m/rad.
        assert!(rel(added, kt * t * t / 2.0) < 0.02, "axis {i}: added {added}");
    }
}

#[test]
fn per_contact_table_through_the_pinch_builder() {
    let t = star24c();
    let s = evaluate_pinch(&t.mass, &t.wall_site(0.01, 0.0), &params(RF, R, 0.002, F, 0.0), &ScoreOptions::default())
        .unwrap();
    let (o, i) = (&s.contacts[0], &s.contacts[1]);
    for (c, kn, kt, kth, a) in [(o, 2.46e7, 1.98e7, 2.16, 0.314e-3), (i, 2.68e7, 2.15e7, 2.80, 0.342e-3)] {
        assert!(rel(c.k_n, kn) < 0.01 && rel(c.k_t, kt) < 0.01 && rel(c.k_theta, kth) < 0.01, "{c:?}");
        assert!(rel(c.contact_radius.unwrap(), a) < 0.01);
    }
}

/// Claim 1: λ_min grows with F_n, about linearly.
#[test]
fn claim1_lambda_min_grows_about_linearly_with_force() {
    let forces = [50.0, 100.0, 180.0, 250.0, 360.0];
    let l: Vec<f64> = forces.iter().map(|&f| lambda_min(&params(RF, R, 0.002, f, 0.0))).collect();
    assert!(l.windows(2).all(|w| w[1] > w[0]), "{l:?}");
    let slope = (l[4] / l[0]).ln() / (forces[4] / forces[0]).ln();
    assert!((0.8..=1.2).contains(&slope), "log-log slope {slope}");
}

/// Claim 2: λ_min ∝ 1/m when the inertia scales with the mass.
#[test]
fn claim2_lambda_min_inverse_to_mass() {
    let t = star24c();
    let site = t.wall_site(0.01, 0.0);
    let p = params(RF, R, 0.002, F, 0.0);
    let l1 = evaluate_pinch(&t.mass, &site, &p, &ScoreOptions::default()).unwrap().lambda_min;
    for s in [0.25, 3.0, 131.0 / 19.7] {
        let ls = evaluate_pinch(&t.mass.scaled(s), &site, &p, &ScoreOptions::default()).unwrap().lambda_min;
        assert!(rel(ls * s, l1) < 1e-8, "scale {s}: {ls} vs {l1}");
    }
    // Across the three STAR motors (own inertia each), heavier is less stable at the same pinch.
    let ls: Vec<f64> = ["star13b", "star24c", "star48b"]
        .iter()
        .map(|n| {
            let t = models::target(n).unwrap();
            evaluate_pinch(&t.mass, &t.wall_site(0.01, 0.0), &p, &ScoreOptions::default()).unwrap().lambda_min
        })
        .collect();
    assert!(ls[0] > ls[1] && ls[1] > ls[2], "{ls:?}");
}

/// Claim 3: λ_min grows as r_f/r → 1 (r_f ≤ r); r_f beyond the inner radius is not a single contact.
#[test]
fn claim3_lambda_min_grows_as_finger_radius_approaches_nozzle_radius() {
    let rfs = [0.002, 0.005, 0.008, 0.01, 0.012, 0.02, 0.03, 0.035, 0.038];
    let l: Vec<f64> = rfs.iter().map(|&rf| lambda_min(&params(rf, R, 0.002, F, 0.0))).collect();
    assert!(l.windows(2).all(|w| w[1] > w[0]), "{l:?}");
    // Paper's Table 2 fingertips: 8 < 10 < 12 mm.
    let t = star24c();
    let site = t.wall_site(0.01, 0.0);
    let r2 = R - 0.001;
    let e = evaluate_pinch(&t.mass, &site, &params(0.045, R, 0.002, F, 0.0), &ScoreOptions::default()).unwrap_err();
    assert!(matches!(e, ScoreError::Contact(ContactError::NotSingleContact { index: 1, .. })), "{e}");
    let e = evaluate_pinch(&t.mass, &site, &params(r2, R, 0.002, F, 0.0), &ScoreOptions::default()).unwrap_err();
    assert!(matches!(e, ScoreError::Contact(ContactError::Singular { index: 1, .. })), "{e}");
    // Smaller nozzle radius (same fingertip) is stabler too.
    let lr: Vec<f64> =
        [0.2, 0.1, 0.05, 0.04, 0.02, 0.015].iter().map(|&r| lambda_min(&params(RF, r, 0.002, F, 0.0))).collect();
    assert!(lr.windows(2).all(|w| w[1] > w[0]), "{lr:?}");
}

/// Claim 4: ψ has no effect for spherical tips, exactly.
#[test]
fn claim4_psi_has_no_effect_for_spherical_tips() {
    let t = star24c();
    let site = t.wall_site(0.01, 0.0);
    let s0 = evaluate_pinch(&t.mass, &site, &params(RF, R, 0.002, F, 0.0), &ScoreOptions::default()).unwrap();
    for psi_deg in [-90.0f64, -30.0, -7.0, 20.0, 45.0, 180.0] {
        let s =
            evaluate_pinch(&t.mass, &site, &params(RF, R, 0.002, F, psi_deg.to_radians()), &ScoreOptions::default())
                .unwrap();
        assert_same_spectrum(&s.eigenvalues, &s0.eigenvalues, &format!("psi {psi_deg}"));
        assert!(rel(s.lambda_min, s0.lambda_min) < 1e-8);
        for i in 0..6 {
            for j in 0..6 {
                assert!((s.stiffness_matrix[i][j] - s0.stiffness_matrix[i][j]).abs() < 1e-6);
            }
        }
    }
}

/// ψ does matter for an anisotropic (toroidal) fingertip: the frames rotate with ψ.
#[test]
fn psi_matters_for_anisotropic_tips() {
    let mut g = closed_form_grasp(0.002, 2.5e7, 2e7, 2.5, F, F);
    for c in &mut g.contacts {
        c.finger_curvatures = [100.0, 20.0];
    }
    let l0 = evaluate(&g, &ScoreOptions::default()).unwrap().eigenvalues;
    for c in &mut g.contacts {
        c.psi = 0.5;
    }
    let l1 = evaluate(&g, &ScoreOptions::default()).unwrap().eigenvalues;
    assert!(l0.iter().zip(&l1).any(|(a, b)| rel(*a, *b) > 1e-4));
}

/// Claim 5: planar tips give a marginal grasp at zero thickness; thickness stiffens it through k_t t²/2.
#[test]
fn claim5_planar_tips_marginal_at_zero_thickness() {
    let t = star24c();
    let site = t.wall_site(0.01, 0.0);
    let planar = |th: f64| {
        let mut p = params(RF, R, th, F, 0.0);
        p.finger.shape = FingerShape::Planar;
        p.finger.stiffness = StiffnessOverride::full(2.5e7, 2.0e7, 2.5);
        evaluate_pinch(&t.mass, &site, &p, &ScoreOptions::default()).unwrap()
    };
    let s0 = planar(0.0);
    assert_eq!(s0.class, StabilityClass::Marginal, "{:?}", s0.eigenvalues);
    assert_eq!(s0.rigid_modes, 1);
    assert!(s0.eigenvalues[5].is_infinite());
    assert!(matches!(s0.contacts[1].contact_model, score::ContactModel::PlanarLimit { concave: true, .. }));
    let thin = planar(0.0005);
    let thick = planar(0.002);
    assert_eq!(thick.class, StabilityClass::Stable);
    assert!(thick.lambda_min > thin.lambda_min && thin.lambda_min > 0.0);
    // Without a given stiffness a planar pad is a typed error, not a number from a near-singular inverse.
    let mut p = params(RF, R, 0.002, F, 0.0);
    p.finger.shape = FingerShape::Planar;
    let e = evaluate_pinch(&t.mass, &site, &p, &ScoreOptions::default()).unwrap_err();
    assert!(matches!(e, ScoreError::Contact(ContactError::NeedsStiffness { .. })), "{e}");
}

/// Claim 6: elasticity moves the large eigenvalues far more than λ_min.
#[test]
fn claim6_elasticity_moves_large_eigenvalues_more_than_lambda_min() {
    let t = star24c();
    let site = t.wall_site(0.01, 0.0);
    let with = |e: f64| {
        let mut p = params(RF, R, 0.002, F, 0.0);
        p.finger.material = Material::new("m", e, 0.33);
        evaluate_pinch(&t.mass, &site, &p, &ScoreOptions::default()).unwrap().eigenvalues
    };
    let (stiff, soft) = (with(70e9), with(3.5e9));
    let d_max = rel(soft[5], stiff[5]);
    let d_min = rel(soft[0], stiff[0]);
    assert!(d_max > 0.3, "{d_max}");
    assert!(d_min < 0.2 * d_max, "λ_min moved {d_min}, λ_max {d_max}");
}

fn skew(v: &Vector3<f64>) -> nalgebra::Matrix3<f64> {
    score::ism::skew(v)
}

/// Claim 7: K_o symmetric exactly at equilibrium; unequal forces give antisymmetric entries ±(F₁ − F₂).
#[test]
fn claim7_symmetric_at_equilibrium_only() {
    let ok = evaluate(&closed_form_grasp(0.002, 2.5e7, 2e7, 2.5, F, F), &ScoreOptions::default()).unwrap();
    assert!(ok.balanced && ok.asymmetry < 1e-15, "{}", ok.asymmetry);
    let (f1, f2) = (180.0, 150.0);
    let s = evaluate(&closed_form_grasp(0.002, 2.5e7, 2e7, 2.5, f1, f2), &ScoreOptions::default()).unwrap();
    assert!(!s.balanced);
    let k = Matrix6::from_fn(|i, j| s.stiffness_matrix[i][j]);
    let w = s.net_wrench;
    let f = Vector3::new(w[0], w[1], w[2]);
    let m = Vector3::new(w[3], w[4], w[5]);
    assert!((f - Vector3::new(0.0, 0.0, f2 - f1)).norm() < 1e-9);
    // K − Kᵀ = [[0, [F×]], [[F×], [M×]]]
    let mut expect = Matrix6::zeros();
    expect.fixed_view_mut::<3, 3>(0, 3).copy_from(&skew(&f));
    expect.fixed_view_mut::<3, 3>(3, 0).copy_from(&skew(&f));
    expect.fixed_view_mut::<3, 3>(3, 3).copy_from(&skew(&m));
    assert!((k - k.transpose() - expect).norm() < 1e-9, "{}", k - k.transpose());
    assert!(((k - k.transpose())[(0, 4)].abs() - (f1 - f2)).abs() < 1e-9);
}

/// The antisymmetric part follows the net wrench under gravity and unequal forces, about any reference point (normal
/// forces only: no follower part).
#[test]
fn asymmetry_matches_net_wrench_with_gravity() {
    let mut g = closed_form_grasp(0.002, 2.5e7, 2e7, 2.5, F, 170.0);
    g.gravity = Vector3::new(0.0, -9.81, 0.0);
    g.reference_point = Vector3::new(0.1, 0.2, -0.3);
    let s = evaluate(&g, &ScoreOptions::default()).unwrap();
    assert!(!s.balanced);
    let k = Matrix6::from_fn(|i, j| s.stiffness_matrix[i][j]);
    let w = s.net_wrench;
    let (f, m) = (Vector3::new(w[0], w[1], w[2]), Vector3::new(w[3], w[4], w[5]));
    assert!((f - Vector3::new(0.0, -9.81 * 19.7, -10.0)).norm() < 1e-9);
    let mut expect = Matrix6::zeros();
    expect.fixed_view_mut::<3, 3>(0, 3).copy_from(&skew(&f));
    expect.fixed_view_mut::<3, 3>(3, 0).copy_from(&skew(&f));
    expect.fixed_view_mut::<3, 3>(3, 3).copy_from(&skew(&m));
    assert!((k - k.transpose() - expect).norm() < 1e-9 * k.norm(), "{}", k - k.transpose() - expect);
}

/// ism.md §4 in full: with tangential and torsional preloads, K_o − K_oᵀ = C(W_net) + Σ T_iᵀ E_i T_i, about any
/// reference point and under gravity; `nonconservative` and `imbalance_asymmetry` report the two parts apart.
#[test]
fn antisymmetric_part_is_the_net_wrench_plus_the_follower_preloads() {
    for (ft, mo, f2) in
        [([15.0, -8.0], 0.3, 170.0), ([0.0, 20.0], 0.0, F), ([0.0, 0.0], 0.5, F), ([0.0, 0.0], 0.0, 150.0)]
    {
        let mut g = closed_form_grasp(0.002, 2.5e7, 2e7, 2.5, F, f2);
        g.contacts[0].tangential_force = Vector2::new(ft[0], ft[1]);
        g.contacts[0].torsional_moment = mo;
        g.contacts[1].tangential_force = Vector2::new(-0.5 * ft[1], 0.25 * ft[0]);
        g.contacts[1].torsional_moment = -0.4 * mo;
        g.gravity = Vector3::new(0.0, -9.81, 0.0);
        g.reference_point = Vector3::new(0.1, 0.2, -0.3);
        let s = evaluate(&g, &ScoreOptions::default()).unwrap();
        let k = Matrix6::from_fn(|i, j| s.stiffness_matrix[i][j]);
        let w = s.net_wrench;
        let (f, m) = (Vector3::new(w[0], w[1], w[2]), Vector3::new(w[3], w[4], w[5]));
        let mut c = Matrix6::zeros();
        c.fixed_view_mut::<3, 3>(0, 3).copy_from(&skew(&f));
        c.fixed_view_mut::<3, 3>(3, 0).copy_from(&skew(&f));
        c.fixed_view_mut::<3, 3>(3, 3).copy_from(&skew(&m));
        let a = score::ism::assemble(&g).unwrap();
        let e: Matrix6<f64> =
            a.contacts.iter().map(|st| score::ism::to_reference(&st.e_c, st, &g.reference_point)).sum();
        let residual = (k - k.transpose() - c - e).norm() / k.norm();
        assert!(residual < 1e-12, "F_t {ft:?}, M_o {mo}: residual {residual:e}");
        let preloaded = ft != [0.0, 0.0] || mo != 0.0;
        assert_eq!(s.nonconservative > 1e-12, preloaded, "{ft:?} {mo}: {}", s.nonconservative);
        assert!((s.imbalance_asymmetry - c.norm() / k.norm()).abs() < 1e-12);
    }
}

/// Claim 8: the generalised λ do not move with O_w; eig(K_o) does.
#[test]
fn claim8_generalised_eigenvalues_invariant_to_reference_point() {
    let mut g = closed_form_grasp(0.002, 2.5e7, 2e7, 2.5, F, F);
    let s0 = evaluate(&g, &ScoreOptions::default()).unwrap();
    let plain0 = SymmetricEigen::new(Matrix6::from_fn(|i, j| s0.stiffness_matrix[i][j])).eigenvalues;
    let scale = s0.eigenvalues[5];
    for o in [Vector3::new(0.3, -0.2, 1.0), Vector3::new(0.0, -0.52, -0.19), Vector3::new(-2.0, 5.0, 0.5)] {
        g.reference_point = o;
        let s = evaluate(&g, &ScoreOptions::default()).unwrap();
        // The mathematics: K_o and M both about O_w, reduced directly (no COM shortcut). Doubles lose digits to
        // the lever-arm cancellation there, so compare against the spectral scale.
        let k = Matrix6::from_fn(|i, j| s.stiffness_matrix[i][j]);
        let m = Matrix6::from_fn(|i, j| s.mass_matrix[i][j]);
        let direct = score::Metric::new(&m).unwrap().eigenvalues(&k).unwrap();
        for (a, b) in direct.iter().zip(&s0.eigenvalues) {
            assert!((a - b).abs() < 1e-9 * scale, "O_w {o}: {direct:?} vs {:?}", s0.eigenvalues);
        }
        // The evaluation (solved about the COM) is independent of O_w to round-off of λ itself.
        for (a, b) in s.eigenvalues.iter().zip(&s0.eigenvalues) {
            assert!(rel(*a, *b) < 1e-9, "O_w {o}: {:?} vs {:?}", s.eigenvalues, s0.eigenvalues);
        }
        let plain = SymmetricEigen::new(k).eigenvalues;
        let mut a: Vec<f64> = plain.iter().copied().collect();
        let mut b: Vec<f64> = plain0.iter().copied().collect();
        a.sort_by(f64::total_cmp);
        b.sort_by(f64::total_cmp);
        assert!(a.iter().zip(&b).any(|(x, y)| rel(*x, *y) > 1e-3), "eig(K_o) should move with O_w");
    }
}

#[test]
fn pinch_fast_path_matches_full_evaluation() {
    for name in ["star13b", "star24c", "star48b"] {
        let t = models::target(name).unwrap();
        let scorer = PinchScorer::new(&t.mass).unwrap();
        for (depth, az, psi, rf) in [(0.0, 0.0, 0.0, 0.01), (0.02, 1.0, 0.3, 0.008), (0.05, -2.0, -0.5, 0.012)] {
            let site = t.wall_site(depth, az);
            let p = params(rf, site.hoop_radius, t.nozzle.wall_thickness, F, psi);
            let full = evaluate_pinch(&t.mass, &site, &p, &ScoreOptions::default()).unwrap();
            let fast = scorer.eigenvalues(&site, &p).unwrap();
            assert_same_spectrum(&fast, &full.eigenvalues, name);
            let lmin = scorer.lambda_min(&site, &p).unwrap();
            assert!(
                (lmin - full.lambda_min).abs() < 1e-12 * full.eigenvalues[5],
                "{name}: {lmin} vs {}",
                full.lambda_min
            );
            assert_eq!(scorer.is_stable(&site, &p).unwrap(), full.class == StabilityClass::Stable);
        }
    }
}

#[test]
fn pinch_grasp_is_in_equilibrium_in_the_pinch_frame() {
    let t = star24c();
    let g = pinch_grasp(&t.mass, &t.wall_site(0.01, 0.3), &params(RF, R, 0.002, F, 0.2)).unwrap();
    assert_eq!(g.contacts.len(), 2);
    assert!((g.contacts[0].position - Vector3::new(0.0, 0.0, 0.001)).norm() < 1e-15);
    let s = evaluate(&g, &ScoreOptions::default()).unwrap();
    assert!(s.balanced && s.net_wrench.iter().all(|x| x.abs() < 1e-9));
}

#[test]
fn unstable_grasp_is_classified_unstable() {
    // A single finger pushing on a convex sphere with weak springs: the geometric term wins.
    let g = Grasp {
        contacts: vec![Contact {
            position: Vector3::zeros(),
            object_normal: Vector3::z(),
            object_direction: Vector3::x(),
            object_curvatures: [50.0, 50.0],
            finger_curvatures: [100.0, 100.0],
            psi: 0.0,
            normal_force: 100.0,
            tangential_force: Vector2::zeros(),
            torsional_moment: 0.0,
            finger_material: None,
            object_material: None,
            stiffness: StiffnessOverride::full(1e5, 100.0, 1.0),
        }],
        body: body(),
        reference_point: Vector3::zeros(),
        gravity: Vector3::zeros(),
    };
    let s = evaluate(&g, &ScoreOptions::default()).unwrap();
    assert_eq!(s.class, StabilityClass::Unstable, "{:?}", s.eigenvalues);
    assert!(s.softest_mode_hz.is_none());
}
