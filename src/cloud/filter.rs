//! Preprocessing filters. Each returns how many points it removed; every filter but NaN removal of an organized
//! cloud makes it unorganized.

use std::collections::HashMap;

use kiddo::{ImmutableKdTree, SquaredEuclidean};
use rayon::prelude::*;

use super::{PointCloud, is_finite};

/// Removes points with a NaN or infinite coordinate.
pub fn remove_invalid(cloud: &mut PointCloud) -> usize {
    let keep: Vec<bool> = cloud.positions.iter().map(is_finite).collect();
    cloud.retain_mask(&keep)
}

/// Whether the point's z lies in [min, max] (m): the test of [`depth_range`].
pub fn in_depth_range(p: &[f32; 3], min: f32, max: f32) -> bool {
    p[2] >= min && p[2] <= max
}

/// Whether the point lies in the axis-aligned box [lo, hi] (m): the test of [`crop_box`].
pub fn in_box(p: &[f32; 3], lo: [f32; 3], hi: [f32; 3]) -> bool {
    (0..3).all(|k| p[k] >= lo[k] && p[k] <= hi[k])
}

/// Keeps points whose z lies in [min, max] (m).
pub fn depth_range(cloud: &mut PointCloud, min: f32, max: f32) -> usize {
    let keep: Vec<bool> = cloud.positions.iter().map(|p| in_depth_range(p, min, max)).collect();
    cloud.retain_mask(&keep)
}

/// Keeps points inside the axis-aligned box [lo, hi] (m, camera frame).
pub fn crop_box(cloud: &mut PointCloud, lo: [f32; 3], hi: [f32; 3]) -> usize {
    let keep: Vec<bool> = cloud.positions.iter().map(|p| in_box(p, lo, hi)).collect();
    cloud.retain_mask(&keep)
}

/// `q` floored as [`voxel_slots`] floors a coordinate over the voxel size: by truncation where the integer is exact
/// (baseline x86-64 has no rounding instruction: `floor` is a library call per coordinate), else `floor` itself.
#[inline(always)]
pub(crate) fn voxel_floor(q: f64) -> f64 {
    if q.abs() < 4e18 {
        let t = q as i64 as f64;
        if t > q { t - 1.0 } else { t }
    } else {
        q.floor()
    }
}

/// Each point's voxel of side `size` (m, positive), numbered by its first point's order (u32::MAX for an invalid
/// point), and how many voxels there are.
pub fn voxel_slots(positions: &[[f32; 3]], size: f32) -> (Vec<u32>, usize) {
    // Voxel indices in f64 (exact integers up to 2^53, finite for any f32 point over any positive f32 size), keyed
    // by their bits: no integer cast that could saturate and merge distant voxels.
    let size = size as f64;
    let key_of = |x: f32| (voxel_floor(x as f64 / size) + 0.0).to_bits();
    // First each point's voxel (numbered by first appearance), then the sums in arrays of the final size: sums
    // kept in one growing array of structs cost several times the hashing (fresh pages and copies at each growth).
    // A fast, fixed-seed hasher (the default SipHash dominated the cost on small clouds); the voxels' order is
    // their first point's, whatever the hasher.
    // Room for a voxel a point up to 64k points (a thinned rim support is nearly that: growing the map three times
    // cost a third of its time), a quarter of them beyond (a frame's points share voxels, and a map of one voxel a
    // point would be most of the memory).
    let room = if positions.len() <= 1 << 16 { positions.len() } else { positions.len() / 4 };
    let mut index: HashMap<(u64, u64, u64), u32, foldhash::fast::FixedState> =
        HashMap::with_capacity_and_hasher(room, foldhash::fast::FixedState::default());
    let slots: Vec<u32> = positions
        .iter()
        .map(|p| {
            if !is_finite(p) {
                return u32::MAX;
            }
            let next = index.len() as u32;
            *index.entry((key_of(p[0]), key_of(p[1]), key_of(p[2]))).or_insert(next)
        })
        .collect();
    let voxels = index.len();
    (slots, voxels)
}

