//! asfm-segment
