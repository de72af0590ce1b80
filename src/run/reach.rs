//! Where the robot could truly have gone: a search on the true occupancy (the factory's solids,
//! the unexpected boxes, the movers where they stand) for the robot's real rectangular
//! footprint, kept `clearance` away from every solid. Evaluation only: the verdict uses it to
//! confirm that a goal the stack gave up on really is unreachable, and the summary to measure
//! the path's efficiency against the shortest collision-free path.
//!
//! The search runs on a lattice of 5 cm cells and 16 headings (the directions of the 16-connected
//! grid neighbours: 0°, 26.6°, 45°, ...). A differential-drive robot moves along its heading
//! (forward or back, one lattice step) or turns on the spot to the next heading; each pose
//! and each turn is checked against the truth. Lengths are over-estimated by at most 2.7 %
//! (the 16-direction lattice against a straight line) and by the 2.5 cm snap of the start.
//!
//! A pose is free when every point of the footprint's outline, sampled every 2 cm, is more than
//! `clearance + 1 cm` from every solid (exact point-to-box distances, through a distance field on
//! 2.5 cm nodes with the exact distance wherever the field cannot decide): by the triangle
//! inequality the footprint is then at least `clearance` from everything. Conservative by at most
//! 1 cm. An obstacle cannot jump inside the outline between two checked poses, since no lattice
//! step or turn moves the outline by more than 11 cm and every world's clearance is at least
//! 0.1 m (and the solids are at least 5 cm thick).

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use crate::math::Pose2;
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
/// Lattice step directions (dx, dy) in cells, counter-clockwise from +x.
const DIRS: [(i32, i32); 16] = [
    (1, 0),
    (2, 1),
    (1, 1),
    (1, 2),
    (0, 1),
    (-1, 2),
    (-1, 1),
    (-2, 1),
    (-1, 0),
    (-2, -1),
    (-1, -1),
    (-1, -2),
    (0, -1),
    (1, -2),
    (1, -1),
    (2, -1),
];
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

/// The robot's chassis outline, as points in the robot frame.
#[derive(Debug, Clone)]
pub struct Footprint {
    outline: Vec<[f64; 2]>,
    /// Radius of the largest circle about the robot origin inside the footprint, and of the
    /// smallest containing it.
    inscribed: f64,
    circumscribed: f64,
}

impl Footprint {
    /// The footprint of the robot's chassis.
    pub fn of(robot: &RobotModel) -> Footprint {
        let (xmin, xmax, hy) = robot.footprint();
        let mut outline = Vec::new();
        let corners = [[xmin, -hy], [xmax, -hy], [xmax, hy], [xmin, hy]];
        for k in 0..4 {
            let (a, b) = (corners[k], corners[(k + 1) % 4]);
            let len = (b[0] - a[0]).hypot(b[1] - a[1]);
            let n = (len / SAMPLE).ceil().max(1.0) as usize;
            for i in 0..n {
                let f = i as f64 / n as f64;
                outline.push([a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1])]);
            }
        }
        Footprint {
            outline,
            inscribed: robot.inscribed_radius(),
            circumscribed: robot.circumscribed_radius(),
        }
    }
}

/// The shortest collision-free path the search found, or why none.
#[derive(Debug, Clone, PartialEq)]
pub struct TruePath {
    /// Its length, metres (the lattice's, at most 2.7 % over the continuous one).
    pub length: f64,
    /// The pose it ends in, inside the goal region.
    pub end: Pose2,
}

/// The lattice search on one occupancy for one footprint and clearance.
pub struct Search<'a> {
    occ: &'a TrueOccupancy,
    foot: &'a Footprint,
    clearance: f64,
    nx: usize,
    ny: usize,
    /// Per state (cell, heading): 0 unknown, 1 free, 2 blocked.
    pose_free: Vec<u8>,
    /// Per state: the turn from this heading to the next (counter-clockwise), same coding.
    turn_free: Vec<u8>,
    /// The distance at which, from a cell centre, every heading is free / none is.
    all_free: f64,
    none_free: f64,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Node {
    f: f64,
    g: f64,
    state: usize,
}

