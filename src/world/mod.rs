//! Worlds: the factory the robot knows, what exists only in the world, the mission and what the
//! scenario expects. One TOML file per world in `worlds/` (format: README, `spec.rs`).
//!
//! The split between the two is a type boundary: [`FactoryModel`] is all the stack may be given;
//! [`World::unexpected`] and [`World::movers`] go only to the simulator.

pub mod spec;

use std::path::{Path, PathBuf};

use crate::error::{FileError, from_toml, key_line_col};
use crate::math::Pose2;
pub use spec::{BoxKind, ExpectedOutcome, MoverMode};
use toml::Spanned;

/// Material names a world may use; each maps to a texture in `assets/`.
pub const MATERIALS: &[&str] = &[
    "floor_concrete",
    "floor_epoxy",
    "wall_paint",
    "wall_brick",
    "racking",
    "pallet_wood",
    "cardboard",
    "concrete",
    "metal",
    "plastic_crate",
    "barcode",
    "matte_light",
    "matte_dark",
];

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
/// What a [`Solid`] is: a wall or one of the box kinds.
pub enum SolidKind {
    /// A wall from `[[factory.walls]]`.
    Wall,
    /// A box of the given kind.
    Box(BoxKind),
}

impl SolidKind {
    /// The name used in reports ("wall", or the box kind's name).
    pub fn name(self) -> &'static str {
        match self {
            SolidKind::Wall => "wall",
            SolidKind::Box(k) => k.name(),
        }
    }
}

/// An oriented box standing on (or above) the floor: every wall, rack, pallet and crate.
#[derive(Debug, Clone, PartialEq)]
pub struct Solid {
    /// What the solid is.
    pub kind: SolidKind,
    /// Centre of the box in the world frame, metres.
    pub center: [f64; 3],
    /// Half extents along the box's own axes.
    pub half: [f64; 3],
    /// Rotation about +z, radians.
    pub yaw: f64,
    /// Render material by name (one of `MATERIALS`).
    pub material: String,
}

impl Solid {
    /// The four footprint corners on the floor, counter-clockwise.
    pub fn footprint(&self) -> [[f64; 2]; 4] {
        let p = Pose2::new(self.center[0], self.center[1], self.yaw);
        let [hx, hy, _] = self.half;
        [
            p.transform_point([hx, hy]),
            p.transform_point([-hx, hy]),
            p.transform_point([-hx, -hy]),
            p.transform_point([hx, -hy]),
        ]
    }

    /// Distance in the floor plane from `q` to the footprint (0 inside), metres.
    pub fn distance_xy(&self, q: [f64; 2]) -> f64 {
        let (c, s) = (self.yaw.cos(), self.yaw.sin());
        let (dx, dy) = (q[0] - self.center[0], q[1] - self.center[1]);
        let (lx, ly) = (c * dx + s * dy, -s * dx + c * dy);
        let ox = (lx.abs() - self.half[0]).max(0.0);
        let oy = (ly.abs() - self.half[1]).max(0.0);
        ox.hypot(oy)
    }

    /// Does the footprint contain the floor point `q`?
    pub fn contains_xy(&self, q: [f64; 2]) -> bool {
        let p = Pose2::new(self.center[0], self.center[1], self.yaw);
        let l = p.inverse_transform_point(q);
        l[0].abs() <= self.half[0] && l[1].abs() <= self.half[1]
    }
}

/// A bar-coded retroreflective target at a surveyed position.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Target {
    /// The bar code's number.
    pub id: u32,
    /// Surveyed position (x, y) in the world frame, metres.
    pub position: [f64; 2],
    /// Height of the target's centre above the floor, metres.
    pub height: f64,
}

#[derive(Debug, Clone, PartialEq)]
/// The drivable floor: an axis-aligned rectangle in the world frame.
pub struct Floor {
    /// Lower-left corner (x, y), metres.
    pub min: [f64; 2],
    /// Upper-right corner (x, y), metres.
    pub max: [f64; 2],
    /// Render material by name.
    pub material: String,
}

impl Floor {
    /// Is the world point `p` (x, y, metres) on the floor (edges included)?
    pub fn contains(&self, p: [f64; 2]) -> bool {
        p[0] >= self.min[0] && p[0] <= self.max[0] && p[1] >= self.min[1] && p[1] <= self.max[1]
    }
}

/// The factory layout the robot's software holds: what the stack is allowed to know.
#[derive(Debug, Clone, PartialEq)]
pub struct FactoryModel {
    /// The drivable floor.
    pub floor: Floor,
    /// Walls and fixed boxes the map knows.
    pub solids: Vec<Solid>,
    /// Localiser targets at their surveyed positions.
    pub targets: Vec<Target>,
}

/// A scripted obstacle moving along a polyline at constant speed, standing at its points for
/// the waits the world gives.
#[derive(Debug, Clone, PartialEq)]
pub struct Mover {
    /// The body (its centre's x, y are taken from the path; z and yaw from motion).
    pub solid: Solid,
    /// Path points (x, y) in the world frame, metres.
    pub path: Vec<[f64; 2]>,
    /// Speed along the track, m/s.
    pub speed: f64,
    /// What the mover does at the end of the path.
    pub mode: MoverMode,
    /// Sim seconds before the mover sets off.
    pub start_delay: f64,
    /// Seconds it stands at each path point (`wait_s`; zeros when the world gives none).
    pub waits: Vec<f64>,
    /// One period of its timetable, from `start_delay` on: the legs driven and the waits, in
    /// order (for ping-pong out and back; for a loop round to the first point). Computed once,
    /// since `pose_at` runs every physics step.
    pub schedule: Vec<Leg>,
}

