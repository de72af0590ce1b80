//! The on-disk TOML format of a world, exactly as a user writes it. `deny_unknown_fields`
//! everywhere: a misspelt key is an error, not a silently ignored line.

use serde::Deserialize;
use toml::Spanned;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
/// A world file as written on disk (one TOML file in `worlds/`), before validation.
pub struct WorldFile {
    /// Short name of the scenario.
    pub name: String,
    #[serde(default)]
    /// Free text saying what the scenario tests.
    pub description: String,
    #[serde(default)]
    /// `[sim]`: physics settings.
    pub sim: SimSpec,
    /// `[floor]`: the rectangle the robot may drive on.
    pub floor: Spanned<FloorSpec>,
    #[serde(default)]
    /// `[factory]`: what the robot's map knows: walls, fixed boxes and localiser targets.
    pub factory: FactorySpec,
    #[serde(default)]
    /// `[unexpected]`: obstacles that exist only in the world, not in the robot's map.
    pub unexpected: UnexpectedSpec,
    /// `[start]`: the robot's true start pose and the operator's guess of it.
    pub start: Spanned<StartSpec>,
    /// `[mission]`: the waypoints to visit.
    pub mission: Spanned<MissionSpec>,
    /// `[expect]`: what the run must achieve to pass.
    pub expect: Spanned<ExpectSpec>,
    /// Choices of the vision stack that this world makes over the robot file's.
    #[serde(default)]
    pub perception: Option<Spanned<WorldPerceptionSpec>>,
    /// Choices of the navigator that this world makes over the robot file's.
    #[serde(default)]
    pub navigation: Option<Spanned<WorldNavigationSpec>>,
}

/// `[navigation]` in a world file: what a scenario needs of the navigator, over the robot's.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WorldNavigationSpec {
    /// The global planner's model of the robot: "circle" or "rectangle" (over the robot file's
    /// `[planner] footprint`).
    pub footprint: Option<String>,
}

/// `[perception]` in a world file: what a scenario needs of the vision stack, over the robot's.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WorldPerceptionSpec {
    /// The corner detector, by name.
    pub detector: Option<String>,
    /// What feeds the obstacle layer: "stereo", "droid", "both" or "none".
    pub obstacle_sources: Option<String>,
    /// Whether the time-to-contact reflex acts (over the robot file's `[reflex] enabled`).
    pub reflex: Option<bool>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
/// `[sim]`: settings of the physics simulation.
pub struct SimSpec {
    /// Physics steps per second.
    #[serde(default = "default_step_hz")]
    pub step_hz: Spanned<f64>,
}

impl Default for SimSpec {
    fn default() -> Self {
        Self {
            step_hz: Spanned::new(0..0, default_step_hz_value()),
        }
    }
}

fn default_step_hz_value() -> f64 {
    200.0
}

