//! Where the robot could truly have gone: a search on the true occupancy (the factory's solids,
//! the unexpected boxes, the movers where they stand) for the robot's real rectangular
//! footprint, kept `clearance` away from every solid. Evaluation only: the verdict uses it to
//! confirm that a goal the stack gave up on really is unreachable, and the summary to measure
//! the path's efficiency against the shortest collision-free path.
//!
//! The search is the navigator's own lattice A* (`nav::lattice`: 16 headings, one lattice step
//! along the heading or a turn on the spot to the next one), here on 5 cm cells of the truth,
//! forward and back, with the path's length as its cost; each pose and each turn is checked
//! against the truth. Lengths are over-estimated by at most 2.7 %
//! (the 16-direction lattice against a straight line) and by the 2.5 cm snap of the start.
//!
//! A pose is free when every point of the footprint's outline, sampled every 2 cm, is more than
//! `clearance + 1 cm` from every solid (exact point-to-box distances, through a distance field on
//! 2.5 cm nodes with the exact distance wherever the field cannot decide): by the triangle
//! inequality the footprint is then at least `clearance` from everything. Conservative by at most
//! 1 cm. An obstacle cannot jump inside the outline between two checked poses, since no lattice
//! step or turn moves the outline by more than 11 cm and every world's clearance is at least
//! 0.1 m (and the solids are at least 5 cm thick).

use crate::math::Pose2;
use crate::nav::lattice::{Clearance, Footprint, Lattice, LatticeParams};
use crate::robot::RobotModel;
use crate::world::{Solid, World};

/// Lattice cell, metres.
const CELL: f64 = 0.05;
/// Distance-field node spacing, metres.
const NODE: f64 = 0.025;
/// Outline sample spacing, metres; the test's margin is half of it.
const SAMPLE: f64 = 0.02;
/// The distance field is exact up to this (metres); farther is "far".
const FIELD_CAP: f64 = 2.0;
/// A tiny cost per turn, so among equally long paths the one with fewer turns wins.
const TURN_COST: f64 = 1e-4;

/// An oriented box on the floor plan.
#[derive(Debug, Clone, Copy)]
struct Rect {
    pose: Pose2,
    half: [f64; 2],
}

impl Rect {
    fn from_solid(s: &Solid) -> Rect {
        Rect {
            pose: Pose2::new(s.center[0], s.center[1], s.yaw),
            half: [s.half[0], s.half[1]],
        }
    }

    fn distance(&self, p: [f64; 2]) -> f64 {
        let l = self.pose.inverse_transform_point(p);
        let dx = (l[0].abs() - self.half[0]).max(0.0);
        let dy = (l[1].abs() - self.half[1]).max(0.0);
        dx.hypot(dy)
    }
}

/// The true floor plan as the robot's chassis meets it.
pub struct TrueOccupancy {
    rects: Vec<Rect>,
    floor_min: [f64; 2],
    floor_max: [f64; 2],
    /// Distance to the nearest solid at each node (capped at `FIELD_CAP`).
    field: Vec<f32>,
    nx: usize,
    ny: usize,
}

