//! The Kreisselmeier–Steinhauser smooth maximum (eq. 8), evaluated stably:
//! `KS(g) = max(g) + ln(sum exp(rho (g_i - max))) / rho`.

/// Accumulates KS over values pushed one by one, in two passes: values
/// first (for the shift), then weights `dKS/dg_i`.
#[derive(Debug, Clone, Copy)]
pub struct KsAggregate {
    pub rho: f64,
    max: f64,
    sum: f64,
}

impl KsAggregate {
    pub fn new(rho: f64) -> Self {
        Self {
            rho,
            max: f64::NEG_INFINITY,
            sum: 0.0,
        }
    }

    /// Pass one: the maximum.
    pub fn observe(&mut self, value: f64) {
        self.max = self.max.max(value);
    }

    /// Pass two: the shifted exponentials.
    pub fn accumulate(&mut self, value: f64) {
        self.sum += (self.rho * (value - self.max)).exp();
    }

    pub fn value(&self) -> f64 {
        self.max + self.sum.ln() / self.rho
    }

    /// `dKS/dg` for one value; valid after both passes.
    pub fn weight(&self, value: f64) -> f64 {
        (self.rho * (value - self.max)).exp() / self.sum
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ks_bounds_the_max_within_ln_n_over_rho() {
        let values = [1.0, 3.0, 2.9, -4.0];
        let mut ks = KsAggregate::new(80.0);
        values.iter().for_each(|&v| ks.observe(v));
        values.iter().for_each(|&v| ks.accumulate(v));
        assert!(ks.value() >= 3.0 && ks.value() <= 3.0 + (4f64).ln() / 80.0);
        let total: f64 = values.iter().map(|&v| ks.weight(v)).sum();
        assert!((total - 1.0).abs() < 1e-12);
    }

    #[test]
    fn ks_is_stable_for_large_values() {
        let mut ks = KsAggregate::new(80.0);
        for v in [1e4, 1e4 - 1.0] {
            ks.observe(v);
        }
        for v in [1e4, 1e4 - 1.0] {
            ks.accumulate(v);
        }
        assert!(ks.value().is_finite() && (ks.value() - 1e4).abs() < 1e-3);
    }
}
