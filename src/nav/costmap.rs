//! The occupancy grid the planner searches: a static layer rasterised from the factory model, an
//! obstacle layer that perception writes into (evidence per cell from stereo points, see
//! [`Costmap::integrate`]), and their union inflated by the robot's footprint into a cost per cell.

use crate::world::{FactoryModel, Solid};

/// Cost of a cell the robot's centre may not enter.
pub const LETHAL: u16 = u16::MAX;

#[derive(Debug, Clone, PartialEq)]
/// Geometry of a square-celled grid over the floor, in the world frame; cell (i, j) has its
/// centre at `origin + (i, j) * resolution` and index `j * width + i`.
pub struct GridSpec {
    /// World position of the centre of cell (0, 0).
    pub origin: [f64; 2],
    /// Cell side, metres.
    pub resolution: f64,
    /// Cells along world x.
    pub width: usize,
    /// Cells along world y.
    pub height: usize,
}

impl GridSpec {
    /// The cell whose centre is nearest to world point `p` (metres), or None off the grid.
    pub fn cell_of(&self, p: [f64; 2]) -> Option<(usize, usize)> {
        let i = ((p[0] - self.origin[0]) / self.resolution).round();
        let j = ((p[1] - self.origin[1]) / self.resolution).round();
        if i < 0.0 || j < 0.0 || i >= self.width as f64 || j >= self.height as f64 {
            None
        } else {
            Some((i as usize, j as usize))
        }
    }

    /// World position (metres) of the centre of cell (i, j).
    pub fn center(&self, i: usize, j: usize) -> [f64; 2] {
        [
            self.origin[0] + i as f64 * self.resolution,
            self.origin[1] + j as f64 * self.resolution,
        ]
    }

    /// Row-major index of cell (i, j) into the per-cell vectors.
    pub fn index(&self, i: usize, j: usize) -> usize {
        j * self.width + i
    }
}

/// How the footprint turns occupancy into cost.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Inflation {
    /// Centres closer than this to an occupied cell are lethal (inscribed radius + margin).
    pub lethal_radius: f64,
    /// Beyond the lethal radius, cost decays to nothing at this distance.
    pub cost_radius: f64,
    /// Cost added at the lethal boundary (a free cell costs 1 per metre... scaled below).
    pub cost_scale: f64,
}

/// How world points from perception turn into obstacle evidence.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObstacleParams {
    /// Points between these heights above the floor (metres) are obstacle points; below the lower
    /// one they are floor points, above the upper one they pass over the robot.
    pub min_height: f64,
    /// Upper height of obstacle points above the floor, metres (see `min_height`).
    pub max_height: f64,
    /// Points farther than this from the camera (metres, in the plane) are not used: the depth
    /// error grows with the square of the distance.
    pub max_range: f64,
    /// A point within this distance (plus twice its own uncertainty) of the factory model's solids
    /// is explained by the model.
    pub explained_within: f64,
    /// Evidence added to a cell holding obstacle points in a frame...
    pub hit: i16,
    /// ... taken from a cell in which the floor was seen, or which a sight line crossed lower
    /// than `min_height` ...
    pub miss: i16,
    /// ... or which the camera had in view without seeing anything in it ...
    pub unseen: i16,
    /// ... kept within 0..=max_evidence, and occupied at or above `threshold` (at least 1).
    pub max_evidence: i16,
    /// Evidence at or above which a cell is occupied (at least 1).
    pub threshold: i16,
    /// A cell whose last hit is older than this (seconds) loses `unseen` per frame whether the
    /// camera has it in view or not: evidence decays by age, so a mover's trail or a cell
    /// behind the robot does not stay for ever.
    pub decay_s: f64,
    /// How far behind the face seen (metres, along the sight line) a perceived obstacle is
    /// taken to go on: the cameras see the near face of a pallet, not its depth. Cells in that
    /// shadow whose floor has not been seen within `decay_s` count as occupied while the cell
    /// that cast them is; seeing their floor clears them. Zero: no shadow.
    pub shadow_depth: f64,
}

impl Default for ObstacleParams {
    fn default() -> Self {
        ObstacleParams {
            min_height: 0.08,
            max_height: 1.8,
            max_range: 8.0,
            explained_within: 0.15,
            hit: 4,
            miss: 2,
            unseen: 1,
            max_evidence: 20,
            threshold: 8,
            decay_s: 10.0,
            shadow_depth: 1.0,
        }
    }
}

