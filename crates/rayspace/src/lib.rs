//! asfm-rayspace
