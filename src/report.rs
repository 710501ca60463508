//! The planner's output: the JSON report of docs/report.md (and its failure form) and the human summary.

use serde::Serialize;

use crate::plan::{Plan, PlanError};

/// The JSON report: the input's name, the models used, and the plan.
#[derive(Debug, Clone, Serialize)]
pub struct Report<'a> {
    /// The input file.
    pub input: String,
    /// The recording's frame, when the input is a recording.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub frame: Option<&'a crate::cloud::recording::FrameInfo>,
    /// Target model name.
    pub target: String,
    /// Gripper model name.
    pub gripper: String,
    /// The plan (points, rim, grasps, counts, timing, warnings).
    #[serde(flatten)]
    pub plan: &'a Plan,
}

/// The failure report: which stage stopped, why, and what was found before.
pub fn failure_json(input: &str, target: &str, gripper: &str, err: &PlanError) -> serde_json::Value {
    let (stage, declined_by, rim, counts) = match err {
        PlanError::NoGrasp { rim, counts, reason } => ("grasp", Some(reason.stage()), Some(rim), Some(counts)),
        _ => ("segment", None, None, None),
    };
    // A hypothesis that failed verification: its test, confidence and evidence.
    let (test, confidence, evidence) = match err.no_rim() {
        Some(crate::segment::NoRim::Unverified { failed, confidence, evidence, .. }) => {
            (Some(failed.test), Some(*confidence), Some(evidence))
        }
        _ => (None, None, None),
    };
    let (likely, tried) = match err {
        PlanError::OtherTarget { likely, .. } => (Some(likely), None),
        PlanError::NoKnownRim { tried, .. } => (None, Some(tried)),
        _ => (None, None),
    };
    serde_json::json!({
        "input": input,
        "target": target,
        "gripper": gripper,
        "rim": rim,
        "grasps": [],
        "counts": counts,
        "error": { "stage": stage, "declined_by": declined_by, "reason": err.to_string(), "test": test, "confidence": confidence,
                   "evidence": evidence, "likely_target": likely, "targets_tried": tried },
    })
}

/// "stiffness 1.00 × pull 0.53 × reach 0.85", the terms checked.
pub fn score_terms_text(t: &crate::plan::ScoreTerms) -> String {
    let mut parts = vec![format!("stiffness {:.2}", t.stiffness)];
    parts.extend(t.pull.map(|p| format!("pull {p:.2}")));
    parts.extend(t.reach.map(|r| format!("reach {r:.2}")));
    parts.join(" × ")
}

fn v3(v: &[f64; 3], scale: f64) -> String {
    format!("[{:.1}, {:.1}, {:.1}]", v[0] * scale, v[1] * scale, v[2] * scale)
}

/// One line for a batch: the top grasp's λ_min, class and ψ, the arc seen, the time.
pub fn one_line(plan: &Plan, input: &str) -> Option<String> {
    let g = plan.grasps.first()?;
    Some(format!(
        "{input}: grasp, λ_min {:.3e} s⁻² ({}), ψ {:+.0}°, rim {:.0}° seen, {:.0} ms\n",
        g.stability.lambda_min,
        g.stability.class,
        g.psi.to_degrees(),
        plan.rim.arc_coverage_deg,
        plan.timing_ms.total
    ))
}

