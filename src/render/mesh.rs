//! Triangle meshes of a world for the renderer: every wall, rack, pallet, box, target and mover,
//! and the floor, with normals, metric texture coordinates and an instance id per triangle.

use bytemuck::{Pod, Zeroable};

use super::materials::Material;
use crate::math::Pose2;
use crate::world::{Solid, SolidKind, Target, World};

/// Largest side of a mesh cell, metres.
pub const CELL: f64 = 1.0;

/// Instance id of pixels that see nothing.
pub const ID_NONE: u32 = 0;
/// Instance id of the floor.
pub const ID_FLOOR: u32 = 1;
/// Bit set in the instance id of a bar-code target; the low bits are its bar-code id.
pub const ID_TARGET_BIT: u32 = 0x8000_0000;

/// A walking person's stride (metres per full gait cycle).
pub const PERSON_STRIDE: f64 = 1.4;

/// Instance id of the `i`-th simulator thing (factory solids, then unexpected, then movers).
pub fn thing_id(i: usize) -> u32 {
    2 + i as u32
}

#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable, PartialEq)]
/// One vertex as the GPU reads it (`#[repr(C)]`, world frame).
pub struct Vertex {
    /// Position in the world frame, metres.
    pub position: [f32; 3],
    /// Unit outward normal, world frame.
    pub normal: [f32; 3],
    /// Texture coordinates along the surface, metres (metric, so one tile covers the material's
    /// `tile_metres`).
    pub uv: [f32; 2],
    /// Texture layer (the material).
    pub layer: u32,
    /// Instance id written to the id image (see the `ID_*` constants).
    pub id: u32,
}

impl Vertex {
    /// An all-zero vertex.
    pub fn zeroed_vertex() -> Vertex {
        Vertex::zeroed()
    }
}

#[derive(Default, Clone)]
/// An indexed triangle mesh.
pub struct Mesh {
    /// The vertices.
    pub vertices: Vec<Vertex>,
    /// Three indices into `vertices` per triangle.
    pub indices: Vec<u32>,
}

