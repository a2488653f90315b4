//! velofcn-kitti
