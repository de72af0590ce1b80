//! Truth from the render: dense optic flow and the time to contact between consecutive frames
//! (from depth, the camera motion and the movers' motion) and the image positions in both cameras of every visible 3-D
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

/// Every pixel of `view` (taken at `cam_from_world`) that sees something, with its depth there
/// and the same scene point in the frame of the camera at `other_from_world` at the other time
/// (points on a mover moved with it: `movers`/`movers_other` are the movers' poses at the two
/// times, with their instance ids).
fn each_point(
    k: &Intrinsics,
    view: &View,
    cam_from_world: &Isometry3<f64>,
    other_from_world: &Isometry3<f64>,
    movers: &[(u32, Pose2)],
    movers_other: &[(u32, Pose2)],
    mut f: impl FnMut(usize, f64, Vector3<f64>),
) {
    let world_from_cam = cam_from_world.inverse();
    let (w, h) = (view.width as usize, view.height as usize);
    for v in 0..h {
        for u in 0..w {
            let (_, z, id) = view.at(u, v);
            if id == 0 || z <= 0.0 {
                continue;
            }
            let pw = world_from_cam * Point3::from(unproject(k, u as f64, v as f64, z as f64));
            let pw = match movers.iter().position(|(mid, _)| *mid == id) {
                Some(m) => {
                    let (p0, p1) = (movers[m].1, movers_other[m].1);
                    let local = p0.inverse_transform_point([pw.x, pw.y]);
                    let [x, y] = p1.transform_point(local);
                    Point3::new(x, y, pw.z)
                }
                None => pw,
            };
            f(v * w + u, z as f64, (other_from_world * pw).coords);
        }
    }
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
    let w = view0.width as usize;
    let mut out = vec![[f32::NAN; 2]; w * view0.height as usize];
    each_point(
        k,
        view0,
        cam0_from_world,
        cam1_from_world,
        movers0,
        movers1,
        |i, _, q| {
            if let Some(p) = project(k, &q) {
                let (u, v) = ((i % w) as f64, (i / w) as f64);
                out[i] = [(p[0] - u) as f32, (p[1] - v) as f32];
            }
        },
    );
    out
}

/// Which of the two frames a per-pixel truth is laid out on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Grid {
    /// The pixels of the earlier frame (where the flow to the next frame starts).
    Earlier,
    /// The pixels of the later frame.
    Later,
}

/// The true time to contact at the later of two frames, in frame intervals, of the scene point
/// each pixel of `view` sees: τ = Z₁ / (Z₀ − Z₁) with Z₀, Z₁ its depths along the optical axis
/// at the two frames (the camera's and the movers' motion both count). It is what a first-order
/// flow's divergence measures between those frames (τ = 2 / div for a frontal plane). +∞ where
/// the point does not approach, NaN where the pixel sees nothing. `view` is taken at
/// `cam_from_world` and laid out on `grid`; `other_from_world` is the other frame's camera.
pub fn tau(
    k: &Intrinsics,
    view: &View,
    grid: Grid,
    cam_from_world: &Isometry3<f64>,
    other_from_world: &Isometry3<f64>,
    movers: &[(u32, Pose2)],
    movers_other: &[(u32, Pose2)],
) -> Vec<f32> {
    let mut out = vec![f32::NAN; view.width as usize * view.height as usize];
    each_point(
        k,
        view,
        cam_from_world,
        other_from_world,
        movers,
        movers_other,
        |i, z, q| {
            let (z0, z1) = match grid {
                Grid::Earlier => (z, q.z),
                Grid::Later => (q.z, z),
            };
            // Rounding in the round trip through the world leaves a still point a hair off.
            out[i] = if z0 - z1 > 1e-9 * z1 && z1 > 0.0 {
                (z1 / (z0 - z1)) as f32
            } else {
                f32::INFINITY
            };
        },
    );
    out
}

/// The true time to contact of one instance in view: over its pixels, frame intervals.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InstanceTau {
    /// Its instance id (as in the id image).
    pub id: u32,
    /// Pixels it covers.
    pub pixels: usize,
    /// The 10th, 50th and 90th percentile of its pixels' τ (+∞ where the share of its pixels
    /// that do not approach reaches that percentile).
    pub tau_frames: [f64; 3],
}