/// An obstacle layer: cells marked occupied by perception, with a per-cell evidence count.
#[derive(Debug, Clone, PartialEq)]
pub struct ObstacleLayer {
    /// How points turn into evidence.
    pub params: ObstacleParams,
    evidence: Vec<i16>,
    /// Scratch: the frame's vote per cell (+1 hit, -1 miss), reset after each frame.
    vote: Vec<i8>,
    touched: Vec<usize>,
    /// Cells with evidence above zero, in index order.
    active: Vec<usize>,
    /// When each cell was last hit (seconds; -inf never).
    last_hit: Vec<f64>,
    /// When the floor of each cell was last seen, or a sight line crossed it low (seconds; -inf
    /// never).
    last_free: Vec<f64>,
    /// The occupied cell whose shadow each cell lies in ([`NO_SHADOW`] none): the unseen part of
    /// a perceived obstacle behind its face (`ObstacleParams::shadow_depth`).
    shadow_of: Vec<u32>,
    /// The cells in a shadow, in index order.
    shadowed: Vec<usize>,
}

/// `ObstacleLayer::shadow_of` of a cell in no shadow.
const NO_SHADOW: u32 = u32::MAX;

impl ObstacleLayer {
    fn new(n: usize) -> Self {
        Self {
            params: ObstacleParams::default(),
            evidence: vec![0; n],
            vote: vec![0; n],
            touched: Vec::new(),
            active: Vec::new(),
            last_hit: vec![f64::NEG_INFINITY; n],
            last_free: vec![f64::NEG_INFINITY; n],
            shadow_of: vec![NO_SHADOW; n],
            shadowed: Vec::new(),
        }
    }

    /// Does the cell at index `idx` lie in the shadow of an occupied cell: behind the face seen
    /// of a perceived obstacle, its floor not seen?
    pub fn shadowed(&self, idx: usize) -> bool {
        self.shadow_of[idx] != NO_SHADOW
    }

    /// Centres of the shadowed cells (world metres), in index order.
    pub fn shadow_cells(&self, spec: &GridSpec) -> Vec<[f64; 2]> {
        self.shadowed
            .iter()
            .map(|&i| spec.center(i % spec.width, i / spec.width))
            .collect()
    }

    /// Drop the shadows whose casting cell is no longer occupied; true if any went.
    fn prune_shadows(&mut self) -> bool {
        let before = self.shadowed.len();
        let mut kept = std::mem::take(&mut self.shadowed);
        kept.retain(|&k| {
            let src = self.shadow_of[k];
            let live = src != NO_SHADOW && self.occupied(src as usize);
            if !live {
                self.shadow_of[k] = NO_SHADOW;
            }
            live
        });
        self.shadowed = kept;
        self.shadowed.len() != before
    }

    /// Is the cell at index `idx` occupied (evidence at or above the threshold)?
    pub fn occupied(&self, idx: usize) -> bool {
        self.evidence[idx] >= self.params.threshold
    }

    /// Number of occupied cells.
    pub fn count(&self) -> usize {
        (0..self.evidence.len())
            .filter(|&i| self.occupied(i))
            .count()
    }

    /// Centres of the occupied cells (world metres), row by row.
    pub fn cells(&self, spec: &GridSpec) -> Vec<[f64; 2]> {
        (0..self.evidence.len())
            .filter(|&i| self.occupied(i))
            .map(|i| spec.center(i % spec.width, i / spec.width))
            .collect()
    }
}

/// A perceived point in the world frame (metres, z up from the floor) with the 1-sigma
/// uncertainty of its floor position (metres).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SeenPoint {
    /// Position in the world frame, metres (z up from the floor).
    pub p: [f64; 3],
    /// 1-sigma uncertainty of the floor position (x, y), metres.
    pub sigma: f64,
}

/// What one frame did to the obstacle layer.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Integration {
    /// Points between the heights that voted for an obstacle.
    pub obstacle_points: usize,
    /// Points below `min_height`: floor seen, which clears their cell.
    pub floor_points: usize,
    /// Obstacle-height points within reach of the factory model: already known, no vote.
    pub explained_points: usize,
    /// Cells that became occupied / free.
    pub marked: usize,
    /// Cells that became free.
    pub cleared: usize,
}

#[derive(Debug, Clone)]
/// The navigation cost map: the factory model rasterised into a static layer, perception's
/// obstacle layer, and the per-cell cost the planner uses after inflation by the footprint.
pub struct Costmap {
    /// Grid geometry, world frame.
    pub spec: GridSpec,
    /// How occupancy turns into cost.
    pub inflation: Inflation,
    /// Occupied by the factory model.
    pub static_layer: Vec<bool>,
    /// Distance from each cell centre to the factory model (static layer only), metres.
    static_distance: Vec<f32>,
    /// Perception's evidence layer.
    pub obstacles: ObstacleLayer,
    /// Distance from each cell centre to the nearest occupied cell, metres.
    distance: Vec<f32>,
    /// Per-cell cost, row-major (`spec.index`); [`LETHAL`] where the robot's centre may not go.
    pub cost: Vec<u16>,
    revision: u64,
}