/// One piece of a mover's timetable: from `a` at `t0` to `b` at `t1` (a wait when `a == b`),
/// heading `yaw` throughout.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Leg {
    /// Seconds after `start_delay` at which the leg begins.
    pub t0: f64,
    /// ... and ends.
    pub t1: f64,
    /// Where it begins (x, y), metres.
    pub a: [f64; 2],
    /// Where it ends.
    pub b: [f64; 2],
    /// The heading, radians: the leg's direction, or the last one driven for a wait.
    pub yaw: f64,
}

impl Mover {
    /// Build the timetable of one period: `order` is the sequence of path indices visited.
    fn timetable(path: &[[f64; 2]], waits: &[f64], speed: f64, mode: MoverMode) -> Vec<Leg> {
        let n = path.len();
        let order: Vec<usize> = match mode {
            MoverMode::Once => (0..n).collect(),
            MoverMode::Loop => (0..n).chain([0]).collect(),
            MoverMode::PingPong => (0..n).chain((0..n - 1).rev()).collect(),
        };
        let heading = |i: usize, j: usize| (path[j][1] - path[i][1]).atan2(path[j][0] - path[i][0]);
        let mut yaw = heading(order[0], order[1]);
        let mut legs = Vec::new();
        let mut t = 0.0;
        let last = order.len() - 1;
        for (k, &i) in order.iter().enumerate() {
            // A loop's or ping-pong's return to the first point waits at the start of the next
            // period instead; the end of a run once waits for ever, which the clamp gives.
            if k < last || mode == MoverMode::Once {
                let w = waits[i];
                if w > 0.0 {
                    legs.push(Leg {
                        t0: t,
                        t1: t + w,
                        a: path[i],
                        b: path[i],
                        yaw,
                    });
                    t += w;
                }
            }
            if k < last {
                let j = order[k + 1];
                let d = (path[j][0] - path[i][0]).hypot(path[j][1] - path[i][1]);
                if d > 0.0 {
                    yaw = heading(i, j);
                    legs.push(Leg {
                        t0: t,
                        t1: t + d / speed,
                        a: path[i],
                        b: path[j],
                        yaw,
                    });
                    t += d / speed;
                }
            }
        }
        legs
    }

    /// Where the mover is at sim time `t`: `(x, y, yaw)`; yaw follows the current leg.
    pub fn pose_at(&self, t: f64) -> Pose2 {
        let Some(end) = self.schedule.last() else {
            return Pose2::new(self.path[0][0], self.path[0][1], 0.0);
        };
        let period = end.t1;
        let local = (t - self.start_delay).max(0.0);
        let local = match self.mode {
            MoverMode::Once => local.min(period),
            MoverMode::Loop | MoverMode::PingPong if period > 0.0 => local % period,
            _ => 0.0,
        };
        let leg = self.schedule.iter().find(|l| local <= l.t1).unwrap_or(end);
        let f = if leg.t1 > leg.t0 {
            ((local - leg.t0) / (leg.t1 - leg.t0)).clamp(0.0, 1.0)
        } else {
            1.0
        };
        Pose2::new(
            leg.a[0] + f * (leg.b[0] - leg.a[0]),
            leg.a[1] + f * (leg.b[1] - leg.a[1]),
            leg.yaw,
        )
    }

    /// Is the mover a walking person (rendered with legs)?
    pub fn is_person(&self) -> bool {
        self.solid.kind == SolidKind::Box(BoxKind::Person)
    }
}

/// The mission handed to the stack.
#[derive(Debug, Clone, PartialEq)]
pub struct Mission {
    /// Points (x, y) in the world frame to visit in order, metres; never empty, the last is the goal.
    pub waypoints: Vec<[f64; 2]>,
    /// Distance at which the goal counts as reached, metres.
    pub goal_tolerance: f64,
}

impl Mission {
    /// The goal: the last waypoint.
    pub fn goal(&self) -> [f64; 2] {
        // Validation guarantees at least one waypoint.
        self.waypoints.last().copied().unwrap_or([0.0, 0.0])
    }
}

/// What the scenario must achieve.
#[derive(Debug, Clone, PartialEq)]
pub struct Expectations {
    /// Whether the robot must reach the goal or stop short of it.
    pub outcome: ExpectedOutcome,
    /// Sim seconds within which the outcome must happen.
    pub within_s: f64,
    /// The localisation error counts from the first tick after this (sim seconds).
    pub localise_within_s: f64,
    /// Most collisions allowed.
    pub max_collisions: u32,
    /// Smallest allowed distance between the chassis and anything in the world, metres.
    pub min_clearance: f64,
    /// Largest allowed localisation position error after `localise_within_s`, metres.
    pub max_position_error: f64,
    /// Largest allowed heading error after `localise_within_s`, radians.
    pub max_heading_error: f64,
}

