//! Pictures of a plan: the camera view with the rim, the gripper and the alternatives drawn in place
//! ([`overlay`]); the cloud with the gripper as coloured points for CloudCompare/MeshLab ([`scene_cloud`]); and
//! the sensitivity sweep as a plot ([`sweep_plot`]).

use ab_glyph::{FontRef, PxScale};
use image::{Rgb, RgbImage};
use imageproc::drawing::{draw_filled_circle_mut, draw_line_segment_mut, draw_text_mut, text_size};
use nalgebra::{Isometry3, Point3, Translation3, Vector3};

use crate::cloud::{Intrinsics, PointCloud, is_finite};
use crate::grasp::collision::{GripperBox, gripper_boxes};
use crate::gripper::Gripper;
use crate::plan::{GraspReport, Plan};
use crate::sweep::SweepRow;

/// DejaVu Sans (Bitstream Vera licence, `assets/fonts/LICENSE-DejaVu.txt`), for legends.
const FONT: &[u8] = include_bytes!("../assets/fonts/DejaVuSans.ttf");

/// Colour of the fitted rim.
pub const RIM: Rgb<u8> = Rgb([255, 235, 0]);
/// Colour of the top grasp's fingers.
pub const FINGERS: Rgb<u8> = Rgb([255, 40, 200]);
/// Colour of the top grasp's palm.
pub const PALM: Rgb<u8> = Rgb([0, 230, 255]);
/// Colour of the approach arrow.
pub const APPROACH: Rgb<u8> = Rgb([255, 255, 255]);
/// Colour of the alternatives.
pub const ALTERNATIVE: Rgb<u8> = Rgb([150, 110, 160]);

fn font() -> FontRef<'static> {
    FontRef::try_from_slice(FONT).expect("the embedded DejaVu Sans parses")
}

/// A pinhole camera for drawing: the cloud's intrinsics when known, otherwise one fitted to the points so that
/// they fill an 848×480 image.
pub fn camera_for(cloud: &PointCloud) -> Intrinsics {
    if let Some(i) = cloud.intrinsics {
        return i;
    }
    let (w, h) = cloud.organized.unwrap_or((848, 480));
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for p in cloud.positions.iter().filter(|p| is_finite(p) && p[2] > 0.0) {
        let (a, b) = (p[0] as f64 / p[2] as f64, p[1] as f64 / p[2] as f64);
        lo = [lo[0].min(a), lo[1].min(b)];
        hi = [hi[0].max(a), hi[1].max(b)];
    }
    if !(lo[0] < hi[0] && lo[1] < hi[1]) {
        return crate::cloud::sensor::d435_intrinsics(w, h);
    }
    // One focal length for both axes (square pixels), the larger extent filling 95 % of its side.
    let f = (0.95 * w as f64 / (hi[0] - lo[0])).min(0.95 * h as f64 / (hi[1] - lo[1]));
    let cx = w as f64 / 2.0 - f * (lo[0] + hi[0]) / 2.0;
    let cy = h as f64 / 2.0 - f * (lo[1] + hi[1]) / 2.0;
    Intrinsics { fx: f, fy: f, cx, cy, depth_scale: 0.001, width: w, height: h }
}

/// Projects a camera-frame point to pixels (None behind the camera).
pub fn project(i: &Intrinsics, p: &Vector3<f64>) -> Option<(f32, f32)> {
    (p.z > 1e-6).then(|| ((i.fx * p.x / p.z + i.cx) as f32, (i.fy * p.y / p.z + i.cy) as f32))
}

/// Turbo-like colour map for t in [0, 1] (near = warm).
fn colour_map(t: f64) -> Rgb<u8> {
    let t = t.clamp(0.0, 1.0);
    let stops =
        [[122.0, 4.0, 3.0], [249.0, 117.0, 29.0], [164.0, 252.0, 60.0], [27.0, 229.0, 181.0], [48.0, 18.0, 59.0]];
    let x = t * (stops.len() - 1) as f64;
    let k = (x.floor() as usize).min(stops.len() - 2);
    let f = x - k as f64;
    let c = |j: usize| (stops[k][j] * (1.0 - f) + stops[k + 1][j] * f) as u8;
    Rgb([c(0), c(1), c(2)])
}