impl Costmap {
    /// Rasterise the factory model at `resolution` metres per cell.
    pub fn from_factory(model: &FactoryModel, resolution: f64, inflation: Inflation) -> Costmap {
        let f = &model.floor;
        let width = ((f.max[0] - f.min[0]) / resolution).ceil() as usize + 1;
        let height = ((f.max[1] - f.min[1]) / resolution).ceil() as usize + 1;
        let spec = GridSpec {
            origin: f.min,
            resolution,
            width,
            height,
        };
        let n = width * height;
        let mut static_layer = vec![false; n];
        // The floor's edge is a wall too: the robot may not leave the factory.
        for i in 0..width {
            static_layer[spec.index(i, 0)] = true;
            static_layer[spec.index(i, height - 1)] = true;
        }
        for j in 0..height {
            static_layer[spec.index(0, j)] = true;
            static_layer[spec.index(width - 1, j)] = true;
        }
        for s in &model.solids {
            rasterise(&spec, s, &mut static_layer);
        }
        let mut map = Costmap {
            static_distance: distance_transform(&spec, &static_layer),
            obstacles: ObstacleLayer::new(n),
            distance: vec![0.0; n],
            cost: vec![0; n],
            spec,
            inflation,
            static_layer,
            revision: 0,
        };
        map.rebuild();
        map
    }

    /// Changes whenever the cost changes; planners compare it to know when to re-plan.
    pub fn revision(&self) -> u64 {
        self.revision
    }

    /// Is the cell occupied by the factory model or by perceived obstacles (their cells, and the
    /// shadows behind them)?
    pub fn occupied(&self, idx: usize) -> bool {
        self.static_layer[idx] || self.obstacles.occupied(idx) || self.obstacles.shadowed(idx)
    }

    /// Recompute distances and costs from both layers.
    pub fn rebuild(&mut self) {
        let occ: Vec<bool> = (0..self.static_layer.len())
            .map(|i| self.occupied(i))
            .collect();
        self.distance = distance_transform(&self.spec, &occ);
        let inf = self.inflation;
        for (c, d) in self.cost.iter_mut().zip(&self.distance) {
            let d = *d as f64;
            *c = if d < inf.lethal_radius {
                LETHAL
            } else if d < inf.cost_radius {
                let f = (inf.cost_radius - d) / (inf.cost_radius - inf.lethal_radius);
                1 + (inf.cost_scale * f * f) as u16
            } else {
                1
            };
        }
        self.revision += 1;
    }

