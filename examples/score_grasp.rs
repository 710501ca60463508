//! Score one two-finger pinch with the stability core alone, and sweep the grip force:
//! `cargo run --release --example score_grasp`.
use nozzle_grasp::score::{self, FingerShape, Fingertip, Material, PinchParams, ScoreOptions, StiffnessOverride};

fn main() {
    let al = Material::new("aluminium", 70e9, 0.33);
    let target = nozzle_grasp::models::target("star24c").expect("shipped target");
    let site = target.wall_site(0.01, 0.0);
    for force in [60.0, 120.0, 180.0] {
        let finger = Fingertip {
            shape: FingerShape::Sphere { radius: 0.01 },
            material: al,
            stiffness: StiffnessOverride::default(),
        };
        let p = PinchParams {
            hoop_radius: site.hoop_radius,
            wall_thickness: 0.002,
            force,
            psi: 0.0,
            finger,
            wall_material: al,
        };
        match score::evaluate_pinch(&target.mass, &site, &p, &ScoreOptions::default()) {
            Ok(s) => println!(
                "{force:>5.0} N: λ_min {:.4e} s⁻² ({}), softest mode {:?} Hz, mostly {}",
                s.lambda_min, s.class, s.softest_mode_hz, s.softest_mode_axis
            ),
            Err(e) => println!("{force:>5.0} N: not scorable: {e}"),
        }
    }
}
