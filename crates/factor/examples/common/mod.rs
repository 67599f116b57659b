//! What the low-rank examples share.

use asfm_factor::LowRankParams;

/// The parameters with the environment's overrides.
pub fn with_env(mut p: LowRankParams) -> LowRankParams {
    let get = |k: &str| std::env::var(k).ok().and_then(|s| s.parse::<f64>().ok());
    if let Some(x) = get("RIDGE_START") {
        p.ridge_start = x;
    }
    if let Some(x) = get("RIDGE_DECAY") {
        p.ridge_decay = x;
    }
    if let Some(x) = get("RIDGE_END") {
        p.ridge_end = x;
    }
    if let Some(x) = get("RIDGE_STAGE_TOL") {
        p.ridge_stage_tolerance = x;
    }
    if let Some(x) = get("MAX_ITER") {
        p.max_iterations = x as usize;
    }
    p
}