    /// Fold one frame of perceived world points (metres, z up from the floor) seen from `camera`
    /// into the obstacle layer, and rebuild the costs if a cell changed state. Within the frame each
    /// cell votes once: a cell holding an obstacle point gains `hit`; a cell where the floor was
    /// seen, or that a sight line to a point crossed below `min_height`, loses `miss` (a sight line
    /// that low would have met any obstacle standing there). Points near the factory model's
    /// solids are explained by the map and only clear.
    ///
    /// A cell holding evidence that the camera had in view (`in_view` of a point `min_height` +
    /// 0.2 m above its centre) without a single point in it this frame loses `unseen`: a real
    /// obstacle gives points in most frames, a wrong stereo match or a mover that has left does
    /// not. Occlusion is not modelled: an obstacle hidden behind another fades, and comes back
    /// when it is seen again.
    ///
    /// A cell not hit for `decay_s` before `time` (the frame's capture, seconds) loses `unseen`
    /// per frame, in view or not.
    pub fn integrate(
        &mut self,
        time: f64,
        camera: [f64; 3],
        points: &[SeenPoint],
        in_view: &dyn Fn([f64; 3]) -> bool,
    ) -> Integration {
        let p = self.obstacles.params;
        let mut out = Integration::default();
        let spec = self.spec.clone();
        let Some(cam_cell) = spec.cell_of([camera[0], camera[1]]) else {
            return out;
        };
        // The obstacle points' cells, where they are and the sight line's direction on: the
        // shadows they cast once the votes are in.
        let mut casts: Vec<(usize, [f64; 2], [f64; 2])> = Vec::new();
        for sp in points {
            let q = sp.p;
            let range = ((q[0] - camera[0]).powi(2) + (q[1] - camera[1]).powi(2)).sqrt();
            if range > p.max_range || q[2] > p.max_height {
                continue;
            }
            let Some(cell) = spec.cell_of([q[0], q[1]]) else {
                continue;
            };
            let idx = spec.index(cell.0, cell.1);
            let obstacle = q[2] >= p.min_height;
            let explained = self.static_distance[idx] as f64 <= p.explained_within + 2.0 * sp.sigma;
            if obstacle && explained {
                out.explained_points += 1;
            } else if obstacle {
                out.obstacle_points += 1;
                self.vote(idx, 1);
                if p.shadow_depth > 0.0 && range > 1e-6 {
                    let dir = [(q[0] - camera[0]) / range, (q[1] - camera[1]) / range];
                    casts.push((idx, [q[0], q[1]], dir));
                }
            } else {
                out.floor_points += 1;
            }
            // The sight line: from the camera's height down (or up) to the point; it clears the
            // cells it crosses below `min_height`, and the point's own cell if it is floor.
            let (ci, cj) = (cam_cell.0 as i64, cam_cell.1 as i64);
            let (ti, tj) = (cell.0 as i64, cell.1 as i64);
            let steps = (ti - ci).abs().max((tj - cj).abs());
            for s in 1..=steps {
                let f = s as f64 / steps as f64;
                let h = camera[2] + f * (q[2] - camera[2]);
                if h >= p.min_height {
                    continue;
                }
                let i = ci + ((ti - ci) as f64 * f).round() as i64;
                let j = cj + ((tj - cj) as f64 * f).round() as i64;
                let k = spec.index(i as usize, j as usize);
                if s == steps && obstacle {
                    continue;
                }
                self.vote(k, -1);
            }
            if !obstacle && steps == 0 {
                self.vote(idx, -1);
            }
        }
        // Cells with evidence that were in view but got no point this frame.
        let active = std::mem::take(&mut self.obstacles.active);
        for &k in &active {
            if self.obstacles.vote[k] == 0 {
                let c = spec.center(k % spec.width, k / spec.width);
                let aged = time - self.obstacles.last_hit[k] > p.decay_s;
                if aged || in_view([c[0], c[1], p.min_height + 0.2]) {
                    self.obstacles.vote[k] = -2;
                    self.obstacles.touched.push(k);
                }
            }
        }
        let mut changed = false;
        let touched = std::mem::take(&mut self.obstacles.touched);
        for &k in &touched {
            let before = self.obstacles.occupied(k);
            let v = self.obstacles.vote[k];
            self.obstacles.vote[k] = 0;
            let e = &mut self.obstacles.evidence[k];
            if v == 1 {
                self.obstacles.last_hit[k] = time;
            } else if v == -1 {
                // The floor seen, or a sight line low across it: nothing stands there now.
                self.obstacles.last_free[k] = time;
                if self.obstacles.shadow_of[k] != NO_SHADOW {
                    self.obstacles.shadow_of[k] = NO_SHADOW;
                    changed = true;
                }
            }
            *e = match v {
                1 => *e + p.hit,
                -2 => *e - p.unseen,
                _ => *e - p.miss,
            }
            .clamp(0, p.max_evidence);
            let after = self.obstacles.occupied(k);
            if before != after {
                changed = true;
                if after {
                    out.marked += 1;
                } else {
                    out.cleared += 1;
                }
            }
        }
        // The active set: what was active or touched and still holds evidence.
        let mut next = active;
        next.extend(touched.iter().copied());
        next.sort_unstable();
        next.dedup();
        next.retain(|&k| self.obstacles.evidence[k] > 0);
        self.obstacles.active = next;
        self.obstacles.touched = touched;
        self.obstacles.touched.clear();
        changed |= self.obstacles.prune_shadows();
        changed |= self.cast_shadows(time, &casts);
        if changed {
            self.rebuild();
        }
        out
    }

