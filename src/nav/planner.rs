//! Global planning on the costmap, for one of two models of the robot ([`FootprintModel`], the
//! robot file's `[planner] footprint`, a world's `[navigation] footprint` over it):
//!
//! - **circle**: A* over the 8-connected grid (`nav::grid`), the robot a circle of the inscribed
//!   radius plus the inflation's margin;
//! - **rectangle** (the default): A* on the pose lattice of `nav::lattice` (16 headings, forward steps and turns
//!   on the spot, each pose's outline kept the inflation's margin from every occupied cell). A
//!   turn on the spot beside a rack is planned only where the swept rectangle clears it, and kept
//!   as a [`Spin`] that the follower makes as planned; new evidence that brings the footprint along
//!   the path nearer than [`COMFORT`] re-plans.
//!
//! Either way the inflated cost is a per-metre weight, and a smoothing pass pulls the path
//! straight where the cost (and, for the rectangle, the footprint) allows.

use super::costmap::{Costmap, Inflation, LETHAL};
use super::grid::{GridSearch, nearest_cell, weight};
use super::lattice::{self, Clearance, Footprint, Lattice, LatticeParams};
use crate::math::Pose2;
use crate::robot::RobotModel;

#[derive(Debug, Clone, PartialEq)]
/// Why the planner found no path.
pub enum PlanError {
    /// The start lies outside the map.
    StartOutside,
    /// The goal lies outside the map or inside an obstacle with no free cell near it.
    GoalBlocked,
    /// Start and goal are not connected through free cells.
    NoPath,
}

/// The costmap as the lattice search sees it: its cells, and the distance from each to the
/// nearest occupied cell of either layer. The planner keeps every outline point farther than the
/// inflation's lethal margin (`lethal_radius` less the inscribed radius) from them.
impl Clearance for Costmap {
    fn size(&self) -> (usize, usize) {
        (self.spec.width, self.spec.height)
    }

    fn centre(&self, ix: usize, iy: usize) -> [f64; 2] {
        self.spec.center(ix, iy)
    }

    fn cell_of(&self, p: [f64; 2]) -> Option<(usize, usize)> {
        self.spec.cell_of(p)
    }

    fn clear_of(&self, p: [f64; 2], d: f64) -> bool {
        self.distance_at(p) > d
    }

    fn distance(&self, p: [f64; 2]) -> f64 {
        self.distance_at(p)
    }

    fn weight(&self, ix: usize, iy: usize) -> f64 {
        match self.cost[self.spec.index(ix, iy)] {
            // Only an escape from a start inside the inflation steps here (at its own weight).
            LETHAL => 1.0,
            c => weight(c),
        }
    }
}

/// The cost of a turn on the spot to the next lattice heading, in metres of driving: enough
/// that the lattice's 16 directions do not zigzag where a straight line would do.
const TURN_COST: f64 = 0.1;
/// An escape from a start inside the inflation costs this many times the distance.
const ESCAPE_WEIGHT: f64 = 50.0;
/// New evidence that brings the footprint along the path nearer an obstacle than it was planned,
/// and nearer than this (metres), makes the navigator plan again: the inflation cost then moves
/// the path off it where there is room.
pub const COMFORT: f64 = 0.3;
/// A turn on the spot of at least this much (radians) in a tight place becomes a [`Spin`].
const SPIN_MIN: f64 = 0.6;
/// Outline sample spacing, metres (half a costmap cell).
const SAMPLE: f64 = 0.025;

/// A planned path: the points to follow and, for each, the footprint's clearance there (along
/// the path's direction) when it was planned.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Plan {
    /// The path, metres, from the start to the goal.
    pub points: Vec<[f64; 2]>,
    /// Per point: the least distance from the footprint along the path to an occupied cell at
    /// planning time, metres, capped at [`COMFORT`].
    pub clearance: Vec<f64>,
    /// The turns on the spot the path makes in tight places (where the footprint cannot swing
    /// round freely), in order along it: the follower stops there and turns as planned.
    pub spins: Vec<Spin>,
    /// The pose the path ends in: its last point, facing the way it arrived (the next leg starts
    /// here).
    pub end: Pose2,
}

/// A turn on the spot that the planned path makes at one of its points.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Spin {
    /// The path point it is made at.
    pub index: usize,
    /// The heading it ends in, radians.
    pub yaw: f64,
    /// The turn, signed (counter-clockwise positive), radians: the way round the planner
    /// found clear, which may be the long way.
    pub turn: f64,
}

/// What the planner takes the robot to be.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum FootprintModel {
    /// A circle of the inscribed radius: grid A*; the follower turns on the spot without looking
    /// (beside an obstacle, the chassis's corners may swing into it).
    Circle,
    /// The real rectangle (the default): lattice A* with turns on the spot swept; the follower
    /// makes the planned turns and turns elsewhere only where the swept rectangle clears the map.
    #[default]
    Rectangle,
}

impl FootprintModel {
    /// The name used in files and reports.
    pub fn name(self) -> &'static str {
        match self {
            FootprintModel::Circle => "circle",
            FootprintModel::Rectangle => "rectangle",
        }
    }
}