impl Eq for Node {}

impl Ord for Node {
    fn cmp(&self, other: &Self) -> Ordering {
        // A min-heap on f, ties broken on the state index for determinism.
        other
            .f
            .total_cmp(&self.f)
            .then_with(|| other.state.cmp(&self.state))
    }
}

impl PartialOrd for Node {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

fn heading(k: usize) -> f64 {
    let (dx, dy) = DIRS[k];
    (dy as f64).atan2(dx as f64)
}

impl<'a> Search<'a> {
    /// A search on `occ` for `foot`, keeping `clearance` metres from every obstacle.
    pub fn new(occ: &'a TrueOccupancy, foot: &'a Footprint, clearance: f64) -> Search<'a> {
        let nx = ((occ.floor_max[0] - occ.floor_min[0]) / CELL).floor() as usize;
        let ny = ((occ.floor_max[1] - occ.floor_min[1]) / CELL).floor() as usize;
        let margin = clearance + 0.5 * SAMPLE;
        Search {
            occ,
            foot,
            clearance,
            nx,
            ny,
            pose_free: vec![0; nx * ny * 16],
            turn_free: vec![0; nx * ny * 16],
            all_free: foot.circumscribed + margin,
            none_free: foot.inscribed + clearance,
        }
    }

    fn centre(&self, cell: usize) -> [f64; 2] {
        let (ix, iy) = (cell % self.nx, cell / self.nx);
        [
            self.occ.floor_min[0] + (ix as f64 + 0.5) * CELL,
            self.occ.floor_min[1] + (iy as f64 + 0.5) * CELL,
        ]
    }

    fn cell_of(&self, p: [f64; 2]) -> Option<usize> {
        let fx = ((p[0] - self.occ.floor_min[0]) / CELL).floor();
        let fy = ((p[1] - self.occ.floor_min[1]) / CELL).floor();
        (fx >= 0.0 && fy >= 0.0 && (fx as usize) < self.nx && (fy as usize) < self.ny)
            .then(|| fy as usize * self.nx + fx as usize)
    }

    /// Is the footprint at this centre and yaw at least `clearance` from everything?
    fn pose_ok(&self, c: [f64; 2], yaw: f64) -> bool {
        let pose = Pose2::new(c[0], c[1], yaw);
        let margin = self.clearance + 0.5 * SAMPLE;
        self.foot
            .outline
            .iter()
            .all(|q| self.occ.clear_of(pose.transform_point(*q), margin))
    }

    /// Free at a cell for every heading, for none, or it depends (None).
    fn cell_class(&self, c: [f64; 2]) -> Option<bool> {
        let d = self.occ.distance_capped(c);
        if d > self.all_free {
            Some(true)
        } else if d < self.none_free {
            Some(false)
        } else {
            None
        }
    }

    fn state_free(&mut self, s: usize) -> bool {
        match self.pose_free[s] {
            1 => return true,
            2 => return false,
            _ => {}
        }
        let c = self.centre(s / 16);
        let ok = match self.cell_class(c) {
            Some(v) => v,
            None => self.pose_ok(c, heading(s % 16)),
        };
        self.pose_free[s] = if ok { 1 } else { 2 };
        ok
    }

    /// The turn on the spot from heading k to k + 1 at this cell, swept in steps of at most 5°.
    fn turn_ok(&mut self, s: usize) -> bool {
        match self.turn_free[s] {
            1 => return true,
            2 => return false,
            _ => {}
        }
        let c = self.centre(s / 16);
        let k = s % 16;
        let a0 = heading(k);
        let mut a1 = heading((k + 1) % 16);
        if a1 < a0 {
            a1 += std::f64::consts::TAU;
        }
        let ok = match self.cell_class(c) {
            Some(v) => v,
            None => {
                let n = ((a1 - a0) / 5f64.to_radians()).ceil() as usize;
                (1..n).all(|i| self.pose_ok(c, a0 + (a1 - a0) * i as f64 / n as f64))
            }
        };
        self.turn_free[s] = if ok { 1 } else { 2 };
        ok
    }

