//! `features`: normals and principal curvatures of a cloud, written as a PLY.

use super::*;

pub(crate) fn run_features(a: FeaturesArgs) -> Result<(), Failure> {
    use nozzle_grasp::cloud::{self, filter};
    use nozzle_grasp::geometry::{self, GeometryParams, Neighbourhood};
    let t0 = std::time::Instant::now();
    let mut cloud = cloud::io::read(&a.input, a.intrinsics.as_deref())?;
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
    // Write the valid points only (CloudCompare and MeshLab do not like NaN coordinates).
    let keep: Vec<usize> = (0..cloud.len()).filter(|&i| cloud::is_finite(&cloud.positions[i])).collect();
    let out = cloud::PointCloud {
        positions: keep.iter().map(|&i| cloud.positions[i]).collect(),
        normals: Some(keep.iter().map(|&i| g.normals[i]).collect()),
        colors: cloud.colors.as_ref().map(|c| keep.iter().map(|&i| c[i]).collect()),
        ..Default::default()
    };
    let col = |f: &dyn Fn(usize) -> f32| -> Vec<f32> { keep.iter().map(|&i| f(i)).collect() };
    let (k1, k2) = (col(&|i| g.k1[i]), col(&|i| g.k2[i]));
    let (d1x, d1y, d1z) = (col(&|i| g.d1[i][0]), col(&|i| g.d1[i][1]), col(&|i| g.d1[i][2]));
    let quality = col(&|i| g.quality[i]);
    cloud::io::write_ply(
        &a.output,
        &out,
        &[("k1", &k1), ("k2", &k2), ("d1x", &d1x), ("d1y", &d1y), ("d1z", &d1z), ("quality", &quality)],
    )?;
    let estimated = k1.iter().filter(|k| k.is_finite()).count();
    println!(
        "{}: {total} points, {valid} valid{}; curvature estimated at {estimated}; wrote {}",
        a.input.display(),
        if a.voxel.is_some() { format!(", {removed_voxel} merged by the voxel grid") } else { String::new() },
        a.output.display()
    );
    if a.stats {
        println!("timing: read {read_ms:.1} ms, normals + curvatures {geo_ms:.1} ms");
        for (name, v) in [("k1", &k1), ("k2", &k2)] {
            let f: Vec<f32> = v.iter().copied().filter(|x| x.is_finite()).collect();
            if f.is_empty() {
                continue;
            }
            let q = nozzle_grasp::stats::quantiles(f.iter().map(|&x| x as f64), &[0.0, 0.05, 0.5, 0.95, 1.0]);
            println!(
                "{name} (1/m): min {:.1}  p5 {:.1}  median {:.1}  p95 {:.1}  max {:.1}",
                q[0], q[1], q[2], q[3], q[4]
            );
            let edges = [-f32::INFINITY, -100.0, -50.0, -20.0, -5.0, 5.0, 20.0, 50.0, 100.0, f32::INFINITY];
            let mut line = String::new();
            for w in edges.windows(2) {
                let c = f.iter().filter(|x| **x >= w[0] && **x < w[1]).count();
                line += &format!("  [{}, {}): {c}", w[0], w[1]);
            }
            println!("  histogram{line}");
        }
    }
    Ok(())
}