/// A whole world as loaded from a file.
#[derive(Debug, Clone, PartialEq)]
pub struct World {
    /// Short name of the scenario.
    pub name: String,
    /// Free text saying what the scenario tests.
    pub description: String,
    /// The file the world was loaded from.
    pub path: PathBuf,
    /// Physics steps per second, Hz.
    pub step_hz: f64,
    /// What the robot's software knows of the factory.
    pub factory: FactoryModel,
    /// Static obstacles that are not in the factory model.
    pub unexpected: Vec<Solid>,
    /// Boxes that move along paths.
    pub movers: Vec<Mover>,
    /// The AGV's true start pose.
    pub start: Pose2,
    /// Standard deviation of the operator's start-pose guess: metres, radians.
    pub guess_sigma: [f64; 2],
    /// The waypoints to visit.
    pub mission: Mission,
    /// The pass criteria.
    pub expect: Expectations,
    /// The corner detector this world asks for (`[perception] detector`), over the robot
    /// file's; `agv run --detector` overrides both.
    pub detector: Option<crate::perception::corners::DetectorKind>,
    /// The obstacle sources this world asks for (`[perception] obstacle_sources`), over the
    /// robot file's; `agv run --obstacle-sources` overrides both.
    pub obstacle_sources: Option<crate::perception::ObstacleSources>,
    /// Whether this world asks for the time-to-contact reflex (`[perception] reflex`), over
    /// the robot file's `[reflex] enabled`.
    pub reflex: Option<bool>,
    /// The planner's model of the robot this world asks for (`[navigation] footprint`), over
    /// the robot file's `[planner] footprint`.
    pub footprint: Option<crate::nav::planner::FootprintModel>,
}

impl World {
    /// Load and validate a world file; errors point at the offending key.
    pub fn load(path: &Path) -> Result<World, FileError> {
        let text = std::fs::read_to_string(path).map_err(|e| {
            FileError::new(
                path,
                format!("cannot read the world file: {e} (check the path)"),
            )
        })?;
        World::from_str(&text, path)
    }

    /// Parse and validate world text; `path` is only used in messages.
    pub fn from_str(text: &str, path: &Path) -> Result<World, FileError> {
        let file: spec::WorldFile = toml::from_str(text).map_err(|e| from_toml(path, text, &e))?;
        Builder { path, text }.build(file)
    }
}

struct Builder<'a> {
    path: &'a Path,
    text: &'a str,
}

