//! Clustering and selection: the surviving candidates are grouped by k-means (linfa) on where they grasp the rim
//! and how they approach it, so that the alternatives offered are distinct; each cluster offers its best.

use linfa::DatasetBase;
use linfa::traits::{Fit, Predict};
use linfa_clustering::{KMeans, KMeansInit};
use nalgebra::Vector3;
use ndarray::Array2;

/// What clustering sees of a candidate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Feature {
    /// Azimuth on the rim (rad).
    pub azimuth: f64,
    /// Unit approach direction (any frame, the same for all).
    pub approach: Vector3<f64>,
}

/// Weight of the approach direction against the rim position (unit circle) in the clustering metric.
pub const APPROACH_WEIGHT: f64 = 0.5;

/// Number of clusters for a rim seen over `arc_deg` degrees: one per 45° of arc, 1 to 8, at most `n`.
pub fn cluster_count(arc_deg: f64, n: usize) -> usize {
    ((arc_deg / 45.0).round() as usize).clamp(1, 8).min(n)
}

/// Cluster labels (0..k) for the features; deterministic: one k-means run (linfa) from [`arc_seeds`].
pub fn cluster(features: &[Feature], k: usize) -> Vec<usize> {
    if features.is_empty() || k <= 1 {
        return vec![0; features.len()];
    }
    // Candidates that differ only in insertion depth share a feature: k-means runs on the distinct ones (a third
    // of the work for three depths), each label then given to every copy.
    let mut index = std::collections::HashMap::new();
    let mut rows: Vec<f64> = Vec::new();
    let of: Vec<usize> = features
        .iter()
        .map(|f| {
            let a = f.approach * APPROACH_WEIGHT;
            let row = [f.azimuth.cos(), f.azimuth.sin(), a.x, a.y, a.z];
            *index.entry(row.map(f64::to_bits)).or_insert_with(|| {
                rows.extend_from_slice(&row);
                rows.len() / 5 - 1
            })
        })
        .collect();
    let distinct = rows.len() / 5;
    if distinct <= k {
        // Fewer distinct places than clusters: each is its own.
        return relabel(&of, distinct);
    }
    let x = Array2::from_shape_vec((distinct, 5), rows).expect("5 columns per feature");
    let seeds = x.select(ndarray::Axis(0), &arc_seeds(&x, k));
    let data = DatasetBase::from(x.clone());
    let params = KMeans::params(k).init_method(KMeansInit::Precomputed(seeds)).n_runs(1);
    match params.max_n_iterations(100).tolerance(1e-6).fit(&data) {
        Ok(model) => {
            let by_row = model.predict(&x);
            let labels: Vec<usize> = of.iter().map(|&r| by_row[r]).collect();
            relabel(&labels, k)
        }
        // k-means fails only on degenerate input (fewer distinct points than k): one cluster then.
        Err(_) => vec![0; features.len()],
    }
}

/// Rows (of `x`: cos, sin of the azimuth first) to start k-means from: the k quantiles of the seen arc, walked in
/// azimuth from just after its largest gap, so that each cluster starts on its own stretch of rim: one
/// deterministic run where k-means++'s random draws were run four times and the best kept.
fn arc_seeds(x: &Array2<f64>, k: usize) -> Vec<usize> {
    let az: Vec<f64> = x.rows().into_iter().map(|r| r[1].atan2(r[0])).collect();
    let mut order: Vec<usize> = (0..az.len()).collect();
    order.sort_by(|&a, &b| az[a].total_cmp(&az[b]).then(a.cmp(&b)));
    let n = order.len();
    let gap = |i: usize| {
        let (a, b) = (az[order[i]], az[order[(i + 1) % n]]);
        if i + 1 == n { b + std::f64::consts::TAU - a } else { b - a }
    };
    let widest = (0..n).max_by(|&i, &j| gap(i).total_cmp(&gap(j)).then(j.cmp(&i))).unwrap_or(0);
    (0..k).map(|c| order[(widest + 1 + (2 * c + 1) * n / (2 * k)) % n]).collect()
}

/// Labels renumbered by first appearance, so that they do not depend on k-means' internal order.
fn relabel(labels: &[usize], k: usize) -> Vec<usize> {
    let mut map = vec![usize::MAX; k];
    let mut next = 0;
    labels
        .iter()
        .map(|&l| {
            if map[l] == usize::MAX {
                map[l] = next;
                next += 1;
            }
            map[l]
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn two_separate_arcs_become_two_clusters() {
        let mut f = Vec::new();
        for i in 0..10 {
            f.push(Feature { azimuth: 0.05 * i as f64, approach: Vector3::z() });
            f.push(Feature { azimuth: 3.0 + 0.05 * i as f64, approach: Vector3::z() });
        }
        let l = cluster(&f, 2);
        assert!(l.iter().step_by(2).all(|&x| x == l[0]));
        assert!(l.iter().skip(1).step_by(2).all(|&x| x == l[1]));
        assert_ne!(l[0], l[1]);
        assert_eq!(l, cluster(&f, 2), "deterministic");
        assert_eq!(cluster_count(360.0, 100), 8);
        assert_eq!(cluster_count(70.0, 100), 2);
        assert_eq!(cluster_count(360.0, 3), 3);
    }

    #[test]
    fn an_arc_across_the_branch_cut_splits_into_contiguous_halves() {
        // 40 places from 150° to 210° (azimuth wraps at ±180°): two clusters, each one contiguous half.
        let f: Vec<Feature> = (0..40)
            .map(|i| Feature { azimuth: (150.0 + 1.5 * i as f64).to_radians(), approach: Vector3::z() })
            .collect();
        let l = cluster(&f, 2);
        assert!(l[..20].iter().all(|&x| x == l[0]) && l[20..].iter().all(|&x| x == l[20]), "{l:?}");
        assert_ne!(l[0], l[20]);
    }
}