fn default_step_hz() -> Spanned<f64> {
    Spanned::new(0..0, default_step_hz_value())
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
/// `[floor]`: an axis-aligned rectangle in the world frame.
pub struct FloorSpec {
    /// Lower-left corner (x, y), metres.
    pub min: [f64; 2],
    /// Upper-right corner (x, y), metres.
    pub max: [f64; 2],
    #[serde(default = "default_floor_material")]
    /// Render material of the floor by name (one of `world::MATERIALS`).
    pub material: String,
}

fn default_floor_material() -> String {
    "floor_concrete".into()
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
/// `[factory]`: the structure the robot's software knows.
pub struct FactorySpec {
    #[serde(default)]
    /// `[[factory.walls]]`: straight walls.
    pub walls: Vec<Spanned<WallSpec>>,
    #[serde(default)]
    /// `[[factory.boxes]]`: racks, pallets and other fixed boxes.
    pub boxes: Vec<Spanned<BoxSpec>>,
    #[serde(default)]
    /// `[[factory.targets]]`: bar-coded retroreflectors for the IR localiser.
    pub targets: Vec<Spanned<TargetSpec>>,
    /// `[factory.layout]`: more fixed boxes, drawn from a seeded layout.
    pub layout: Option<Spanned<LayoutSpec>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
/// `[factory.layout]`: `count` boxes the map knows, placed by a seeded generator (ChaCha8 of
/// `seed`, so the same file gives the same hall whatever the run's seed), each kept `clear` of
/// the route (the start and the mission's waypoints, joined) and of every other solid, and
/// `margin` inside the floor's edge.
pub struct LayoutSpec {
    /// The layout's own seed.
    pub seed: u64,
    /// How many boxes.
    pub count: usize,
    /// The range each side and the height are drawn from, metres.
    pub size: [f64; 2],
    /// Free distance between each box and the route, metres.
    #[serde(default = "default_layout_clear")]
    pub clear: f64,
    /// Free distance between each box and the floor's edge, and between boxes, metres.
    #[serde(default = "default_layout_margin")]
    pub margin: f64,
    /// What the boxes are (their render material follows).
    #[serde(default = "default_layout_kind")]
    pub kind: BoxKind,
}

fn default_layout_clear() -> f64 {
    1.5
}

fn default_layout_margin() -> f64 {
    1.0
}

fn default_layout_kind() -> BoxKind {
    BoxKind::Crate
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
/// A straight wall segment standing on the floor.
pub struct WallSpec {
    /// Start of the wall's centre line (x, y), metres.
    pub from: [f64; 2],
    /// End of the wall's centre line (x, y), metres.
    pub to: [f64; 2],
    #[serde(default = "default_wall_thickness")]
    /// Wall thickness, metres (default 0.2).
    pub thickness: f64,
    #[serde(default = "default_wall_height")]
    /// Wall height, metres (default 3.0).
    pub height: f64,
    #[serde(default = "default_wall_material")]
    /// Render material by name (default "wall_paint").
    pub material: String,
}

fn default_wall_thickness() -> f64 {
    0.2
}
fn default_wall_height() -> f64 {
    3.0
}
fn default_wall_material() -> String {
    "wall_paint".into()
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
/// What a box in the world is; sets its default material and its name in reports.
pub enum BoxKind {
    /// Storage racking.
    Rack,
    /// A loading pallet.
    Pallet,
    /// A crate or carton.
    Crate,
    /// A building column.
    Column,
    /// A trolley (often used as a mover).
    Trolley,
    /// A work bench.
    Bench,
    /// A person (as a mover, a walking one: rendered with a body and moving legs; about
    /// 0.4 x 0.5 x 1.75 m, its size's default).
    Person,
}

impl BoxKind {
    /// Render material used when the box names none.
    pub fn default_material(self) -> &'static str {
        match self {
            BoxKind::Rack => "racking",
            BoxKind::Pallet => "pallet_wood",
            BoxKind::Crate => "cardboard",
            BoxKind::Column => "concrete",
            BoxKind::Trolley => "metal",
            BoxKind::Bench => "metal",
            BoxKind::Person => "plastic_crate",
        }
    }

    /// The kind as written in world files (snake_case).
    pub fn name(self) -> &'static str {
        match self {
            BoxKind::Rack => "rack",
            BoxKind::Pallet => "pallet",
            BoxKind::Crate => "crate",
            BoxKind::Column => "column",
            BoxKind::Trolley => "trolley",
            BoxKind::Bench => "bench",
            BoxKind::Person => "person",
        }
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
/// An oriented box on (or above) the floor.
pub struct BoxSpec {
    /// What the box is.
    pub kind: BoxKind,
    /// Centre of the footprint on the floor, metres.
    pub center: [f64; 2],
    /// Length (along its own x), width, height in metres.
    pub size: [f64; 3],
    #[serde(default)]
    /// Rotation about +z, degrees.
    pub yaw_deg: f64,
    /// Height of the underside above the floor (0 = standing on it).
    #[serde(default)]
    pub base: f64,
    /// Render material by name; None: the kind's default.
    pub material: Option<String>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
/// A bar-coded retroreflective target of the IR localiser.
pub struct TargetSpec {
    /// The bar code's number; unique within a world.
    pub id: u32,
    /// Surveyed position of the retroreflector, metres.
    pub position: [f64; 2],
    /// Height of the target's centre above the floor, metres.
    pub height: f64,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
/// `[unexpected]`: what exists in the world but not in the robot's map.
pub struct UnexpectedSpec {
    #[serde(default)]
    /// Static boxes the robot has to discover.
    pub boxes: Vec<Spanned<BoxSpec>>,
    #[serde(default)]
    /// Boxes that move along a path.
    pub movers: Vec<Spanned<MoverSpec>>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
/// How a mover behaves at the end of its path.
pub enum MoverMode {
    /// Back to the first point after the last.
    Loop,
    /// Back and forth along the path.
    PingPong,
    /// Stop at the last point.
    Once,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
/// A box that drives along a polyline at constant speed.
pub struct MoverSpec {
    /// What the mover is.
    pub kind: BoxKind,
    /// Length (along its own x, the way it goes), width, height, metres; a person's defaults to
    /// [`PERSON_SIZE`], every other kind must give it.
    pub size: Option<[f64; 3]>,
    /// Points of the path (x, y) in the world frame, metres.
    pub path: Vec<[f64; 2]>,
    /// Seconds the mover stands at each path point when it gets there (one per point; the
    /// first is a wait before it sets off, after `start_delay`). None: it never stops.
    #[serde(default)]
    pub wait_s: Option<Vec<f64>>,
    /// Metres per second along the path.
    pub speed: f64,
    #[serde(default = "default_mover_mode")]
    /// What the mover does at the end of its path (default: ping-pong).
    pub mode: MoverMode,
    /// Seconds of sim time before the mover sets off.
    #[serde(default)]
    pub start_delay: f64,
    /// Render material by name; None: the kind's default.
    pub material: Option<String>,
}

/// A walking person's box when the world gives none: 0.4 m front to back, 0.5 m shoulder to
/// shoulder, 1.75 m tall.
pub const PERSON_SIZE: [f64; 3] = [0.4, 0.5, 1.75];

fn default_mover_mode() -> MoverMode {
    MoverMode::PingPong
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
/// `[start]`: where the robot truly starts and how well the operator knows it.
pub struct StartSpec {
    /// `[x, y, yaw_deg]`: where the AGV truly stands at t = 0.
    pub pose: [f64; 3],
    /// Standard deviation of the operator's initial pose guess given to the stack (metres, degrees).
    #[serde(default = "default_guess_sigma")]
    pub guess_sigma: [f64; 2],
}

fn default_guess_sigma() -> [f64; 2] {
    [0.3, 5.0]
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
/// `[mission]`: what the stack is asked to do.
pub struct MissionSpec {
    /// Points to visit in order; the last is the goal.
    pub waypoints: Vec<[f64; 2]>,
    /// Distance at which the goal counts as reached, metres.
    #[serde(default = "default_goal_tolerance")]
    pub goal_tolerance: f64,
}

fn default_goal_tolerance() -> f64 {
    0.25
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
/// The outcome a scenario expects of the run.
pub enum ExpectedOutcome {
    /// The AGV reaches the goal.
    Reached,
    /// The stack reports the goal unreachable and stops safely.
    Unreachable,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
/// `[expect]`: the pass criteria of a scenario.
pub struct ExpectSpec {
    /// Whether the robot must reach the goal or must stop short of it.
    pub outcome: ExpectedOutcome,
    /// Sim seconds within which the outcome must happen.
    pub within_s: f64,
    #[serde(default)]
    /// Most collisions allowed (default 0).
    pub max_collisions: u32,
    /// Smallest allowed distance between the chassis and anything in the world, metres.
    #[serde(default)]
    pub min_clearance: f64,
    /// Sim seconds the localiser is allowed to converge in: the localisation error counts
    /// from the first control tick after this, whatever the stack says of itself.
    #[serde(default = "default_localise_within")]
    pub localise_within_s: f64,
    /// Largest allowed localisation position error after `localise_within_s`, metres.
    #[serde(default = "default_max_pos_err")]
    pub max_position_error: f64,
    /// Largest allowed heading error after `localise_within_s`, degrees.
    #[serde(default = "default_max_heading_err")]
    pub max_heading_error_deg: f64,
}

fn default_localise_within() -> f64 {
    5.0
}
fn default_max_pos_err() -> f64 {
    0.05
}
fn default_max_heading_err() -> f64 {
    1.0
}