    /// The shortest path from `start` to within `tolerance` of `goal` (A* on the lattice). The
    /// start pose itself is taken as given (the robot is there); every other pose is checked.
    pub fn shortest(&mut self, start: Pose2, goal: [f64; 2], tolerance: f64) -> Option<TruePath> {
        let cell = self.cell_of([start.x, start.y])?;
        let k0 = (0..16)
            .min_by(|&a, &b| {
                let da = crate::math::wrap_angle(heading(a) - start.yaw).abs();
                let db = crate::math::wrap_angle(heading(b) - start.yaw).abs();
                da.total_cmp(&db)
            })
            .unwrap_or(0);
        let s0 = cell * 16 + k0;
        let n = self.nx * self.ny * 16;
        let mut g = vec![f64::INFINITY; n];
        let mut heap = BinaryHeap::new();
        let h = |p: [f64; 2]| ((p[0] - goal[0]).hypot(p[1] - goal[1]) - tolerance).max(0.0);
        g[s0] = 0.0;
        heap.push(Node {
            f: h(self.centre(cell)),
            g: 0.0,
            state: s0,
        });
        while let Some(Node { g: gs, state, .. }) = heap.pop() {
            if gs > g[state] {
                continue;
            }
            let c = self.centre(state / 16);
            if (c[0] - goal[0]).hypot(c[1] - goal[1]) <= tolerance {
                return Some(TruePath {
                    length: gs,
                    end: Pose2::new(c[0], c[1], heading(state % 16)),
                });
            }
            let (ix, iy) = ((state / 16) % self.nx, (state / 16) / self.nx);
            let k = state % 16;
            let mut next: [(usize, f64, bool); 4] = [(0, 0.0, false); 4];
            // Turns: to k + 1 (this state's sweep) and to k - 1 (that state's sweep).
            let (kp, km) = ((k + 1) % 16, (k + 15) % 16);
            let base = state - k;
            next[0] = (base + kp, TURN_COST, self.turn_ok(state));
            next[1] = (base + km, TURN_COST, self.turn_ok(base + km));
            // Forward and back one lattice step; a two-cell step also checks its midpoint.
            let (dx, dy) = DIRS[k];
            for (slot, sign) in [(2usize, 1i32), (3, -1)] {
                let (tx, ty) = (
                    ix as i64 + (sign * dx) as i64,
                    iy as i64 + (sign * dy) as i64,
                );
                if tx < 0 || ty < 0 || tx as usize >= self.nx || ty as usize >= self.ny {
                    continue;
                }
                let t = (ty as usize * self.nx + tx as usize) * 16 + k;
                let len = CELL * ((dx * dx + dy * dy) as f64).sqrt();
                let mut ok = true;
                if dx.abs() + dy.abs() == 3 {
                    let m = [
                        c[0] + 0.5 * (sign * dx) as f64 * CELL,
                        c[1] + 0.5 * (sign * dy) as f64 * CELL,
                    ];
                    ok = match self.cell_class(m) {
                        Some(v) => v,
                        None => self.pose_ok(m, heading(k)),
                    };
                }
                next[slot] = (t, len, ok);
            }
            for (t, cost, ok) in next {
                if !ok || cost == 0.0 {
                    continue;
                }
                let gt = gs + cost;
                if gt < g[t] && self.state_free(t) {
                    g[t] = gt;
                    heap.push(Node {
                        f: gt + h(self.centre(t / 16)),
                        g: gt,
                        state: t,
                    });
                }
            }
        }
        None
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
        let foot = Footprint::of(&r);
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
        let foot = Footprint::of(&r);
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