/// Replaces the points of each `size`-metre voxel by their centroid (normals averaged and renormalised, colours
/// averaged). Output order follows the first point of each voxel, so the result is deterministic. A size that is
/// not positive leaves the cloud as it is.
pub fn voxel_grid(cloud: &mut PointCloud, size: f32) -> usize {
    let before = cloud.len();
    if size.is_nan() || size <= 0.0 {
        return 0;
    }
    let (slots, voxels) = voxel_slots(&cloud.positions, size);
    let mut count = vec![0u32; voxels];
    let mut position = vec![[0.0f64; 3]; voxels];
    for (&v, p) in slots.iter().zip(&cloud.positions) {
        if v != u32::MAX {
            count[v as usize] += 1;
            position[v as usize].iter_mut().zip(p).for_each(|(a, b)| *a += *b as f64);
        }
    }
    let normals = cloud.normals.as_ref().map(|n| {
        let mut sum = vec![[0.0f64; 3]; voxels];
        for (&v, n) in slots.iter().zip(n) {
            if v != u32::MAX {
                sum[v as usize].iter_mut().zip(n).for_each(|(a, b)| *a += *b as f64);
            }
        }
        sum.iter()
            .map(|s| {
                let l = s.iter().map(|x| x * x).sum::<f64>().sqrt().max(1e-30);
                s.map(|x| (x / l) as f32)
            })
            .collect()
    });
    let colors = cloud.colors.as_ref().map(|c| {
        let mut sum = vec![[0u32; 3]; voxels];
        for (&v, c) in slots.iter().zip(c) {
            if v != u32::MAX {
                sum[v as usize].iter_mut().zip(c).for_each(|(a, b)| *a += *b as u32);
            }
        }
        sum.iter().zip(&count).map(|(s, &k)| s.map(|x| (x / k) as u8)).collect()
    });
    cloud.positions = position.iter().zip(&count).map(|(s, &k)| s.map(|x| (x / k as f64) as f32)).collect();
    cloud.normals = normals;
    cloud.colors = colors;
    cloud.organized = None;
    before - cloud.len()
}

/// Statistical outlier removal (as PCL's): for each point the mean distance to its `k` nearest neighbours; points
/// whose mean is above the global mean + `std_ratio` standard deviations are removed. Invalid points are removed.
pub fn statistical_outliers(cloud: &mut PointCloud, k: usize, std_ratio: f32) -> usize {
    remove_invalid(cloud);
    let keep = statistical_inliers(&cloud.positions, k, std_ratio);
    cloud.retain_mask(&keep)
}

/// [`statistical_outliers`]' test as a mask over `points` (all finite): `true` for the points it keeps.
pub fn statistical_inliers(points: &[[f32; 3]], k: usize, std_ratio: f32) -> Vec<bool> {
    let n = points.len();
    if n <= k || k == 0 {
        return vec![true; n];
    }
    let tree: ImmutableKdTree<f32, 3> = ImmutableKdTree::new_from_slice(points);
    let kk = std::num::NonZero::new(k + 1).expect("k + 1 > 0");
    let means: Vec<f32> = points
        .par_iter()
        .map(|p| {
            let nn = tree.nearest_n::<SquaredEuclidean>(p, kk);
            let s: f32 = nn.iter().skip(1).map(|x| x.distance.sqrt()).sum();
            s / k as f32
        })
        .collect();
    let mean = means.iter().map(|&x| x as f64).sum::<f64>() / n as f64;
    let var = means.iter().map(|&x| (x as f64 - mean).powi(2)).sum::<f64>() / n as f64;
    let limit = (mean + std_ratio as f64 * var.sqrt()) as f32;
    means.iter().map(|&m| m <= limit).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn filters_count_what_they_remove() {
        let mut c =
            PointCloud::from_positions(vec![[0.0, 0.0, 0.5], [f32::NAN, 0.0, 1.0], [0.0, 0.0, 2.0], [0.001, 0.0, 0.5]]);
        assert_eq!(remove_invalid(&mut c), 1);
        assert_eq!(depth_range(&mut c, 0.1, 1.0), 1);
        assert_eq!(crop_box(&mut c, [-1.0; 3], [0.0005, 1.0, 1.0]), 1);
        assert_eq!(c.len(), 1);
    }

    #[test]
    fn voxel_grid_averages_per_voxel() {
        let mut c = PointCloud::from_positions(vec![[0.001, 0.001, 0.001], [0.003, 0.003, 0.003], [0.5, 0.5, 0.5]]);
        assert_eq!(voxel_grid(&mut c, 0.01), 1);
        assert!((c.positions[0][0] - 0.002).abs() < 1e-7);
    }

    #[test]
    fn a_tiny_voxel_merges_nothing() {
        // 1e-10 m voxels over points a metre apart: indices near 1e10, past i32; every point keeps its own voxel.
        let pts: Vec<[f32; 3]> = (0..1000).map(|i| [i as f32 * 0.001, 0.5, 1.0 + i as f32 * 1e-3]).collect();
        let mut c = PointCloud::from_positions(pts);
        assert_eq!(voxel_grid(&mut c, 1e-10), 0);
        assert_eq!(c.len(), 1000);
        // Either side of zero stays apart; -0.0 and 0.0 are one voxel.
        let mut c = PointCloud::from_positions(vec![[-0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [-0.001, 0.0, 0.0]]);
        assert_eq!(voxel_grid(&mut c, 0.01), 1);
    }

    #[test]
    fn statistical_outlier_removal_drops_isolated_points() {
        let mut pts: Vec<[f32; 3]> =
            (0..400).map(|i| [(i % 20) as f32 * 0.001, (i / 20) as f32 * 0.001, 0.5]).collect();
        pts.push([0.3, 0.3, 0.9]);
        let mut c = PointCloud::from_positions(pts);
        assert_eq!(statistical_outliers(&mut c, 8, 2.0), 1);
        assert!(c.positions.iter().all(|p| p[2] == 0.5));
    }
}
