//! A* on a lattice of poses for the robot's real rectangular footprint: cells of a grid and 16
//! headings (the directions of the 16-connected grid neighbours: 0°, 26.6°, 45°, ...). A
//! differential-drive robot moves along its heading by one lattice step (forward, and back where
//! the search allows it) or turns on the spot to the next heading; each pose is checked with the
//! footprint's outline and each turn by sweeping it in steps of at most 5°.
//!
//! One search, two users: the navigator plans on its costmap with it (`nav::planner`, forward
//! only, the inflation cost as a per-metre weight), and the truth side (`run::reach`) asks it
//! whether the robot could truly have gone somewhere, on the true occupancy. What is an obstacle
//! comes from a [`Clearance`]; the search itself knows nothing of either.
//!
//! A pose is free when every point of the outline is farther than the search's `margin` from
//! every obstacle. A centre farther than the circumscribed radius plus the margin from every
//! obstacle is free at every heading; one nearer than the inscribed radius plus the margin is free
//! at none (the segment from the centre to the obstacle crosses the outline within the margin of
//! it). An obstacle can lie inside the outline of a pose only if it jumped there between two
//! checked poses, and no lattice step or checked part of a turn moves the outline by more than a
//! few centimetres.

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use crate::math::Pose2;
use crate::robot::RobotModel;

