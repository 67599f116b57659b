//! The scaled-orthographic shape solve of seed 001 eqs. 7-10 (owned by the rigid work).
