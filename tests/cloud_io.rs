//! Readers and writer: round trips for every format, and malformed inputs that must give a clear error.

use std::path::Path;
use std::process::Command;

use nozzle_grasp::cloud::io::{self, parse_intrinsics, parse_pcd, parse_ply};
use nozzle_grasp::cloud::{Intrinsics, PointCloud, lzf};

fn sample() -> PointCloud {
    PointCloud {
        positions: vec![[0.0, 0.1, 0.5], [0.01, -0.02, 0.55], [-0.3, 0.2, 1.25]],
        normals: Some(vec![[0.0, 0.0, -1.0], [0.6, 0.0, -0.8], [0.0, 1.0, 0.0]]),
        colors: Some(vec![[255, 0, 0], [0, 255, 0], [1, 2, 3]]),
        ..Default::default()
    }
}

fn pcd_header(data: &str, w: usize, h: usize) -> String {
    format!(
        "# .PCD v0.7\nVERSION 0.7\nFIELDS x y z rgb\nSIZE 4 4 4 4\nTYPE F F F U\nCOUNT 1 1 1 1\nWIDTH {w}\nHEIGHT {h}\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {}\nDATA {data}\n",
        w * h
    )
}

#[test]
fn binary_ply_round_trip_with_extra_properties() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("c.ply");
    let c = sample();
    let k: Vec<f32> = vec![1.0, 2.0, 3.0];
    io::write_ply(&path, &c, &[("k1", &k)]).unwrap();
    let back = io::read(&path, None).unwrap();
    assert_eq!(back.positions, c.positions);
    assert_eq!(back.normals, c.normals);
    assert_eq!(back.colors, c.colors);
    let text = std::fs::read(&path).unwrap();
    assert!(String::from_utf8_lossy(&text[..300]).contains("property float k1"));
}

#[test]
fn ascii_and_big_endian_ply_with_doubles_other_elements_and_properties() {
    let ascii = "ply\nformat ascii 1.0\ncomment test\nelement camera 1\nproperty float view_px\nelement vertex 2\nproperty double x\nproperty double y\nproperty double z\nproperty float intensity\nproperty uchar red\nproperty uchar green\nproperty uchar blue\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n0.5\n1 2 3 0.7 10 20 30\n4 5 6 0.1 40 50 60\n3 0 1 1\n";
    let c = parse_ply(ascii.as_bytes()).unwrap();
    assert_eq!(c.positions, vec![[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]]);
    assert_eq!(c.colors, Some(vec![[10, 20, 30], [40, 50, 60]]));
    assert!(c.normals.is_none());
    let mut be = b"ply\nformat binary_big_endian 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\nend_header\n".to_vec();
    for v in [1.0f32, 2.0, 3.0, -1.0, -2.0, -3.5] {
        be.extend_from_slice(&v.to_be_bytes());
    }
    assert_eq!(parse_ply(&be).unwrap().positions, vec![[1.0, 2.0, 3.0], [-1.0, -2.0, -3.5]]);
}

#[test]
fn malformed_ply_files_are_errors_not_fewer_points() {
    let head = "ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nend_header\n";
    let mut truncated = head.as_bytes().to_vec();
    truncated.extend_from_slice(&[0u8; 4 * 3 * 2 + 5]);
    let e = parse_ply(&truncated).unwrap_err();
    assert!(e.0.contains("vertex"), "{e}");
    let short_ascii = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nend_header\n1 2 3\n4 5 6\n";
    assert!(parse_ply(short_ascii.as_bytes()).is_err());
    let missing_value = "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\nend_header\n1 2 3\n4 5\n";
    assert!(parse_ply(missing_value.as_bytes()).is_err());
    let int_x = "ply\nformat ascii 1.0\nelement vertex 1\nproperty int x\nproperty float y\nproperty float z\nend_header\n1 2 3\n";
    assert!(parse_ply(int_x.as_bytes()).unwrap_err().0.contains("'x' has type"));
    let no_vertex = "ply\nformat ascii 1.0\nelement face 0\nproperty list uchar int vertex_indices\nend_header\n";
    assert!(parse_ply(no_vertex.as_bytes()).unwrap_err().0.contains("no 'vertex'"));
    let empty =
        "ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nproperty float y\nproperty float z\nend_header\n";
    assert!(parse_ply(empty.as_bytes()).unwrap_err().0.contains("no vertices"));
    assert!(parse_ply(b"plx\nnonsense").is_err());
    assert!(parse_ply(b"").is_err());
}

