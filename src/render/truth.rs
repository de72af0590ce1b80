//! Truth from the render: dense optic flow between consecutive frames (from depth, the camera
//! motion and the movers' motion) and the image positions in both cameras of every visible 3-D
//! corner of the world's boxes (vertex visibility by depth test), with depth and disparity.

use nalgebra::{Isometry3, Point3, Vector3};

use super::View;
use super::mesh::thing_id;
use crate::math::Pose2;
use crate::robot::Intrinsics;
use crate::world::Solid;

/// Pixel of a camera-frame point (x right, y down, z forward), if in front of the camera.
pub fn project(k: &Intrinsics, p: &Vector3<f64>) -> Option<[f64; 2]> {
    (p.z > 1e-6).then(|| [k.fx * p.x / p.z + k.cx, k.fy * p.y / p.z + k.cy])
}

/// Camera-frame point of pixel (u, v) at depth z along the optical axis.
pub fn unproject(k: &Intrinsics, u: f64, v: f64, z: f64) -> Vector3<f64> {
    Vector3::new((u - k.cx) / k.fx * z, (v - k.cy) / k.fy * z, z)
}

fn inside(k: &Intrinsics, p: [f64; 2]) -> bool {
    p[0] >= -0.5 && p[1] >= -0.5 && p[0] < k.width as f64 - 0.5 && p[1] < k.height as f64 - 0.5
}

/// Dense flow from `view0` (taken at `cam0_from_world`) to the frame at `cam1_from_world`:
/// displacement (du, dv) per pixel, NaN where the pixel sees nothing. `movers0`/`movers1` are
/// the movers' poses at the two times, with their instance ids, so points on a mover move with it.
pub fn flow(
    k: &Intrinsics,
    view0: &View,
    cam0_from_world: &Isometry3<f64>,
    cam1_from_world: &Isometry3<f64>,
    movers0: &[(u32, Pose2)],
    movers1: &[(u32, Pose2)],
) -> Vec<[f32; 2]> {
    let world_from_cam0 = cam0_from_world.inverse();
    let (w, h) = (view0.width as usize, view0.height as usize);
    let mut out = vec![[f32::NAN; 2]; w * h];
    for v in 0..h {
        for u in 0..w {
            let (_, z, id) = view0.at(u, v);
            if id == 0 || z <= 0.0 {
                continue;
            }
            let pw = world_from_cam0 * Point3::from(unproject(k, u as f64, v as f64, z as f64));
            let pw = match movers0.iter().position(|(mid, _)| *mid == id) {
                Some(m) => {
                    let (p0, p1) = (movers0[m].1, movers1[m].1);
                    let local = p0.inverse_transform_point([pw.x, pw.y]);
                    let [x, y] = p1.transform_point(local);
                    Point3::new(x, y, pw.z)
                }
                None => pw,
            };
            if let Some(q) = project(k, &(cam1_from_world * pw).coords) {
                out[v * w + u] = [(q[0] - u as f64) as f32, (q[1] - v as f64) as f32];
            }
        }
    }
    out
}

/// A visible 3-D corner of a box, in both cameras.
#[derive(Debug, Clone, PartialEq)]
pub struct TrueCorner {
    /// Pixel position in the left image (x right, y down).
    pub left: [f64; 2],
    /// Pixel position in the right image.
    pub right: [f64; 2],
    /// Depth along the left camera's optical axis, metres.
    pub depth: f64,
    /// Position in the world frame, metres.
    pub world: [f64; 3],
    /// Instance id of the box it belongs to.
    pub id: u32,
}

fn visible(k: &Intrinsics, view: &View, p: [f64; 2], z: f64) -> bool {
    if !inside(k, p) {
        return false;
    }
    let (u, v) = (
        p[0].round().max(0.0) as usize,
        p[1].round().max(0.0) as usize,
    );
    let (u, v) = (
        u.min(view.width as usize - 1),
        v.min(view.height as usize - 1),
    );
    let (_, d, id) = view.at(u, v);
    // The pixel sees the corner's own surface or something behind it, not an occluder in front.
    id == 0 || d as f64 >= z - (0.03 * z + 0.03)
}

/// Every box vertex (the 8 corners of each solid, movers placed at their current poses) seen by
/// both cameras, by depth test against the rendered depth of each.
pub fn corners(
    k: &Intrinsics,
    solids: &[(usize, Solid)],
    left: (&View, &Isometry3<f64>),
    right: (&View, &Isometry3<f64>),
) -> Vec<TrueCorner> {
    let mut out = Vec::new();
    for (idx, s) in solids {
        let pose = Pose2::new(s.center[0], s.center[1], s.yaw);
        let [hx, hy, hz] = s.half;
        for (sx, sy) in [(1.0, 1.0), (-1.0, 1.0), (-1.0, -1.0), (1.0, -1.0)] {
            let [x, y] = pose.transform_point([sx * hx, sy * hy]);
            for z in [s.center[2] - hz, s.center[2] + hz] {
                let pw = Point3::new(x, y, z);
                let pl = (left.1 * pw).coords;
                let pr = (right.1 * pw).coords;
                let (Some(ul), Some(ur)) = (project(k, &pl), project(k, &pr)) else {
                    continue;
                };
                if visible(k, left.0, ul, pl.z) && visible(k, right.0, ur, pr.z) {
                    out.push(TrueCorner {
                        left: ul,
                        right: ur,
                        depth: pl.z,
                        world: [x, y, z],
                        id: thing_id(*idx),
                    });
                }
            }
        }
    }
    out
}

/// Where the scene point seen at pixel `p` of one view appears in another: its depth read from
/// the first view (the nearest surface in the 3 x 3 pixels round `p`, since a corner on an
/// occluding edge belongs to the object in front), the point projected into the second camera,
/// None where the first view sees nothing there, or the second does not see the point (outside
/// its image or hidden). The mapping of the repeatability criterion (Schmid, Mohr & Bauckhage
/// 2000) for a rigid scene. The cameras are camera_from_world.
pub fn map_point(
    k: &Intrinsics,
    from: (&View, &Isometry3<f64>),
    to: (&View, &Isometry3<f64>),
    p: [f64; 2],
) -> Option<[f64; 2]> {
    let (w, h) = (from.0.width as i64, from.0.height as i64);
    let (cu, cv) = (p[0].round() as i64, p[1].round() as i64);
    let mut z = f32::INFINITY;
    for v in cv - 1..=cv + 1 {
        for u in cu - 1..=cu + 1 {
            if u >= 0 && v >= 0 && u < w && v < h {
                let d = from.0.depth[(v * w + u) as usize];
                if d > 0.0 {
                    z = z.min(d);
                }
            }
        }
    }
    if !z.is_finite() {
        return None;
    }
    let pc = unproject(k, p[0], p[1], z as f64);
    let pw = from.1.inverse() * Point3::from(pc);
    let q = (to.1 * pw).coords;
    let uv = project(k, &q)?;
    visible(k, to.0, uv, q.z).then_some(uv)
}
