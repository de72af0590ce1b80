//! Small geometric types shared by every stage, and the one place where glam (rapier's math)
//! meets nalgebra (ours).
//!
//! Frames follow DESIGN.md: world x forward along the main aisle, y left, z up. A transform is
//! named by what it maps: `world_from_robot` takes robot-frame coordinates to world coordinates.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

/// Wrap an angle to (-pi, pi].
pub fn wrap_angle(a: f64) -> f64 {
    let mut a = a % std::f64::consts::TAU;
    if a > std::f64::consts::PI {
        a -= std::f64::consts::TAU;
    } else if a <= -std::f64::consts::PI {
        a += std::f64::consts::TAU;
    }
    a
}

/// The median of `v` (reordered; the upper one of an even count); NaN for none.
pub fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    let mid = v.len() / 2;
    let (_, m, _) = v.select_nth_unstable_by(mid, f64::total_cmp);
    *m
}

/// Length of a polyline, metres.
pub fn polyline_length(path: &[[f64; 2]]) -> f64 {
    path.windows(2)
        .map(|w| (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]))
        .sum()
}

/// A planar pose: position in metres, heading (yaw about +z) in radians.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Pose2 {
    /// x, metres.
    pub x: f64,
    /// y, metres.
    pub y: f64,
    /// Heading about +z, radians, counter-clockwise from +x.
    pub yaw: f64,
}

impl Pose2 {
    /// A pose from position (metres) and heading (radians), taken as given (not wrapped).
    pub const fn new(x: f64, y: f64, yaw: f64) -> Self {
        Self { x, y, yaw }
    }

    /// Map a point given in this pose's frame into the parent frame.
    pub fn transform_point(&self, p: [f64; 2]) -> [f64; 2] {
        let (s, c) = self.yaw.sin_cos();
        [self.x + c * p[0] - s * p[1], self.y + s * p[0] + c * p[1]]
    }

    /// Map a point given in the parent frame into this pose's frame.
    pub fn inverse_transform_point(&self, p: [f64; 2]) -> [f64; 2] {
        let (s, c) = self.yaw.sin_cos();
        let dx = p[0] - self.x;
        let dy = p[1] - self.y;
        [c * dx + s * dy, -s * dx + c * dy]
    }

    /// Composition `self * other` (other expressed in self's frame).
    pub fn compose(&self, other: &Pose2) -> Pose2 {
        let [x, y] = self.transform_point([other.x, other.y]);
        Pose2::new(x, y, wrap_angle(self.yaw + other.yaw))
    }

    /// Planar distance from the pose's position to `p`, metres.
    pub fn distance_to(&self, p: [f64; 2]) -> f64 {
        (p[0] - self.x).hypot(p[1] - self.y)
    }

    /// The 3-D isometry of this pose lifted to height `z`.
    pub fn to_isometry3(&self, z: f64) -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::new(self.x, self.y, z),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), self.yaw),
        )
    }

    /// Project a 3-D isometry onto the floor plane (yaw from the rotated x axis).
    pub fn from_isometry3(iso: &Isometry3<f64>) -> Pose2 {
        let x_axis = iso.rotation * Vector3::x();
        Pose2::new(
            iso.translation.x,
            iso.translation.y,
            x_axis.y.atan2(x_axis.x),
        )
    }
}

/// Conversions between rapier's glam types (f32) and nalgebra (f64). Nothing else in the crate
/// converts by hand.
pub mod glam_conv {
    use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};
    use rapier3d::math::{Pose, Rotation, Vector};

    /// A rapier (f32) vector as an nalgebra f64 vector.
    pub fn vec_to_na(v: Vector) -> Vector3<f64> {
        Vector3::new(v.x as f64, v.y as f64, v.z as f64)
    }

    /// An nalgebra f64 vector as a rapier (f32) vector.
    pub fn vec_from_na(v: &Vector3<f64>) -> Vector {
        Vector::new(v.x as f32, v.y as f32, v.z as f32)
    }

    /// A rapier rotation as a unit quaternion in f64 (renormalised).
    pub fn rot_to_na(q: Rotation) -> UnitQuaternion<f64> {
        UnitQuaternion::new_normalize(Quaternion::new(
            q.w as f64, q.x as f64, q.y as f64, q.z as f64,
        ))
    }

    /// A unit quaternion as a rapier rotation (renormalised after the cast to f32).
    pub fn rot_from_na(q: &UnitQuaternion<f64>) -> Rotation {
        Rotation::from_xyzw(q.i as f32, q.j as f32, q.k as f32, q.w as f32).normalize()
    }

    /// A rapier pose as an nalgebra isometry in f64.
    pub fn pose_to_na(p: &Pose) -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::from(vec_to_na(p.translation)),
            rot_to_na(p.rotation),
        )
    }

    /// An nalgebra isometry as a rapier pose in f32.
    pub fn pose_from_na(iso: &Isometry3<f64>) -> Pose {
        Pose::from_parts(
            vec_from_na(&iso.translation.vector),
            rot_from_na(&iso.rotation),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_keeps_range() {
        for k in -20..20 {
            let a = wrap_angle(k as f64 * 0.7);
            assert!(a > -std::f64::consts::PI && a <= std::f64::consts::PI);
        }
        assert!((wrap_angle(3.0 * std::f64::consts::PI) - std::f64::consts::PI).abs() < 1e-12);
    }

    #[test]
    fn pose_round_trip() {
        let p = Pose2::new(1.0, -2.0, 0.7);
        let q = p.transform_point([0.3, 0.4]);
        let r = p.inverse_transform_point(q);
        assert!((r[0] - 0.3).abs() < 1e-12 && (r[1] - 0.4).abs() < 1e-12);
        let back = Pose2::from_isometry3(&p.to_isometry3(0.5));
        assert!((back.x - p.x).abs() < 1e-12 && (back.yaw - p.yaw).abs() < 1e-12);
    }
}
