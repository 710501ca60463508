//! Contact compliances k_n, k_t, k_θ from Hertz, Mindlin and Lubkin (ism.md §3).

use serde::{Deserialize, Serialize};

/// An isotropic linear-elastic material (`Copy`: the scoring hot path passes it by value).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Material {
    /// Name as listed in `models/materials/materials.toml`, when it came from there.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub name: Option<&'static str>,
    /// Young's modulus E (Pa).
    pub youngs_modulus: f64,
    /// Poisson's ratio ν (dimensionless, in (−1, 0.5)).
    pub poisson_ratio: f64,
}

impl Material {
    /// A named material with Young's modulus `e` (Pa) and Poisson's ratio `nu`.
    pub fn new(name: &'static str, e: f64, nu: f64) -> Self {
        Self { name: Some(name), youngs_modulus: e, poisson_ratio: nu }
    }

    /// Shear modulus G = E / (2(1+ν)) (Pa).
    pub fn shear_modulus(&self) -> f64 {
        self.youngs_modulus / (2.0 * (1.0 + self.poisson_ratio))
    }

    /// Checks that E > 0 and −1 < ν < 0.5; returns a reason otherwise.
    pub fn validate(&self) -> Result<(), super::error::ValueError> {
        self.validate_message().map_err(super::error::ValueError)
    }

    fn validate_message(&self) -> Result<(), String> {
        if !(self.youngs_modulus.is_finite() && self.youngs_modulus > 0.0) {
            return Err(format!("youngs_modulus must be a positive number of pascals, got {}", self.youngs_modulus));
        }
        if !(self.poisson_ratio > -1.0 && self.poisson_ratio < 0.5) {
            return Err(format!("poisson_ratio must lie in (-1, 0.5), got {}", self.poisson_ratio));
        }
        Ok(())
    }
}

/// Per-contact stiffness overrides; a `None` field is computed from the materials.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StiffnessOverride {
    /// Normal stiffness k_n (N/m).
    #[serde(default)]
    pub normal: Option<f64>,
    /// Tangential stiffness k_t (N/m), both tangent directions.
    #[serde(default)]
    pub tangential: Option<f64>,
    /// Torsional stiffness k_θ (N·m/rad) about the contact normal.
    #[serde(default)]
    pub torsional: Option<f64>,
}

impl StiffnessOverride {
    /// All three given.
    pub fn full(k_n: f64, k_t: f64, k_theta: f64) -> Self {
        Self { normal: Some(k_n), tangential: Some(k_t), torsional: Some(k_theta) }
    }

    /// `true` when all three values are given, so no material model is needed.
    pub fn is_complete(&self) -> bool {
        self.normal.is_some() && self.tangential.is_some() && self.torsional.is_some()
    }
}

/// Where a contact's k_n, k_t, k_θ came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ComplianceSource {
    /// All three from the Hertz/Mindlin/Lubkin model.
    Hertz,
    /// All three given by the user.
    Given,
    /// Some given, the rest from the Hertz model.
    Mixed,
}

/// The contact's compliance values.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Compliance {
    /// Normal stiffness k_n (N/m).
    pub k_n: f64,
    /// Tangential stiffness k_t (N/m).
    pub k_t: f64,
    /// Torsional stiffness k_θ (N·m/rad).
    pub k_theta: f64,
    /// Hertz contact radius a (m), when the Hertz model was evaluated.
    pub contact_radius: Option<f64>,
    /// Effective radius R_e = (κ₁κ₂)^(−1/2) (m), when the Hertz model was evaluated.
    pub effective_radius: Option<f64>,
    /// Where the values came from.
    pub source: ComplianceSource,
}

/// Effective modulus E* with 1/E* = (1−ν₁²)/E₁ + (1−ν₂²)/E₂ (Pa).
pub fn effective_modulus(a: &Material, b: &Material) -> f64 {
    1.0 / ((1.0 - a.poisson_ratio.powi(2)) / a.youngs_modulus + (1.0 - b.poisson_ratio.powi(2)) / b.youngs_modulus)
}

