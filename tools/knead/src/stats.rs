//! Percentiles of measured samples, one definition for every report of the CLI.

/// Nearest-rank (rounded) percentile `p` ∈ [0, 1] of ascending `sorted`; 0 when empty.
pub fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return 0.0;
    }
    let i = ((sorted.len() - 1) as f64 * p).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}
