//! The machine a result was measured on: libtorch's CPU kernels differ by instruction set
//! (issue #33), so a results file records the CPU, its vector extensions and the dispatch
//! settings that were in force, and a reader can tell whose bytes they are comparing.

/// CPU model, x86 vector extensions, and libtorch / oneDNN dispatch settings from the
/// environment ("auto" where unset: libtorch then uses the best the CPU has).
pub fn describe() -> serde_json::Value {
    let env = |k: &str| std::env::var(k).unwrap_or_else(|_| "auto".into());
    serde_json::json!({
        "cpu": cpu_model(),
        "features": features(),
        "ATEN_CPU_CAPABILITY": env("ATEN_CPU_CAPABILITY"),
        "ONEDNN_MAX_CPU_ISA": env("ONEDNN_MAX_CPU_ISA"),
        "threads": std::thread::available_parallelism().map(|n| n.get()).unwrap_or(0),
    })
}

fn cpu_model() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|t| t.lines().find(|l| l.starts_with("model name")).and_then(|l| l.split(':').nth(1)).map(|m| m.trim().to_string()))
        .unwrap_or_else(|| std::env::consts::ARCH.to_string())
}

#[cfg(target_arch = "x86_64")]
fn features() -> Vec<&'static str> {
    let mut out = vec![];
    if std::arch::is_x86_feature_detected!("avx2") {
        out.push("avx2");
    }
    if std::arch::is_x86_feature_detected!("fma") {
        out.push("fma");
    }
    if std::arch::is_x86_feature_detected!("avx512f") {
        out.push("avx512f");
    }
    out
}

#[cfg(not(target_arch = "x86_64"))]
fn features() -> Vec<&'static str> {
    vec![]
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_host_is_described() {
        let h = super::describe();
        assert!(!h["cpu"].as_str().unwrap().is_empty());
        assert!(h["features"].is_array() && h["threads"].as_u64().unwrap() >= 1);
    }
}
