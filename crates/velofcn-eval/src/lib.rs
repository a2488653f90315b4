//! velofcn-eval
