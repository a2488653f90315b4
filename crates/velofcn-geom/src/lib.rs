//! velofcn-geom
