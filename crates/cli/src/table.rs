//! Plain-text tables for the terminal.

use asfm_pipeline::RunReport;

/// The stage table: name, status, wall time.
pub fn stages(report: &RunReport) -> String {
    let mut out = String::from("stage       status     time (s)\n");
    for o in &report.outcomes {
        out.push_str(&format!(
            "{:<11} {:<10} {:>8.3}\n",
            o.stage.as_str(),
            o.status.as_str(),
            o.time_s
        ));
    }
    for (s, why) in &report.skipped {
        out.push_str(&format!("{:<11} {:<10} {}\n", s.as_str(), "skipped", why));
    }
    for n in &report.notes {
        out.push_str(&format!("{n}\n"));
    }
    for w in &report.warnings {
        out.push_str(&format!("warning: {w}\n"));
    }
    out
}