fn blend(img: &mut RgbImage, x: i64, y: i64, c: Rgb<u8>, a: f32) {
    if x < 0 || y < 0 || x >= img.width() as i64 || y >= img.height() as i64 {
        return;
    }
    let p = img.get_pixel_mut(x as u32, y as u32);
    for k in 0..3 {
        p.0[k] = (p.0[k] as f32 * (1.0 - a) + c.0[k] as f32 * a) as u8;
    }
}

fn thick_line(img: &mut RgbImage, a: (f32, f32), b: (f32, f32), c: Rgb<u8>, width: i32) {
    for dx in -(width / 2)..=(width - 1) / 2 {
        for dy in -(width / 2)..=(width - 1) / 2 {
            draw_line_segment_mut(img, (a.0 + dx as f32, a.1 + dy as f32), (b.0 + dx as f32, b.1 + dy as f32), c);
        }
    }
}

fn draw_box(img: &mut RgbImage, cam: &Intrinsics, pose: &Isometry3<f64>, b: &GripperBox, c: Rgb<u8>, width: i32) {
    let corner = b.corners(pose);
    for (i, j) in [(0, 1), (2, 3), (4, 5), (6, 7), (0, 2), (1, 3), (4, 6), (5, 7), (0, 4), (1, 5), (2, 6), (3, 7)] {
        if let (Some(a), Some(bb)) = (project(cam, &corner[i]), project(cam, &corner[j])) {
            thick_line(img, a, bb, c, width);
        }
    }
}

fn draw_gripper(img: &mut RgbImage, cam: &Intrinsics, g: &GraspReport, gripper: &Gripper, wall: f64, top: bool) {
    let pose = g.pose.isometry();
    let boxes = gripper_boxes(gripper, wall, 0.0, None, 0.0);
    for b in &boxes {
        let c = match (top, b.part) {
            (false, _) => ALTERNATIVE,
            (true, "palm") => PALM,
            (true, _) => FINGERS,
        };
        draw_box(img, cam, &pose, b, c, if top { 2 } else { 1 });
    }
    // The approach arrow: from the pre-grasp to the TCP.
    let tcp = Vector3::from(g.pose.position);
    let pre = Vector3::from(g.pregrasp.position);
    if let (Some(a), Some(b)) = (project(cam, &pre), project(cam, &tcp)) {
        let colour = if top { APPROACH } else { ALTERNATIVE };
        thick_line(img, a, b, colour, if top { 2 } else { 1 });
        let (dx, dy) = (b.0 - a.0, b.1 - a.1);
        let l = (dx * dx + dy * dy).sqrt().max(1e-3);
        let (ux, uy) = (dx / l, dy / l);
        for s in [-1.0f32, 1.0] {
            let tip = (b.0 - 12.0 * ux + s * 6.0 * uy, b.1 - 12.0 * uy - s * 6.0 * ux);
            thick_line(img, b, tip, colour, if top { 2 } else { 1 });
        }
    }
}

/// Options of the overlay.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OverlayOptions {
    /// Depth range for the colour map (m); `None`: the 2nd–98th percentile of the cloud.
    pub depth_range: Option<[f64; 2]>,
}

/// The cloud coloured by depth (dimmed, so drawings stand out) in its camera's image, and that camera.
fn depth_view(cloud: &PointCloud, opts: &OverlayOptions) -> (RgbImage, Intrinsics) {
    let cam = camera_for(cloud);
    let (w, h) = (cam.width as u32, cam.height as u32);
    let mut img = RgbImage::from_pixel(w, h, Rgb([24, 24, 28]));
    let mut zbuf = vec![f32::INFINITY; (w * h) as usize];
    let [z0, z1] = opts.depth_range.unwrap_or_else(|| {
        let z = cloud.positions.iter().filter(|p| is_finite(p)).map(|p| p[2] as f64);
        match crate::stats::quantiles(z, &[0.02, 0.98])[..] {
            [lo, hi] if lo.is_finite() => [lo, hi.max(lo + 1e-3)],
            _ => [0.0, 1.0],
        }
    });
    // Unorganized clouds splat 2×2 so the view has no holes at the fitted camera's resolution.
    let splat = if cloud.organized.is_some() { 0 } else { 1 };
    for p in cloud.positions.iter().filter(|p| is_finite(p)) {
        let v = Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64);
        let Some((u, vv)) = project(&cam, &v) else { continue };
        let c = colour_map((v.z - z0) / (z1 - z0));
        for dy in 0..=splat {
            for dx in 0..=splat {
                let (x, y) = (u.round() as i64 + dx, vv.round() as i64 + dy);
                if x < 0 || y < 0 || x >= w as i64 || y >= h as i64 {
                    continue;
                }
                let k = (y as u32 * w + x as u32) as usize;
                if p[2] < zbuf[k] {
                    zbuf[k] = p[2];
                    img.put_pixel(x as u32, y as u32, c);
                }
            }
        }
    }
    // Dim the cloud so the drawing stands out.
    for px in img.pixels_mut() {
        for c in px.0.iter_mut() {
            *c = (*c as f32 * 0.7) as u8;
        }
    }
    (img, cam)
}