/// Lattice step directions (dx, dy) in cells, counter-clockwise from +x.
pub const DIRS: [(i32, i32); 16] = [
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

/// The heading of lattice direction `k`, radians.
pub fn heading(k: usize) -> f64 {
    let (dx, dy) = DIRS[k];
    (dy as f64).atan2(dx as f64)
}

/// The lattice direction nearest a yaw.
pub fn nearest_heading(yaw: f64) -> usize {
    (0..16)
        .min_by(|&a, &b| {
            let da = crate::math::wrap_angle(heading(a) - yaw).abs();
            let db = crate::math::wrap_angle(heading(b) - yaw).abs();
            da.total_cmp(&db)
        })
        .unwrap_or(0)
}

/// What the search needs to know of the floor: its grid and where the obstacles are.
pub trait Clearance {
    /// Cells along x and y.
    fn size(&self) -> (usize, usize);
    /// The centre of cell (ix, iy), metres.
    fn centre(&self, ix: usize, iy: usize) -> [f64; 2];
    /// The cell holding a point, or None off the grid.
    fn cell_of(&self, p: [f64; 2]) -> Option<(usize, usize)>;
    /// Is the point farther than `d` from every obstacle?
    fn clear_of(&self, p: [f64; 2], d: f64) -> bool;
    /// The distance from a point to the nearest obstacle, exact at least up to the footprint's
    /// circumscribed radius plus the margin (farther may read as any larger value).
    fn distance(&self, p: [f64; 2]) -> f64;
    /// Cost per metre of travel into a cell (at least 1).
    fn weight(&self, _ix: usize, _iy: usize) -> f64 {
        1.0
    }
}

/// The robot's chassis outline, as points in the robot frame.
#[derive(Debug, Clone)]
pub struct Footprint {
    outline: Vec<[f64; 2]>,
    /// Radius of the largest circle about the robot origin inside the footprint.
    pub inscribed: f64,
    /// Radius of the smallest circle about the robot origin containing the footprint.
    pub circumscribed: f64,
}

impl Footprint {
    /// The footprint of the robot's chassis, its outline sampled every `sample` metres.
    pub fn of(robot: &RobotModel, sample: f64) -> Footprint {
        let (xmin, xmax, hy) = robot.footprint();
        let mut outline = Vec::new();
        let corners = [[xmin, -hy], [xmax, -hy], [xmax, hy], [xmin, hy]];
        for k in 0..4 {
            let (a, b) = (corners[k], corners[(k + 1) % 4]);
            let len = (b[0] - a[0]).hypot(b[1] - a[1]);
            let n = (len / sample).ceil().max(1.0) as usize;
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

    /// Is the footprint at this centre and yaw farther than `margin` from every obstacle?
    pub fn clear<C: Clearance + ?Sized>(
        &self,
        occ: &C,
        c: [f64; 2],
        yaw: f64,
        margin: f64,
    ) -> bool {
        let d = occ.distance(c);
        if d > self.circumscribed + margin {
            return true;
        }
        if d <= self.inscribed + margin {
            return false;
        }
        let pose = Pose2::new(c[0], c[1], yaw);
        self.outline
            .iter()
            .all(|q| occ.clear_of(pose.transform_point(*q), margin))
    }

    /// The least distance from the outline at this pose to an obstacle, or `cap` if that is less.
    pub fn clearance_capped<C: Clearance + ?Sized>(
        &self,
        occ: &C,
        c: [f64; 2],
        yaw: f64,
        cap: f64,
    ) -> f64 {
        if occ.distance(c) > self.circumscribed + cap {
            return cap;
        }
        self.clearance(occ, c, yaw).min(cap)
    }

    /// The least distance from the outline at this pose to an obstacle.
    pub fn clearance<C: Clearance + ?Sized>(&self, occ: &C, c: [f64; 2], yaw: f64) -> f64 {
        let pose = Pose2::new(c[0], c[1], yaw);
        self.outline
            .iter()
            .map(|q| occ.distance(pose.transform_point(*q)))
            .fold(f64::INFINITY, f64::min)
    }
}

/// How the search moves.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LatticeParams {
    /// Every outline point of every pose stays farther than this from every obstacle, metres.
    pub margin: f64,
    /// Lattice steps backwards are allowed too.
    pub reverse: bool,
    /// The cost of one turn on the spot to the next heading (22.5° or 26.6°), in metres of
    /// travel.
    pub turn_cost: f64,
    /// A start pose that is not free may move only to poses whose outline clearance grows, at
    /// this many times the weight, until it is free: escape, never approach. Without it (None)
    /// the start pose is taken as given and every other pose must be free.
    pub escape_weight: Option<f64>,
}

/// A path the search found.
#[derive(Debug, Clone, PartialEq)]
pub struct LatticePath {
    /// Its cost: metres times the cells' weights, plus the turns.
    pub cost: f64,
    /// The poses it passes, from the start's cell to the end (a turn on the spot repeats the
    /// position with the new heading).
    pub poses: Vec<Pose2>,
}

impl LatticePath {
    /// The pose it ends in.
    pub fn end(&self) -> Pose2 {
        *self.poses.last().expect("a path has at least its start")
    }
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

/// Reusable buffers of the search (per state: cell × 16 + heading).
#[derive(Default, Debug, Clone)]
pub struct Lattice {
    g: Vec<f64>,
    parent: Vec<u32>,
    /// Per state: 0 unknown, 1 free, 2 blocked.
    pose_free: Vec<u8>,
    /// Per state: the turn from this heading to the next (counter-clockwise), same coding.
    turn_free: Vec<u8>,
    /// States expanded by the last search.
    pub expanded: usize,
}

/// One search's view of the floor.
struct Run<'a, C: Clearance + ?Sized> {
    occ: &'a C,
    foot: &'a Footprint,
    params: LatticeParams,
    nx: usize,
}

impl<C: Clearance + ?Sized> Run<'_, C> {
    fn centre(&self, cell: usize) -> [f64; 2] {
        self.occ.centre(cell % self.nx, cell / self.nx)
    }

    fn pose_ok(&self, c: [f64; 2], yaw: f64) -> bool {
        self.foot.clear(self.occ, c, yaw, self.params.margin)
    }
}

impl Lattice {
    /// The cheapest path from `start` to a cell whose centre lies within `tolerance` of `goal`,
    /// on `occ` for `foot`. None if there is none. What the last search found free is reused
    /// unless [`Lattice::forget`] was called: the obstacles and the footprint must be the same.
    pub fn search<C: Clearance + ?Sized>(
        &mut self,
        occ: &C,
        foot: &Footprint,
        params: LatticeParams,
        start: Pose2,
        goal: [f64; 2],
        tolerance: f64,
    ) -> Option<LatticePath> {
        let (nx, ny) = occ.size();
        let run = Run {
            occ,
            foot,
            params,
            nx,
        };
        let (sx, sy) = occ.cell_of([start.x, start.y])?;
        let cell = sy * nx + sx;
        let s0 = cell * 16 + nearest_heading(start.yaw);
        let n = nx * ny * 16;
        if self.pose_free.len() != n {
            self.forget();
            self.pose_free.resize(n, 0);
            self.turn_free.resize(n, 0);
        }
        self.g.clear();
        self.g.resize(n, f64::INFINITY);
        self.parent.clear();
        self.parent.resize(n, u32::MAX);
        self.expanded = 0;
        let escaping =
            params.escape_weight.is_some() && !run.pose_ok(run.centre(cell), heading(s0 % 16));
        let mut heap = BinaryHeap::new();
        let h = |p: [f64; 2]| ((p[0] - goal[0]).hypot(p[1] - goal[1]) - tolerance).max(0.0);
        self.g[s0] = 0.0;
        heap.push(Node {
            f: h(run.centre(cell)),
            g: 0.0,
            state: s0,
        });
        while let Some(Node { g: gs, state, .. }) = heap.pop() {
            if gs > self.g[state] {
                continue;
            }
            self.expanded += 1;
            let c = run.centre(state / 16);
            if (c[0] - goal[0]).hypot(c[1] - goal[1]) <= tolerance {
                return Some(LatticePath {
                    cost: gs,
                    poses: self.trace(&run, state),
                });
            }
            let (ix, iy) = ((state / 16) % nx, (state / 16) / nx);
            let k = state % 16;
            // Escape mode: the states reached from a start that is not free, while not free.
            let here_escape = escaping && !self.state_free(&run, state);
            let here_clear = if here_escape {
                foot.clearance(occ, c, heading(k))
            } else {
                0.0
            };
            let mut next: [(usize, f64, bool); 4] = [(0, 0.0, false); 4];
            // Turns: to k + 1 (this state's sweep) and to k - 1 (that state's sweep).
            let (kp, km) = ((k + 1) % 16, (k + 15) % 16);
            let base = state - k;
            if here_escape {
                next[0] = (base + kp, params.turn_cost, true);
                next[1] = (base + km, params.turn_cost, true);
            } else {
                next[0] = (base + kp, params.turn_cost, self.turn_ok(&run, state));
                next[1] = (base + km, params.turn_cost, self.turn_ok(&run, base + km));
            }
            // One lattice step along the heading (and back); a two-cell step also checks its
            // midpoint.
            let (dx, dy) = DIRS[k];
            let signs: &[(usize, i32)] = if params.reverse {
                &[(2, 1), (3, -1)]
            } else {
                &[(2, 1)]
            };
            for &(slot, sign) in signs {
                let (tx, ty) = (
                    ix as i64 + (sign * dx) as i64,
                    iy as i64 + (sign * dy) as i64,
                );
                if tx < 0 || ty < 0 || tx as usize >= nx || ty as usize >= ny {
                    continue;
                }
                let t = (ty as usize * nx + tx as usize) * 16 + k;
                let tc = run.centre(t / 16);
                let len = (tc[0] - c[0]).hypot(tc[1] - c[1]);
                let mut ok = true;
                if !here_escape && dx.abs() + dy.abs() == 3 {
                    let m = [0.5 * (c[0] + tc[0]), 0.5 * (c[1] + tc[1])];
                    ok = run.pose_ok(m, heading(k));
                }
                next[slot] = (t, len * occ.weight(tx as usize, ty as usize), ok);
            }
            for (t, cost, ok) in next {
                if !ok || cost == 0.0 {
                    continue;
                }
                let mut cost = cost;
                let free = self.state_free(&run, t);
                if !free {
                    // Only out of a start that is not free, and only away from the obstacles.
                    let tc = run.centre(t / 16);
                    let Some(w) = params.escape_weight.filter(|_| here_escape) else {
                        continue;
                    };
                    let tclear = foot.clearance(occ, tc, heading(t % 16));
                    if tclear <= here_clear || tclear <= 0.0 {
                        continue;
                    }
                    cost *= w;
                }
                let gt = gs + cost;
                if gt < self.g[t] {
                    self.g[t] = gt;
                    self.parent[t] = state as u32;
                    heap.push(Node {
                        f: gt + h(run.centre(t / 16)),
                        g: gt,
                        state: t,
                    });
                }
            }
        }
        None
    }

    /// Forget which poses and turns were found free: the next search checks them again (call it
    /// when the obstacles change; a search on the same obstacles may reuse them).
    pub fn forget(&mut self) {
        self.pose_free.clear();
        self.turn_free.clear();
    }

    fn trace<C: Clearance + ?Sized>(&self, run: &Run<'_, C>, end: usize) -> Vec<Pose2> {
        let mut states = vec![end];
        let mut cur = end;
        while self.parent[cur] != u32::MAX {
            cur = self.parent[cur] as usize;
            states.push(cur);
        }
        states.reverse();
        states
            .into_iter()
            .map(|s| {
                let c = run.centre(s / 16);
                Pose2::new(c[0], c[1], heading(s % 16))
            })
            .collect()
    }

    fn state_free<C: Clearance + ?Sized>(&mut self, run: &Run<'_, C>, s: usize) -> bool {
        match self.pose_free[s] {
            1 => return true,
            2 => return false,
            _ => {}
        }
        let ok = run.pose_ok(run.centre(s / 16), heading(s % 16));
        self.pose_free[s] = if ok { 1 } else { 2 };
        ok
    }

    /// The turn on the spot from heading k to k + 1 at this cell, swept in steps of at most 5°.
    fn turn_ok<C: Clearance + ?Sized>(&mut self, run: &Run<'_, C>, s: usize) -> bool {
        match self.turn_free[s] {
            1 => return true,
            2 => return false,
            _ => {}
        }
        let c = run.centre(s / 16);
        let k = s % 16;
        let a0 = heading(k);
        let mut a1 = heading((k + 1) % 16);
        if a1 < a0 {
            a1 += std::f64::consts::TAU;
        }
        let n = ((a1 - a0) / 5f64.to_radians()).ceil() as usize;
        let ok = (1..n).all(|i| run.pose_ok(c, a0 + (a1 - a0) * i as f64 / n as f64));
        self.turn_free[s] = if ok { 1 } else { 2 };
        ok
    }
}
