//! asfm-pipeline