    /// Lay the shadow of each occupied cell that held an obstacle point this frame: the cells
    /// up to `shadow_depth` beyond the point along its sight line, stopping at the factory model,
    /// except those whose floor was seen within `decay_s`. True if a cell came into a shadow.
    fn cast_shadows(&mut self, time: f64, casts: &[(usize, [f64; 2], [f64; 2])]) -> bool {
        let p = self.obstacles.params;
        let step = 0.5 * self.spec.resolution;
        let steps = (p.shadow_depth / step).round() as usize;
        let mut added = false;
        for &(src, q, dir) in casts {
            if !self.obstacles.occupied(src) {
                continue;
            }
            for s in 1..=steps {
                let d = s as f64 * step;
                let Some((i, j)) = self.spec.cell_of([q[0] + d * dir[0], q[1] + d * dir[1]]) else {
                    break;
                };
                let k = self.spec.index(i, j);
                if self.static_layer[k] {
                    break;
                }
                if k == src
                    || self.obstacles.occupied(k)
                    || time - self.obstacles.last_free[k] <= p.decay_s
                {
                    continue;
                }
                let slot = &mut self.obstacles.shadow_of[k];
                if *slot == NO_SHADOW {
                    self.obstacles.shadowed.push(k);
                    added = true;
                }
                *slot = src as u32;
            }
        }
        if added {
            self.obstacles.shadowed.sort_unstable();
        }
        added
    }

    /// Forget the evidence of every cell not hit within `stale_s` before `now` (the recovery's
    /// "clear what has gone stale"); rebuilds the costs if a cell was occupied. Returns the
    /// occupied cells cleared.
    pub fn clear_stale(&mut self, now: f64, stale_s: f64) -> usize {
        let mut cleared = 0;
        let active = std::mem::take(&mut self.obstacles.active);
        let mut keep = Vec::with_capacity(active.len());
        for k in active {
            if now - self.obstacles.last_hit[k] > stale_s {
                if self.obstacles.occupied(k) {
                    cleared += 1;
                }
                self.obstacles.evidence[k] = 0;
            } else {
                keep.push(k);
            }
        }
        self.obstacles.active = keep;
        self.obstacles.prune_shadows();
        if cleared > 0 {
            self.rebuild();
        }
        cleared
    }

    /// The points of a frame (world metres, z up) that the obstacle layer would take as
    /// obstacle points: at obstacle height, within range of `camera` and not explained by the
    /// factory model. The collision monitor's evidence.
    pub fn obstacle_points(&self, camera: [f64; 3], points: &[SeenPoint]) -> Vec<[f64; 2]> {
        let p = self.obstacles.params;
        points
            .iter()
            .filter(|sp| {
                let q = sp.p;
                let range = (q[0] - camera[0]).hypot(q[1] - camera[1]);
                if range > p.max_range || q[2] > p.max_height || q[2] < p.min_height {
                    return false;
                }
                self.spec.cell_of([q[0], q[1]]).is_some_and(|(i, j)| {
                    self.static_distance[self.spec.index(i, j)] as f64
                        > p.explained_within + 2.0 * sp.sigma
                })
            })
            .map(|sp| [sp.p[0], sp.p[1]])
            .collect()
    }

    /// Is `p` within the lethal radius of the factory model alone (not of perceived obstacles)?
    /// Off the grid counts as lethal.
    pub fn static_lethal(&self, p: [f64; 2]) -> bool {
        self.spec.cell_of(p).is_none_or(|(i, j)| {
            (self.static_distance[self.spec.index(i, j)] as f64) < self.inflation.lethal_radius
        })
    }

    /// A hit outvotes misses within one frame: the point is there, whatever else was seen past it.
    fn vote(&mut self, idx: usize, v: i8) {
        let slot = &mut self.obstacles.vote[idx];
        if *slot == 0 {
            self.obstacles.touched.push(idx);
        }
        if v > 0 {
            *slot = 1;
        } else if *slot == 0 {
            *slot = -1;
        }
    }

    /// Cost of the cell containing world point `p` (metres); [`LETHAL`] off the grid.
    pub fn cost_at(&self, p: [f64; 2]) -> u16 {
        self.spec
            .cell_of(p)
            .map_or(LETHAL, |(i, j)| self.cost[self.spec.index(i, j)])
    }

    /// Distance (metres) from `p` to the nearest occupied cell.
    pub fn distance_at(&self, p: [f64; 2]) -> f64 {
        self.spec
            .cell_of(p)
            .map_or(0.0, |(i, j)| self.distance[self.spec.index(i, j)] as f64)
    }
}