impl TrueOccupancy {
    /// The world's factory solids and unexpected boxes, and the movers at the given poses (by
    /// mover index), that reach into the height the robot occupies.
    pub fn new(world: &World, robot: &RobotModel, movers: &[Pose2]) -> TrueOccupancy {
        let top = std::iter::once(&robot.chassis)
            .chain(&robot.body)
            .map(|b| b.center.z + b.half.z)
            .fold(0.0, f64::max);
        let reaches = |s: &Solid| s.center[2] - s.half[2] < top && s.center[2] + s.half[2] > 0.01;
        let mut rects: Vec<Rect> = world
            .factory
            .solids
            .iter()
            .chain(&world.unexpected)
            .filter(|s| reaches(s))
            .map(Rect::from_solid)
            .collect();
        for (m, pose) in world.movers.iter().zip(movers) {
            if reaches(&m.solid) {
                rects.push(Rect {
                    pose: *pose,
                    half: [m.solid.half[0], m.solid.half[1]],
                });
            }
        }
        let floor = &world.factory.floor;
        let nx = ((floor.max[0] - floor.min[0]) / NODE).ceil() as usize + 1;
        let ny = ((floor.max[1] - floor.min[1]) / NODE).ceil() as usize + 1;
        let mut field = vec![FIELD_CAP as f32; nx * ny];
        for r in &rects {
            // The nodes within FIELD_CAP of the box's bounding circle.
            let reach = r.half[0].hypot(r.half[1]) + FIELD_CAP;
            let lo = |c: f64, m: f64| (((c - reach - m) / NODE).floor().max(0.0)) as usize;
            let (x0, y0) = (lo(r.pose.x, floor.min[0]), lo(r.pose.y, floor.min[1]));
            let x1 =
                ((((r.pose.x + reach - floor.min[0]) / NODE).ceil()).max(0.0) as usize).min(nx - 1);
            let y1 =
                ((((r.pose.y + reach - floor.min[1]) / NODE).ceil()).max(0.0) as usize).min(ny - 1);
            for iy in y0..=y1 {
                for ix in x0..=x1 {
                    let p = [
                        floor.min[0] + ix as f64 * NODE,
                        floor.min[1] + iy as f64 * NODE,
                    ];
                    let d = r.distance(p) as f32;
                    let f = &mut field[iy * nx + ix];
                    if d < *f {
                        *f = d;
                    }
                }
            }
        }
        TrueOccupancy {
            rects,
            floor_min: floor.min,
            floor_max: floor.max,
            field,
            nx,
            ny,
        }
    }

    /// Distance from a floor point to the floor's edge (negative outside).
    fn edge_distance(&self, p: [f64; 2]) -> f64 {
        (p[0] - self.floor_min[0])
            .min(self.floor_max[0] - p[0])
            .min(p[1] - self.floor_min[1])
            .min(self.floor_max[1] - p[1])
    }

    /// Exact distance from a floor point to the nearest solid (the floor's edge counts as one).
    pub fn distance(&self, p: [f64; 2]) -> f64 {
        let edge = self.edge_distance(p);
        self.rects
            .iter()
            .map(|r| r.distance(p))
            .fold(edge, f64::min)
    }

    /// Is the point farther than `d` from every solid and from the floor's edge?
    fn clear_of(&self, p: [f64; 2], d: f64) -> bool {
        let edge = self.edge_distance(p);
        if edge <= d {
            return false;
        }
        let fx = (p[0] - self.floor_min[0]) / NODE;
        let fy = (p[1] - self.floor_min[1]) / NODE;
        let (ix, iy) = (fx.round() as usize, fy.round() as usize);
        let node = self.field[iy.min(self.ny - 1) * self.nx + ix.min(self.nx - 1)] as f64;
        // The field is 1-Lipschitz: the point is within half a node diagonal of its node.
        let slack = NODE * std::f64::consts::FRAC_1_SQRT_2 + 1e-6;
        if node >= FIELD_CAP - 1e-6 && d < FIELD_CAP - slack {
            return true;
        }
        if node - slack > d {
            return true;
        }
        if node + slack <= d {
            return false;
        }
        self.rects.iter().all(|r| r.distance(p) > d)
    }
}

/// The robot's chassis outline, sampled every 2 cm.
pub fn footprint(robot: &RobotModel) -> Footprint {
    Footprint::of(robot, SAMPLE)
}

/// The shortest collision-free path the search found, or why none.
#[derive(Debug, Clone, PartialEq)]
pub struct TruePath {
    /// Its length, metres (the lattice's, at most 2.7 % over the continuous one).
    pub length: f64,
    /// The pose it ends in, inside the goal region.
    pub end: Pose2,
}

/// The lattice search (`nav::lattice`) on one occupancy for one footprint and clearance,
/// forward and back.
pub struct Search<'a> {
    occ: &'a TrueOccupancy,
    foot: &'a Footprint,
    params: LatticeParams,
    lattice: Lattice,
}

