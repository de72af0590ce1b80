//! The on-disk TOML format of a world, exactly as a user writes it. `deny_unknown_fields`
//! everywhere: a misspelt key is an error, not a silently ignored line.

use serde::Deserialize;
use toml::Spanned;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WorldFile {
    pub name: String,
    #[serde(default)]
    pub description: String,
    #[serde(default)]
    pub sim: SimSpec,
    pub floor: Spanned<FloorSpec>,
    #[serde(default)]
    pub factory: FactorySpec,
    #[serde(default)]
    pub unexpected: UnexpectedSpec,
    pub start: Spanned<StartSpec>,
    pub mission: Spanned<MissionSpec>,
    pub expect: Spanned<ExpectSpec>,
    /// Choices of the vision stack that this world makes over the robot file's.
    #[serde(default)]
    pub perception: Option<Spanned<WorldPerceptionSpec>>,
}

/// `[perception]` in a world file: what a scenario needs of the vision stack, over the robot's.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WorldPerceptionSpec {
    /// The corner detector, by name.
    pub detector: Option<String>,
    /// What feeds the obstacle layer: "stereo", "droid" or "both".
    pub obstacle_sources: Option<String>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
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
pub struct FloorSpec {
    pub min: [f64; 2],
    pub max: [f64; 2],
    #[serde(default = "default_floor_material")]
    pub material: String,
}

fn default_floor_material() -> String {
    "floor_concrete".into()
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FactorySpec {
    #[serde(default)]
    pub walls: Vec<Spanned<WallSpec>>,
    #[serde(default)]
    pub boxes: Vec<Spanned<BoxSpec>>,
    #[serde(default)]
    pub targets: Vec<Spanned<TargetSpec>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WallSpec {
    pub from: [f64; 2],
    pub to: [f64; 2],
    #[serde(default = "default_wall_thickness")]
    pub thickness: f64,
    #[serde(default = "default_wall_height")]
    pub height: f64,
    #[serde(default = "default_wall_material")]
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
pub enum BoxKind {
    Rack,
    Pallet,
    Crate,
    Column,
    Trolley,
    Bench,
}

impl BoxKind {
    pub fn default_material(self) -> &'static str {
        match self {
            BoxKind::Rack => "racking",
            BoxKind::Pallet => "pallet_wood",
            BoxKind::Crate => "cardboard",
            BoxKind::Column => "concrete",
            BoxKind::Trolley => "metal",
            BoxKind::Bench => "metal",
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            BoxKind::Rack => "rack",
            BoxKind::Pallet => "pallet",
            BoxKind::Crate => "crate",
            BoxKind::Column => "column",
            BoxKind::Trolley => "trolley",
            BoxKind::Bench => "bench",
        }
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoxSpec {
    pub kind: BoxKind,
    /// Centre of the footprint on the floor, metres.
    pub center: [f64; 2],
    /// Length (along its own x), width, height in metres.
    pub size: [f64; 3],
    #[serde(default)]
    pub yaw_deg: f64,
    /// Height of the underside above the floor (0 = standing on it).
    #[serde(default)]
    pub base: f64,
    pub material: Option<String>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TargetSpec {
    pub id: u32,
    /// Surveyed position of the retroreflector, metres.
    pub position: [f64; 2],
    /// Height of the target's centre above the floor, metres.
    pub height: f64,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UnexpectedSpec {
    #[serde(default)]
    pub boxes: Vec<Spanned<BoxSpec>>,
    #[serde(default)]
    pub movers: Vec<Spanned<MoverSpec>>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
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
pub struct MoverSpec {
    pub kind: BoxKind,
    pub size: [f64; 3],
    pub path: Vec<[f64; 2]>,
    /// Metres per second along the path.
    pub speed: f64,
    #[serde(default = "default_mover_mode")]
    pub mode: MoverMode,
    /// Seconds of sim time before the mover sets off.
    #[serde(default)]
    pub start_delay: f64,
    pub material: Option<String>,
}

fn default_mover_mode() -> MoverMode {
    MoverMode::PingPong
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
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
pub enum ExpectedOutcome {
    /// The AGV reaches the goal.
    Reached,
    /// The stack reports the goal unreachable and stops safely.
    Unreachable,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExpectSpec {
    pub outcome: ExpectedOutcome,
    /// Sim seconds within which the outcome must happen.
    pub within_s: f64,
    #[serde(default)]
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
