//! DROID's surface and drivable region (seed §4, step 6): the Delaunay triangulation of the
//! current points' image positions (the `spade` crate), each triangle deprojected into a 3-D
//! facet through its three points' estimates, and the drivable region as the transitive closure,
//! across shared edges, of the facets close to the floor plane, starting from the facet just in
//! front of the vehicle. Facets not drivable are where the robot may not go; their points that
//! stand off the floor are obstacle evidence for the navigator.

use std::collections::BTreeMap;

use nalgebra::{Point3, Vector3};
use spade::{DelaunayTriangulation, HasPosition, Triangulation};

use super::tracker::Track;

/// The surface's parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct SurfaceParams {
    /// A point takes part once it has been matched in this many frames...
    pub min_seen: u32,
    /// ... and its position's largest 1-sigma (the ellipsoid's longest semi-axis) is below this
    /// (metres).
    pub max_sigma: f64,
    /// A point is on the floor plane (z = 0 in the world) when its height is within this plus
    /// twice its height's 1-sigma (metres).
    pub floor_tolerance: f64,
    /// A facet is close to the floor plane when its three points are and its normal is within
    /// this of the vertical (degrees).
    pub max_tilt_deg: f64,
    /// The drivable region starts at the floor facet under the point this far ahead of the
    /// camera (metres), or the floor facet nearest it within `seed_radius`.
    pub seed_ahead: f64,
    /// Radius of the search for a floor facet near that point, metres.
    pub seed_radius: f64,
    /// A vertex is obstacle evidence only once matched in this many frames and its longest
    /// 1-sigma is below this (metres): stricter than taking part in the surface, because the
    /// obstacle layer counts a point again every frame it is reported, so one wrong point would
    /// build up evidence by itself. On the aisle loop's drive, 3.5 % of the obstacle vertices
    /// of the looser rule were more than 0.3 m off their true point; those were younger (54 %
    /// seen fewer than 8 times, against 27 % of the rest) and less certain (75 % with a sigma
    /// over 8 cm, against 36 %).
    pub obstacle_min_seen: u32,
    /// See `obstacle_min_seen`: the largest longest-axis 1-sigma of an obstacle vertex, metres.
    pub obstacle_max_sigma: f64,
}

impl Default for SurfaceParams {
    fn default() -> Self {
        SurfaceParams {
            min_seen: 3,
            max_sigma: 0.15,
            floor_tolerance: 0.05,
            max_tilt_deg: 20.0,
            seed_ahead: 2.5,
            seed_radius: 1.5,
            obstacle_min_seen: 8,
            obstacle_max_sigma: 0.08,
        }
    }
}

/// A point of the surface.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SurfaceVertex {
    /// The track's id.
    pub id: u64,
    /// Its image position (pixels) and world position (metres).
    pub px: [f64; 2],
    /// Its world position, metres.
    pub p: [f64; 3],
    /// Its position's longest 1-sigma and its height's 1-sigma, metres.
    pub sigma: f64,
    /// Its height's 1-sigma, metres.
    pub sigma_z: f64,
    /// Frames it has been matched in.
    pub seen: u32,
    /// On the floor plane (see [`SurfaceParams::floor_tolerance`]).
    pub floor: bool,
}

/// A triangle of the surface.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Facet {
    /// Indices into [`Surface::vertices`], counter-clockwise in the image.
    pub v: [usize; 3],
    /// Unit normal in the world, pointing up (z ≥ 0).
    pub normal: [f64; 3],
    /// Close to the floor plane.
    pub floor: bool,
    /// In the drivable region.
    pub drivable: bool,
}

/// The triangulated surface of one frame.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Surface {
    /// The vertices: DROID's points that took part.
    pub vertices: Vec<SurfaceVertex>,
    /// The triangles over the vertices.
    pub facets: Vec<Facet>,
}

struct Site {
    x: f64,
    y: f64,
    index: usize,
}

impl HasPosition for Site {
    type Scalar = f64;
    fn position(&self) -> spade::Point2<f64> {
        spade::Point2::new(self.x, self.y)
    }
}

