//! velofcn-ipc