#[test]
fn pcd_ascii_binary_and_compressed_agree_and_keep_organization() {
    let pts: Vec<([f32; 3], u32)> =
        vec![([0.0, 0.0, 0.5], 0), ([f32::NAN; 3], 0), ([0.1, 0.2, 0.6], 0x00ff0000), ([0.3, -0.1, 0.7], 0x000000ff)];
    let ascii = pcd_header("ascii", 2, 2)
        + &pts.iter().map(|(p, c)| format!("{} {} {} {c}\n", p[0], p[1], p[2])).collect::<String>();
    let mut bin = pcd_header("binary", 2, 2).into_bytes();
    for (p, c) in &pts {
        for v in p {
            bin.extend_from_slice(&v.to_le_bytes());
        }
        bin.extend_from_slice(&c.to_le_bytes());
    }
    // binary_compressed: column-major, LZF.
    let mut cols = Vec::new();
    for k in 0..3 {
        for (p, _) in &pts {
            cols.extend_from_slice(&p[k].to_le_bytes());
        }
    }
    for (_, c) in &pts {
        cols.extend_from_slice(&c.to_le_bytes());
    }
    let packed = lzf::compress_literal(&cols);
    let mut comp = pcd_header("binary_compressed", 2, 2).into_bytes();
    comp.extend_from_slice(&(packed.len() as u32).to_le_bytes());
    comp.extend_from_slice(&(cols.len() as u32).to_le_bytes());
    comp.extend_from_slice(&packed);
    for bytes in [ascii.as_bytes(), &bin[..], &comp[..]] {
        let c = parse_pcd(bytes).unwrap();
        assert_eq!(c.organized, Some((2, 2)));
        assert_eq!(c.positions[0], [0.0, 0.0, 0.5]);
        assert!(c.positions[1][0].is_nan());
        assert_eq!(c.positions[3], [0.3, -0.1, 0.7]);
        let col = c.colors.unwrap();
        assert_eq!(col[2], [255, 0, 0]);
        assert_eq!(col[3], [0, 0, 255]);
    }
}

#[test]
fn malformed_pcd_files_name_the_problem() {
    let short = pcd_header("binary", 2, 2).into_bytes();
    assert!(parse_pcd(&short).unwrap_err().0.contains("bytes"));
    let bad_type = pcd_header("ascii", 1, 1).replace("TYPE F F F U", "TYPE F F F Q") + "0 0 0 0\n";
    assert!(parse_pcd(bad_type.as_bytes()).unwrap_err().0.contains("TYPE"));
    let mismatch = pcd_header("ascii", 1, 1).replace("SIZE 4 4 4 4", "SIZE 4 4 4") + "0 0 0 0\n";
    assert!(parse_pcd(mismatch.as_bytes()).unwrap_err().0.contains("FIELDS has 4"));
    let few = pcd_header("ascii", 2, 1) + "0 0 0 0\n";
    assert!(parse_pcd(few.as_bytes()).unwrap_err().0.contains("ends after 1"));
    let values = pcd_header("ascii", 1, 1) + "0 0 0\n";
    assert!(parse_pcd(values.as_bytes()).unwrap_err().0.contains("3 values"));
    let mut bad_lzf = pcd_header("binary_compressed", 1, 1).into_bytes();
    bad_lzf.extend_from_slice(&10u32.to_le_bytes());
    bad_lzf.extend_from_slice(&16u32.to_le_bytes());
    bad_lzf.extend_from_slice(&[31, 1, 2, 3, 4, 5, 6, 7, 8, 9]);
    assert!(parse_pcd(&bad_lzf).unwrap_err().0.contains("LZF"));
    assert!(parse_pcd(b"VERSION 0.7\n").unwrap_err().0.contains("DATA"));
}