fn draw_rim(img: &mut RgbImage, cam: &Intrinsics, rim: &crate::segment::Rim) {
    let ring: Vec<Option<(f32, f32)>> =
        (0..=180).map(|k| project(cam, &rim.mid_point(k as f64 * std::f64::consts::TAU / 180.0))).collect();
    for seg in ring.windows(2) {
        if let [Some(a), Some(b)] = seg {
            thick_line(img, *a, *b, RIM, 2);
        }
    }
}

/// Colour of the depth-edge points in a failure picture (off the depth colour map's hues).
pub const EDGES: Rgb<u8> = Rgb([235, 235, 235]);
/// Colour of the rejected rim hypotheses.
pub const REJECTED: Rgb<u8> = Rgb([0, 230, 255]);

/// The camera view of a failed plan: the cloud by depth, the depth-edge points and the best rim hypotheses the
/// search tried (numbered, best first) or the rim that was found, and a legend naming the stage and the test that
/// rejected them.
pub fn failure_overlay(
    cloud: &PointCloud,
    err: &crate::plan::PlanError,
    seen: &crate::segment::SearchView,
    opts: &OverlayOptions,
) -> RgbImage {
    use crate::plan::PlanError;
    let (mut img, cam) = depth_view(cloud, opts);
    for p in &seen.edges {
        if let Some((x, y)) = project(&cam, p) {
            blend(&mut img, x.round() as i64, y.round() as i64, EDGES, 0.9);
        }
    }
    let fnt = font();
    let rim = match err {
        PlanError::NoGrasp { rim, .. } => Some(rim),
        _ => None,
    };
    if let Some(r) = rim {
        draw_rim(&mut img, &cam, r);
    } else {
        for (k, c) in seen.circles.iter().enumerate() {
            let (u, v) = crate::geometry::tangent_basis(&c.normal);
            let ring: Vec<Option<(f32, f32)>> = (0..=120)
                .map(|t| {
                    let a = t as f64 * std::f64::consts::TAU / 120.0;
                    project(&cam, &(c.centre + (u * a.cos() + v * a.sin()) * c.radius))
                })
                .collect();
            for seg in ring.windows(2) {
                if let [Some(a), Some(b)] = seg {
                    thick_line(&mut img, *a, *b, REJECTED, if k == 0 { 2 } else { 1 });
                }
            }
            if let Some((x, y)) = ring.iter().flatten().next() {
                draw_text_mut(
                    &mut img,
                    REJECTED,
                    *x as i32 + 4,
                    *y as i32 - 18,
                    PxScale::from(16.0),
                    &fnt,
                    &format!("#{}", k + 1),
                );
            }
        }
    }
    let stage = if rim.is_some() { "grasp" } else { "segment" };
    let mut lines = vec![format!("no plan: stage {stage}")];
    match err.no_rim() {
        Some(crate::segment::NoRim::Unverified { failed, confidence, .. }) => {
            lines.push(format!("hypothesis #1 rejected by the {} test", failed.test.name()));
            lines.push(format!("confidence {confidence:.2}"));
        }
        Some(other) => lines.push(format!("rejected: {}", other.kind())),
        None => {}
    }
    lines.extend(wrap(&err.to_string(), 70));
    lines.push(format!("{} edge points, {} hypotheses drawn", seen.edges.len(), seen.circles.len()));
    // Keep the legend off what it explains.
    let centre = rim.map(|r| Vector3::from(r.center)).or_else(|| seen.circles.first().map(|c| c.centre));
    text_box(&mut img, &lines, &fnt, centre.and_then(|c| project(&cam, &c)));
    img
}

