//! velofcn-velodyne
