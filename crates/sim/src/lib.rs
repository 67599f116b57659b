//! asfm-sim
