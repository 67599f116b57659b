//! asfm-factor (being written)
pub mod scaled_ortho;