/// `text` broken into lines of at most about `width` characters at spaces.
fn wrap(text: &str, width: usize) -> Vec<String> {
    let mut out = vec![String::new()];
    for word in text.split_whitespace() {
        let last = out.last_mut().expect("one line");
        if !last.is_empty() && last.chars().count() + 1 + word.chars().count() > width {
            out.push(word.to_string());
        } else {
            if !last.is_empty() {
                last.push(' ');
            }
            last.push_str(word);
        }
    }
    out
}

/// The camera view of a plan: the cloud coloured by depth, the fitted rim, the top grasp's fingers and palm with its
/// approach arrow, the alternatives fainter with their ranks, and a legend.
pub fn overlay(cloud: &PointCloud, plan: &Plan, gripper: &Gripper, opts: &OverlayOptions) -> RgbImage {
    let (mut img, cam) = depth_view(cloud, opts);
    // The rim: the circle through the middle of the rim annulus.
    draw_rim(&mut img, &cam, &plan.rim);
    let wall = plan.rim.wall_thickness;
    let fnt = font();
    for g in plan.grasps.iter().skip(1).rev() {
        draw_gripper(&mut img, &cam, g, gripper, wall, false);
        if let Some((x, y)) = project(&cam, &Vector3::from(g.pose.position)) {
            draw_text_mut(
                &mut img,
                ALTERNATIVE,
                x as i32 + 6,
                y as i32 - 18,
                PxScale::from(16.0),
                &fnt,
                &format!("#{}", g.rank),
            );
        }
    }
    let mut top_at = None;
    if let Some(top) = plan.grasps.first() {
        draw_gripper(&mut img, &cam, top, gripper, wall, true);
        top_at = project(&cam, &Vector3::from(top.pose.position));
        if let Some((x, y)) = top_at {
            draw_filled_circle_mut(&mut img, (x as i32, y as i32), 3, APPROACH);
        }
    }
    legend(&mut img, plan, &fnt, top_at);
    img
}

/// The legend, in the image corner farthest from `avoid` (the top grasp's TCP in the image) so it does not hide it.
fn legend(img: &mut RgbImage, plan: &Plan, fnt: &FontRef<'_>, avoid: Option<(f32, f32)>) {
    let mut lines = vec![format!(
        "rim r {:.1} mm, {:.0}° seen, RMS {:.1} mm",
        plan.rim.radius * 1e3,
        plan.rim.arc_coverage_deg,
        plan.rim.fit_rms * 1e3
    )];
    if let Some(g) = plan.grasps.first() {
        let s = &g.stability;
        lines.push(format!("best: λmin {:.3e} s⁻² ({})", s.lambda_min, s.class));
        lines.push(format!(
            "ψ {:+.0}°, depth {:.0} mm, score {:.2}",
            g.psi.to_degrees(),
            g.insertion_depth * 1e3,
            g.score
        ));
        lines.push(match &g.reachability {
            Some(r) if r.reachable => format!("reachable, score {:.2}, pull {:.0}°", r.score, r.alignment_deg),
            Some(_) => "unreachable".to_string(),
            None => "reachability not checked".to_string(),
        });
        if plan.grasps.len() > 1 {
            lines.push(format!("{} alternatives (#2–#{})", plan.grasps.len() - 1, plan.grasps.len()));
        }
    }
    text_box(img, &lines, fnt, avoid);
}

