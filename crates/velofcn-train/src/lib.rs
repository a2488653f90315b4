//! velofcn-train
