//! asfm-articulate
