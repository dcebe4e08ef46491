//! The one percentile definition of the stack (`cis audit`, the campaign
//! summary, `cis-monitor`, the benches), so their medians agree.

/// Nearest-rank percentile of `sorted` (ascending): the smallest value with
/// at least a fraction `q` of the values at or below it. `None` when empty.
pub fn nearest_rank(sorted: &[f64], q: f64) -> Option<f64> {
    let last = sorted.len().checked_sub(1)?;
    let rank = (q * sorted.len() as f64).ceil() as usize;
    Some(sorted[rank.saturating_sub(1).min(last)])
}

/// Sorts `values` (NaN last) and returns them, for [`nearest_rank`].
pub fn sorted(mut values: Vec<f64>) -> Vec<f64> {
    values.sort_by(f64::total_cmp);
    values
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_rank_of_one_to_a_hundred() {
        let v: Vec<f64> = (1..=100).map(f64::from).collect();
        let at = |q| nearest_rank(&v, q).unwrap();
        assert_eq!(
            (at(0.5), at(0.9), at(0.99), at(1.0)),
            (50.0, 90.0, 99.0, 100.0)
        );
        assert_eq!(at(0.0), 1.0);
        assert_eq!(nearest_rank(&[], 0.5), None);
        assert_eq!(nearest_rank(&[1.0, 2.0], 0.5), Some(1.0));
    }
}
