//! `score`: the stability of one pinch from flags, or of an N-contact grasp from a JSON file.

use super::*;

pub(crate) fn pinch_setup(a: &PinchArgs) -> Result<PinchSetup, Failure> {
    let target = models::target(&a.target)?;
    let shape = a.finger_radius;
    let stiffness = match a.stiffness.as_deref() {
        Some([kn, kt, kth]) => StiffnessOverride::full(*kn, *kt, *kth),
        _ => StiffnessOverride::default(),
    };
    let wall_material = match &a.wall_material {
        Some(m) => models::material(m)?,
        None => target.nozzle.material,
    };
    let params = PinchParams {
        hoop_radius: a.nozzle_radius,
        wall_thickness: a.wall.unwrap_or(target.nozzle.wall_thickness),
        force: a.force,
        psi: a.psi_deg.to_radians(),
        finger: Fingertip { shape, material: models::material(&a.finger_material)?, stiffness },
        wall_material,
    };
    if !(a.depth >= 0.0 && a.depth <= target.nozzle.length) {
        return Err(input_failure(format!(
            "--depth must lie in [0, {}] m (the nozzle's length)",
            target.nozzle.length
        )));
    }
    Ok(PinchSetup { target, depth: a.depth, azimuth: 0.0, params, mass_scale: 1.0 })
}

pub(crate) fn run_score(a: ScoreArgs) -> Result<(), Failure> {
    let opts = ScoreOptions::default();
    let (description, header, stability) = if let Some(path) = &a.contacts {
        let file = ContactsFile::read(path)?;
        let grasp = file.to_grasp(path)?;
        let s = score::evaluate(&grasp, &opts).map_err(|e| describe_score_error(path, &e))?;
        let header = format!("grasp from {} ({} contacts)", path.display(), grasp.contacts.len());
        (serde_json::json!({ "contacts_file": path }), header, s)
    } else {
        let setup = pinch_setup(&a.pinch)?;
        let s = setup.evaluate(&opts).map_err(|e| input_failure(e.to_string()))?;
        let p = &setup.params;
        let header = format!(
            "{} nozzle pinch: F_n {} N per finger, fingertip {}, r {} m, t {} m, psi {:.1} deg, depth {} m",
            setup.target.name,
            p.force,
            p.finger.shape,
            p.hoop_radius,
            p.wall_thickness,
            p.psi.to_degrees(),
            setup.depth
        );
        (setup.describe(), header, s)
    };
    if a.json {
        let mut v = serde_json::to_value(&stability).expect("serialisable");
        v.as_object_mut().expect("object").insert("input".into(), description);
        println!("{}", serde_json::to_string_pretty(&v).expect("serialisable"));
    } else {
        print_stability(&header, &stability);
    }
    Ok(())
}

pub(crate) fn print_stability(header: &str, s: &Stability) {
    println!("{header}");
    print!("{}", nozzle_grasp::report::stability_text(s));
}