/// `lines` on a dark box in the image corner farthest from `avoid` (the first corner without); the second line
/// in the fingers' colour.
fn text_box(img: &mut RgbImage, lines: &[String], fnt: &FontRef<'_>, avoid: Option<(f32, f32)>) {
    let scale = PxScale::from(17.0);
    let line_h: i32 = 21;
    let width = lines.iter().map(|l| text_size(scale, fnt, l).0).max().unwrap_or(0) as i64 + 16;
    let height = lines.len() as i64 * line_h as i64 + 10;
    let (iw, ih) = (img.width() as i64, img.height() as i64);
    let corners = [(6, 6), (iw - width - 6, 6), (6, ih - height - 6), (iw - width - 6, ih - height - 6)];
    let (ox, oy) = avoid
        .map(|(ax, ay)| {
            let d = |&(x, y): &(i64, i64)| {
                let (cx, cy) = (x as f32 + width as f32 / 2.0, y as f32 + height as f32 / 2.0);
                (cx - ax).powi(2) + (cy - ay).powi(2)
            };
            *corners.iter().max_by(|a, b| d(a).total_cmp(&d(b))).expect("four corners")
        })
        .unwrap_or(corners[0]);
    for y in 0..height {
        for x in 0..width {
            blend(img, ox + x, oy + y, Rgb([0, 0, 0]), 0.65);
        }
    }
    for (k, l) in lines.iter().enumerate() {
        let colour = if k == 1 { FINGERS } else { Rgb([235, 235, 235]) };
        draw_text_mut(img, colour, ox as i32 + 8, oy as i32 + 5 + k as i32 * line_h, scale, fnt, l);
    }
}

/// The cloud with the gripper at the top grasp (and its pre-grasp, fainter) and the fitted rim as coloured points,
/// for a PLY that CloudCompare and MeshLab open: cloud grey by depth, fingers magenta, palm cyan, rim yellow,
/// pre-grasp gripper dim magenta. Box surfaces are sampled every `spacing` metres.
pub fn scene_cloud(cloud: &PointCloud, plan: &Plan, gripper: &Gripper, spacing: f64) -> PointCloud {
    let mut pos = Vec::new();
    let mut col = Vec::new();
    for p in cloud.positions.iter().filter(|p| is_finite(p)) {
        pos.push(*p);
        col.push([170, 170, 170]);
    }
    let mut add = |p: Vector3<f64>, c: [u8; 3]| {
        pos.push([p.x as f32, p.y as f32, p.z as f32]);
        col.push(c);
    };
    let rim = &plan.rim;
    let r = rim.radius + 0.5 * rim.wall_thickness;
    let k = ((std::f64::consts::TAU * r / spacing).ceil() as usize).max(36);
    for i in 0..k {
        add(rim.mid_point(i as f64 * std::f64::consts::TAU / k as f64), [255, 235, 0]);
    }
    if let Some(g) = plan.grasps.first() {
        let pose = g.pose.isometry();
        let pre = Isometry3::from_parts(Translation3::from(Vector3::from(g.pregrasp.position)), pose.rotation);
        let closed = gripper_boxes(gripper, rim.wall_thickness, 0.0, None, 0.0);
        let open = gripper_boxes(gripper, rim.wall_thickness, 0.0, Some(g.opening_width), 0.0);
        for (pose, boxes, dim) in [(pose, closed, false), (pre, open, true)] {
            for b in &boxes {
                let c = match (b.part, dim) {
                    ("palm", false) => [0, 230, 255],
                    (_, false) => [255, 40, 200],
                    ("palm", true) => [0, 110, 125],
                    (_, true) => [125, 20, 100],
                };
                for p in box_surface(b, spacing) {
                    add((pose * Point3::from(p)).coords, c);
                }
            }
        }
    }
    PointCloud { positions: pos, colors: Some(col), ..Default::default() }
}

/// Points on the six faces of a box (box frame), about `spacing` apart.
fn box_surface(b: &GripperBox, spacing: f64) -> Vec<Vector3<f64>> {
    let mut out = Vec::new();
    let n = b.half.map(|h| ((2.0 * h / spacing).ceil() as usize).max(1));
    for axis in 0..3 {
        let (i, j) = ((axis + 1) % 3, (axis + 2) % 3);
        for side in [-1.0, 1.0] {
            for a in 0..=n[i] {
                for c in 0..=n[j] {
                    let mut p = b.centre;
                    p[axis] += side * b.half[axis];
                    p[i] += -b.half[i] + 2.0 * b.half[i] * a as f64 / n[i] as f64;
                    p[j] += -b.half[j] + 2.0 * b.half[j] * c as f64 / n[j] as f64;
                    out.push(p);
                }
            }
        }
    }
    out
}