impl Mesh {
    /// A planar quad (corners counter-clockwise seen from outside), subdivided into cells of at
    /// most [`CELL`] metres so per-vertex lighting stays smooth.
    fn quad(&mut self, p: [[f64; 3]; 4], n: [f64; 3], uv: [[f64; 2]; 4], layer: u32, id: u32) {
        let len = |a: [f64; 3], b: [f64; 3]| {
            ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2) + (b[2] - a[2]).powi(2)).sqrt()
        };
        let nu = ((len(p[0], p[1]) / CELL).ceil() as usize).clamp(1, 64);
        let nv = ((len(p[1], p[2]) / CELL).ceil() as usize).clamp(1, 64);
        let base = self.vertices.len() as u32;
        for j in 0..=nv {
            let t = j as f64 / nv as f64;
            for i in 0..=nu {
                let s = i as f64 / nu as f64;
                // Bilinear in the quad's corners (exact for the planar parallelograms used here).
                let w = [(1.0 - s) * (1.0 - t), s * (1.0 - t), s * t, (1.0 - s) * t];
                let mut pos = [0.0f64; 3];
                let mut tex = [0.0f64; 2];
                for k in 0..4 {
                    for c in 0..3 {
                        pos[c] += w[k] * p[k][c];
                    }
                    tex[0] += w[k] * uv[k][0];
                    tex[1] += w[k] * uv[k][1];
                }
                self.vertices.push(Vertex {
                    position: [pos[0] as f32, pos[1] as f32, pos[2] as f32],
                    normal: [n[0] as f32, n[1] as f32, n[2] as f32],
                    uv: [tex[0] as f32, tex[1] as f32],
                    layer,
                    id,
                });
            }
        }
        let row = nu as u32 + 1;
        for j in 0..nv as u32 {
            for i in 0..nu as u32 {
                let a = base + j * row + i;
                self.indices
                    .extend_from_slice(&[a, a + 1, a + row + 1, a, a + row + 1, a + row]);
            }
        }
    }

    /// An oriented box: four sides, the top, and the underside of one off the floor (one on the
    /// floor has none: it is never seen). Every face is counter-clockwise seen from outside, as
    /// the renderer's back-face culling needs.
    pub fn add_solid(&mut self, s: &Solid, pose: Pose2, material: Material, id: u32) {
        let tile = material.tile_metres();
        let layer = material.layer();
        let [hx, hy, hz] = s.half;
        let z0 = s.center[2] - hz;
        let z1 = s.center[2] + hz;
        let corner = |x: f64, y: f64| pose.transform_point([x, y]);
        // Footprint corners counter-clockwise from (+x, +y).
        let c = [
            corner(hx, hy),
            corner(-hx, hy),
            corner(-hx, -hy),
            corner(hx, -hy),
        ];
        // Side faces: from corner k to k+1 seen from outside, u along the face, v down from the top.
        let mut u0 = 0.0;
        for k in 0..4 {
            let (a, b) = (c[(k + 3) % 4], c[k]);
            let len = (b[0] - a[0]).hypot(b[1] - a[1]);
            let n = [(b[1] - a[1]) / len, -(b[0] - a[0]) / len, 0.0];
            let (ua, ub) = (u0 / tile, (u0 + len) / tile);
            let (vt, vb) = (0.0, (z1 - z0) / tile);
            self.quad(
                [
                    [a[0], a[1], z0],
                    [b[0], b[1], z0],
                    [b[0], b[1], z1],
                    [a[0], a[1], z1],
                ],
                n,
                [[ua, vb], [ub, vb], [ub, vt], [ua, vt]],
                layer,
                id,
            );
            u0 += len;
        }
        let top = [c[3], c[0], c[1], c[2]];
        self.quad(
            top.map(|p| [p[0], p[1], z1]),
            [0.0, 0.0, 1.0],
            top.map(|p| [p[0] / tile, p[1] / tile]),
            layer,
            id,
        );
        if z0 > 0.0 {
            let bottom = [c[3], c[2], c[1], c[0]];
            self.quad(
                bottom.map(|p| [p[0], p[1], z0]),
                [0.0, 0.0, -1.0],
                bottom.map(|p| [p[0] / tile, p[1] / tile]),
                layer,
                id,
            );
        }
    }

    /// A walking person in the box `s` at `pose` (x ahead): two legs, a torso in `material`,
    /// two arms and a head. The legs and arms swing opposite each other with a stride of
    /// [`PERSON_STRIDE`] m; the gait's phase is the distance along the heading
    /// (`x cos yaw + y sin yaw`), so a person standing still stands with still legs and one
    /// walking straight steps in time with its speed.
    pub fn add_person(&mut self, s: &Solid, pose: Pose2, material: Material, id: u32) {
        let [hl, hw, hh] = s.half;
        let (l, w, h) = (2.0 * hl, 2.0 * hw, 2.0 * hh);
        let along = pose.x * pose.yaw.cos() + pose.y * pose.yaw.sin();
        let phase = (2.0 * std::f64::consts::PI * along / PERSON_STRIDE).sin();
        let swing = 0.3 * l * phase;
        let z0 = s.center[2] - hh;
        let leg_h = 0.48 * h;
        let torso = [0.55 * l, 0.7 * w, 0.34 * h];
        let mut part = |dx: f64, dy: f64, size: [f64; 3], z_bottom: f64, m: Material| {
            let c = pose.transform_point([dx, dy]);
            let solid = Solid {
                center: [c[0], c[1], z_bottom + 0.5 * size[2]],
                half: [0.5 * size[0], 0.5 * size[1], 0.5 * size[2]],
                yaw: pose.yaw,
                ..s.clone()
            };
            self.add_solid(&solid, Pose2::new(c[0], c[1], pose.yaw), m, id);
        };
        let leg = [0.35 * l, 0.26 * w, leg_h];
        part(swing, 0.22 * w, leg, z0, Material::MatteDark);
        part(-swing, -0.22 * w, leg, z0, Material::MatteDark);
        part(0.0, 0.0, torso, z0 + leg_h, material);
        let arm = [0.25 * l, 0.14 * w, 0.36 * h];
        let arm_z = z0 + leg_h + torso[2] - arm[2];
        part(-0.7 * swing, 0.42 * w, arm, arm_z, Material::MatteLight);
        part(0.7 * swing, -0.42 * w, arm, arm_z, Material::MatteLight);
        let head = [0.5 * l, 0.4 * w, h - leg_h - torso[2]];
        part(0.0, 0.0, head, z0 + leg_h + torso[2], Material::MatteLight);
    }

    /// A bar-code target: a small square column of the bar-code material at the surveyed point.
    pub fn add_target(&mut self, t: &Target) {
        let s = Solid {
            kind: crate::world::SolidKind::Wall,
            center: [t.position[0], t.position[1], t.height],
            half: [0.05, 0.05, 0.15],
            yaw: 0.0,
            material: "barcode".into(),
        };
        self.add_solid(
            &s,
            Pose2::new(t.position[0], t.position[1], 0.0),
            Material::Barcode,
            ID_TARGET_BIT | t.id,
        );
    }

    /// The static scene of a world: floor, factory solids, unexpected obstacles, targets (movers
    /// are added per frame with [`Mesh::add_solid`]).
    pub fn static_scene(world: &World) -> Mesh {
        let mut m = Mesh::default();
        // The walls after the other solids: they bound the floor, so from inside they are
        // behind whatever stands in front of them, and their fragments there fail the depth
        // test before they are shaded (bench_hall `--perception off` ran 4-8 % faster so,
        // docs/BENCHMARKS.md). Each solid keeps its instance id.
        let solids: Vec<(usize, &Solid)> = world
            .factory
            .solids
            .iter()
            .chain(&world.unexpected)
            .enumerate()
            .collect();
        let is_wall = |s: &Solid| s.kind == SolidKind::Wall;
        let walls_last = solids
            .iter()
            .filter(|(_, s)| !is_wall(s))
            .chain(solids.iter().filter(|(_, s)| is_wall(s)));
        for &(i, s) in walls_last {
            let pose = Pose2::new(s.center[0], s.center[1], s.yaw);
            m.add_solid(s, pose, Material::from_name(&s.material), thing_id(i));
        }
        for t in &world.factory.targets {
            m.add_target(t);
        }
        // The floor last: where a solid stands in front of it, its fragments fail the depth
        // test before they are shaded.
        let f = &world.factory.floor;
        let mat = Material::from_name(&f.material);
        let tile = mat.tile_metres();
        let p = [
            [f.min[0], f.min[1]],
            [f.max[0], f.min[1]],
            [f.max[0], f.max[1]],
            [f.min[0], f.max[1]],
        ];
        m.quad(
            p.map(|q| [q[0], q[1], 0.0]),
            [0.0, 0.0, 1.0],
            p.map(|q| [q[0] / tile, q[1] / tile]),
            mat.layer(),
            ID_FLOOR,
        );
        m
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::SolidKind;

    /// The triangles' winding normals ((b - a) x (c - a)) of `m`, each with its centroid.
    fn faces(m: &Mesh) -> Vec<([f64; 3], [f64; 3])> {
        m.indices
            .chunks_exact(3)
            .map(|t| {
                let p = |i: u32| m.vertices[i as usize].position.map(f64::from);
                let (a, b, c) = (p(t[0]), p(t[1]), p(t[2]));
                let (u, v) = (
                    [b[0] - a[0], b[1] - a[1], b[2] - a[2]],
                    [c[0] - a[0], c[1] - a[1], c[2] - a[2]],
                );
                let n = [
                    u[1] * v[2] - u[2] * v[1],
                    u[2] * v[0] - u[0] * v[2],
                    u[0] * v[1] - u[1] * v[0],
                ];
                let centroid = [0, 1, 2].map(|k| (a[k] + b[k] + c[k]) / 3.0);
                (n, centroid)
            })
            .collect()
    }

    /// bench_hall and the instance id of each of its static scene's triangles, in draw order.
    fn bench_hall_triangle_ids() -> (World, Vec<u32>) {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("worlds/bench_hall.toml");
        let world = World::load(&path).expect("bench_hall loads");
        let m = Mesh::static_scene(&world);
        let ids = m
            .indices
            .chunks_exact(3)
            .map(|t| m.vertices[t[0] as usize].id)
            .collect();
        (world, ids)
    }

    /// The floor is the static scene's last triangles, after every solid and target: drawn
    /// last, its fragments behind a solid fail the depth test before they are shaded
    /// (bench_hall `--perception off` ran 11 % faster so, docs/BENCHMARKS.md).
    #[test]
    fn the_floor_is_drawn_after_everything_on_it() {
        let (_, ids) = bench_hall_triangle_ids();
        let first_floor = ids.iter().position(|&id| id == ID_FLOOR).expect("a floor");
        assert!(first_floor > 0, "something besides the floor");
        assert!(
            ids[first_floor..].iter().all(|&id| id == ID_FLOOR),
            "a triangle of another solid after the floor's first"
        );
    }

    /// The walls come after every other solid (and before the targets and the floor): from
    /// inside the hall they are behind the rest, so drawn after it their hidden fragments fail
    /// the depth test before they are shaded.
    #[test]
    fn the_walls_are_drawn_after_the_other_solids() {
        let (world, ids) = bench_hall_triangle_ids();
        let wall_ids: std::collections::BTreeSet<u32> = world
            .factory
            .solids
            .iter()
            .enumerate()
            .filter(|(_, s)| s.kind == SolidKind::Wall)
            .map(|(i, _)| thing_id(i))
            .collect();
        let solid_ids: std::collections::BTreeSet<u32> = (0..world.factory.solids.len()
            + world.unexpected.len())
            .map(thing_id)
            .collect();
        assert!(!wall_ids.is_empty() && wall_ids.len() < solid_ids.len());
        let solids: Vec<bool> = ids
            .iter()
            .filter(|id| solid_ids.contains(id))
            .map(|id| wall_ids.contains(id))
            .collect();
        let first_wall = solids.iter().position(|&w| w).expect("a wall");
        assert!(first_wall > 0, "a solid besides the walls");
        assert!(
            solids[first_wall..].iter().all(|&w| w),
            "a triangle of another solid after the first wall's"
        );
    }

    #[test]
    fn every_face_of_a_solid_winds_counter_clockwise_seen_from_outside() {
        // One on the floor (no underside) and one off it (with one), turned, 3 m long so that
        // its faces are subdivided.
        for (z, faces_expected) in [(0.5, 5), (1.2, 6)] {
            let s = Solid {
                kind: SolidKind::Wall,
                center: [2.0, -1.0, z],
                half: [1.5, 0.4, 0.5],
                yaw: 0.7,
                material: "crate_wood".into(),
            };
            let mut m = Mesh::default();
            m.add_solid(
                &s,
                Pose2::new(2.0, -1.0, 0.7),
                Material::from_name(&s.material),
                7,
            );
            let mut directions = std::collections::BTreeSet::new();
            for (n, c) in faces(&m) {
                let out = [c[0] - s.center[0], c[1] - s.center[1], c[2] - s.center[2]];
                let dot = n[0] * out[0] + n[1] * out[1] + n[2] * out[2];
                assert!(dot > 0.0, "a triangle at {c:?} faces into the solid");
                let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
                directions.insert(n.map(|v| (v / len * 100.0).round() as i64));
            }
            assert_eq!(
                directions.len(),
                faces_expected,
                "faces of the solid at z = {z}"
            );
            let down = directions.iter().any(|d| d[2] == -100);
            assert_eq!(down, z - 0.5 > 0.0, "an underside only off the floor");
        }
        // The floor faces up.
        let mut m = Mesh::default();
        m.quad(
            [
                [0.0, 0.0, 0.0],
                [3.0, 0.0, 0.0],
                [3.0, 2.0, 0.0],
                [0.0, 2.0, 0.0],
            ],
            [0.0, 0.0, 1.0],
            [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]],
            0,
            ID_FLOOR,
        );
        assert!(faces(&m).iter().all(|(n, _)| n[2] > 0.0));
    }
}