impl Builder<'_> {
    fn err<T>(&self, span: &Spanned<T>, field: String, msg: impl Into<String>) -> FileError {
        let sp = span.span();
        let at = if sp.is_empty() && sp.start == 0 {
            None
        } else {
            let key = field.rsplit('.').next().unwrap_or("");
            Some(key_line_col(
                self.text,
                sp,
                key.split('[').next().unwrap_or(key),
            ))
        };
        FileError::new(self.path, msg).at(at).field(field)
    }

    fn finite<T>(&self, s: &Spanned<T>, field: &str, vals: &[f64]) -> Result<(), FileError> {
        if vals.iter().all(|v| v.is_finite()) {
            Ok(())
        } else {
            Err(self.err(s, field.into(), "every number must be finite"))
        }
    }

    fn material<T>(&self, s: &Spanned<T>, field: String, m: &str) -> Result<String, FileError> {
        if MATERIALS.contains(&m) {
            Ok(m.to_string())
        } else {
            Err(self.err(
                s,
                field,
                format!(
                    "unknown material `{m}`; use one of: {}",
                    MATERIALS.join(", ")
                ),
            ))
        }
    }

    fn solid_from_box(
        &self,
        b: &Spanned<spec::BoxSpec>,
        at: &str,
        floor: &Floor,
    ) -> Result<Solid, FileError> {
        let v = b.get_ref();
        self.finite(b, at, &[v.center[0], v.center[1], v.yaw_deg, v.base])?;
        self.finite(b, at, &v.size)?;
        if v.size.iter().any(|s| *s <= 0.0) {
            return Err(self.err(
                b,
                format!("{at}.size"),
                format!("every extent must be positive (metres), got {:?}", v.size),
            ));
        }
        if v.base < 0.0 {
            return Err(self.err(
                b,
                format!("{at}.base"),
                "must be >= 0 (metres above the floor)",
            ));
        }
        if !floor.contains(v.center) {
            return Err(self.err(
                b,
                format!("{at}.center"),
                format!(
                    "{:?} lies outside the floor {:?}..{:?}",
                    v.center, floor.min, floor.max
                ),
            ));
        }
        let material = match &v.material {
            Some(m) => self.material(b, format!("{at}.material"), m)?,
            None => v.kind.default_material().to_string(),
        };
        Ok(Solid {
            kind: SolidKind::Box(v.kind),
            center: [v.center[0], v.center[1], v.base + v.size[2] / 2.0],
            half: [v.size[0] / 2.0, v.size[1] / 2.0, v.size[2] / 2.0],
            yaw: v.yaw_deg.to_radians(),
            material,
        })
    }

    /// Validate a parsed world file section by section and assemble the [`World`].
    fn build(&self, f: spec::WorldFile) -> Result<World, FileError> {
        let step_hz = self.name_and_rate(&f)?;
        let floor = self.floor(&f)?;
        let solids = self.factory_solids(&f, &floor)?;
        let targets = self.targets(&f, &floor)?;
        let unexpected = self.unexpected_boxes(&f, &floor)?;
        let movers = self.movers(&f, &floor)?;
        let (start, guess_sigma) = self.start(&f, &floor, &solids, &unexpected)?;
        let mission = self.mission(&f, &floor)?;
        let mut solids = solids;
        if let Some(l) = &f.factory.layout {
            let route: Vec<[f64; 2]> = std::iter::once([start.x, start.y])
                .chain(mission.waypoints.iter().copied())
                .collect();
            let placed = self.layout(l, &floor, &route, &solids, &unexpected)?;
            solids.extend(placed);
        }
        let expect = self.expect(&f)?;
        let (detector, obstacle_sources) = self.perception(&f)?;
        let reflex = f.perception.as_ref().and_then(|p| p.get_ref().reflex);
        let footprint = match &f.navigation {
            Some(n) => match &n.get_ref().footprint {
                Some(m) => Some(
                    m.parse()
                        .map_err(|e: String| self.err(n, "navigation.footprint".into(), e))?,
                ),
                None => None,
            },
            None => None,
        };
        Ok(World {
            detector,
            obstacle_sources,
            reflex,
            footprint,
            name: f.name,
            description: f.description,
            path: self.path.to_path_buf(),
            step_hz,
            factory: FactoryModel {
                floor,
                solids,
                targets,
            },
            unexpected,
            movers,
            start,
            guess_sigma,
            mission,
            expect,
        })
    }

    /// A non-empty name and a physics rate of 50 to 2000 Hz (`[sim] step_hz`), returned.
    fn name_and_rate(&self, f: &spec::WorldFile) -> Result<f64, FileError> {
        if f.name.trim().is_empty() {
            return Err(
                FileError::new(self.path, "the world needs a non-empty name").field("name"),
            );
        }
        let step = &f.sim.step_hz;
        if !step.get_ref().is_finite() || *step.get_ref() < 50.0 || *step.get_ref() > 2000.0 {
            return Err(self.err(
                step,
                "sim.step_hz".into(),
                format!(
                    "physics rate must be between 50 and 2000 Hz, got {}",
                    step.get_ref()
                ),
            ));
        }
        Ok(*step.get_ref())
    }

    /// `[floor]`: finite corners, max beyond min in x and y, a known material.
    fn floor(&self, f: &spec::WorldFile) -> Result<Floor, FileError> {
        let fl = f.floor.get_ref();
        self.finite(
            &f.floor,
            "floor",
            &[fl.min[0], fl.min[1], fl.max[0], fl.max[1]],
        )?;
        if fl.max[0] <= fl.min[0] || fl.max[1] <= fl.min[1] {
            return Err(self.err(
                &f.floor,
                "floor.max".into(),
                format!(
                    "max {:?} must exceed min {:?} in both x and y",
                    fl.max, fl.min
                ),
            ));
        }
        Ok(Floor {
            min: fl.min,
            max: fl.max,
            material: self.material(&f.floor, "floor.material".into(), &fl.material)?,
        })
    }

    /// `[[factory.walls]]` then `[[factory.boxes]]`: the solids the map knows.
    fn factory_solids(&self, f: &spec::WorldFile, floor: &Floor) -> Result<Vec<Solid>, FileError> {
        let mut solids = Vec::new();
        for (i, w) in f.factory.walls.iter().enumerate() {
            solids.push(self.wall(w, format!("factory.walls[{i}]"))?);
        }
        for (i, b) in f.factory.boxes.iter().enumerate() {
            solids.push(self.solid_from_box(b, &format!("factory.boxes[{i}]"), floor)?);
        }
        Ok(solids)
    }

    /// `[factory.layout]`: the seeded boxes, drawn one by one (centre, sides, height, yaw) and
    /// kept where they stand `clear` of the route and `margin` of the floor's edge and of every
    /// solid; an error if `count` of them do not fit in a thousand draws each.
    fn layout(
        &self,
        l: &Spanned<spec::LayoutSpec>,
        floor: &Floor,
        route: &[[f64; 2]],
        solids: &[Solid],
        unexpected: &[Solid],
    ) -> Result<Vec<Solid>, FileError> {
        use rand::{Rng, SeedableRng};
        let v = l.get_ref();
        self.finite(
            l,
            "factory.layout",
            &[v.size[0], v.size[1], v.clear, v.margin],
        )?;
        if !(v.size[0] > 0.0 && v.size[1] >= v.size[0]) {
            return Err(self.err(
                l,
                "factory.layout.size".into(),
                format!(
                    "{:?}: give [smallest, largest] with 0 < smallest <= largest (metres)",
                    v.size
                ),
            ));
        }
        if v.clear < 0.0 || v.margin < 0.0 {
            return Err(self.err(
                l,
                "factory.layout".into(),
                "`clear` and `margin` must be >= 0 (metres)",
            ));
        }
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(v.seed);
        let (lo, hi) = (v.size[0], v.size[1]);
        // A solid as a circle round its footprint.
        let disc = |s: &Solid| ([s.center[0], s.center[1]], s.half[0].hypot(s.half[1]));
        let mut discs: Vec<([f64; 2], f64)> = solids
            .iter()
            .chain(unexpected)
            .filter(|s| !matches!(s.kind, SolidKind::Wall))
            .map(disc)
            .collect();
        let mut placed = Vec::with_capacity(v.count);
        let mut draws = 0;
        while placed.len() < v.count {
            if draws >= 1000 * v.count.max(1) {
                return Err(self.err(
                    l,
                    "factory.layout.count".into(),
                    format!(
                        "only {} of {} boxes fit clear of the route ({} m), of each other and of the floor's edge ({} m); ask for fewer or smaller ones",
                        placed.len(),
                        v.count,
                        v.clear,
                        v.margin
                    ),
                ));
            }
            draws += 1;
            let size = [
                rng.random_range(lo..=hi),
                rng.random_range(lo..=hi),
                rng.random_range(lo..=hi),
            ];
            let r = size[0].hypot(size[1]) / 2.0;
            let centre = [
                rng.random_range(floor.min[0]..=floor.max[0]),
                rng.random_range(floor.min[1]..=floor.max[1]),
            ];
            let yaw = rng.random_range(0.0..std::f64::consts::PI);
            let inside = (0..2).all(|k| {
                centre[k] - r - v.margin >= floor.min[k] && centre[k] + r + v.margin <= floor.max[k]
            });
            // The route has the start and at least one waypoint: its legs cover its points.
            let off_route = route
                .windows(2)
                .all(|w| segment_distance(centre, w[0], w[1]) > r + v.clear);
            let apart = discs
                .iter()
                .all(|(c, rc)| (c[0] - centre[0]).hypot(c[1] - centre[1]) > r + rc + v.margin);
            if !(inside && off_route && apart) {
                continue;
            }
            discs.push((centre, r));
            placed.push(Solid {
                kind: SolidKind::Box(v.kind),
                center: [centre[0], centre[1], size[2] / 2.0],
                half: [size[0] / 2.0, size[1] / 2.0, size[2] / 2.0],
                yaw,
                material: v.kind.default_material().to_string(),
            });
        }
        Ok(placed)
    }

    /// One wall: finite, `from` and `to` apart, positive thickness and height, known material.
    fn wall(&self, w: &Spanned<spec::WallSpec>, at: String) -> Result<Solid, FileError> {
        let v = w.get_ref();
        self.finite(
            w,
            &at,
            &[
                v.from[0],
                v.from[1],
                v.to[0],
                v.to[1],
                v.thickness,
                v.height,
            ],
        )?;
        let len = (v.to[0] - v.from[0]).hypot(v.to[1] - v.from[1]);
        if len < 1e-6 {
            return Err(self.err(w, format!("{at}.to"), "a wall needs `from` and `to` apart"));
        }
        if v.thickness <= 0.0 || v.height <= 0.0 {
            return Err(self.err(w, at, "`thickness` and `height` must be positive (metres)"));
        }
        let material = self.material(w, format!("{at}.material"), &v.material)?;
        Ok(Solid {
            kind: SolidKind::Wall,
            center: [
                (v.from[0] + v.to[0]) / 2.0,
                (v.from[1] + v.to[1]) / 2.0,
                v.height / 2.0,
            ],
            // Walls overlap by half their thickness at the ends, so corners close.
            half: [
                len / 2.0 + v.thickness / 2.0,
                v.thickness / 2.0,
                v.height / 2.0,
            ],
            yaw: (v.to[1] - v.from[1]).atan2(v.to[0] - v.from[0]),
            material,
        })
    }

    /// `[[factory.targets]]`: finite, unique ids, positive heights, on the floor.
    fn targets(&self, f: &spec::WorldFile, floor: &Floor) -> Result<Vec<Target>, FileError> {
        let mut targets: Vec<Target> = Vec::new();
        for (i, t) in f.factory.targets.iter().enumerate() {
            let at = format!("factory.targets[{i}]");
            let v = t.get_ref();
            self.finite(t, &at, &[v.position[0], v.position[1], v.height])?;
            if targets.iter().any(|o| o.id == v.id) {
                return Err(self.err(
                    t,
                    format!("{at}.id"),
                    format!("target id {} is used twice; bar codes must be unique", v.id),
                ));
            }
            if v.height <= 0.0 {
                return Err(self.err(t, format!("{at}.height"), "must be positive (metres)"));
            }
            if !floor.contains(v.position) {
                return Err(self.err(
                    t,
                    format!("{at}.position"),
                    format!("{:?} lies outside the floor", v.position),
                ));
            }
            targets.push(Target {
                id: v.id,
                position: v.position,
                height: v.height,
            });
        }
        Ok(targets)
    }

    /// `[[unexpected.boxes]]`: static obstacles the map does not know.
    fn unexpected_boxes(
        &self,
        f: &spec::WorldFile,
        floor: &Floor,
    ) -> Result<Vec<Solid>, FileError> {
        let mut unexpected = Vec::new();
        for (i, b) in f.unexpected.boxes.iter().enumerate() {
            unexpected.push(self.solid_from_box(b, &format!("unexpected.boxes[{i}]"), floor)?);
        }
        Ok(unexpected)
    }

    /// `[[unexpected.movers]]`: each a valid mover.
    fn movers(&self, f: &spec::WorldFile, floor: &Floor) -> Result<Vec<Mover>, FileError> {
        let mut movers = Vec::new();
        for (i, m) in f.unexpected.movers.iter().enumerate() {
            movers.push(self.mover(m, format!("unexpected.movers[{i}]"), floor)?);
        }
        Ok(movers)
    }

    /// One mover: finite, a path of two or more floor points with non-zero length, speed in
    /// (0, 5] m/s, extents in (0, 4] m, a non-negative start delay, a known material.
    fn mover(
        &self,
        m: &Spanned<spec::MoverSpec>,
        at: String,
        floor: &Floor,
    ) -> Result<Mover, FileError> {
        let v = m.get_ref();
        let size = match (v.size, v.kind) {
            (Some(s), _) => s,
            (None, BoxKind::Person) => spec::PERSON_SIZE,
            (None, k) => {
                return Err(self.err(
                    m,
                    format!("{at}.size"),
                    format!(
                        "a {} mover needs `size = [length, width, height]` in metres",
                        k.name()
                    ),
                ));
            }
        };
        self.finite(m, &at, &size)?;
        self.finite(m, &at, &[v.speed, v.start_delay])?;
        if v.path.len() < 2 {
            return Err(self.err(m, format!("{at}.path"), "a mover needs at least two points"));
        }
        for p in &v.path {
            self.finite(m, &format!("{at}.path"), p)?;
            if !floor.contains(*p) {
                return Err(self.err(
                    m,
                    format!("{at}.path"),
                    format!("point {p:?} lies outside the floor"),
                ));
            }
        }
        if v.speed <= 0.0 || v.speed > 5.0 {
            return Err(self.err(
                m,
                format!("{at}.speed"),
                format!("must be in (0, 5] m/s, got {}", v.speed),
            ));
        }
        if size.iter().any(|s| *s <= 0.0 || *s > 4.0) {
            return Err(self.err(
                m,
                format!("{at}.size"),
                "every extent must be positive and at most 4 m (a mover is a vehicle or a load)",
            ));
        }
        if v.start_delay < 0.0 {
            return Err(self.err(m, format!("{at}.start_delay"), "must be >= 0 seconds"));
        }
        let waits = match &v.wait_s {
            None => vec![0.0; v.path.len()],
            Some(w) => {
                self.finite(m, &format!("{at}.wait_s"), w)?;
                if w.len() != v.path.len() {
                    return Err(self.err(
                        m,
                        format!("{at}.wait_s"),
                        format!(
                            "needs one wait per path point: {} given for {} points",
                            w.len(),
                            v.path.len()
                        ),
                    ));
                }
                if let Some(x) = w.iter().find(|x| **x < 0.0) {
                    return Err(self.err(
                        m,
                        format!("{at}.wait_s"),
                        format!("every wait must be >= 0 seconds, got {x}"),
                    ));
                }
                w.clone()
            }
        };
        let material = match &v.material {
            Some(x) => self.material(m, format!("{at}.material"), x)?,
            None => v.kind.default_material().to_string(),
        };
        if crate::math::polyline_length(&v.path) < 1e-6 {
            return Err(self.err(m, format!("{at}.path"), "the path has zero length"));
        }
        let mover = Mover {
            solid: Solid {
                kind: SolidKind::Box(v.kind),
                center: [v.path[0][0], v.path[0][1], size[2] / 2.0],
                half: [size[0] / 2.0, size[1] / 2.0, size[2] / 2.0],
                yaw: 0.0,
                material,
            },
            schedule: Mover::timetable(&v.path, &waits, v.speed, v.mode),
            path: v.path.clone(),
            speed: v.speed,
            mode: v.mode,
            start_delay: v.start_delay,
            waits,
        };
        Ok(mover)
    }

    /// `[start]`: a finite pose on free floor (outside every solid) and a guess sigma of
    /// [metres in [0, 2], degrees >= 0]. Returns the start pose and the sigma (metres, radians).
    fn start(
        &self,
        f: &spec::WorldFile,
        floor: &Floor,
        solids: &[Solid],
        unexpected: &[Solid],
    ) -> Result<(Pose2, [f64; 2]), FileError> {
        let st = f.start.get_ref();
        self.finite(&f.start, "start.pose", &st.pose)?;
        self.finite(&f.start, "start.guess_sigma", &st.guess_sigma)?;
        if !floor.contains([st.pose[0], st.pose[1]]) {
            return Err(self.err(
                &f.start,
                "start.pose".into(),
                "the start lies outside the floor",
            ));
        }
        if st.guess_sigma.iter().any(|s| *s < 0.0) || st.guess_sigma[0] > 2.0 {
            return Err(self.err(
                &f.start,
                "start.guess_sigma".into(),
                "must be [metres >= 0 and <= 2, degrees >= 0]",
            ));
        }
        let start_xy = [st.pose[0], st.pose[1]];
        if let Some(s) = solids
            .iter()
            .chain(unexpected)
            .find(|s| s.contains_xy(start_xy))
        {
            return Err(self.err(
                &f.start,
                "start.pose".into(),
                format!(
                    "the start lies inside a {}; move it to free floor",
                    s.kind.name()
                ),
            ));
        }
        Ok((
            Pose2::new(st.pose[0], st.pose[1], st.pose[2].to_radians()),
            [st.guess_sigma[0], st.guess_sigma[1].to_radians()],
        ))
    }

    /// `[mission]`: at least one finite waypoint, all on the floor, goal tolerance in (0, 2] m.
    fn mission(&self, f: &spec::WorldFile, floor: &Floor) -> Result<Mission, FileError> {
        let mi = f.mission.get_ref();
        if mi.waypoints.is_empty() {
            return Err(self.err(
                &f.mission,
                "mission.waypoints".into(),
                "give at least one waypoint (the last is the goal)",
            ));
        }
        for p in &mi.waypoints {
            self.finite(&f.mission, "mission.waypoints", p)?;
            if !floor.contains(*p) {
                return Err(self.err(
                    &f.mission,
                    "mission.waypoints".into(),
                    format!("waypoint {p:?} lies outside the floor"),
                ));
            }
        }
        if !(mi.goal_tolerance.is_finite() && mi.goal_tolerance > 0.0 && mi.goal_tolerance <= 2.0) {
            return Err(self.err(
                &f.mission,
                "mission.goal_tolerance".into(),
                "must be in (0, 2] metres",
            ));
        }
        Ok(Mission {
            waypoints: mi.waypoints.clone(),
            goal_tolerance: mi.goal_tolerance,
        })
    }

    /// `[expect]`: finite, a time limit in (0, 3600] s, the localisation window inside it,
    /// non-negative clearance and positive error bounds.
    fn expect(&self, f: &spec::WorldFile) -> Result<Expectations, FileError> {
        let ex = f.expect.get_ref();
        self.finite(
            &f.expect,
            "expect",
            &[
                ex.within_s,
                ex.localise_within_s,
                ex.min_clearance,
                ex.max_position_error,
                ex.max_heading_error_deg,
            ],
        )?;
        if ex.within_s <= 0.0 || ex.within_s > 3600.0 {
            return Err(self.err(
                &f.expect,
                "expect.within_s".into(),
                "must be in (0, 3600] seconds",
            ));
        }
        if ex.localise_within_s < 0.0 || ex.localise_within_s >= ex.within_s {
            return Err(self.err(
                &f.expect,
                "expect.localise_within_s".into(),
                "must be >= 0 seconds and shorter than `within_s`",
            ));
        }
        if ex.min_clearance < 0.0 || ex.max_position_error <= 0.0 || ex.max_heading_error_deg <= 0.0
        {
            return Err(self.err(
                &f.expect,
                "expect".into(),
                "`min_clearance` must be >= 0, `max_position_error` and `max_heading_error_deg` > 0",
            ));
        }
        Ok(Expectations {
            outcome: ex.outcome,
            within_s: ex.within_s,
            localise_within_s: ex.localise_within_s,
            max_collisions: ex.max_collisions,
            min_clearance: ex.min_clearance,
            max_position_error: ex.max_position_error,
            max_heading_error: ex.max_heading_error_deg.to_radians(),
        })
    }

    /// `[perception]` (optional): a known corner detector and known obstacle sources.
    fn perception(
        &self,
        f: &spec::WorldFile,
    ) -> Result<
        (
            Option<crate::perception::corners::DetectorKind>,
            Option<crate::perception::ObstacleSources>,
        ),
        FileError,
    > {
        let detector = match &f.perception {
            Some(p) => match &p.get_ref().detector {
                Some(d) => Some(
                    d.parse()
                        .map_err(|e: String| self.err(p, "perception.detector".into(), e))?,
                ),
                None => None,
            },
            None => None,
        };
        let obstacle_sources = match &f.perception {
            Some(p) => match &p.get_ref().obstacle_sources {
                Some(o) => Some(crate::perception::ObstacleSources::by_name(o).ok_or_else(
                    || {
                        self.err(
                            p,
                            "perception.obstacle_sources".into(),
                            crate::perception::ObstacleSources::unknown(o),
                        )
                    },
                )?),
                None => None,
            },
            None => None,
        };
        Ok((detector, obstacle_sources))
    }
}

