//! `features`: normals and principal curvatures of a cloud, written as a PLY.

use super::*;

pub(crate) fn run_features(a: FeaturesArgs) -> Result<(), Failure> {
    use nozzle_grasp::cloud::{self, filter};
    use nozzle_grasp::geometry::{self, GeometryParams, Neighbourhood};
    let t0 = std::time::Instant::now();
    let mut cloud = cloud::io::read(&a.input, a.intrinsics.as_deref())?;
    if let Some(w) = cloud::units_warning(&cloud, a.units) {
        eprintln!("warning: {}: {w}", a.input.display());
    }
    cloud.to_metres(a.units);
    let read_ms = t0.elapsed().as_secs_f64() * 1e3;
    let total = cloud.len();
    let valid = cloud.valid_count();
    if valid == 0 {
        return Err(input_failure(format!("{}: all {total} points are invalid (NaN or infinite)", a.input.display())));
    }
    let mut removed_voxel = 0;
    if let Some(v) = a.voxel {
        if v.is_nan() || v <= 0.0 {
            return Err(input_failure("--voxel must be positive (m)".into()));
        }
        filter::remove_invalid(&mut cloud);
        removed_voxel = filter::voxel_grid(&mut cloud, v);
    }
    let neighbourhood = match (a.radius, a.knn) {
        (_, Some(k)) if k >= 6 => Neighbourhood::Knn(k),
        (_, Some(k)) => return Err(input_failure(format!("--knn must be at least 6, got {k}"))),
        (Some(r), None) if r > 0.0 => Neighbourhood::Radius(r),
        (Some(r), None) => return Err(input_failure(format!("--radius must be positive (m), got {r}"))),
        (None, None) => Neighbourhood::Radius(0.02),
    };
    let params = GeometryParams { neighbourhood, ..Default::default() };
    let t1 = std::time::Instant::now();
    let g = if cloud.organized.is_some() && cloud.intrinsics.is_some() {
        geometry::estimate_organized(&cloud, &params)
    } else {
        geometry::estimate(&cloud, &params)
    };
    let geo_ms = t1.elapsed().as_secs_f64() * 1e3;
    let estimated = geometry::write_ply(&a.output, &cloud, &g)?;
    println!(
        "{}: {total} points, {valid} valid{}; curvature estimated at {estimated}; wrote {}",
        a.input.display(),
        if a.voxel.is_some() { format!(", {removed_voxel} merged by the voxel grid") } else { String::new() },
        a.output.display()
    );
    if a.stats {
        println!("timing: read {read_ms:.1} ms, normals + curvatures {geo_ms:.1} ms");
        for (name, v) in [("k1", &g.k1), ("k2", &g.k2)] {
            let valid: Vec<f32> =
                v.iter().zip(&cloud.positions).filter(|(_, p)| cloud::is_finite(p)).map(|(k, _)| *k).collect();
            if let Some(text) = nozzle_grasp::report::curvature_stats(name, &valid) {
                println!("{text}");
            }
        }
    }
    Ok(())
}
