//! asfm-chain
