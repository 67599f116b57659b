//! Plain-text tables for the terminal.

use asfm_pipeline::{RunReport, StageStatus};
use asfm_types::Evaluation;

/// The stage table: name, status, wall time.
pub fn stages(report: &RunReport) -> String {
    let mut out = String::from("stage       status     time (s)\n");
    for o in &report.outcomes {
        let status = match o.status {
            StageStatus::Ran => "ran",
            StageStatus::Cached => "cached",
            StageStatus::Oracle => "oracle",
            StageStatus::Imported => "imported",
        };
        out.push_str(&format!(
            "{:<11} {:<10} {:>8.3}\n",
            o.stage.as_str(),
            status,
            o.time_s
        ));
    }
    for (s, why) in &report.skipped {
        out.push_str(&format!("{:<11} {:<10} {}\n", s.as_str(), "skipped", why));
    }
    out
}

/// The evaluation table: one metric a line, grouped, `-` where the run has none.
pub fn evaluation(eval: &Evaluation) -> String {
    let width = eval
        .metrics
        .keys()
        .map(|k| k.len())
        .max()
        .unwrap_or(10)
        .max(10);
    let mut out = format!("{:<width$}  value\n", "metric");
    let mut last_group = "";
    for (key, value) in &eval.metrics {
        let group = key.split('.').next().unwrap_or("");
        if group != last_group && !last_group.is_empty() {
            out.push('\n');
        }
        last_group = group;
        let shown = match value {
            None => "-".to_string(),
            Some(v) if v.fract() == 0.0 && v.abs() < 1e9 => format!("{v:.0}"),
            Some(v) => format!("{v:.4}"),
        };
        out.push_str(&format!("{key:<width$}  {shown}\n"));
    }
    for n in &eval.notes {
        out.push_str(&format!("note: {n}\n"));
    }
    out
}
