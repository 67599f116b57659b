//! asfm-rigid
