//! asfm-io
