//! Latency histograms (ns resolution, 3 significant digits) and their JSON summary.

use hdrhistogram::Histogram;
use serde_json::{Value, json};

/// One latency distribution.
pub struct Latency {
    hist: Histogram<u64>,
}

impl Default for Latency {
    fn default() -> Self {
        Latency {
            hist: Histogram::new_with_bounds(1, 60_000_000_000, 3).expect("valid bounds"),
        }
    }
}

impl Latency {
    /// Records one sample (ns); negative or zero values count as 1 ns.
    pub fn record(&mut self, ns: i64) {
        let _ = self.hist.record(ns.max(1) as u64);
    }

    /// Quantile in µs.
    pub fn quantile_us(&self, q: f64) -> f64 {
        self.hist.value_at_quantile(q) as f64 / 1e3
    }

    /// `{p50_us, p99_us, p999_us, max_us, samples}`.
    pub fn to_json(&self) -> Value {
        if self.hist.is_empty() {
            return json!({"p50_us": null, "p99_us": null, "p999_us": null, "max_us": null, "samples": 0});
        }
        json!({
            "p50_us": self.quantile_us(0.5),
            "p99_us": self.quantile_us(0.99),
            "p999_us": self.quantile_us(0.999),
            "max_us": self.hist.max() as f64 / 1e3,
            "samples": self.hist.len(),
        })
    }
}