/// Mark every cell whose centre lies inside the solid's footprint (grown by half a cell so thin
/// walls never fall between centres).
fn rasterise(spec: &GridSpec, s: &Solid, occ: &mut [bool]) {
    let grown = Solid {
        half: [
            s.half[0] + spec.resolution * 0.5,
            s.half[1] + spec.resolution * 0.5,
            s.half[2],
        ],
        ..s.clone()
    };
    let fp = grown.footprint();
    let (mut xmin, mut xmax, mut ymin, mut ymax) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for p in fp {
        xmin = xmin.min(p[0]);
        xmax = xmax.max(p[0]);
        ymin = ymin.min(p[1]);
        ymax = ymax.max(p[1]);
    }
    let r = spec.resolution;
    let i0 = ((xmin - spec.origin[0]) / r).floor().max(0.0) as usize;
    let i1 = (((xmax - spec.origin[0]) / r).ceil() as usize).min(spec.width - 1);
    let j0 = ((ymin - spec.origin[1]) / r).floor().max(0.0) as usize;
    let j1 = (((ymax - spec.origin[1]) / r).ceil() as usize).min(spec.height - 1);
    for j in j0..=j1 {
        for i in i0..=i1 {
            if grown.contains_xy(spec.center(i, j)) {
                occ[spec.index(i, j)] = true;
            }
        }
    }
}

/// Exact Euclidean distance transform (Felzenszwalb & Huttenlocher), in metres.
fn distance_transform(spec: &GridSpec, occ: &[bool]) -> Vec<f32> {
    let (w, h) = (spec.width, spec.height);
    let inf = 1e20f64;
    let mut f: Vec<f64> = occ.iter().map(|&o| if o { 0.0 } else { inf }).collect();
    let mut buf = vec![0.0; w.max(h)];
    let mut out = vec![0.0; w.max(h)];
    let mut v = vec![0usize; w.max(h)];
    let mut z = vec![0.0f64; w.max(h) + 1];
    // Columns then rows.
    for i in 0..w {
        for j in 0..h {
            buf[j] = f[j * w + i];
        }
        dt_1d(&buf[..h], &mut out[..h], &mut v, &mut z);
        for j in 0..h {
            f[j * w + i] = out[j];
        }
    }
    for j in 0..h {
        buf[..w].copy_from_slice(&f[j * w..(j + 1) * w]);
        dt_1d(&buf[..w], &mut out[..w], &mut v, &mut z);
        f[j * w..(j + 1) * w].copy_from_slice(&out[..w]);
    }
    f.iter()
        .map(|d| (d.sqrt() * spec.resolution) as f32)
        .collect()
}