/// A human summary: rim, top grasp, alternatives, counts, times.
pub fn summary(plan: &Plan, input: &str) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let r = &plan.rim;
    let _ = writeln!(s, "{input}: {} points ({} valid)", plan.points, plan.points_used);
    let _ = writeln!(
        s,
        "rim: centre {} mm, axis [{:.3}, {:.3}, {:.3}], inner radius {:.1} mm, wall {:.1} mm, {} inliers over {:.0}°, \
         fit RMS {:.2} mm, {:?}{}",
        v3(&r.center, 1e3),
        r.axis[0],
        r.axis[1],
        r.axis[2],
        r.radius * 1e3,
        r.wall_thickness * 1e3,
        r.inliers,
        r.arc_coverage_deg,
        r.fit_rms * 1e3,
        r.quality,
        r.exit_half_angle_deg.map(|a| format!(", exit half-angle {a:.1}° (measured)")).unwrap_or_default()
    );
    for g in &plan.grasps {
        let p = &g.pose;
        let head = if g.rank == 1 { "best grasp" } else { "alternative" };
        let _ = writeln!(
            s,
            "{head} #{} (cluster {}): score {:.3} ({}){}, TCP {} mm (camera), q_xyzw [{:.4}, {:.4}, {:.4}, {:.4}], \
             ψ {:+.0}°, depth {:.1} mm, azimuth {:.0}°{}",
            g.rank,
            g.cluster,
            g.score,
            score_terms_text(&g.score_terms),
            g.equivalent_to_rank.map(|r| format!(", equivalent to #{r}")).unwrap_or_default(),
            v3(&p.position, 1e3),
            p.orientation_xyzw[0],
            p.orientation_xyzw[1],
            p.orientation_xyzw[2],
            p.orientation_xyzw[3],
            g.psi.to_degrees(),
            g.insertion_depth * 1e3,
            g.azimuth.to_degrees(),
            if g.observed { "" } else { " (inferred arc)" }
        );
        let st = &g.stability;
        let _ = write!(
            s,
            "    stability: λ_min {:.4} s⁻² ({}{}), {}",
            st.lambda_min,
            st.class,
            st.softest_mode_hz.map(|f| format!(", softest mode {f:.3} Hz")).unwrap_or_default(),
            st.model
        );
        match &g.reachability {
            Some(re) => {
                let _ = writeln!(
                    s,
                    "; reach: manipulability {:.4}, joint margin {:.2} rad, pull alignment {:.0}°, score {:.2}",
                    re.manipulability, re.joint_margin, re.alignment_deg, re.score
                );
            }
            None => s.push('\n'),
        }
        if let Some(p) = &g.pull {
            let along = match p.direction_source {
                "to_base" => "toward the robot base",
                "setup" => "along the setup's pull",
                _ => "straight out of the exit",
            };
            let _ = writeln!(
                s,
                "    pull: holds up to {:.2} m/s² {along} (μ {}, {} contacts), margin {:.2} over the {:.1} m/s² profile{}",
                p.resistance.a_max_m_s2,
                p.mu,
                p.contact_model.replace('_', " "),
                p.margin,
                p.profile_m_s2,
                if p.margin < 1.0 { ": would slip" } else { "" }
            );
        }
        if g.rank == 1 {
            if let Some(b) = &g.pose_base {
                let _ = writeln!(s, "    TCP {} mm (base)", v3(&b.position, 1e3));
            }
            for c in &g.contacts {
                let _ = writeln!(
                    s,
                    "    {:?} contact {} mm, model curvature [{:.2}, {:.2}] 1/m{}",
                    c.side,
                    v3(&c.position, 1e3),
                    c.curvatures[0],
                    c.curvatures[1],
                    match (c.observed, c.measured_curvatures) {
                        (true, Some(m)) => format!(", seen: measured [{:.2}, {:.2}] 1/m", m[0], m[1]),
                        (true, None) => ", seen (too few points for a curvature)".to_string(),
                        (false, _) => ", not seen".to_string(),
                    }
                );
            }
        }
    }
    let c = &plan.counts;
    let unreach: usize = c.unreachable.values().sum();
    let coll: usize = c.collision.values().sum();
    let _ = writeln!(
        s,
        "candidates {}: {} unstable, {} marginal, {} not scorable, {} unreachable, {} clustered into {}; collision checked {} ({} hit); {} reported",
        c.candidates,
        c.unstable,
        c.marginal,
        c.unscorable,
        unreach,
        c.clustered,
        c.clusters,
        c.collision_checked,
        coll,
        c.grasps
    );
    let reasons = c.unreachable.iter().map(|(k, v)| (k.to_string(), v));
    for (k, v) in reasons.chain(c.collision.iter().map(|(k, v)| (k.to_string(), v))) {
        let _ = writeln!(s, "    {v:>5}  {k}");
    }
    let t = &plan.timing_ms;
    let _ = writeln!(
        s,
        "time (ms): read {:.1}, segment {:.1}, candidates {:.1}, score {:.1}, select {:.1}, geometry {:.1}, total {:.1}",
        t.read, t.segment, t.candidates, t.score, t.select, t.geometry, t.total
    );
    for w in &plan.warnings {
        let _ = writeln!(s, "note: {w}");
    }
    s
}

