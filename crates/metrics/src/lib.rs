//! asfm-metrics