fn dt_1d(f: &[f64], d: &mut [f64], v: &mut [usize], z: &mut [f64]) {
    let n = f.len();
    let parabola = |q: usize, p: usize| {
        ((f[q] + (q * q) as f64) - (f[p] + (p * p) as f64)) / (2.0 * (q as f64 - p as f64))
    };
    let mut k = 0usize;
    v[0] = 0;
    z[0] = f64::NEG_INFINITY;
    z[1] = f64::INFINITY;
    for q in 1..n {
        let mut s = parabola(q, v[k]);
        while s <= z[k] {
            k -= 1;
            s = parabola(q, v[k]);
        }
        k += 1;
        v[k] = q;
        z[k] = s;
        z[k + 1] = f64::INFINITY;
    }
    k = 0;
    for (q, dq) in d.iter_mut().enumerate().take(n) {
        while z[k + 1] < q as f64 {
            k += 1;
        }
        let p = v[k];
        let dx = q as f64 - p as f64;
        *dq = dx * dx + f[p];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn evidence_decays_by_age_out_of_view_and_clearing_forgets_stale_cells() {
        let model = crate::world::FactoryModel {
            floor: crate::world::Floor {
                min: [0.0, 0.0],
                max: [10.0, 10.0],
                material: "floor_concrete".into(),
            },
            solids: vec![],
            targets: vec![],
        };
        let inflation = Inflation {
            lethal_radius: 0.3,
            cost_radius: 1.0,
            cost_scale: 30.0,
        };
        let mut map = Costmap::from_factory(&model, 0.05, inflation);
        let cam = [1.0, 5.0, 1.0];
        let pts: Vec<SeenPoint> = (0..5)
            .map(|k| SeenPoint {
                p: [5.0, 5.0 + 0.004 * k as f64, 0.5],
                sigma: 0.01,
            })
            .collect();
        // Five frames with hits: occupied and at full evidence.
        for k in 0..5 {
            map.integrate(0.1 * k as f64, cam, &pts, &|_| false);
        }
        assert_eq!(map.obstacles.count(), 1);
        // Out of view and unseen for less than decay_s: it stays.
        for k in 0..50 {
            map.integrate(1.0 + 0.1 * k as f64, cam, &[], &|_| false);
        }
        assert_eq!(map.obstacles.count(), 1, "decayed before decay_s");
        // Past decay_s it loses `unseen` a frame, out of view, and clears.
        for k in 0..30 {
            map.integrate(11.0 + 0.1 * k as f64, cam, &[], &|_| false);
        }
        assert_eq!(map.obstacles.count(), 0, "never decayed out of view");
        // Clearing stale cells: a cell hit at t = 20 is forgotten at 23 with stale_s 2, and a
        // fresh one is kept.
        for k in 0..3 {
            map.integrate(20.0 + 0.1 * k as f64, cam, &pts, &|_| false);
        }
        assert_eq!(map.obstacles.count(), 1);
        assert_eq!(map.clear_stale(20.5, 2.0), 0);
        assert_eq!(map.clear_stale(23.0, 2.0), 1);
        assert_eq!(map.obstacles.count(), 0);
    }

    fn empty_map() -> Costmap {
        let model = FactoryModel {
            floor: crate::world::Floor {
                min: [0.0, 0.0],
                max: [10.0, 6.0],
                material: "floor_concrete".into(),
            },
            solids: Vec::new(),
            targets: Vec::new(),
        };
        let inf = Inflation {
            lethal_radius: 0.45,
            cost_radius: 1.0,
            cost_scale: 30.0,
        };
        Costmap::from_factory(&model, 0.05, inf)
    }

    /// The floor points of a strip at `x` between y 2.8 and 3.2.
    fn floor_strip(x: f64) -> Vec<SeenPoint> {
        (0..9)
            .map(|i| SeenPoint {
                p: [x, 2.8 + 0.05 * i as f64, 0.0],
                sigma: 0.02,
            })
            .collect()
    }

    #[test]
    fn the_unseen_depth_behind_a_face_is_occupied_until_its_floor_is_seen() {
        let face: Vec<SeenPoint> = (0..9)
            .map(|i| SeenPoint {
                p: [5.0, 2.8 + 0.05 * i as f64, 0.5],
                sigma: 0.02,
            })
            .collect();
        let cam = [1.0, 3.0, 0.85];
        let occupied_at = |map: &Costmap, p: [f64; 2]| {
            let (i, j) = map.spec.cell_of(p).unwrap();
            map.occupied(map.spec.index(i, j))
        };
        let mut map = empty_map();
        map.integrate(0.0, cam, &face, &|_| false);
        assert!(
            map.obstacles.shadow_cells(&map.spec).is_empty(),
            "a face not yet taken for an obstacle casts no shadow"
        );
        map.integrate(0.1, cam, &face, &|_| false);
        // Behind the face along the sight lines, to the shadow's depth (1 m) and no farther.
        for x in [5.3, 5.6, 5.95] {
            assert!(occupied_at(&map, [x, 3.0]), "x = {x} not in the shadow");
        }
        assert!(
            !occupied_at(&map, [6.2, 3.0]),
            "the shadow goes past its depth"
        );
        assert!(
            !occupied_at(&map, [5.5, 3.6]),
            "the shadow spreads off the sight lines"
        );
        assert!(
            !occupied_at(&map, [4.7, 3.0]),
            "a shadow in front of the face"
        );
        assert_eq!(map.obstacles.count(), 9, "the shadow is not evidence");
        assert_eq!(map.cost_at([6.3, 3.0]), LETHAL, "the shadow is inflated");
        // Seen from the side, the floor behind the face clears its cells of the shadow.
        map.integrate(0.2, [5.6, 1.0, 0.85], &floor_strip(5.6), &|_| false);
        assert!(!occupied_at(&map, [5.6, 3.0]));
        assert!(occupied_at(&map, [5.3, 3.0]));
        // ... and a floor seen within decay_s is not shadowed again.
        map.integrate(0.3, cam, &face, &|_| false);
        assert!(!occupied_at(&map, [5.6, 3.0]));
        assert!(occupied_at(&map, [5.3, 3.0]));
        // The face's own floor seen: once the face is no longer occupied, nor is its shadow.
        for k in 0..12 {
            map.integrate(
                0.4 + 0.1 * k as f64,
                [5.0, 1.0, 0.85],
                &floor_strip(5.0),
                &|_| false,
            );
        }
        assert_eq!(map.obstacles.count(), 0);
        assert!(map.obstacles.shadow_cells(&map.spec).is_empty());
        assert!(!occupied_at(&map, [5.3, 3.0]));
        // A depth of 0: no shadow.
        let mut map = empty_map();
        map.obstacles.params.shadow_depth = 0.0;
        for k in 0..3 {
            map.integrate(0.1 * k as f64, cam, &face, &|_| false);
        }
        assert_eq!(map.obstacles.count(), 9);
        assert!(!occupied_at(&map, [5.3, 3.0]));
    }

    #[test]
    fn stereo_points_mark_an_obstacle_and_the_floor_seen_again_clears_it() {
        let mut map = empty_map();
        let cam = [1.0, 3.0, 1.4];
        // A box face at x = 5 between y 2.8 and 3.2, 0.2 to 1.0 m up.
        let face: Vec<SeenPoint> = (0..9)
            .flat_map(|i| {
                (0..5).map(move |k| SeenPoint {
                    p: [5.0, 2.8 + 0.05 * i as f64, 0.2 + 0.2 * k as f64],
                    sigma: 0.02,
                })
            })
            .collect();
        let r0 = map.revision();
        let first = map.integrate(0.0, cam, &face, &|_| false);
        assert_eq!(first.obstacle_points, 45);
        assert_eq!(first.marked, 0, "one frame is not yet evidence enough");
        let second = map.integrate(0.0, cam, &face, &|_| false);
        assert!(second.marked >= 9, "{second:?}");
        assert!(map.revision() > r0);
        assert_eq!(map.cost_at([5.0, 3.0]), LETHAL);
        assert_eq!(map.cost_at([4.6, 3.0]), LETHAL, "inflated by the footprint");
        assert_eq!(map.cost_at([3.0, 3.0]), 1);
        // The box is gone: the floor where it stood is seen, frame after frame.
        let floor: Vec<SeenPoint> = (0..9)
            .map(|i| SeenPoint {
                p: [5.0, 2.8 + 0.05 * i as f64, 0.0],
                sigma: 0.02,
            })
            .collect();
        let mut cleared = 0;
        for _ in 0..4 {
            cleared += map.integrate(0.0, cam, &floor, &|_| false).cleared;
        }
        assert!(cleared >= 9);
        assert_eq!(map.obstacles.count(), 0);
        assert_eq!(map.cost_at([5.0, 3.0]), 1);
    }

    #[test]
    fn an_obstacle_in_view_that_gives_no_more_points_fades() {
        let mut map = empty_map();
        let cam = [1.0, 3.0, 1.4];
        let pts = [SeenPoint {
            p: [5.0, 3.0, 0.5],
            sigma: 0.02,
        }];
        for _ in 0..5 {
            map.integrate(0.0, cam, &pts, &|_| true);
        }
        assert_eq!(map.obstacles.count(), 1);
        // Out of view, it stays; in view without points, it fades.
        for _ in 0..10 {
            map.integrate(0.0, cam, &[], &|_| false);
        }
        assert_eq!(map.obstacles.count(), 1);
        let mut frames = 0;
        while map.obstacles.count() > 0 {
            map.integrate(0.0, cam, &[], &|_| true);
            frames += 1;
            assert!(frames < 20);
        }
        assert!(frames >= 3, "one empty frame must not erase it ({frames})");
    }

    #[test]
    fn points_on_the_factory_model_and_over_the_robot_are_not_obstacles() {
        let mut map = empty_map();
        let cam = [1.0, 3.0, 1.4];
        // The floor's edge is a wall of the static layer (y = 6).
        let wall: Vec<SeenPoint> = (0..5)
            .map(|k| SeenPoint {
                p: [4.0, 5.98, 0.3 * k as f64 + 0.2],
                sigma: 0.05,
            })
            .collect();
        let high = [SeenPoint {
            p: [5.0, 3.0, 2.5],
            sigma: 0.01,
        }];
        for _ in 0..5 {
            let r = map.integrate(0.0, cam, &wall, &|_| false);
            assert_eq!(r.explained_points, 5);
            map.integrate(0.0, cam, &high, &|_| false);
        }
        assert_eq!(map.obstacles.count(), 0);
    }

    #[test]
    fn distance_transform_matches_brute_force() {
        let spec = GridSpec {
            origin: [0.0, 0.0],
            resolution: 0.1,
            width: 23,
            height: 17,
        };
        let mut occ = vec![false; 23 * 17];
        for &(i, j) in &[(3usize, 4usize), (15, 2), (20, 16), (7, 12)] {
            occ[spec.index(i, j)] = true;
        }
        let d = distance_transform(&spec, &occ);
        for j in 0..17 {
            for i in 0..23 {
                let mut best = f64::MAX;
                for jj in 0..17 {
                    for ii in 0..23 {
                        if occ[spec.index(ii, jj)] {
                            let dd = ((i as f64 - ii as f64).powi(2)
                                + (j as f64 - jj as f64).powi(2))
                            .sqrt();
                            best = best.min(dd);
                        }
                    }
                }
                assert!(
                    (d[spec.index(i, j)] as f64 - best * 0.1).abs() < 1e-4,
                    "({i},{j})"
                );
            }
        }
    }
}