impl std::str::FromStr for FootprintModel {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "circle" => Ok(FootprintModel::Circle),
            "rectangle" => Ok(FootprintModel::Rectangle),
            _ => Err(format!(
                "unknown footprint model {s:?}: use \"circle\" or \"rectangle\""
            )),
        }
    }
}

/// The global planner (see the module's docs).
pub struct Planner {
    model: FootprintModel,
    grid: GridSearch,
    lattice: Lattice,
    foot: Footprint,
    margin: f64,
    /// Cells (circle) or lattice states (rectangle) expanded by the last search.
    pub expanded: usize,
}

impl Planner {
    /// A planner for the robot's chassis, as `model` takes it, on a costmap inflated with
    /// `inflation`.
    pub fn new(robot: &RobotModel, inflation: &Inflation, model: FootprintModel) -> Planner {
        let foot = Footprint::of(robot, SAMPLE);
        let margin = (inflation.lethal_radius - foot.inscribed).max(0.0);
        Planner {
            model,
            grid: GridSearch::default(),
            lattice: Lattice::default(),
            foot,
            margin,
            expanded: 0,
        }
    }

    /// How the planner takes the robot.
    pub fn model(&self) -> FootprintModel {
        self.model
    }

    /// The footprint the planner keeps clear, and the margin it keeps it by, metres.
    pub fn footprint(&self) -> (&Footprint, f64) {
        (&self.foot, self.margin)
    }

    /// Is the footprint at `p` facing `yaw` clear of the map by the planner's margin?
    pub fn pose_clear(&self, map: &Costmap, p: [f64; 2], yaw: f64) -> bool {
        self.foot.clear(map, p, yaw, self.margin)
    }

    /// Plan from `start` to `goal` (world metres). When the footprint fits at the goal in no
    /// heading, `goal_tolerance` lets the path end at the nearest cell within that distance where
    /// it does.
    pub fn plan(
        &mut self,
        map: &Costmap,
        start: Pose2,
        goal: [f64; 2],
        goal_tolerance: f64,
    ) -> Result<Plan, PlanError> {
        match self.model {
            FootprintModel::Circle => self.plan_circle(map, start, goal, goal_tolerance),
            FootprintModel::Rectangle => self.plan_rectangle(map, start, goal, goal_tolerance),
        }
    }

    fn plan_circle(
        &mut self,
        map: &Costmap,
        start: Pose2,
        goal: [f64; 2],
        goal_tolerance: f64,
    ) -> Result<Plan, PlanError> {
        let found = self
            .grid
            .plan(map, [start.x, start.y], goal, goal_tolerance);
        self.expanded = self.grid.expanded;
        let points = smooth(map, &found?, |_, _| true);
        let n = points.len();
        let end = match n {
            0 | 1 => start,
            _ => {
                let (a, b) = (points[n - 2], points[n - 1]);
                Pose2::new(b[0], b[1], (b[1] - a[1]).atan2(b[0] - a[0]))
            }
        };
        Ok(Plan {
            // Not used: the circle's path is planned again only when it is blocked.
            clearance: vec![0.0; n],
            points,
            spins: Vec::new(),
            end,
        })
    }

    fn plan_rectangle(
        &mut self,
        map: &Costmap,
        start: Pose2,
        goal: [f64; 2],
        goal_tolerance: f64,
    ) -> Result<Plan, PlanError> {
        let spec = &map.spec;
        spec.cell_of([start.x, start.y])
            .ok_or(PlanError::StartOutside)?;
        let fits = |i: usize, j: usize| {
            let p = spec.center(i, j);
            (0..16).any(|k| self.pose_clear(map, p, lattice::heading(k)))
        };
        let goal_cell = spec.cell_of(goal).ok_or(PlanError::GoalBlocked)?;
        let goal_exact = fits(goal_cell.0, goal_cell.1);
        let tolerance = if goal_exact {
            // The goal's own cell (or a neighbour as near).
            spec.resolution * std::f64::consts::FRAC_1_SQRT_2 + 1e-9
        } else {
            nearest_cell(map, goal, goal_tolerance, fits).ok_or(PlanError::GoalBlocked)?;
            goal_tolerance
        };
        let params = LatticeParams {
            margin: self.margin,
            reverse: false,
            turn_cost: TURN_COST,
            escape_weight: Some(ESCAPE_WEIGHT),
        };
        // The map may have changed since the last plan.
        self.lattice.forget();
        let found = self
            .lattice
            .search(map, &self.foot, params, start, goal, tolerance);
        self.expanded = self.lattice.expanded;
        let found = found.ok_or(PlanError::NoPath)?;
        let mut end = found.end();
        // The lattice's poses as positions, each turn on the spot kept where it is tight.
        let mut path: Vec<[f64; 2]> = Vec::with_capacity(found.poses.len() + 1);
        let mut turns: Vec<(usize, f64, f64)> = Vec::new();
        let mut k = 0;
        while k < found.poses.len() {
            let p = found.poses[k];
            let mut turn = 0.0;
            let mut last = k;
            while last + 1 < found.poses.len()
                && found.poses[last + 1].x == p.x
                && found.poses[last + 1].y == p.y
            {
                turn += crate::math::wrap_angle(found.poses[last + 1].yaw - found.poses[last].yaw);
                last += 1;
            }
            if turn.abs() >= SPIN_MIN
                && map.distance_at([p.x, p.y])
                    <= self.foot.circumscribed + self.margin + spec.resolution
            {
                turns.push((path.len(), found.poses[last].yaw, turn));
            }
            path.push([p.x, p.y]);
            k = last + 1;
        }
        path[0] = [start.x, start.y];
        if goal_exact {
            if path.len() > 1 && turns.last().is_none_or(|t| t.0 + 1 < path.len()) {
                path.pop();
            }
            path.push(goal);
        }
        // Each stretch between tight turns is smoothed on its own, its ends held.
        let mut points: Vec<[f64; 2]> = Vec::new();
        let mut spins = Vec::new();
        let mut from = 0;
        for (at, yaw, turn) in
            turns
                .iter()
                .copied()
                .chain(std::iter::once((path.len() - 1, 0.0, 0.0)))
        {
            let piece = smooth(map, &path[from..=at], |p, yaw| self.pose_clear(map, p, yaw));
            if !points.is_empty() {
                points.pop();
            }
            points.extend(piece);
            if turn != 0.0 {
                spins.push(Spin {
                    index: points.len() - 1,
                    yaw,
                    turn,
                });
            }
            from = at;
        }
        let clearance = self.path_clearance(map, &points);
        if let Some(&[x, y]) = points.last() {
            end.x = x;
            end.y = y;
        }
        Ok(Plan {
            points,
            clearance,
            spins,
            end,
        })
    }