impl Surface {
    /// The surface of the visible `tracks` that qualify, seen from a camera at
    /// `camera` (world) looking along `forward` (world, its floor-plane part is used).
    pub fn build(
        tracks: &[Track],
        camera: [f64; 3],
        forward: [f64; 3],
        params: &SurfaceParams,
    ) -> Surface {
        let mut vertices = Vec::new();
        for t in tracks {
            if !t.visible || t.seen < params.min_seen {
                continue;
            }
            let Some((p, cov)) = t.estimate() else {
                continue;
            };
            let sigma = cov.symmetric_eigenvalues().max().max(0.0).sqrt();
            if sigma.is_nan() || sigma > params.max_sigma {
                continue;
            }
            let sigma_z = cov[(2, 2)].max(0.0).sqrt();
            vertices.push(SurfaceVertex {
                id: t.id,
                px: t.px,
                p: [p.x, p.y, p.z],
                sigma,
                sigma_z,
                seen: t.seen,
                floor: p.z.abs() <= params.floor_tolerance + 2.0 * sigma_z,
            });
        }
        let sites: Vec<Site> = vertices
            .iter()
            .enumerate()
            .map(|(index, v)| Site {
                x: v.px[0],
                y: v.px[1],
                index,
            })
            .collect();
        let Ok(dt) = DelaunayTriangulation::<Site>::bulk_load_stable(sites) else {
            // Only a non-finite position fails, and positions are finite here; an empty surface
            // all the same rather than a panic.
            return Surface {
                vertices,
                facets: Vec::new(),
            };
        };
        let cos_tilt = params.max_tilt_deg.to_radians().cos();
        let mut facets: Vec<Facet> = dt
            .inner_faces()
            .map(|f| {
                let v = f.vertices().map(|h| h.data().index);
                let q = v.map(|i| Point3::from(vertices[i].p));
                let n = (q[1] - q[0]).cross(&(q[2] - q[0]));
                let n = if n.z < 0.0 { -n } else { n };
                let n = n.try_normalize(1e-12).unwrap_or(Vector3::z());
                let floor = v.iter().all(|&i| vertices[i].floor) && n.z >= cos_tilt;
                Facet {
                    v,
                    normal: [n.x, n.y, n.z],
                    floor,
                    drivable: false,
                }
            })
            .collect();
        // Facets sharing an edge (a BTreeMap, so the closure's order never depends on hashing).
        let mut by_edge: BTreeMap<(usize, usize), Vec<usize>> = BTreeMap::new();
        for (fi, f) in facets.iter().enumerate() {
            for e in 0..3 {
                let (a, b) = (f.v[e], f.v[(e + 1) % 3]);
                by_edge.entry((a.min(b), a.max(b))).or_default().push(fi);
            }
        }
        // The seed: the floor facet under the point ahead, else the floor facet nearest it.
        let fw = Vector3::new(forward[0], forward[1], 0.0)
            .try_normalize(1e-9)
            .unwrap_or(Vector3::x());
        let ahead = [
            camera[0] + params.seed_ahead * fw.x,
            camera[1] + params.seed_ahead * fw.y,
        ];
        let under =
            |f: &Facet| in_triangle(f.v.map(|i| [vertices[i].p[0], vertices[i].p[1]]), ahead);
        let centroid_d2 = |f: &Facet| {
            let c = f.v.iter().fold([0.0; 2], |c, &i| {
                [c[0] + vertices[i].p[0] / 3.0, c[1] + vertices[i].p[1] / 3.0]
            });
            (c[0] - ahead[0]).powi(2) + (c[1] - ahead[1]).powi(2)
        };
        let seed = facets.iter().position(|f| f.floor && under(f)).or_else(|| {
            facets
                .iter()
                .enumerate()
                .filter(|(_, f)| f.floor)
                .map(|(i, f)| (i, centroid_d2(f)))
                .filter(|(_, d2)| *d2 <= params.seed_radius * params.seed_radius)
                .min_by(|a, b| a.1.total_cmp(&b.1))
                .map(|(i, _)| i)
        });
        if let Some(s) = seed {
            let mut stack = vec![s];
            facets[s].drivable = true;
            while let Some(fi) = stack.pop() {
                let f = facets[fi];
                for e in 0..3 {
                    let (a, b) = (f.v[e], f.v[(e + 1) % 3]);
                    for &g in &by_edge[&(a.min(b), a.max(b))] {
                        if facets[g].floor && !facets[g].drivable {
                            facets[g].drivable = true;
                            stack.push(g);
                        }
                    }
                }
            }
        }
        Surface { vertices, facets }
    }

    /// The vertices that stand off the floor and belong to a facet outside the drivable region,
    /// seen often and certain enough ([`SurfaceParams::obstacle_min_seen`],
    /// [`SurfaceParams::obstacle_max_sigma`]): the surface's obstacle evidence.
    pub fn obstacle_vertices(&self, params: &SurfaceParams) -> Vec<usize> {
        let mut mark = vec![false; self.vertices.len()];
        for f in self.facets.iter().filter(|f| !f.drivable) {
            for &i in &f.v {
                let v = &self.vertices[i];
                mark[i] |= !v.floor
                    && v.seen >= params.obstacle_min_seen
                    && v.sigma <= params.obstacle_max_sigma;
            }
        }
        (0..self.vertices.len()).filter(|&i| mark[i]).collect()
    }

    /// The vertices of drivable facets: floor the camera saw.
    pub fn drivable_vertices(&self) -> Vec<usize> {
        let mut mark = vec![false; self.vertices.len()];
        for f in self.facets.iter().filter(|f| f.drivable) {
            for &i in &f.v {
                mark[i] = true;
            }
        }
        (0..self.vertices.len()).filter(|&i| mark[i]).collect()
    }