impl<'a> Search<'a> {
    /// A search on `occ` for `foot`, keeping `clearance` metres from every obstacle.
    pub fn new(occ: &'a TrueOccupancy, foot: &'a Footprint, clearance: f64) -> Search<'a> {
        Search {
            occ,
            foot,
            params: LatticeParams {
                margin: clearance + 0.5 * SAMPLE,
                reverse: true,
                turn_cost: TURN_COST,
                escape_weight: None,
            },
            lattice: Lattice::default(),
        }
    }

    /// The shortest path from `start` to within `tolerance` of `goal` (A* on the lattice). The
    /// start pose itself is taken as given (the robot is there); every other pose is checked.
    pub fn shortest(&mut self, start: Pose2, goal: [f64; 2], tolerance: f64) -> Option<TruePath> {
        let p = self
            .lattice
            .search(self.occ, self.foot, self.params, start, goal, tolerance)?;
        Some(TruePath {
            length: p.cost,
            end: p.end(),
        })
    }
}

impl Clearance for TrueOccupancy {
    fn size(&self) -> (usize, usize) {
        (
            ((self.floor_max[0] - self.floor_min[0]) / CELL).floor() as usize,
            ((self.floor_max[1] - self.floor_min[1]) / CELL).floor() as usize,
        )
    }

    fn centre(&self, ix: usize, iy: usize) -> [f64; 2] {
        [
            self.floor_min[0] + (ix as f64 + 0.5) * CELL,
            self.floor_min[1] + (iy as f64 + 0.5) * CELL,
        ]
    }

    fn cell_of(&self, p: [f64; 2]) -> Option<(usize, usize)> {
        let (nx, ny) = self.size();
        let fx = ((p[0] - self.floor_min[0]) / CELL).floor();
        let fy = ((p[1] - self.floor_min[1]) / CELL).floor();
        (fx >= 0.0 && fy >= 0.0 && (fx as usize) < nx && (fy as usize) < ny)
            .then_some((fx as usize, fy as usize))
    }

    fn clear_of(&self, p: [f64; 2], d: f64) -> bool {
        TrueOccupancy::clear_of(self, p, d)
    }

    fn distance(&self, p: [f64; 2]) -> f64 {
        self.distance_capped(p)
    }
}

impl TrueOccupancy {
    /// The distance to the nearest solid or the floor's edge, exact where it is below
    /// `FIELD_CAP` (the field is read first; beyond its cap, "far" is enough).
    fn distance_capped(&self, p: [f64; 2]) -> f64 {
        let fx = (p[0] - self.floor_min[0]) / NODE;
        let fy = (p[1] - self.floor_min[1]) / NODE;
        if fx < 0.0 || fy < 0.0 {
            return 0.0;
        }
        let (ix, iy) = (fx.round() as usize, fy.round() as usize);
        if ix >= self.nx || iy >= self.ny {
            return 0.0;
        }
        let node = self.field[iy * self.nx + ix] as f64;
        let edge = self.edge_distance(p);
        if node >= FIELD_CAP - 1e-6 {
            return edge.min(FIELD_CAP);
        }
        self.distance(p)
    }
}