/// Effective shear modulus G* with 1/G* = (2−ν₁)/G₁ + (2−ν₂)/G₂ (Pa).
pub fn effective_shear_modulus(a: &Material, b: &Material) -> f64 {
    1.0 / ((2.0 - a.poisson_ratio) / a.shear_modulus() + (2.0 - b.poisson_ratio) / b.shear_modulus())
}

/// x^(1/3), within 0.67 ulp (not always the correctly rounded value that `f64::cbrt` gives, at a third of its
/// cost, which was half of a spherical pinch's closed-form K_o): a bit-level first guess, a polynomial to 23 bits,
/// then one Newton step in full precision (the classic FreeBSD/musl scheme). Zero, subnormal, infinite and NaN x go
/// to `f64::cbrt`.
pub fn cbrt(x: f64) -> f64 {
    // 1/cbrt(r) ≈ P(r) on the reduced range, |error| < 2^-23.5.
    const P: [f64; 5] =
        [1.87595182427177, -1.8849797954337717, 1.6214297201053545, -0.758397934778766, 0.14599619288661245];
    // (1023 − 1023/3 − 0.03306235651) · 2^20: the exponent divided by three, bias kept.
    const B1: u64 = 715_094_163;
    let bits = x.to_bits();
    let hx = (bits >> 32) & 0x7fff_ffff;
    if !(0x0010_0000..0x7ff0_0000).contains(&hx) {
        return x.cbrt();
    }
    let mut t = f64::from_bits((bits & (1 << 63)) | ((hx / 3 + B1) << 32));
    let r = (t * t) * (t / x);
    t *= (P[0] + r * (P[1] + r * P[2])) + ((r * r) * r) * (P[3] + r * P[4]);
    // Round to 21 significant bits so that t·t below is exact.
    t = f64::from_bits((t.to_bits() + 0x8000_0000) & 0xffff_ffff_c000_0000);
    let s = t * t;
    let r = x / s;
    let w = t + t;
    let r = (r - t) / (w + r);
    t + t * r
}

/// Hertz/Mindlin/Lubkin compliances for relative curvatures κ₁, κ₂ > 0 (1/m) under normal force `f_n` (N):
/// R_e = (κ₁κ₂)^(−1/2), a = (3 F_n R_e / 4E*)^(1/3), k_n = 2E*a, k_t = 8G*a, k_θ = (16/3)a³/(1/G₁ + 1/G₂).
pub fn hertz(kappa: [f64; 2], f_n: f64, finger: &Material, object: &Material) -> Compliance {
    let r_e = 1.0 / (kappa[0] * kappa[1]).sqrt();
    let e_star = effective_modulus(finger, object);
    let g_star = effective_shear_modulus(finger, object);
    let a = cbrt(3.0 * f_n * r_e / (4.0 * e_star));
    Compliance {
        k_n: 2.0 * e_star * a,
        k_t: 8.0 * g_star * a,
        k_theta: (16.0 / 3.0) * a.powi(3) / (1.0 / finger.shear_modulus() + 1.0 / object.shear_modulus()),
        contact_radius: Some(a),
        effective_radius: Some(r_e),
        source: ComplianceSource::Hertz,
    }
}

