//! velofcn-trace
