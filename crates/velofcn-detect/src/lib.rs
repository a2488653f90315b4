//! velofcn-detect
