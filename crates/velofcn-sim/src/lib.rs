//! velofcn-sim