#[test]
fn depth_png_with_intrinsics_back_projects_to_an_organized_cloud() {
    let dir = tempfile::tempdir().unwrap();
    let png = dir.path().join("scene-depth.png");
    let (w, h) = (8usize, 6usize);
    let depth: Vec<u16> = (0..w * h).map(|i| if i == 5 { 0 } else { 500 + i as u16 }).collect();
    io::write_depth_png(&png, &depth, w, h).unwrap();
    std::fs::write(
        dir.path().join("scene-intrinsics.json"),
        r#"{"fx": 4.0, "fy": 4.0, "cx": 4.0, "cy": 3.0, "depth_scale": 0.001, "width": 8, "height": 6}"#,
    )
    .unwrap();
    let c = io::read(&png, None).unwrap();
    assert_eq!(c.organized, Some((w, h)));
    assert!(c.positions[5][0].is_nan());
    let p = c.positions[w + 7]; // (u = 7, v = 1)
    let z = (500 + 7 + w) as f32 * 0.001;
    assert!(
        (p[2] - z).abs() < 1e-6
            && (p[0] - (7.0 - 4.0) * z / 4.0).abs() < 1e-6
            && (p[1] - (1.0 - 3.0) * z / 4.0).abs() < 1e-6
    );
    // Missing intrinsics, wrong size, unreadable PNG, 8-bit PNG.
    let lone = dir.path().join("lone.png");
    io::write_depth_png(&lone, &depth, w, h).unwrap();
    let e = io::read(&lone, None).unwrap_err().to_string();
    assert!(e.contains("lone.png") && e.contains("intrinsics"), "{e}");
    let wrong = dir.path().join("wrong.json");
    std::fs::write(&wrong, r#"{"fx": 4, "fy": 4, "cx": 4, "cy": 3, "depth_scale": 0.001, "width": 9, "height": 6}"#)
        .unwrap();
    assert!(io::read(&png, Some(&wrong)).unwrap_err().to_string().contains("8×6"));
    let garbage = dir.path().join("garbage-depth.png");
    std::fs::write(&garbage, b"\x89PNG\r\n\x1a\nnot really").unwrap();
    std::fs::copy(dir.path().join("scene-intrinsics.json"), dir.path().join("garbage-intrinsics.json")).unwrap();
    assert!(io::read(&garbage, None).unwrap_err().to_string().contains("unreadable PNG"));
    let gray8 = dir.path().join("g8-depth.png");
    image::GrayImage::new(4, 4).save(&gray8).unwrap();
    std::fs::copy(dir.path().join("scene-intrinsics.json"), dir.path().join("g8-intrinsics.json")).unwrap();
    assert!(io::read(&gray8, None).unwrap_err().to_string().contains("16-bit"));
    assert!(parse_intrinsics(br#"{"fx": 1}"#).unwrap_err().0.contains("fy"));
    assert!(
        parse_intrinsics(br#"{"fx": -1, "fy": 1, "cx": 0, "cy": 0, "depth_scale": 0.001}"#)
            .unwrap_err()
            .0
            .contains("fx")
    );
    let _ = Intrinsics { fx: 1.0, fy: 1.0, cx: 0.0, cy: 0.0, depth_scale: 1.0, width: 0, height: 0 };
}

fn features(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_nozzle-grasp")).arg("features").args(args).output().unwrap()
}

/// A 60 × 60 depth image of a plane tilted about x plus a bump, for the CLI.
fn write_scene(dir: &Path) -> std::path::PathBuf {
    let (w, h) = (60usize, 60usize);
    let depth: Vec<u16> = (0..w * h)
        .map(|i| {
            let (u, v) = ((i % w) as f64, (i / w) as f64);
            let r2 = (u - 30.0).powi(2) + (v - 30.0).powi(2);
            (500.0 + 0.5 * v - 20.0 * (-r2 / 200.0).exp()) as u16
        })
        .collect();
    let png = dir.join("bump-depth.png");
    io::write_depth_png(&png, &depth, w, h).unwrap();
    std::fs::write(
        dir.join("bump-intrinsics.json"),
        r#"{"fx": 600, "fy": 600, "cx": 30, "cy": 30, "depth_scale": 0.001}"#,
    )
    .unwrap();
    png
}

#[test]
fn features_writes_curvature_plys_for_all_three_input_kinds() {
    let dir = tempfile::tempdir().unwrap();
    let png = write_scene(dir.path());
    let cloud = io::read(&png, None).unwrap();
    let ply_in = dir.path().join("bump.ply");
    io::write_ply(&ply_in, &PointCloud { organized: None, intrinsics: None, ..cloud.clone() }, &[]).unwrap();
    let pcd_in = dir.path().join("bump.pcd");
    io::write_pcd(&pcd_in, &cloud).unwrap();
    for input in [&png, &ply_in, &pcd_in] {
        let out = dir.path().join(format!("{}.features.ply", input.file_name().unwrap().to_str().unwrap()));
        let o = features(&[input.to_str().unwrap(), "--radius", "0.01", "-o", out.to_str().unwrap(), "--stats"]);
        assert!(o.status.success(), "{}: {}", input.display(), String::from_utf8_lossy(&o.stderr));
        assert!(String::from_utf8_lossy(&o.stdout).contains("histogram"));
        let bytes = std::fs::read(&out).unwrap();
        let header = String::from_utf8_lossy(&bytes[..600.min(bytes.len())]).to_string();
        for p in ["x", "y", "z", "nx", "ny", "nz", "k1", "k2", "d1x", "d1y", "d1z", "quality"] {
            assert!(header.contains(&format!("property float {p}\n")), "{p} missing in {header}");
        }
        let back = parse_ply(&bytes).unwrap();
        assert_eq!(back.len(), 3600);
    }
}

#[test]
fn features_reports_bad_inputs_with_exit_code_2() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("o.ply");
    let nan = dir.path().join("nan.ply");
    io::write_ply(&nan, &PointCloud::from_positions(vec![[f32::NAN; 3]; 4]), &[]).unwrap();
    let txt = dir.path().join("cloud.xyz");
    std::fs::write(&txt, "1 2 3\n").unwrap();
    for (input, needle) in
        [(&nan, "invalid"), (&txt, "unknown point-cloud format"), (&dir.path().join("missing.ply"), "cannot read")]
    {
        let o = features(&[input.to_str().unwrap(), "-o", out.to_str().unwrap()]);
        assert_eq!(o.status.code(), Some(2), "{}", input.display());
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(needle) && err.contains(input.file_name().unwrap().to_str().unwrap()), "{err}");
    }
}

/// Inputs the fuzzers found (or that probe the same class of bug): each must be an error, never a panic or a
/// huge allocation.
#[test]
fn fuzz_regressions_are_errors() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fuzz-regressions");
    let mut n = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        let bytes = std::fs::read(&path).unwrap();
        let name = path.file_name().unwrap().to_str().unwrap().to_string();
        if name.starts_with("recording") {
            // A whole recording file: it must open to an error or give an error on its frames.
            let r =
                nozzle_grasp::cloud::recording::Recording::open(&path).and_then(|rec| rec.frames(&Default::default()));
            assert!(r.is_err(), "{name} read");
            n += 1;
            continue;
        }
        let r = if name.starts_with("ply") {
            parse_ply(&bytes).map(|_| ())
        } else if name.starts_with("pcd") {
            parse_pcd(&bytes).map(|_| ())
        } else {
            let split = bytes.iter().position(|&b| b == 0).unwrap_or(bytes.len());
            parse_intrinsics(&bytes[..split])
                .and_then(|i| io::parse_depth_png(bytes.get(split + 1..).unwrap_or(&[]), &i))
                .map(|_| ())
        };
        assert!(r.is_err(), "{name} parsed");
        n += 1;
    }
    assert!(n >= 2);
}

