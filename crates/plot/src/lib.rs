//! asfm-plot
