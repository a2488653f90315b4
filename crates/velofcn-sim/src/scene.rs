//! A scene: ground, world primitives, and the ground-truth objects they belong to.

use crate::ground::Ground;
use crate::shape::{Material, Shape};
use nalgebra::Vector3;
use velofcn_geom::Box3;
use velofcn_kitti::ObjectType;

/// Owner of primitives that belong to no ground-truth object (buildings, poles, vegetation).
pub const NO_OWNER: u32 = u32::MAX;

/// A shape with its optics, in the lidar frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Primitive {
    /// Geometry.
    pub shape: Shape,
    /// Optics.
    pub material: Material,
    /// Index into [`Scene::objects`], or [`NO_OWNER`].
    pub owner: u32,
}

/// A ground-truth object of a frame.
#[derive(Debug, Clone, PartialEq)]
pub struct SimObject {
    /// KITTI class.
    pub kind: ObjectType,
    /// The tight box around all its parts, lidar frame.
    pub bbox: Box3,
    /// Identity that stays the same across the frames of a sequence.
    pub track_id: u64,
    /// Velocity over the ground, lidar frame, m/s (zero in single frames of parked objects).
    pub velocity: Vector3<f64>,
}

/// Everything a scan is cast against.
#[derive(Debug, Clone, PartialEq)]
pub struct Scene {
    /// The ground surface.
    pub ground: Ground,
    /// All shapes.
    pub prims: Vec<Primitive>,
    /// Ground-truth objects (the owners of some primitives).
    pub objects: Vec<SimObject>,
}