/// Applies overrides on top of computed values (or alone when `computed` is `None` and the override is complete).
pub fn with_overrides(computed: Option<Compliance>, o: &StiffnessOverride) -> Option<Compliance> {
    match computed {
        Some(c) => {
            let any = o.normal.is_some() || o.tangential.is_some() || o.torsional.is_some();
            Some(Compliance {
                k_n: o.normal.unwrap_or(c.k_n),
                k_t: o.tangential.unwrap_or(c.k_t),
                k_theta: o.torsional.unwrap_or(c.k_theta),
                source: if o.is_complete() {
                    ComplianceSource::Given
                } else if any {
                    ComplianceSource::Mixed
                } else {
                    ComplianceSource::Hertz
                },
                ..c
            })
        }
        None if o.is_complete() => Some(Compliance {
            k_n: o.normal.unwrap_or_default(),
            k_t: o.tangential.unwrap_or_default(),
            k_theta: o.torsional.unwrap_or_default(),
            contact_radius: None,
            effective_radius: None,
            source: ComplianceSource::Given,
        }),
        None => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rel(a: f64, b: f64) -> f64 {
        (a - b).abs() / b.abs()
    }

    /// ism.md §6 per-contact table: F_n = 180 N, r_f = 10 mm, r = 40 mm, t = 2 mm, E = 70 GPa, ν = 0.33.
    #[test]
    fn reproduces_the_per_contact_table_within_one_percent() {
        let al = Material::new("al", 70e9, 0.33);
        let outer = hertz([100.0, 1.0 / 0.041 + 100.0], 180.0, &al, &al);
        let inner = hertz([100.0 - 1.0 / 0.039, 100.0], 180.0, &al, &al);
        for (c, re, a, kn, kt, kth) in
            [(outer, 8.97e-3, 0.314e-3, 2.46e7, 1.98e7, 2.16), (inner, 11.60e-3, 0.342e-3, 2.68e7, 2.15e7, 2.80)]
        {
            assert!(rel(c.effective_radius.unwrap(), re) < 0.01, "R_e {c:?}");
            assert!(rel(c.contact_radius.unwrap(), a) < 0.01, "a {c:?}");
            assert!(rel(c.k_n, kn) < 0.01, "k_n {c:?}");
            assert!(rel(c.k_t, kt) < 0.01, "k_t {c:?}");
            assert!(rel(c.k_theta, kth) < 0.01, "k_theta {c:?}");
        }
    }

    #[test]
    fn torsional_stiffness_for_identical_materials_is_2_1_minus_nu_fn_re() {
        // k_θ = 2(1−ν) F_n R_e, independent of E (ism.md §3).
        for e in [3.5e9, 70e9, 200e9] {
            let m = Material::new("m", e, 0.3);
            let c = hertz([50.0, 80.0], 120.0, &m, &m);
            let expect = 2.0 * (1.0 - 0.3) * 120.0 * c.effective_radius.unwrap();
            assert!(rel(c.k_theta, expect) < 1e-12);
        }
    }

    #[test]
    fn overrides_replace_only_given_values() {
        let al = Material::new("al", 70e9, 0.33);
        let c = hertz([100.0, 100.0], 180.0, &al, &al);
        let o = StiffnessOverride { normal: Some(1.0), ..Default::default() };
        let m = with_overrides(Some(c), &o).unwrap();
        assert_eq!((m.k_n, m.k_t, m.source), (1.0, c.k_t, ComplianceSource::Mixed));
        assert!(with_overrides(None, &o).is_none());
        let g = with_overrides(None, &StiffnessOverride::full(1.0, 2.0, 3.0)).unwrap();
        assert_eq!((g.k_n, g.k_t, g.k_theta, g.source), (1.0, 2.0, 3.0, ComplianceSource::Given));
    }

    #[test]
    fn fast_cbrt_is_within_an_ulp_of_the_library_s() {
        let mut x = 1e-300f64;
        while x < 1e300 {
            for y in [x, -x, x * 1.2345678901, x * std::f64::consts::FRAC_1_SQRT_2] {
                let (ours, lib) = (cbrt(y), y.cbrt());
                assert!((ours - lib).abs() <= lib.abs() * f64::EPSILON, "cbrt({y}): {ours} vs {lib}");
            }
            x *= 1.37;
        }
        assert_eq!(cbrt(0.0), 0.0);
        assert_eq!(cbrt(27.0), 3.0);
        assert!(cbrt(f64::NAN).is_nan());
        assert_eq!(cbrt(f64::INFINITY), f64::INFINITY);
        assert_eq!(cbrt(5e-320), 5e-320f64.cbrt());
    }
}