/// Distance from `p` to the segment `a`..`b` (metres).
fn segment_distance(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let len2 = dx * dx + dy * dy;
    let t = if len2 > 0.0 {
        (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (p[0] - a[0] - t * dx).hypot(p[1] - a[1] - t * dy)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn mover(path: Vec<[f64; 2]>, waits: Vec<f64>, mode: MoverMode) -> Mover {
        Mover {
            solid: Solid {
                kind: SolidKind::Box(BoxKind::Person),
                center: [0.0, 0.0, 0.875],
                half: [0.2, 0.25, 0.875],
                yaw: 0.0,
                material: "plastic_crate".into(),
            },
            schedule: Mover::timetable(&path, &waits, 1.0, mode),
            path,
            speed: 1.0,
            mode,
            start_delay: 2.0,
            waits,
        }
    }

    fn at(m: &Mover, t: f64) -> [f64; 3] {
        let p = m.pose_at(t);
        [p.x, p.y, p.yaw]
    }

    #[test]
    fn a_seeded_layout_is_the_same_every_time_and_keeps_clear_of_the_route() {
        let text = |seed: u64| {
            format!(
                "name = \"t\"\n[floor]\nmin = [0.0, 0.0]\nmax = [30.0, 20.0]\n\
                 [factory.layout]\nseed = {seed}\ncount = 40\nsize = [0.5, 2.0]\nclear = 1.2\n\
                 [[factory.targets]]\nid = 1\nposition = [0.1, 4.0]\nheight = 1.5\n\
                 [start]\npose = [2.0, 2.0, 0.0]\n[mission]\nwaypoints = [[28.0, 2.0], [28.0, 18.0]]\n\
                 [expect]\noutcome = \"reached\"\nwithin_s = 30.0\n"
            )
        };
        let load = |seed| World::from_str(&text(seed), Path::new("t.toml")).unwrap();
        let (a, b, c) = (load(7), load(7), load(8));
        assert_eq!(a.factory.solids.len(), 40);
        assert_eq!(a.factory.solids, b.factory.solids, "same seed, same hall");
        assert_ne!(
            a.factory.solids, c.factory.solids,
            "another seed, another hall"
        );
        let route = [[2.0, 2.0], [28.0, 2.0], [28.0, 18.0]];
        for s in &a.factory.solids {
            let r = s.half[0].hypot(s.half[1]);
            let d = route
                .windows(2)
                .map(|w| segment_distance([s.center[0], s.center[1]], w[0], w[1]))
                .fold(f64::INFINITY, f64::min);
            assert!(
                d > r + 1.2,
                "a box at {:?} is {d:.2} m from the route",
                s.center
            );
            for k in 0..3 {
                assert!((0.25..=1.0).contains(&s.half[k]), "size {:?}", s.half);
            }
            assert!(
                s.center[0] - r >= 1.0 && s.center[0] + r <= 29.0,
                "{:?}",
                s.center
            );
        }
        // Boxes do not overlap: their footprint circles are a margin apart.
        for (i, s) in a.factory.solids.iter().enumerate() {
            for t in &a.factory.solids[i + 1..] {
                let d = (s.center[0] - t.center[0]).hypot(s.center[1] - t.center[1]);
                assert!(d > s.half[0].hypot(s.half[1]) + t.half[0].hypot(t.half[1]) + 1.0);
            }
        }
    }

    #[test]
    fn a_mover_waits_at_its_points_and_keeps_its_heading() {
        // 0 -> (4, 0) -> (4, 3), waiting 1 s at the start, 2 s at the corner, 0 at the end.
        let m = mover(
            vec![[0.0, 0.0], [4.0, 0.0], [4.0, 3.0]],
            vec![1.0, 2.0, 0.0],
            MoverMode::Once,
        );
        let close = |a: [f64; 3], b: [f64; 3]| a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-9);
        // Before the start delay and during the first wait: at the first point, facing the leg.
        assert!(close(at(&m, 0.0), [0.0, 0.0, 0.0]));
        assert!(close(at(&m, 2.9), [0.0, 0.0, 0.0]));
        // Driving: 1 m/s from t = 3.
        assert!(close(at(&m, 5.0), [2.0, 0.0, 0.0]));
        // At the corner from t = 7 to 9, still facing +x.
        assert!(close(at(&m, 7.5), [4.0, 0.0, 0.0]));
        assert!(close(at(&m, 8.9), [4.0, 0.0, 0.0]));
        // Then up +y.
        let h = std::f64::consts::FRAC_PI_2;
        assert!(close(at(&m, 10.0), [4.0, 1.0, h]));
        // Done at t = 12; stays.
        assert!(close(at(&m, 50.0), [4.0, 3.0, h]));
    }

    #[test]
    fn ping_pong_and_loop_periods_include_the_waits() {
        let pp = mover(
            vec![[0.0, 0.0], [2.0, 0.0]],
            vec![1.0, 3.0],
            MoverMode::PingPong,
        );
        // Period: wait 1, drive 2, wait 3, drive back 2 = 8 s.
        assert_eq!(pp.schedule.last().map(|l| l.t1), Some(8.0));
        let p = pp.pose_at(2.0 + 1.0 + 2.0 + 1.5);
        assert!((p.x - 2.0).abs() < 1e-9);
        let back = pp.pose_at(2.0 + 7.0);
        assert!((back.x - 1.0).abs() < 1e-9);
        assert!((back.yaw.abs() - std::f64::consts::PI).abs() < 1e-9);
        // The next period starts with the first point's wait.
        assert!(pp.pose_at(2.0 + 8.5).x.abs() < 1e-9);
        let lp = mover(
            vec![[0.0, 0.0], [3.0, 0.0], [3.0, 4.0]],
            vec![0.0, 0.0, 2.0],
            MoverMode::Loop,
        );
        // Round the 3-4-5 triangle (12 m) with 2 s at the last point.
        assert_eq!(lp.schedule.last().map(|l| l.t1), Some(14.0));
        let p = lp.pose_at(2.0 + 14.0 + 1.0);
        assert!((p.x - 1.0).abs() < 1e-9 && p.y.abs() < 1e-9);
    }
}
