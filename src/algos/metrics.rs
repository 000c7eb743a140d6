//! The metrics of an update by name: each algorithm reports its own struct of named fields
//! (`DsacMetrics`, ...) and hands the loop a [`Metrics`], the (name, value) pairs in the order
//! of its `progress.csv` columns. NaN is a value this update did not compute (the actor terms
//! on a critic-only iteration, say); the loop logs the latest computed value of each.

/// (name, value) in column order.
#[derive(Debug, Clone, PartialEq)]
pub struct Metrics(Vec<(&'static str, f64)>);

impl Metrics {
    pub fn new(entries: Vec<(&'static str, f64)>) -> Self {
        Metrics(entries)
    }

    /// This set with one more column at the end.
    pub fn with(mut self, name: &'static str, value: f64) -> Self {
        self.0.push((name, value));
        self
    }

    /// The column names, in order.
    pub fn names(&self) -> Vec<&'static str> {
        self.0.iter().map(|(n, _)| *n).collect()
    }

    pub fn iter(&self) -> impl Iterator<Item = (&'static str, f64)> + '_ {
        self.0.iter().copied()
    }

    pub fn get(&self, name: &str) -> Option<f64> {
        self.0.iter().find(|(n, _)| *n == name).map(|(_, v)| *v)
    }

    /// Take each value `update` computed (not NaN), by name: afterwards every metric holds its
    /// latest value. A non-finite value is returned as `Err((name, value))`: the run diverged.
    pub fn keep_latest(&mut self, update: &Metrics) -> Result<(), (&'static str, f64)> {
        for (name, v) in update.iter() {
            if v.is_nan() {
                continue;
            }
            if !v.is_finite() {
                return Err((name, v));
            }
            if let Some(slot) = self.0.iter_mut().find(|(n, _)| *n == name) {
                slot.1 = v;
            }
        }
        Ok(())
    }

    /// The values in column order, None where not finite (for the resume state's JSON).
    pub fn saved(&self) -> Vec<Option<f64>> {
        self.0
            .iter()
            .map(|(_, v)| v.is_finite().then_some(*v))
            .collect()
    }

    /// Inverse of [`Metrics::saved`] into these columns (None: NaN).
    pub fn restore(&mut self, saved: &[Option<f64>]) -> Result<(), String> {
        if saved.len() != self.0.len() {
            return Err(format!(
                "resume state: last_metrics holds {} values but this algorithm reports {} ({})",
                saved.len(),
                self.0.len(),
                self.names().join(", ")
            ));
        }
        for ((_, v), s) in self.0.iter_mut().zip(saved) {
            *v = s.unwrap_or(f64::NAN);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_latest_computed_value_of_each_metric_is_kept() {
        let nan = f64::NAN;
        let mut last = Metrics::new(vec![("a", nan), ("b", nan)]);
        last.keep_latest(&Metrics::new(vec![("a", 1.0), ("b", nan)]))
            .unwrap();
        last.keep_latest(&Metrics::new(vec![("a", nan), ("b", 2.0)]))
            .unwrap();
        assert_eq!(last.saved(), vec![Some(1.0), Some(2.0)]);
        let err = last.keep_latest(&Metrics::new(vec![("a", nan), ("b", f64::INFINITY)]));
        assert_eq!(err, Err(("b", f64::INFINITY)));
        let mut back = Metrics::new(vec![("a", nan), ("b", nan)]);
        back.restore(&[None, Some(2.0)]).unwrap();
        assert!(back.get("a").unwrap().is_nan());
        assert_eq!(back.get("b"), Some(2.0));
        assert!(
            back.restore(&[None])
                .unwrap_err()
                .contains("holds 1 values")
        );
    }
}