/// The instances of `ids` (the nothing id 0 left out) with their true τ from [`tau`] laid out on
/// the same pixels, in id order; instances of fewer than `min_pixels` are left out.
pub fn instance_tau(ids: &[u32], tau: &[f32], min_pixels: usize) -> Vec<InstanceTau> {
    let mut by: std::collections::BTreeMap<u32, Vec<f32>> = std::collections::BTreeMap::new();
    for (&id, &t) in ids.iter().zip(tau) {
        if id != 0 && !t.is_nan() {
            by.entry(id).or_default().push(t);
        }
    }
    by.into_iter()
        .filter(|(_, ts)| ts.len() >= min_pixels)
        .map(|(id, mut ts)| {
            ts.sort_by(f32::total_cmp);
            let q = |p: f64| f64::from(ts[((ts.len() - 1) as f64 * p).round() as usize]);
            InstanceTau {
                id,
                pixels: ts.len(),
                tau_frames: [q(0.1), q(0.5), q(0.9)],
            }
        })
        .collect()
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

/// The pixel of the 3 x 3 round `p` that sees the nearest surface (a point on an occluding
/// edge belongs to the object in front), as an index into the view's buffers; None where none of
/// them sees anything.
pub fn nearest_surface(view: &View, p: [f64; 2]) -> Option<usize> {
    let (w, h) = (view.width as i64, view.height as i64);
    let (cu, cv) = (p[0].round() as i64, p[1].round() as i64);
    let mut best: Option<(f32, usize)> = None;
    for v in cv - 1..=cv + 1 {
        for u in cu - 1..=cu + 1 {
            if u >= 0 && v >= 0 && u < w && v < h {
                let i = (v * w + u) as usize;
                let d = view.depth[i];
                if d > 0.0 && best.is_none_or(|b| d < b.0) {
                    best = Some((d, i));
                }
            }
        }
    }
    best.map(|b| b.1)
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
    let z = from.0.depth[nearest_surface(from.0, p)?];
    let pc = unproject(k, p[0], p[1], z as f64);
    let pw = from.1.inverse() * Point3::from(pc);
    let q = (to.1 * pw).coords;
    let uv = project(k, &q)?;
    visible(k, to.0, uv, q.z).then_some(uv)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A view of a frontal plane at depth `z` (instance 2) with a nothing stripe on its left.
    fn plane(z: f32) -> View {
        let (w, h) = (40u32, 30u32);
        let n = (w * h) as usize;
        let mut view = View {
            width: w,
            height: h,
            gray: vec![0; n],
            depth: vec![z; n],
            ids: vec![2; n],
        };
        for v in 0..h as usize {
            for u in 0..4 {
                view.depth[v * w as usize + u] = 0.0;
                view.ids[v * w as usize + u] = 0;
            }
        }
        view
    }

    fn k() -> Intrinsics {
        Intrinsics {
            fx: 30.0,
            fy: 30.0,
            cx: 19.5,
            cy: 14.5,
            width: 40,
            height: 30,
        }
    }

    #[test]
    fn tau_of_a_frontal_plane_is_its_depth_over_the_step() {
        let k = k();
        let cam0 = Isometry3::identity();
        // The camera 0.1 m nearer the plane at the second frame.
        let cam1 = Isometry3::translation(0.0, 0.0, -0.1);
        let t0 = tau(&k, &plane(5.0), Grid::Earlier, &cam0, &cam1, &[], &[]);
        let t1 = tau(&k, &plane(4.9), Grid::Later, &cam1, &cam0, &[], &[]);
        for t in [&t0, &t1] {
            assert!(t[0].is_nan(), "nothing seen, no tau");
            let seen: Vec<f32> = t.iter().copied().filter(|x| !x.is_nan()).collect();
            assert_eq!(seen.len(), 36 * 30);
            assert!(
                seen.iter().all(|x| (x - 49.0).abs() < 1e-3),
                "{:?}",
                &seen[..3]
            );
        }
        // Backing away: not approaching.
        let back = tau(&k, &plane(5.0), Grid::Earlier, &cam1, &cam0, &[], &[]);
        assert!(back.iter().all(|x| x.is_nan() || x.is_infinite()));
        let inst = instance_tau(&plane(5.0).ids, &t0, 50);
        assert_eq!(inst.len(), 1);
        assert_eq!(inst[0].id, 2);
        assert_eq!(inst[0].pixels, 36 * 30);
        assert!((inst[0].tau_frames[1] - 49.0).abs() < 1e-3);
    }

    #[test]
    fn a_mover_coming_on_has_the_tau_of_its_own_motion() {
        let k = k();
        // The camera stands at the world origin looking along world x (its z); instance 2 is a
        // mover 5 m ahead that comes 0.1 m nearer between the frames.
        let world_from_cam = nalgebra::Rotation3::from_matrix_unchecked(nalgebra::Matrix3::new(
            0.0, 0.0, 1.0, -1.0, 0.0, 0.0, 0.0, -1.0, 0.0,
        ));
        let cam = Isometry3::from_parts(
            nalgebra::Translation3::identity(),
            nalgebra::UnitQuaternion::from_rotation_matrix(&world_from_cam),
        )
        .inverse();
        let m0 = [(2, Pose2::new(0.0, 0.0, 0.0))];
        let m1 = [(2, Pose2::new(-0.1, 0.0, 0.0))];
        let t = tau(&k, &plane(5.0), Grid::Earlier, &cam, &cam, &m0, &m1);
        let seen: Vec<f32> = t.iter().copied().filter(|x| !x.is_nan()).collect();
        assert_eq!(seen.len(), 36 * 30);
        assert!(
            seen.iter().all(|x| (x - 49.0).abs() < 1e-2),
            "{:?}",
            &seen[..3]
        );
        // Standing still itself: it never comes nearer.
        let still = tau(&k, &plane(5.0), Grid::Earlier, &cam, &cam, &m0, &m0);
        assert!(still.iter().all(|x| x.is_nan() || x.is_infinite()));
    }
}
