//! The machine a benchmark ran on, stamped into every `--json` report as `cpu` (the model name
//! from /proc/cpuinfo) and `isa` (the widest vector instruction set this CPU runs, which is the
//! dense kernels' pick: `avx512`, `avx2`, or `portable`). Machines here differ by 2× between
//! AVX-512 and AVX2, so no figure travels without them.

use serde_json::Value;

/// The CPU's model name, or `unknown` where /proc/cpuinfo has none.
pub fn cpu_model() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|text| {
            text.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split_once(':'))
                .map(|(_, v)| v.trim().to_string())
        })
        .unwrap_or_else(|| "unknown".into())
}

/// The vector ISA the dense kernels use here (`knead_c3::gemm::Kernel::detect`).
pub fn isa() -> &'static str {
    match knead_c3::gemm::Kernel::detect() {
        #[cfg(target_arch = "x86_64")]
        knead_c3::gemm::Kernel::Avx512 => "avx512",
        #[cfg(target_arch = "x86_64")]
        knead_c3::gemm::Kernel::Avx2 => "avx2",
        knead_c3::gemm::Kernel::Portable => "portable",
    }
}

/// `report` with `cpu` and `isa` added (an object; anything else is returned as it is).
pub fn stamped(mut report: Value) -> Value {
    if let Some(map) = report.as_object_mut() {
        map.insert("cpu".into(), Value::String(cpu_model()));
        map.insert("isa".into(), Value::String(isa().into()));
    }
    report
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_report_object_carries_cpu_and_isa() {
        let v = stamped(serde_json::json!({ "p50_us": 1.0 }));
        assert_eq!(v["p50_us"], 1.0);
        assert!(!v["cpu"].as_str().unwrap().is_empty());
        assert!(["avx512", "avx2", "portable"].contains(&v["isa"].as_str().unwrap()));
    }
}
