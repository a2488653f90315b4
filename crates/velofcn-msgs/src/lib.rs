//! velofcn-msgs
