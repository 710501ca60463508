//! Order statistics for summaries: one quantile rule for every report.

/// The `p` quantiles (each in [0, 1]) of `values`, NaNs left out: the nearest-rank value, index round((n − 1) p) of
/// the sorted values. NaN for each when nothing is left.
pub fn quantiles(values: impl IntoIterator<Item = f64>, ps: &[f64]) -> Vec<f64> {
    let mut v: Vec<f64> = values.into_iter().filter(|x| !x.is_nan()).collect();
    if v.is_empty() {
        return vec![f64::NAN; ps.len()];
    }
    v.sort_by(f64::total_cmp);
    ps.iter().map(|p| v[((v.len() - 1) as f64 * p.clamp(0.0, 1.0)).round() as usize]).collect()
}

#[cfg(test)]
mod tests {
    #[test]
    fn nearest_rank_quantiles() {
        let q = super::quantiles([5.0, 1.0, f64::NAN, 3.0, 2.0, 4.0], &[0.0, 0.5, 0.95, 1.0]);
        assert_eq!(q, vec![1.0, 3.0, 5.0, 5.0]);
        assert!(super::quantiles([], &[0.5])[0].is_nan());
    }
}