/// A tick label: three significant figures, without trailing zeros.
fn tick(v: f64) -> String {
    if v == 0.0 {
        return "0".into();
    }
    let a = v.abs();
    if !(1e-3..1e5).contains(&a) {
        return format!("{v:.1e}");
    }
    let decimals = (2 - a.log10().floor() as i32).max(0) as usize;
    let t = format!("{v:.decimals$}");
    if t.contains('.') { t.trim_end_matches('0').trim_end_matches('.').to_string() } else { t }
}

/// The λ axis: from 0 (the stability limit) to 10 % above the largest; a flat series gets ±10 % around it.
fn y_range(y0: f64, y1: f64) -> std::ops::Range<f64> {
    if y1 - y0 <= 1e-9 * y1.abs() { 0.9 * y0..1.1 * y1 } else { 0.0..1.1 * y1 }
}

/// λ_min against each swept parameter, one panel per parameter (a linear λ axis from 0, as in the paper's
/// figures), the nominal value ringed, unscorable or non-positive points left out. Writes a PNG.
pub fn sweep_plot(rows: &[SweepRow], path: &std::path::Path) -> Result<(), crate::error::InputError> {
    sweep_plot_or_reason(rows, path).map_err(|m| crate::error::InputError::invalid(path, m))
}

fn sweep_plot_or_reason(rows: &[SweepRow], path: &std::path::Path) -> Result<(), String> {
    use plotters::prelude::*;
    let mut params: Vec<crate::sweep::Parameter> = Vec::new();
    for r in rows {
        if !params.contains(&r.parameter) {
            params.push(r.parameter);
        }
    }
    if params.is_empty() {
        return Err("nothing to plot".into());
    }
    let cols = params.len().min(3);
    let nrows = params.len().div_ceil(cols);
    plot_png(path, (420 * cols as u32, 340 * nrows as u32), |root| {
        let panels = root.split_evenly((nrows, cols));
        for (panel, p) in panels.iter().zip(&params) {
            let pts: Vec<(f64, f64, bool)> = rows
                .iter()
                .filter(|r| r.parameter == *p)
                .filter_map(|r| r.lambda_min.filter(|l| *l > 0.0).map(|l| (r.value, l, r.nominal)))
                .collect();
            let unit = rows.iter().find(|r| r.parameter == *p).map_or("", |r| r.unit);
            let title = p.name().to_string();
            if pts.is_empty() {
                panel.titled(&format!("{title}: nothing scorable"), ("sans-serif", 18)).map_err(|e| e.to_string())?;
                continue;
            }
            let (x0, x1) = pts.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |a, q| (a.0.min(q.0), a.1.max(q.0)));
            let (y0, y1) = pts.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |a, q| (a.0.min(q.1), a.1.max(q.1)));
            let pad = (x1 - x0).abs().max(1e-12) * 0.05;
            let xr = (x0 - pad)..(x1 + pad);
            let mut chart = ChartBuilder::on(panel)
                .caption(format!("λ_min vs {title}"), ("sans-serif", 18))
                .margin(8)
                .x_label_area_size(34)
                .y_label_area_size(64)
                .build_cartesian_2d(xr, y_range(y0, y1))
                .map_err(|e| e.to_string())?;
            chart
                .configure_mesh()
                .x_desc(unit.to_string())
                .y_desc("λ_min (1/s²)")
                .x_label_formatter(&|v| tick(*v))
                .y_label_formatter(&|v| tick(*v))
                .label_style(("sans-serif", 13))
                .draw()
                .map_err(|e| e.to_string())?;
            chart
                .draw_series(LineSeries::new(pts.iter().map(|q| (q.0, q.1)), BLUE.stroke_width(2)))
                .map_err(|e| e.to_string())?;
            chart
                .draw_series(pts.iter().map(|q| Circle::new((q.0, q.1), 3, BLUE.filled())))
                .map_err(|e| e.to_string())?;
            chart
                .draw_series(pts.iter().filter(|q| q.2).map(|q| Circle::new((q.0, q.1), 7, RED.stroke_width(2))))
                .map_err(|e| e.to_string())?
                .label("nominal")
                .legend(|(x, y)| Circle::new((x, y), 5, RED.stroke_width(2)));
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .draw()
                .map_err(|e| e.to_string())?;
        }
        Ok(())
    })
}