#[test]
fn a_cloud_in_millimetres_is_named_and_read_with_units_mm() {
    // The close-up sample scaled to millimetres: read as metres it has no rim and says why it might not; with
    // --units mm it plans as the original does; the original read as millimetres gets the opposite hint.
    let src = io::read(Path::new("data/star13b-closeup.ply"), None).unwrap();
    let mm = PointCloud { positions: src.positions.iter().map(|p| p.map(|x| x * 1000.0)).collect(), ..src.clone() };
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("mm.ply");
    io::write_ply(&path, &mm, &[]).unwrap();
    let run = |args: &[&str]| Command::new(env!("CARGO_BIN_EXE_nozzle-grasp")).arg("plan").args(args).output().unwrap();
    let o = run(&[path.to_str().unwrap(), "--target", "star13b"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(4), "{err}");
    assert!(err.contains("millimetres? pass --units mm") && err.contains("no rim"), "{err}");
    let o = run(&[path.to_str().unwrap(), "--target", "star13b", "--units", "mm", "--json", "-"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let r = v["rim"]["radius"].as_f64().unwrap();
    assert!((r - 0.108).abs() < 0.002, "radius {r} m");
    let o = run(&["data/star13b-closeup.ply", "--target", "star13b", "--units", "mm", "--json", "-"]);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(v["warnings"][0].as_str().unwrap().contains("metres? pass --units m"), "{v}");
    assert_eq!(nozzle_grasp::cloud::units_warning(&src, nozzle_grasp::cloud::Units::M), None);
}

/// A binary PLY of `n` vertices with mixed property types: double x, float y z, an int, normals named normal_*,
/// uchar colours, a float after them, and a face element after the vertices; `lead` puts a one-value element first.
fn mixed_ply(n: usize, big: bool, lead: bool) -> Vec<u8> {
    let fmt = if big { "binary_big_endian" } else { "binary_little_endian" };
    let camera = if lead { "element camera 1\nproperty float view_px\n" } else { "" };
    let mut b = format!(
        "ply\nformat {fmt} 1.0\n{camera}element vertex {n}\nproperty double x\nproperty float y\nproperty float z\nproperty int id\nproperty float normal_x\nproperty float normal_y\nproperty float normal_z\nproperty uchar red\nproperty uchar green\nproperty uchar blue\nproperty float k1\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n"
    )
    .into_bytes();
    let f = |b: &mut Vec<u8>, v: f32| b.extend_from_slice(&if big { v.to_be_bytes() } else { v.to_le_bytes() });
    if lead {
        f(&mut b, 0.25);
    }
    for i in 0..n {
        let x = i as f64 * 1e-3 - 0.3;
        b.extend_from_slice(&if big { x.to_be_bytes() } else { x.to_le_bytes() });
        f(&mut b, (i % 97) as f32 * 0.01);
        f(&mut b, 0.5 + (i % 13) as f32 * 0.1);
        b.extend_from_slice(&if big { (i as i32).to_be_bytes() } else { (i as i32).to_le_bytes() });
        for v in [0.0, 0.6, -0.8] {
            f(&mut b, v);
        }
        b.extend_from_slice(&[(i % 256) as u8, 7, 200]);
        f(&mut b, 3.5);
    }
    b.push(3);
    for v in [0i32, 1, 2] {
        b.extend_from_slice(&if big { v.to_be_bytes() } else { v.to_le_bytes() });
    }
    b
}

#[test]
fn binary_ply_records_read_directly_match_the_general_reader_in_memory_and_streamed() {
    for big in [false, true] {
        // The vertex element first: read from its records; behind another element: through ply-rs.
        let direct = parse_ply(&mixed_ply(5, big, false)).unwrap();
        let general = parse_ply(&mixed_ply(5, big, true)).unwrap();
        assert_eq!(direct, general);
        assert_eq!(direct.positions[2], [(2e-3 - 0.3) as f32, 0.02, 0.7]);
        assert_eq!(direct.normals.as_ref().unwrap()[4], [0.0, 0.6, -0.8]);
        assert_eq!(direct.colors.as_ref().unwrap()[3], [3, 7, 200]);
        // From a file of 60k records (2.5 MB): streamed in chunks, records straddling their boundaries.
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("mixed.ply");
        let bytes = mixed_ply(60_000, big, false);
        std::fs::write(&path, &bytes).unwrap();
        let streamed = io::read(&path, None).unwrap();
        assert_eq!(streamed, parse_ply(&mixed_ply(60_000, big, true)).unwrap());
        // An ASCII file larger than the first chunk goes through ply-rs from the file: the chunk and the rest.
        if !big {
            let mut ascii = String::from(
                "ply\nformat ascii 1.0\nelement vertex 30000\nproperty float x\nproperty float y\nproperty float z\nend_header\n",
            );
            for i in 0..30_000 {
                ascii += &format!("{} {} 0.{:06}\n", i as f32 * 1e-3, -(i as f32) * 2e-3, i);
            }
            let text = dir.path().join("ascii.ply");
            std::fs::write(&text, &ascii).unwrap();
            assert!(ascii.len() > 1 << 18);
            assert_eq!(io::read(&text, None).unwrap(), parse_ply(ascii.as_bytes()).unwrap());
        }
        // Cut inside the vertices: an error naming them, from the file too.
        std::fs::write(&path, &bytes[..bytes.len() / 2]).unwrap();
        let e = io::read(&path, None).unwrap_err().to_string();
        assert!(e.contains("vertex") && e.contains("mixed.ply"), "{e}");
    }
}