/// The shortest collision-free path through the mission's waypoints in order (each
/// intermediate one within `waypoint_radius`, the goal within the mission's tolerance), leg by
/// leg from where the last one ended. None if some leg has no path.
pub fn mission_path(
    search: &mut Search<'_>,
    start: Pose2,
    waypoints: &[[f64; 2]],
    goal_tolerance: f64,
    waypoint_radius: f64,
) -> Option<f64> {
    let mut from = start;
    let mut total = 0.0;
    for (i, wp) in waypoints.iter().enumerate() {
        let tol = if i + 1 == waypoints.len() {
            goal_tolerance
        } else {
            waypoint_radius
        };
        let leg = search.shortest(from, *wp, tol)?;
        total += leg.length;
        from = leg.end;
    }
    Some(total)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    fn world(extra: &str) -> World {
        let text = format!(
            r#"
name = "t"
description = "t"
[floor]
min = [0.0, 0.0]
max = [12.0, 6.0]
material = "floor_concrete"
[[factory.walls]]
from = [0.0, 0.0]
to = [12.0, 0.0]
[[factory.walls]]
from = [12.0, 0.0]
to = [12.0, 6.0]
[[factory.walls]]
from = [12.0, 6.0]
to = [0.0, 6.0]
[[factory.walls]]
from = [0.0, 6.0]
to = [0.0, 0.0]
[[factory.targets]]
id = 1
position = [0.1, 3.0]
height = 1.5
[[factory.targets]]
id = 2
position = [11.9, 3.0]
height = 1.5
[[factory.targets]]
id = 3
position = [6.0, 0.1]
height = 1.5
{extra}
[start]
pose = [2.0, 3.0, 0.0]
[mission]
waypoints = [[10.0, 3.0]]
[expect]
outcome = "reached"
within_s = 30.0
min_clearance = 0.2
max_position_error = 0.03
max_heading_error_deg = 1.0
"#
        );
        World::from_str(&text, Path::new("t.toml")).expect("test world")
    }

    fn robot() -> crate::robot::Robot {
        crate::robot::Robot::load(&RobotModel::default_path()).expect("robot")
    }

    fn path_through(extra: &str, clearance: f64) -> Option<TruePath> {
        let w = world(extra);
        let r = robot();
        let occ = TrueOccupancy::new(&w, &r, &[]);
        let foot = footprint(&r);
        let mut s = Search::new(&occ, &foot, clearance);
        s.shortest(w.start, [10.0, 3.0], 0.25)
    }

    #[test]
    fn an_open_room_gives_the_straight_line() {
        let p = path_through("", 0.2).expect("a path");
        // 8 m less the 0.25 m tolerance, on lattice cells.
        assert!((p.length - 7.75).abs() < 0.06, "{p:?}");
    }

    #[test]
    fn a_wall_with_a_gap_is_passed_only_where_the_footprint_fits() {
        // A wall across the room at x = 6 with a gap from y = 2.5 to y = 2.5 + w. The chassis
        // is 0.7 m wide: with 0.2 m clearance it needs 1.1 m.
        let wall = |gap: f64| {
            format!(
                r#"
[[unexpected.boxes]]
kind = "crate"
center = [6.0, 1.25]
size = [0.2, 2.5, 1.0]
[[unexpected.boxes]]
kind = "crate"
center = [6.0, {c}]
size = [0.2, {h}, 1.0]
"#,
                c = 2.5 + gap + 0.5 * (3.5 - gap),
                h = 3.5 - gap
            )
        };
        let wide = path_through(&wall(1.2), 0.2).expect("a 1.2 m gap passes");
        assert!(wide.length > 7.75 && wide.length < 8.5, "{wide:?}");
        assert!(
            path_through(&wall(1.05), 0.2).is_none(),
            "a 1.05 m gap passed"
        );
        // With no clearance asked, 0.75 m passes and 0.65 m does not.
        assert!(path_through(&wall(0.75), 0.0).is_some());
        assert!(path_through(&wall(0.65), 0.0).is_none());
    }

    #[test]
    fn a_room_too_narrow_to_turn_in_is_a_dead_end() {
        // A corridor along +x that the robot fits driving straight, closed at its far end; the
        // goal lies to the side past the closed end. The robot's 1.22 m turning circle does
        // not fit in the 0.9 m corridor, so it can back out but never turn.
        let extra = r#"
[[unexpected.boxes]]
kind = "crate"
center = [5.0, 2.35]
size = [6.0, 0.1, 1.0]
[[unexpected.boxes]]
kind = "crate"
center = [5.0, 3.65]
size = [6.0, 0.1, 1.0]
[[unexpected.boxes]]
kind = "crate"
center = [8.05, 3.0]
size = [0.1, 1.4, 1.0]
"#;
        let w = world(extra);
        let r = robot();
        let occ = TrueOccupancy::new(&w, &r, &[]);
        let foot = footprint(&r);
        let mut s = Search::new(&occ, &foot, 0.05);
        // From inside the corridor facing +x: out backwards, round the outside.
        let p = s
            .shortest(Pose2::new(5.0, 3.0, 0.0), [10.0, 3.0], 0.25)
            .expect("backing out");
        assert!(p.length > 8.0, "{p:?}");
        // Blocked at the goal side too: nothing.
        let mut closed = world(&format!(
            "{extra}\n[[unexpected.boxes]]\nkind = \"crate\"\ncenter = [1.95, 3.0]\nsize = [0.1, 1.4, 1.0]\n"
        ));
        closed.start = Pose2::new(5.0, 3.0, 0.0);
        let occ = TrueOccupancy::new(&closed, &r, &[]);
        let mut s = Search::new(&occ, &foot, 0.05);
        assert!(s.shortest(closed.start, [10.0, 3.0], 0.25).is_none());
    }
}
