//! asfm-merge
