//! Keeping a stream's answer steady: which of a frame's grasps to act on, given the frames before (live mode).

use crate::plan::GraspReport;

/// Keeps the answer steady from frame to frame: the grasp chosen before stays chosen while it is still offered
/// (a grasp of this frame with its TCP within [`GraspTracker::match_distance`]) and scores within
/// [`GraspTracker::margin`] of the frame's best; a better one replaces it only after it has led for
/// [`GraspTracker::persist`] consecutive frames. Without a match (the held grasp is gone) the frame's best is taken.
#[derive(Debug, Clone)]
pub struct GraspTracker {
    /// TCP distance that makes two frames' grasps the same (m).
    pub match_distance: f64,
    /// Score lead a challenger needs (absolute, scores are in [0, 1]).
    pub margin: f64,
    /// Frames a challenger must lead before it replaces the held grasp.
    pub persist: usize,
    held: Option<[f64; 3]>,
    challenger: Option<([f64; 3], usize)>,
}

impl Default for GraspTracker {
    fn default() -> Self {
        Self { match_distance: 0.015, margin: 0.05, persist: 3, held: None, challenger: None }
    }
}

fn dist(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

impl GraspTracker {
    /// The index into `grasps` of the grasp to act on this frame, and whether it changed.
    pub fn update(&mut self, grasps: &[GraspReport]) -> Option<(usize, bool)> {
        let best = grasps.first()?;
        let find = |p: &[f64; 3], d: f64| grasps.iter().position(|g| dist(&g.pose.position, p) < d);
        let Some(held) = self.held else {
            self.held = Some(best.pose.position);
            return Some((0, true));
        };
        let Some(k) = find(&held, self.match_distance) else {
            self.held = Some(best.pose.position);
            self.challenger = None;
            return Some((0, true));
        };
        // Follow the held grasp as it moves slightly from frame to frame.
        self.held = Some(grasps[k].pose.position);
        if k == 0 || best.score <= grasps[k].score + self.margin {
            self.challenger = None;
            return Some((k, false));
        }
        let count = match self.challenger {
            Some((p, c)) if dist(&p, &best.pose.position) < self.match_distance => c + 1,
            _ => 1,
        };
        if count >= self.persist {
            self.held = Some(best.pose.position);
            self.challenger = None;
            Some((0, true))
        } else {
            self.challenger = Some((best.pose.position, count));
            Some((k, false))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plan::{PoseReport, PregraspReport, StabilityReport};
    use crate::score::StabilityClass;

    fn g(x: f64, score: f64) -> GraspReport {
        let pose = PoseReport::new(&nalgebra::Isometry3::translation(x, 0.0, 0.5), "camera");
        GraspReport {
            rank: 0,
            cluster: 0,
            pregrasp: PregraspReport { position: pose.position, orientation_xyzw: pose.orientation_xyzw },
            pose,
            pose_base: None,
            psi: 0.0,
            insertion_depth: 0.02,
            opening_width: 0.03,
            azimuth: 0.0,
            observed: true,
            contacts: vec![],
            stability: StabilityReport {
                lambda_min: 1.0,
                eigenvalues: vec![],
                class: StabilityClass::Stable,
                softest_mode_hz: None,
                model: "",
                hoop_radius_m: 0.2,
                hoop_radius_source: crate::plan::HoopSource::Wall,
            },
            reachability: None,
            score,
            score_terms: Default::default(),
            equivalent_to_rank: None,
            pull: None,
        }
    }

    #[test]
    fn holds_a_grasp_until_a_better_one_persists() {
        let mut t = GraspTracker::default();
        assert_eq!(t.update(&[g(0.0, 0.9), g(0.1, 0.8)]), Some((0, true)));
        // The other grasp leads by a small margin: hold; it moves 5 mm: still the same grasp.
        assert_eq!(t.update(&[g(0.1, 0.92), g(0.005, 0.9)]), Some((1, false)));
        // A clear lead must persist for 3 frames.
        assert_eq!(t.update(&[g(0.1, 1.0), g(0.005, 0.8)]), Some((1, false)));
        assert_eq!(t.update(&[g(0.1, 1.0), g(0.005, 0.8)]), Some((1, false)));
        assert_eq!(t.update(&[g(0.1, 1.0), g(0.005, 0.8)]), Some((0, true)));
        // The held grasp disappears: take the frame's best.
        assert_eq!(t.update(&[g(0.3, 0.5)]), Some((0, true)));
        assert_eq!(t.update(&[]), None);
    }
}

/// Plans a stream frame by frame, each seeded from the last frame's rim and grasps ([`crate::plan::plan_from`]):
/// a rim that verifies in its region again is tracked, and on it the last frame's grasps are checked again
/// (`grasp_search: held`); a rim that does not sends the frame to a search of the whole image. Every
/// [`RimTracker::full_every`]-th frame searches every candidate on the tracked rim (a better grasp that has come
/// into view is found then), and so does a frame where fewer than half of the held grasps pass. After a frame
/// without a rim the next is searched in full.
#[derive(Debug, Clone)]
pub struct RimTracker {
    hint: Option<crate::plan::RimHint>,
    /// Search every frame in full (no tracking).
    pub disabled: bool,
    /// Frames from one search of every candidate to the next (1: every frame; the rim is still tracked).
    pub full_every: usize,
    since_full: usize,
}

impl Default for RimTracker {
    fn default() -> Self {
        Self { hint: None, disabled: false, full_every: 10, since_full: 0 }
    }
}

impl RimTracker {
    /// Plans `cloud` with `cfg`, from the last frame's rim and grasps, and keeps this frame's for the next.
    pub fn plan(
        &mut self,
        cloud: &crate::cloud::PointCloud,
        cfg: &crate::plan::PlanConfig,
    ) -> Result<crate::plan::Plan, crate::plan::PlanError> {
        use crate::plan::{GraspSearchKind, PlanError, RimHint};
        let mut hint = if self.disabled { None } else { self.hint.clone() };
        if self.since_full + 1 >= self.full_every.max(1)
            && let Some(h) = &mut hint
        {
            h.held = None;
        }
        let result = crate::plan::plan_from(cloud, cfg, hint.as_ref());
        self.since_full = match &result {
            Ok(p) if p.grasp_search == GraspSearchKind::Held => self.since_full + 1,
            _ => 0,
        };
        self.hint = match &result {
            Ok(p) => Some(RimHint::of(p)),
            // A rim without a grasp is still the rim (of the given target: a chosen one is not reported here).
            Err(PlanError::NoGrasp { rim, .. }) if cfg.target_choice == crate::plan::TargetChoice::Given => {
                Some(RimHint::of_rim(&cfg.target.name, rim))
            }
            Err(_) => None,
        };
        result
    }
}
