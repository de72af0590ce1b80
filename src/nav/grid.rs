//! The circle planner: A* over the 8-connected grid of the costmap with the inflated cost as a
//! per-metre weight, the robot a circle of the inscribed radius plus the inflation's margin (the
//! cost's lethal cells). `nav::planner` smooths its path. The default; the rectangle planner
//! (`nav::lattice`) is the other choice (`[planner] footprint`).

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use super::costmap::{Costmap, LETHAL};
use super::planner::PlanError;

#[derive(Copy, Clone, PartialEq)]
struct Node {
    f: f64,
    /// Insertion order breaks ties, so the search is deterministic.
    order: u64,
    idx: usize,
}

impl Eq for Node {}

impl Ord for Node {
    fn cmp(&self, other: &Self) -> Ordering {
        other
            .f
            .total_cmp(&self.f)
            .then_with(|| other.order.cmp(&self.order))
    }
}

impl PartialOrd for Node {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

/// Reusable A* buffers.
#[derive(Default, Debug, Clone)]
pub struct GridSearch {
    g: Vec<f64>,
    parent: Vec<u32>,
    closed: Vec<bool>,
    /// Cells expanded by the last search (for the benchmarks and the record).
    pub expanded: usize,
}

/// Weight per metre of a cell's cost: a cell at the lethal boundary costs `1 + scale` per metre.
pub(super) fn weight(c: u16) -> f64 {
    c as f64
}

impl GridSearch {
    /// Plan from `start` to `goal` (world metres), unsmoothed. `goal_tolerance` lets a goal inside
    /// an inflated cell be replaced by the nearest free cell within that distance.
    pub fn plan(
        &mut self,
        map: &Costmap,
        start: [f64; 2],
        goal: [f64; 2],
        goal_tolerance: f64,
    ) -> Result<Vec<[f64; 2]>, PlanError> {
        let spec = &map.spec;
        let (si, sj) = spec.cell_of(start).ok_or(PlanError::StartOutside)?;
        let goal_cell = spec.cell_of(goal).ok_or(PlanError::GoalBlocked)?;
        let goal_exact = map.cost[spec.index(goal_cell.0, goal_cell.1)] != LETHAL;
        let goal_cell = if goal_exact {
            goal_cell
        } else {
            nearest_cell(map, goal, goal_tolerance, |i, j| {
                map.cost[spec.index(i, j)] != LETHAL
            })
            .ok_or(PlanError::GoalBlocked)?
        };
        let n = spec.width * spec.height;
        self.g.clear();
        self.g.resize(n, f64::INFINITY);
        self.parent.clear();
        self.parent.resize(n, u32::MAX);
        self.closed.clear();
        self.closed.resize(n, false);
        self.expanded = 0;
        let start_idx = spec.index(si, sj);
        let goal_idx = spec.index(goal_cell.0, goal_cell.1);
        // A start inside the inflation (after a bump, or parked close to a rack) may move through
        // lethal cells only while they get farther from obstacles: escape, never approach.
        let start_lethal = map.cost[start_idx] == LETHAL;
        let h = |i: usize, j: usize| {
            let dx = i as f64 - goal_cell.0 as f64;
            let dy = j as f64 - goal_cell.1 as f64;
            (dx * dx + dy * dy).sqrt() * spec.resolution
        };
        let mut heap = BinaryHeap::new();
        let mut order = 0u64;
        self.g[start_idx] = 0.0;
        heap.push(Node {
            f: h(si, sj),
            order,
            idx: start_idx,
        });
        const NB: [(i64, i64, f64); 8] = [
            (1, 0, 1.0),
            (-1, 0, 1.0),
            (0, 1, 1.0),
            (0, -1, 1.0),
            (1, 1, std::f64::consts::SQRT_2),
            (1, -1, std::f64::consts::SQRT_2),
            (-1, 1, std::f64::consts::SQRT_2),
            (-1, -1, std::f64::consts::SQRT_2),
        ];
        let mut found = false;
        while let Some(Node { idx, .. }) = heap.pop() {
            if self.closed[idx] {
                continue;
            }
            self.closed[idx] = true;
            self.expanded += 1;
            if idx == goal_idx {
                found = true;
                break;
            }
            let (i, j) = ((idx % spec.width) as i64, (idx / spec.width) as i64);
            let here_lethal = map.cost[idx] == LETHAL;
            for (di, dj, len) in NB {
                let (ni, nj) = (i + di, j + dj);
                if ni < 0 || nj < 0 || ni >= spec.width as i64 || nj >= spec.height as i64 {
                    continue;
                }
                let nidx = spec.index(ni as usize, nj as usize);
                if self.closed[nidx] {
                    continue;
                }
                let c = map.cost[nidx];
                let cost = if c == LETHAL {
                    let escaping = start_lethal
                        && here_lethal
                        && map.distance_at(spec.center(ni as usize, nj as usize))
                            > map.distance_at(spec.center(i as usize, j as usize))
                        && !map.occupied(nidx);
                    if !escaping {
                        continue;
                    }
                    50.0
                } else {
                    weight(c)
                };
                let g = self.g[idx] + len * spec.resolution * cost;
                if g < self.g[nidx] {
                    self.g[nidx] = g;
                    self.parent[nidx] = idx as u32;
                    order += 1;
                    heap.push(Node {
                        f: g + h(ni as usize, nj as usize),
                        order,
                        idx: nidx,
                    });
                }
            }
        }
        if !found {
            return Err(PlanError::NoPath);
        }
        let mut cells = vec![goal_idx];
        let mut cur = goal_idx;
        while cur != start_idx {
            cur = self.parent[cur] as usize;
            cells.push(cur);
        }
        cells.reverse();
        let mut path: Vec<[f64; 2]> = cells
            .iter()
            .map(|&c| spec.center(c % spec.width, c / spec.width))
            .collect();
        path[0] = start;
        if goal_exact && let Some(last) = path.last_mut() {
            *last = goal;
        }
        Ok(path)
    }
}

/// The cell nearest the goal within `tol` of it (by cell centres) that `ok` accepts, if any.
pub(super) fn nearest_cell(
    map: &Costmap,
    goal: [f64; 2],
    tol: f64,
    ok: impl Fn(usize, usize) -> bool,
) -> Option<(usize, usize)> {
    let spec = &map.spec;
    let r = (tol / spec.resolution).ceil() as i64;
    let (gi, gj) = spec.cell_of(goal)?;
    let mut best: Option<((usize, usize), f64)> = None;
    for dj in -r..=r {
        for di in -r..=r {
            let (i, j) = (gi as i64 + di, gj as i64 + dj);
            if i < 0 || j < 0 || i >= spec.width as i64 || j >= spec.height as i64 {
                continue;
            }
            let d = ((di * di + dj * dj) as f64).sqrt() * spec.resolution;
            if d > tol || !ok(i as usize, j as usize) {
                continue;
            }
            if best.is_none_or(|(_, bd)| d < bd) {
                best = Some(((i as usize, j as usize), d));
            }
        }
    }
    best.map(|b| b.0)
}