    /// Whether image pixel `px` lies in a drivable facet, a facet not drivable, or outside the
    /// triangulation (None). A linear scan, for evaluation and pictures.
    pub fn classify(&self, px: [f64; 2]) -> Option<bool> {
        self.facets
            .iter()
            .find_map(|f| in_triangle(f.v.map(|i| self.vertices[i].px), px).then_some(f.drivable))
    }
}

/// Whether `p` lies in the triangle `q` (on its edges included), whichever its winding.
pub fn in_triangle(q: [[f64; 2]; 3], p: [f64; 2]) -> bool {
    let side =
        |a: [f64; 2], b: [f64; 2]| (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0]);
    let s = [side(q[0], q[1]), side(q[1], q[2]), side(q[2], q[0])];
    s.iter().all(|&x| x >= 0.0) || s.iter().all(|&x| x <= 0.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::perception::droid::{Description, Pinhole, PointFilter};
    use crate::perception::image::ImageF32;
    use nalgebra::{Isometry3, Matrix3};

    /// A track at a known world point with a tight covariance, seen from a camera at the origin
    /// looking along +x at height 1.
    fn track(id: u64, p: [f64; 3]) -> Track {
        let k = Pinhole {
            fx: 500.0,
            fy: 500.0,
            cx: 320.0,
            cy: 240.0,
        };
        let r = nalgebra::Rotation3::from_matrix_unchecked(Matrix3::new(
            0.0, 0.0, 1.0, //
            -1.0, 0.0, 0.0, //
            0.0, -1.0, 0.0,
        ));
        let cam = Isometry3::from_parts(
            nalgebra::Translation3::new(0.0, 0.0, 1.0),
            nalgebra::UnitQuaternion::from_rotation_matrix(&r),
        );
        let c = cam.inverse() * Point3::from(p);
        let px = [k.fx * c.x / c.z + k.cx, k.fy * c.y / c.z + k.cy];
        let filter = PointFilter::from_stereo(&k, cam, px, 0.1, c.z, 0.001);
        let mut img = ImageF32::new(16, 16);
        img.data
            .iter_mut()
            .enumerate()
            .for_each(|(i, v)| *v = i as f32);
        let mut t = Track::new(
            id,
            filter,
            Description::of(&img, 8.0, 8.0).expect("textured"),
            px,
            true,
            0,
        );
        t.seen = 10;
        t
    }

    /// A floor grid in front of the camera with a box standing on it to the right: the drivable
    /// region is the floor facets connected to the one ahead, the box's off-floor points are the
    /// obstacle vertices.
    #[test]
    fn the_drivable_region_is_the_floor_reached_from_ahead() {
        let mut tracks = Vec::new();
        let mut id = 0;
        for i in 0..8 {
            for j in -3..=3 {
                tracks.push(track(id, [2.0 + 0.8 * i as f64, 0.5 * j as f64, 0.0]));
                id += 1;
            }
        }
        // A box front face at x = 4, y in [-1.6, -1.0], up to 0.8 m.
        for (y, z) in [
            (-1.6, 0.4),
            (-1.0, 0.4),
            (-1.6, 0.8),
            (-1.0, 0.8),
            (-1.3, 0.6),
        ] {
            tracks.push(track(id, [4.0, y, z]));
            id += 1;
        }
        let s = Surface::build(
            &tracks,
            [0.0, 0.0, 1.0],
            [1.0, 0.0, 0.0],
            &SurfaceParams::default(),
        );
        assert_eq!(s.vertices.len(), tracks.len());
        let box_ids: Vec<u64> = (56..61).collect();
        let obstacles: Vec<u64> = s
            .obstacle_vertices(&SurfaceParams::default())
            .iter()
            .map(|&i| s.vertices[i].id)
            .collect();
        assert_eq!(obstacles, box_ids);
        let drivable = s.facets.iter().filter(|f| f.drivable).count();
        let floor = s.facets.iter().filter(|f| f.floor).count();
        assert!(
            drivable > 20,
            "{drivable} drivable of {} facets",
            s.facets.len()
        );
        for f in &s.facets {
            assert!(!f.drivable || f.floor, "a drivable facet off the floor");
            let on_box = f.v.iter().any(|&i| box_ids.contains(&s.vertices[i].id));
            assert!(
                !(on_box && f.floor),
                "a facet with a box point on the floor"
            );
        }
        // The image point straight ahead on the floor is drivable; the box's face is not.
        assert_eq!(s.classify([320.0, 240.0 + 500.0 / 3.0]), Some(true));
        println!(
            "{drivable} drivable, {floor} floor, {} facets",
            s.facets.len()
        );
    }
}