/// The simulated pulls' slip signals against time, one colour per profile: the planar slip d of each finger
/// (outer solid, inner thin) in mm, and its pivot dθ in degrees, with the slip threshold dashed. Writes a PNG.
pub fn pull_plot(runs: &[crate::sim::ProfileRun], path: &std::path::Path) -> Result<(), crate::error::InputError> {
    pull_plot_or_reason(runs, path).map_err(|m| crate::error::InputError::invalid(path, m))
}

fn pull_plot_or_reason(runs: &[crate::sim::ProfileRun], path: &std::path::Path) -> Result<(), String> {
    use plotters::prelude::*;
    let first = runs.first().ok_or("nothing to plot")?;
    let t1 = runs.iter().flat_map(|r| r.run.samples.last()).map(|s| s.t_s).fold(0.0f64, f64::max).max(1e-3);
    let colours = [RGBColor(31, 119, 180), RGBColor(255, 127, 14), RGBColor(214, 39, 40), RGBColor(44, 160, 44)];
    plot_png(path, (900, 640), |root| {
        let panels = root.split_evenly((2, 1));
        let threshold = [first.run.options.slip_m * 1e3, first.run.options.pivot_rad.to_degrees()];
        for (k, panel) in panels.iter().enumerate() {
            let value =
                |s: &crate::sim::Sample, f: usize| if k == 0 { s.d_m[f] * 1e3 } else { s.dtheta_rad[f].to_degrees() };
            let top = runs
                .iter()
                .flat_map(|r| r.run.samples.iter().flat_map(move |s| [value(s, 0), value(s, 1)]))
                .fold(threshold[k], f64::max)
                * 1.15;
            let (caption, unit) = if k == 0 {
                ("planar slip d of each finger", "d (mm)")
            } else {
                ("pivot dθ about the wall normal", "dθ (°)")
            };
            let mut chart = ChartBuilder::on(panel)
                .caption(caption, ("sans-serif", 18))
                .margin(10)
                .x_label_area_size(34)
                .y_label_area_size(64)
                .build_cartesian_2d(0.0..t1, 0.0..top)
                .map_err(|e| e.to_string())?;
            chart
                .configure_mesh()
                .x_desc("time from the start of the pull (s)")
                .y_desc(unit)
                .x_label_formatter(&|v| tick(*v))
                .y_label_formatter(&|v| tick(*v))
                .label_style(("sans-serif", 13))
                .draw()
                .map_err(|e| e.to_string())?;
            for (r, c) in runs.iter().zip(colours.iter().cycle()) {
                let name = format!("{}: {}", r.profile, if r.run.held { "holds" } else { "slips" });
                let pts = |f: usize| r.run.samples.iter().map(move |s| (s.t_s, value(s, f))).collect::<Vec<_>>();
                chart
                    .draw_series(LineSeries::new(pts(0), c.stroke_width(2)))
                    .map_err(|e| e.to_string())?
                    .label(name)
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(2)));
                chart.draw_series(LineSeries::new(pts(1), c.stroke_width(1))).map_err(|e| e.to_string())?;
            }
            chart
                .draw_series(DashedLineSeries::new(
                    [(0.0, threshold[k]), (t1, threshold[k])],
                    6,
                    4,
                    BLACK.stroke_width(1),
                ))
                .map_err(|e| e.to_string())?
                .label("slip threshold")
                .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], BLACK));
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::UpperLeft)
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .label_font(("sans-serif", 13))
                .draw()
                .map_err(|e| e.to_string())?;
        }
        Ok(())
    })
}

/// A `w`×`h` plot drawn by `draw` on a white canvas (the bundled font registered as "sans-serif"), saved as a PNG.
fn plot_png(
    path: &std::path::Path,
    (w, h): (u32, u32),
    draw: impl FnOnce(
        &plotters::drawing::DrawingArea<plotters::backend::BitMapBackend, plotters::coord::Shift>,
    ) -> Result<(), String>,
) -> Result<(), String> {
    use plotters::prelude::*;
    plotters::style::register_font("sans-serif", FontStyle::Normal, FONT).map_err(|_| "font".to_string())?;
    let mut buf = vec![0u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        draw(&root)?;
        root.present().map_err(|e| e.to_string())?;
    }
    let img = RgbImage::from_raw(w, h, buf).ok_or("plot buffer")?;
    img.save(path).map_err(|e| format!("{}: {e}", path.display()))
}
