//! Point-cloud stages on an 848×480 D435-like frame (~300k valid points): reading a binary PLY, and normals +
//! principal curvatures at r = 20 mm through the kd-tree path and the organized (image-cell) path, fresh and into a
//! reused workspace; both paths on the shipped lab scene; the organized path on real RealSense and Kinect frames
//! (`../shared/real`). Targets (issue 14): unorganized geometry ≤ 0.3 s;
//! organized ≤ 10 ms (2 cores).

use criterion::{Criterion, criterion_group, criterion_main};
use nozzle_grasp::cloud::{Intrinsics, PointCloud, io};
use nozzle_grasp::geometry::{self, GeometryParams};

/// A wall at 1.2 m with a 0.3 m sphere and a cylinder in front of it; pixels past 2 m are left empty so about
/// 300k of the 407k pixels hold points.
fn frame() -> PointCloud {
    let (w, h, f) = (848usize, 480usize, 424.0f64);
    let (cx, cy) = (w as f64 / 2.0, h as f64 / 2.0);
    let mut pos = Vec::with_capacity(w * h);
    for v in 0..h {
        for u in 0..w {
            let d = [(u as f64 - cx) / f, (v as f64 - cy) / f, 1.0];
            let l = (d[0] * d[0] + d[1] * d[1] + 1.0).sqrt();
            let d = [d[0] / l, d[1] / l, d[2] / l];
            // Sphere centre (0.1, 0, 0.8), r 0.15.
            let (c, r) = ([0.1, 0.0, 0.8], 0.15);
            let b = d[0] * c[0] + d[1] * c[1] + d[2] * c[2];
            let disc = b * b - (c[0] * c[0] + c[1] * c[1] + c[2] * c[2] - r * r);
            let mut t = if disc > 0.0 { b - disc.sqrt() } else { f64::INFINITY };
            // Wall tilted about y: z = 1.2 + 0.8 x.
            let tw = 1.2 / (d[2] - 0.8 * d[0]);
            if tw > 0.0 && tw < t {
                t = tw;
            }
            if t * d[2] > 2.0 || !t.is_finite() {
                pos.push([f32::NAN; 3]);
            } else {
                pos.push([(t * d[0]) as f32, (t * d[1]) as f32, (t * d[2]) as f32]);
            }
        }
    }
    PointCloud {
        positions: pos,
        organized: Some((w, h)),
        intrinsics: Some(Intrinsics { fx: f, fy: f, cx, cy, depth_scale: 0.001, width: w, height: h }),
        ..Default::default()
    }
}

fn bench(c: &mut Criterion) {
    let organized = frame();
    let mut unorganized = organized.clone();
    nozzle_grasp::cloud::filter::remove_invalid(&mut unorganized);
    eprintln!("frame: {} pixels, {} valid points", organized.len(), unorganized.len());
    let dir = tempfile::tempdir().unwrap();
    let ply = dir.path().join("frame.ply");
    io::write_ply(&ply, &unorganized, &[]).unwrap();
    let mut g = c.benchmark_group("cloud_848x480");
    g.sample_size(10);
    g.bench_function("read_binary_ply", |b| b.iter(|| io::read(&ply, None).unwrap().len()));
    let params = GeometryParams::default();
    g.bench_function("normals_curvatures_kdtree_r20mm", |b| {
        b.iter(|| geometry::estimate(&unorganized, &params).k1.len())
    });
    g.bench_function("normals_curvatures_organized_r20mm", |b| {
        b.iter(|| geometry::estimate_organized(&organized, &params).k1.len())
    });
    // A camera loop keeps its buffers: the same estimate into a reused workspace (no fresh 18 MB per frame).
    let mut ws = geometry::Workspace::default();
    g.bench_function("normals_curvatures_organized_r20mm_workspace", |b| {
        b.iter(|| ws.estimate_organized(&organized, &params).k1.len())
    });
    g.finish();

    // The shipped lab scene (STAR-24C before a wall and floor that reach several metres, ~397k valid points): far
    // surfaces are sparse, a voxel to a point or two, so the kd-tree path fits nearly once per point there.
    let lab = io::read(std::path::Path::new("data/star24c-lab-depth.png"), None).expect("sample scene");
    let lab_loose =
        PointCloud::from_positions(lab.positions.iter().copied().filter(nozzle_grasp::cloud::is_finite).collect());
    eprintln!("lab frame: {} valid points", lab_loose.len());
    let mut g = c.benchmark_group("cloud_lab_848x480");
    g.sample_size(10);
    g.bench_function("normals_curvatures_kdtree_r20mm", |b| {
        b.iter(|| geometry::estimate(&lab_loose, &params).k1.len())
    });
    g.bench_function("normals_curvatures_organized_r20mm_workspace", |b| {
        b.iter(|| ws.estimate_organized(&lab, &params).k1.len())
    });
    g.finish();

    // Real frames, organized path into the workspace: RealSense D435 640×480 (a mug on a table at ~0.5 m: 17 px
    // cells, depth edges at the mug's rim and sides) and Kinect (mOSD bowl), from ../shared/real when it is there.
    let mut g = c.benchmark_group("cloud_real");
    g.sample_size(10);
    for (name, file) in [("d435_blue_mug", "6dof_graspnet/blue_mug-depth.png"), ("kinect_learn34", "mosd/learn34.pcd")]
    {
        let path = std::path::Path::new("../shared/real").join(file);
        let Ok(cloud) = io::read(&path, None) else {
            eprintln!("{}: not there, its bench skipped", path.display());
            continue;
        };
        g.bench_function(format!("{name}_organized_r20mm_workspace"), |b| {
            b.iter(|| ws.estimate_organized(&cloud, &params).k1.len())
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