    /// The direction of the path at point k (from its neighbours).
    fn tangent(pts: &[[f64; 2]], k: usize) -> f64 {
        let a = pts[k.saturating_sub(1)];
        let b = pts[(k + 1).min(pts.len() - 1)];
        (b[1] - a[1]).atan2(b[0] - a[0])
    }

    /// Per point: the least distance from the footprint along the path to an occupied cell,
    /// capped at [`COMFORT`].
    fn path_clearance(&self, map: &Costmap, pts: &[[f64; 2]]) -> Vec<f64> {
        (0..pts.len())
            .map(|k| self.clearance_at(map, pts, k))
            .collect()
    }

    /// The footprint's clearance at path point k along the path, capped at [`COMFORT`].
    pub fn clearance_at(&self, map: &Costmap, pts: &[[f64; 2]], k: usize) -> f64 {
        if pts.len() < 2 {
            return 0.0;
        }
        self.foot
            .clearance_capped(map, pts[k], Self::tangent(pts, k), COMFORT)
    }
}

/// Resample to a fixed spacing, then relax: each interior point moves toward the mean of its
/// neighbours, but never into a cell that costs more than the one it leaves, nor to where `keep`
/// (the point and the path's direction there) says no, so the path keeps its distance from
/// obstacles while its grid or lattice corners are rounded off.
pub fn smooth(
    map: &Costmap,
    path: &[[f64; 2]],
    keep: impl Fn([f64; 2], f64) -> bool,
) -> Vec<[f64; 2]> {
    let mut pts = resample(path, 0.1);
    if pts.len() < 3 {
        return pts;
    }
    let orig = pts.clone();
    for _ in 0..60 {
        for k in 1..pts.len() - 1 {
            let p = pts[k];
            let target = [
                p[0] + 0.1 * (orig[k][0] - p[0])
                    + 0.4 * (pts[k - 1][0] + pts[k + 1][0] - 2.0 * p[0]),
                p[1] + 0.1 * (orig[k][1] - p[1])
                    + 0.4 * (pts[k - 1][1] + pts[k + 1][1] - 2.0 * p[1]),
            ];
            let c_new = map.cost_at(target);
            if c_new == LETHAL || c_new > map.cost_at(p).max(1) {
                continue;
            }
            let yaw = (pts[k + 1][1] - pts[k - 1][1]).atan2(pts[k + 1][0] - pts[k - 1][0]);
            if keep(target, yaw) {
                pts[k] = target;
            }
        }
    }
    pts
}

/// Points along the polyline every `spacing` metres, keeping both ends.
pub fn resample(path: &[[f64; 2]], spacing: f64) -> Vec<[f64; 2]> {
    let mut out = Vec::new();
    let Some(&first) = path.first() else {
        return out;
    };
    out.push(first);
    let mut carry = 0.0;
    for w in path.windows(2) {
        let (a, b) = (w[0], w[1]);
        let len = (b[0] - a[0]).hypot(b[1] - a[1]);
        let mut s = spacing - carry;
        while s < len {
            let f = s / len;
            out.push([a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1])]);
            s += spacing;
        }
        carry = len - (s - spacing);
    }
    if let Some(&last) = path.last()
        && out
            .last()
            .is_none_or(|p| (p[0] - last[0]).hypot(p[1] - last[1]) > 1e-9)
    {
        out.push(last);
    }
    out
}

/// Length of a polyline, metres.
pub fn length(path: &[[f64; 2]]) -> f64 {
    crate::math::polyline_length(path)
}
