//! Clustering and selection: the surviving candidates are grouped by k-means (linfa) on where they grasp the rim
//! and how they approach it, so that the alternatives offered are distinct; each cluster offers its best.

use linfa::DatasetBase;
use linfa::traits::{Fit, Predict};
use linfa_clustering::KMeans;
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

/// Cluster labels (0..k) for the features; deterministic (linfa's seeded k-means++, several runs).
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
    let data = DatasetBase::from(x.clone());
    match KMeans::params(k).n_runs(4).max_n_iterations(100).tolerance(1e-6).fit(&data) {
        Ok(model) => {
            let by_row = model.predict(&x);
            let labels: Vec<usize> = of.iter().map(|&r| by_row[r]).collect();
            relabel(&labels, k)
        }
        // k-means fails only on degenerate input (fewer distinct points than k): one cluster then.
        Err(_) => vec![0; features.len()],
    }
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
}