/// The stability report as `score` prints it: the λ, λ_min and its class, equilibrium, the non-conservative part,
/// rigid modes, and each contact's compliance and model.
pub fn stability_text(s: &crate::score::Stability) -> String {
    use std::fmt::Write;
    let mut out = String::new();
    let eig: Vec<String> =
        s.eigenvalues.iter().map(|x| if x.is_finite() { format!("{x:.4e}") } else { "rigid".into() }).collect();
    let _ = writeln!(out, "eigenvalues of M^-1 K_o (1/s^2): {}", eig.join("  "));
    let hz = s.softest_mode_hz.map(|f| format!(", softest mode {f:.3} Hz")).unwrap_or_default();
    let _ =
        writeln!(out, "lambda_min = {:.6e} 1/s^2 -> {}{} (mostly {})", s.lambda_min, s.class, hz, s.softest_mode_axis);
    if s.balanced {
        let _ = writeln!(out, "equilibrium: balanced (asymmetry {:.1e})", s.asymmetry);
    } else {
        let w = s.net_wrench;
        let _ = writeln!(
            out,
            "equilibrium: NOT balanced: net force [{:.3}, {:.3}, {:.3}] N, moment [{:.3}, {:.3}, {:.3}] N*m, asymmetry {:.3e}; eigenvalues are of K_o's symmetric part",
            w[0], w[1], w[2], w[3], w[4], w[5], s.asymmetry
        );
    }
    if s.nonconservative > 0.0 {
        let _ = writeln!(
            out,
            "non-conservative part (follower tangential/torsional preloads, ism.md §4): {:.3e} of K_o, beside the \
             imbalance's {:.3e}; eigenvalues are of K_o's symmetric part",
            s.nonconservative, s.imbalance_asymmetry
        );
    }
    if s.rigid_modes > 0 {
        let _ = writeln!(
            out,
            "planar pads: {} rolling mode(s) rigid (line-contact limit) and removed from the eigenproblem",
            s.rigid_modes
        );
    }
    for (i, c) in s.contacts.iter().enumerate() {
        let a = c.contact_radius.map(|a| format!(", a {:.3} mm", a * 1e3)).unwrap_or_default();
        let _ = writeln!(
            out,
            "contact {i}: k_n {:.3e} N/m, k_t {:.3e} N/m, k_theta {:.3e} N*m/rad{a} ({:?}, {})",
            c.k_n,
            c.k_t,
            c.k_theta,
            c.stiffness_source,
            match c.contact_model {
                crate::score::ContactModel::Hertzian { .. } => "Hertzian point".to_string(),
                crate::score::ContactModel::PlanarLimit { concave: true, .. } =>
                    "planar line-contact limit; on a concave wall the real pad bears on its edges".to_string(),
                crate::score::ContactModel::PlanarLimit { .. } => "planar line-contact limit".to_string(),
            }
        );
    }
    out
}

/// A principal curvature's spread as text (`features --stats`): quantiles and a histogram (1/m) of its finite
/// values; `None` when it has none.
pub fn curvature_stats(name: &str, values: &[f32]) -> Option<String> {
    let f: Vec<f32> = values.iter().copied().filter(|x| x.is_finite()).collect();
    if f.is_empty() {
        return None;
    }
    let q = crate::stats::quantiles(f.iter().map(|&x| x as f64), &[0.0, 0.05, 0.5, 0.95, 1.0]);
    let mut text = format!(
        "{name} (1/m): min {:.1}  p5 {:.1}  median {:.1}  p95 {:.1}  max {:.1}\n  histogram",
        q[0], q[1], q[2], q[3], q[4]
    );
    let edges = [-f32::INFINITY, -100.0, -50.0, -20.0, -5.0, 5.0, 20.0, 50.0, 100.0, f32::INFINITY];
    for w in edges.windows(2) {
        let c = f.iter().filter(|x| **x >= w[0] && **x < w[1]).count();
        text += &format!("  [{}, {}): {c}", w[0], w[1]);
    }
    Some(text)
}
