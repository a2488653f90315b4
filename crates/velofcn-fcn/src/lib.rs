//! velofcn-fcn
