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

/// A scripted obstacle moving along a polyline at constant speed.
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
    /// The polyline actually driven (`path`, closed for [`MoverMode::Loop`]) and its length:
    /// computed once, since `pose_at` runs every physics step.
    pub track: Vec<[f64; 2]>,
    /// Length of `track`, metres.
    pub track_length: f64,
}

impl Mover {
    /// Where the mover is at sim time `t`: `(x, y, yaw)`; yaw follows the current segment.
    pub fn pose_at(&self, t: f64) -> Pose2 {
        let pts = &self.track;
        let len = self.track_length;
        let travelled = (t - self.start_delay).max(0.0) * self.speed;
        let (mut s, reverse) = match self.mode {
            MoverMode::Once => (travelled.min(len), false),
            MoverMode::Loop => (travelled % len, false),
            MoverMode::PingPong => {
                let m = travelled % (2.0 * len);
                if m <= len {
                    (m, false)
                } else {
                    (2.0 * len - m, true)
                }
            }
        };
        let n = pts.len();
        for (k, w) in pts.windows(2).enumerate() {
            let seg = (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]);
            if s <= seg || k + 2 == n {
                let f = if seg > 0.0 {
                    (s / seg).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                let mut yaw = (w[1][1] - w[0][1]).atan2(w[1][0] - w[0][0]);
                if reverse {
                    yaw = crate::math::wrap_angle(yaw + std::f64::consts::PI);
                }
                return Pose2::new(
                    w[0][0] + f * (w[1][0] - w[0][0]),
                    w[0][1] + f * (w[1][1] - w[0][1]),
                    yaw,
                );
            }
            s -= seg;
        }
        Pose2::new(self.path[0][0], self.path[0][1], 0.0)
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
        let expect = self.expect(&f)?;
        let (detector, obstacle_sources) = self.perception(&f)?;
        let reflex = f.perception.as_ref().and_then(|p| p.get_ref().reflex);
        Ok(World {
            detector,
            obstacle_sources,
            reflex,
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
        self.finite(m, &at, &v.size)?;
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
        if v.size.iter().any(|s| *s <= 0.0 || *s > 4.0) {
            return Err(self.err(
                m,
                format!("{at}.size"),
                "every extent must be positive and at most 4 m (a mover is a vehicle or a load)",
            ));
        }
        if v.start_delay < 0.0 {
            return Err(self.err(m, format!("{at}.start_delay"), "must be >= 0 seconds"));
        }
        let material = match &v.material {
            Some(x) => self.material(m, format!("{at}.material"), x)?,
            None => v.kind.default_material().to_string(),
        };
        let mut track = v.path.clone();
        if v.mode == MoverMode::Loop {
            track.push(v.path[0]);
        }
        let track_length = crate::math::polyline_length(&track);
        let mover = Mover {
            solid: Solid {
                kind: SolidKind::Box(v.kind),
                center: [v.path[0][0], v.path[0][1], v.size[2] / 2.0],
                half: [v.size[0] / 2.0, v.size[1] / 2.0, v.size[2] / 2.0],
                yaw: 0.0,
                material,
            },
            path: v.path.clone(),
            speed: v.speed,
            mode: v.mode,
            start_delay: v.start_delay,
            track,
            track_length,
        };
        if crate::math::polyline_length(&mover.path) < 1e-6 {
            return Err(self.err(m, format!("{at}.path"), "the path has zero length"));
        }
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
