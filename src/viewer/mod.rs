//! The live view (`agv view`): an egui window on the closed loop as it runs. A 3-D view of the
//! world from a free orbit camera (the project's own renderer), a top-down map (the factory, the
//! costmap's layers, the plan, the true and the estimated robot with its uncertainty, what the
//! map does not know, the moving objects and where they are heading), the cameras with each
//! stage's marks, plots, and the controls: play, pause, step, speed, restart with another seed,
//! world, detector or obstacle sources, and a click on the map to drop a box or set a goal.
//!
//! The loop runs on its own thread ([`session`]); the window only reads its snapshots and sends
//! it commands. rerun stays the tool for recordings; this is the live, interactive side.

pub mod scene;
pub mod session;

use std::path::{Path, PathBuf};
use std::sync::Arc;

use eframe::egui;
use egui::{Align2, Color32, FontId, Pos2, Rect, Sense, Shape, Stroke, Vec2, pos2, vec2};

use crate::math::Pose2;
use crate::perception::ObstacleSources;
use crate::perception::corners::DetectorKind;
use crate::perception::flow::FlowMethod;
use crate::robot::Robot;
use crate::run::RunOptions;
use crate::world::{Solid, World};
use scene::{Orbit, Scene};
use session::{Command, FrameView, PlotRow, Session, Snapshot};

/// What a run in the viewer is started with (the settings panel; applied on restart).
#[derive(Debug, Clone, PartialEq)]
pub struct Settings {
    /// The world file.
    pub world: PathBuf,
    /// The run's seed.
    pub seed: u64,
    /// The corner detector (None: the world's or the robot file's).
    pub detector: Option<DetectorKind>,
    /// The obstacle sources (None: the world's or the robot file's).
    pub sources: Option<ObstacleSources>,
    /// The optic flow's scheme (None: the flow, and with it the time to contact, off).
    pub flow: Option<FlowMethod>,
    /// The vision on at all (off: the stack drives on the factory map alone).
    pub perception: bool,
}

impl Settings {
    /// The run options these settings give.
    pub fn options(&self, robot: &Robot) -> RunOptions {
        RunOptions {
            seed: self.seed,
            max_time: Some(1.0e6),
            detector: self.detector,
            obstacle_sources: self.sources,
            flow: (self.flow != robot.perception.flow).then_some(self.flow),
            blind: !self.perception,
            ..RunOptions::default()
        }
    }
}

/// Which way a click on the map acts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Tool {
    /// Drag to pan, scroll to zoom.
    Look,
    /// A click drops a box there.
    DropBox,
    /// A click sets a new goal there.
    SetGoal,
}

/// Which marks the cameras panel draws.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Overlays {
    /// The detector's corners.
    pub corners: bool,
    /// Stereo matches, as their disparity, coloured by depth.
    pub matches: bool,
    /// The edge flow's arrows.
    pub flow: bool,
    /// DROID's points.
    pub droid: bool,
    /// Time-to-contact groups.
    pub ttc: bool,
}

impl Default for Overlays {
    fn default() -> Self {
        Overlays {
            corners: true,
            matches: true,
            flow: false,
            droid: false,
            ttc: true,
        }
    }
}

/// The map's pan and zoom.
#[derive(Debug, Clone, Copy, PartialEq)]
struct MapView {
    zoom: f32,
    pan: Vec2,
}

/// The viewer's state.
pub struct Viewer {
    robot_path: PathBuf,
    robot: Robot,
    world: World,
    worlds: Vec<PathBuf>,
    /// What the next restart uses.
    pub settings: Settings,
    /// What the running session was started with.
    running: Settings,
    session: Session,
    ctx: egui::Context,
    /// The map's click tool.
    pub tool: Tool,
    /// The size of a dropped box, metres (x, y, z).
    pub box_size: [f64; 3],
    /// The cameras' marks.
    pub overlays: Overlays,
    /// The 3-D view's camera.
    pub orbit: Orbit,
    /// Draw the 3-D view (off, it costs nothing: on a CPU renderer a frame of it is a render).
    pub show_scene: bool,
    /// Sim seconds per wall second.
    pub speed: f64,
    /// Print the stages' wall times over the cameras (off for snapshot tests: they vary).
    pub show_times: bool,
    /// As fast as it goes, whatever the speed says.
    pub flat_out: bool,
    map: MapView,
    /// Where the map was last drawn: its centre on the screen, pixels a metre, and the world
    /// point at that centre.
    map_frame: Option<(Pos2, f32, [f64; 2])>,
    scene: Option<Result<Scene, String>>,
    scene_key: Option<(u64, Orbit)>,
    scene_tex: Option<egui::TextureHandle>,
    cam_tex: Option<(u64, egui::TextureHandle, egui::TextureHandle)>,
    cost_tex: Option<(u64, egui::TextureHandle)>,
    history: Vec<PlotRow>,
    message: Option<String>,
    /// The last snapshot drawn.
    shown: Option<Arc<Snapshot>>,
    /// A scripted end: after this many wall seconds, take the screenshot (if asked) and close.
    pub script: Option<Script>,
    /// Frames drawn, since when, and the loop's tick when counting began.
    frames: (u64, Option<std::time::Instant>, u64),
}

/// An unattended run of the window (`agv view --quit-after S [--screenshot FILE]`).
#[derive(Debug, Clone, Default)]
pub struct Script {
    /// Wall seconds after the first frame.
    pub quit_after: f64,
    /// Write the window's pixels here (PNG) before closing.
    pub screenshot: Option<PathBuf>,
    /// The screenshot was asked for.
    asked: bool,
    /// What became of it (written, or why not), once known.
    done: Arc<std::sync::Mutex<Option<Result<(), String>>>>,
}

impl Script {
    /// Close after `quit_after` wall seconds, writing `screenshot` first if given.
    pub fn new(quit_after: f64, screenshot: Option<PathBuf>) -> Script {
        Script {
            quit_after,
            screenshot,
            ..Script::default()
        }
    }

    /// What became of the screenshot: None if none was taken (yet).
    pub fn outcome(&self) -> Option<Result<(), String>> {
        self.done.lock().ok().and_then(|d| d.clone())
    }
}

/// The window's frame rate over a run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameRate {
    /// Frames drawn.
    pub frames: u64,
    /// Wall seconds they took.
    pub seconds: f64,
    /// Control ticks the loop ran meanwhile.
    pub ticks: u64,
    /// Sim seconds the loop ran meanwhile.
    pub sim_s: f64,
}

/// The window's frame rate while the loop runs, at most.
pub const FRAME_HZ: f64 = 15.0;

/// At most this many plot rows are kept (about 17 minutes at 20 Hz).
const HISTORY: usize = 20_000;

impl Viewer {
    /// A viewer on `world_path` with the robot of `robot_path`, paused at the start; `worlds`
    /// is the folder the world picker lists.
    pub fn new(
        ctx: &egui::Context,
        world_path: &Path,
        robot_path: &Path,
        seed: u64,
        worlds: &Path,
    ) -> Result<Viewer, String> {
        let robot = Robot::load(robot_path).map_err(|e| e.to_string())?;
        let world = World::load(world_path).map_err(|e| e.to_string())?;
        let mut list: Vec<PathBuf> = std::fs::read_dir(worlds)
            .map(|d| {
                d.filter_map(|e| e.ok().map(|e| e.path()))
                    .filter(|p| p.extension().is_some_and(|x| x == "toml"))
                    .collect()
            })
            .unwrap_or_default();
        list.sort();
        if !list.iter().any(|p| p == world_path) {
            list.insert(0, world_path.to_path_buf());
        }
        let settings = Settings {
            world: world_path.to_path_buf(),
            seed,
            detector: None,
            sources: None,
            flow: robot.perception.flow,
            perception: true,
        };
        let session = start(ctx, &world, &robot, &settings);
        Ok(Viewer {
            robot_path: robot_path.to_path_buf(),
            robot,
            world,
            worlds: list,
            running: settings.clone(),
            settings,
            session,
            ctx: ctx.clone(),
            tool: Tool::Look,
            box_size: [0.6, 0.6, 0.8],
            overlays: Overlays::default(),
            orbit: Orbit::default(),
            show_scene: true,
            speed: 1.0,
            show_times: true,
            flat_out: false,
            map: MapView {
                zoom: 1.0,
                pan: Vec2::ZERO,
            },
            map_frame: None,
            scene: None,
            scene_key: None,
            scene_tex: None,
            cam_tex: None,
            cost_tex: None,
            history: Vec::new(),
            message: None,
            shown: None,
            script: None,
            frames: (0, None, 0),
        })
    }

    /// Where a world point (metres) was on the screen in the last map drawn (tests click there).
    pub fn map_to_screen(&self, p: [f64; 2]) -> Option<Pos2> {
        self.map_frame.map(|(c, k, mid)| {
            pos2(
                c.x + ((p[0] - mid[0]) as f32) * k,
                c.y - ((p[1] - mid[1]) as f32) * k,
            )
        })
    }

    /// Drop the textures made so far (they belong to the egui context that made them; a test
    /// that moves the viewer into another harness calls this).
    pub fn forget_textures(&mut self) {
        self.cam_tex = None;
        self.cost_tex = None;
        self.scene_tex = None;
        self.scene_key = None;
    }

    /// The loop's session (tests and scripts wait on it).
    pub fn session(&self) -> &Session {
        &self.session
    }

    /// The snapshot the last frame drew.
    pub fn shown(&self) -> Option<&Snapshot> {
        self.shown.as_deref()
    }

    /// Start again with the settings panel's choices (a new world is loaded from its file).
    pub fn restart(&mut self) {
        if self.settings.world != self.running.world {
            match World::load(&self.settings.world) {
                Ok(w) => self.world = w,
                Err(e) => {
                    self.message = Some(e.to_string());
                    self.settings.world = self.running.world.clone();
                    return;
                }
            }
            self.scene = None;
        }
        match Robot::load(&self.robot_path) {
            Ok(r) => self.robot = r,
            Err(e) => self.message = Some(e.to_string()),
        }
        self.session = start(&self.ctx, &self.world, &self.robot, &self.settings);
        self.running = self.settings.clone();
        self.history.clear();
        self.forget_textures();
        self.shown = None;
        self.send_speed();
    }

    /// Play at the speed set.
    pub fn play(&self) {
        self.send_speed();
        self.session.send(Command::Play);
    }

    fn send_speed(&self) {
        self.session
            .send(Command::Speed((!self.flat_out).then_some(self.speed)));
    }

    /// Frames drawn since the first, and what the loop did meanwhile.
    pub fn frame_rate(&self) -> Option<FrameRate> {
        let (n, t0, tick0) = self.frames;
        let s = self.shown.as_ref()?;
        Some(FrameRate {
            frames: n,
            seconds: t0?.elapsed().as_secs_f64(),
            ticks: s.tick.saturating_sub(tick0),
            sim_s: s.time,
        })
    }

    /// The scripted end: screenshot, then close.
    fn run_script(&mut self, ui: &egui::Ui) {
        let Some(script) = self.script.as_mut() else {
            return;
        };
        let elapsed = self.frames.1.map_or(0.0, |t| t.elapsed().as_secs_f64());
        if elapsed < script.quit_after {
            ui.ctx()
                .request_repaint_after(std::time::Duration::from_millis(100));
            return;
        }
        match (&script.screenshot, script.asked) {
            (Some(path), false) => {
                script.asked = true;
                let (path, done, ctx) = (path.clone(), script.done.clone(), ui.ctx().clone());
                ui.ctx().request_screenshot(move |img| {
                    let r = save_png(&path, &img);
                    if let Ok(mut d) = done.lock() {
                        *d = Some(r);
                    }
                    ctx.request_repaint();
                });
                ui.ctx().request_repaint();
            }
            (Some(_), true) if script.outcome().is_none() => ui.ctx().request_repaint(),
            _ => ui.ctx().send_viewport_cmd(egui::ViewportCommand::Close),
        }
    }

    /// The whole window: controls on top, settings on the left, plots at the bottom, the map
    /// and the 3-D view in the middle, the cameras on the right.
    pub fn show(&mut self, ui: &mut egui::Ui) {
        if self.frames.1.is_none() {
            self.frames = (0, Some(std::time::Instant::now()), 0);
        }
        self.frames.0 += 1;
        self.run_script(ui);
        self.shown = self.session.snapshot().or(self.shown.take());
        self.history.extend(self.session.take_rows());
        if self.history.len() > HISTORY {
            let cut = self.history.len() - HISTORY;
            self.history.drain(..cut);
        }
        if let Some(r) = self.session.take_refusal() {
            self.message = Some(r);
        }
        egui::Panel::top("controls").show(ui, |ui| self.controls(ui));
        egui::Panel::left("settings")
            .resizable(false)
            .exact_size(230.0)
            .show(ui, |ui| self.settings_panel(ui));
        egui::Panel::bottom("plots")
            .exact_size(170.0)
            .show(ui, |ui| self.plots(ui));
        egui::Panel::right("cameras")
            .resizable(false)
            .exact_size(420.0)
            .show(ui, |ui| self.cameras(ui));
        egui::CentralPanel::default().show(ui, |ui| {
            let h = ui.available_height();
            ui.allocate_ui(vec2(ui.available_width(), 0.55 * h), |ui| {
                self.map_panel(ui)
            });
            ui.separator();
            self.world_view(ui);
        });
    }

    /// Play, pause, step, speed, and the run's state in one line.
    pub fn controls(&mut self, ui: &mut egui::Ui) {
        ui.horizontal(|ui| {
            let playing = self.session.playing();
            if ui.button(if playing { "Pause" } else { "Play" }).clicked() {
                self.send_speed();
                self.session.send(if playing {
                    Command::Pause
                } else {
                    Command::Play
                });
            }
            if ui.button("Step").clicked() {
                self.session.send(Command::Step);
            }
            let s = ui.add_enabled(
                !self.flat_out,
                egui::Slider::new(&mut self.speed, 0.25..=16.0)
                    .logarithmic(true)
                    .text("× real time"),
            );
            let f = ui.checkbox(&mut self.flat_out, "flat out");
            if s.changed() || f.changed() {
                self.send_speed();
            }
            ui.separator();
            match (self.session.setup_error(), self.shown.as_deref()) {
                (Some(e), _) => {
                    ui.colored_label(Color32::LIGHT_RED, e);
                }
                (None, Some(s)) => {
                    ui.monospace(format!(
                        "t {:6.1} s  {:5.2}×  {}{}  collisions {}  clearance {:.2} m",
                        s.time,
                        s.real_time_factor,
                        s.status,
                        if s.settled { " (settled)" } else { "" },
                        s.collisions,
                        s.clearance
                    ));
                    if let Some(f) = &s.failure {
                        ui.colored_label(Color32::LIGHT_RED, format!("stopped: {f}"));
                    }
                }
                (None, None) => {
                    ui.label("starting…");
                }
            }
        });
    }

    /// The run's settings (applied on Restart), the map tool, the camera marks, the events.
    pub fn settings_panel(&mut self, ui: &mut egui::Ui) {
        ui.heading("Run");
        egui::ComboBox::from_label("world")
            .selected_text(name_of(&self.settings.world))
            .show_ui(ui, |ui| {
                for w in &self.worlds {
                    ui.selectable_value(&mut self.settings.world, w.clone(), name_of(w));
                }
            });
        ui.add(egui::DragValue::new(&mut self.settings.seed).prefix("seed "));
        egui::ComboBox::from_label("detector")
            .selected_text(self.settings.detector.map_or("(world's)", |d| d.name()))
            .show_ui(ui, |ui| {
                ui.selectable_value(&mut self.settings.detector, None, "(world's)");
                for d in DetectorKind::ALL {
                    ui.selectable_value(&mut self.settings.detector, Some(d), d.name());
                }
            });
        egui::ComboBox::from_label("obstacles")
            .selected_text(
                self.settings
                    .sources
                    .map_or("(world's)".into(), |s| s.to_string()),
            )
            .show_ui(ui, |ui| {
                ui.selectable_value(&mut self.settings.sources, None, "(world's)");
                for n in crate::perception::OBSTACLE_SOURCES {
                    if let Ok(s) = n.parse::<ObstacleSources>() {
                        ui.selectable_value(&mut self.settings.sources, Some(s), n);
                    }
                }
            });
        ui.checkbox(&mut self.settings.perception, "vision");
        ui.add_enabled_ui(self.settings.perception, |ui| {
            egui::ComboBox::from_label("optic flow, τ")
                .selected_text(self.settings.flow.map_or("off", |f| f.name()))
                .show_ui(ui, |ui| {
                    ui.selectable_value(&mut self.settings.flow, None, "off");
                    for f in FlowMethod::ALL {
                        ui.selectable_value(&mut self.settings.flow, Some(f), f.name());
                    }
                });
        });
        let changed = self.settings != self.running;
        if ui
            .button(if changed {
                "Restart (changed)"
            } else {
                "Restart"
            })
            .clicked()
        {
            self.restart();
        }
        ui.separator();
        ui.heading("Map click");
        ui.radio_value(&mut self.tool, Tool::Look, "look (drag, scroll)");
        ui.radio_value(&mut self.tool, Tool::DropBox, "drop a box");
        ui.radio_value(&mut self.tool, Tool::SetGoal, "set the goal");
        if self.tool == Tool::DropBox {
            ui.horizontal(|ui| {
                for (v, l) in self.box_size.iter_mut().zip(["x", "y", "z"]) {
                    ui.add(
                        egui::DragValue::new(v)
                            .range(0.1..=3.0)
                            .speed(0.05)
                            .prefix(l),
                    );
                }
            });
        }
        ui.separator();
        ui.heading("Camera marks");
        let o = &mut self.overlays;
        ui.checkbox(&mut o.corners, "corners");
        ui.checkbox(&mut o.matches, "stereo matches");
        ui.checkbox(&mut o.flow, "optic flow");
        ui.checkbox(&mut o.droid, "DROID points and surface");
        ui.checkbox(&mut o.ttc, "time to contact");
        ui.separator();
        if let Some(m) = &self.message {
            ui.colored_label(Color32::from_rgb(255, 170, 90), m);
        }
        if let Some(s) = &self.shown {
            egui::ScrollArea::vertical().show(ui, |ui| {
                for (t, e) in s.events.iter().rev() {
                    ui.small(format!("{t:6.1} s  {e}"));
                }
            });
        }
    }

    /// The top-down map. Drag to pan, scroll to zoom; with a tool, a click acts there.
    pub fn map_panel(&mut self, ui: &mut egui::Ui) {
        let size = ui.available_size();
        let (resp, painter) = ui.allocate_painter(size, Sense::click_and_drag());
        let rect = resp.rect;
        painter.rect_filled(rect, 0.0, Color32::from_gray(24));
        let f = &self.world.factory.floor;
        let (w, h) = (f.max[0] - f.min[0], f.max[1] - f.min[1]);
        let base = (rect.width() as f64 / w).min(rect.height() as f64 / h) * 0.95;
        let scale = (base * self.map.zoom as f64) as f32;
        let centre = rect.center() + self.map.pan;
        let mid = [0.5 * (f.min[0] + f.max[0]), 0.5 * (f.min[1] + f.max[1])];
        let to = move |p: [f64; 2]| -> Pos2 {
            pos2(
                centre.x + ((p[0] - mid[0]) as f32) * scale,
                centre.y - ((p[1] - mid[1]) as f32) * scale,
            )
        };
        self.map_frame = Some((centre, scale, mid));
        let from = move |q: Pos2| -> [f64; 2] {
            [
                mid[0] + ((q.x - centre.x) / scale) as f64,
                mid[1] - ((q.y - centre.y) / scale) as f64,
            ]
        };
        if resp.hovered() {
            let scroll = ui.input(|i| i.smooth_scroll_delta.y);
            if scroll != 0.0 {
                let z = (self.map.zoom * (scroll * 0.002).exp()).clamp(0.5, 20.0);
                // Zoom about the pointer.
                if let Some(p) = resp.hover_pos() {
                    let k = z / self.map.zoom;
                    self.map.pan = (p - rect.center()) * (1.0 - k) + self.map.pan * k;
                }
                self.map.zoom = z;
            }
        }
        if resp.dragged() && self.tool == Tool::Look {
            self.map.pan += resp.drag_delta();
        }
        let painter = painter.with_clip_rect(rect);
        painter.rect_stroke(
            Rect::from_two_pos(to(f.min), to(f.max)),
            0.0,
            Stroke::new(1.0, Color32::from_gray(120)),
            egui::StrokeKind::Middle,
        );
        let Some(s) = self.shown.clone() else {
            return;
        };
        // The costmap: static layer, perceived obstacles, inflation.
        if let Some(c) = &s.costmap {
            if self.cost_tex.as_ref().is_none_or(|(r, _)| *r != c.revision) {
                let img = egui::ColorImage::from_rgba_unmultiplied(c.size, &c.rgba);
                let tex = ui
                    .ctx()
                    .load_texture("costmap", img, egui::TextureOptions::NEAREST);
                self.cost_tex = Some((c.revision, tex));
            }
            if let Some((_, tex)) = &self.cost_tex {
                let half = 0.5 * c.resolution;
                let lo = [c.origin[0] - half, c.origin[1] - half];
                let hi = [
                    c.origin[0] + (c.size[0] as f64 - 0.5) * c.resolution,
                    c.origin[1] + (c.size[1] as f64 - 0.5) * c.resolution,
                ];
                // The image's first row is the grid's highest y, the top of the map.
                let r = Rect::from_min_max(to([lo[0], hi[1]]), to([hi[0], lo[1]]));
                painter.image(
                    tex.id(),
                    r,
                    Rect::from_min_max(pos2(0.0, 0.0), pos2(1.0, 1.0)),
                    Color32::WHITE,
                );
            }
        }
        // The obstacle layer's cells, a dot each (one cell is a pixel or two at full view).
        for c in &s.obstacle_cells {
            painter.circle_filled(to(*c), 1.8, Color32::from_rgb(240, 50, 50));
        }
        let outline = |s: &Solid, stroke: Stroke| {
            let pts: Vec<Pos2> = s.footprint().iter().map(|p| to(*p)).collect();
            painter.add(Shape::closed_line(pts, stroke));
        };
        for solid in &self.world.factory.solids {
            outline(solid, Stroke::new(1.0, Color32::from_gray(150)));
        }
        for t in &self.world.factory.targets {
            painter.circle_filled(to(t.position), 2.5, Color32::from_rgb(90, 160, 255));
        }
        // The truth the map does not know: unexpected things and movers.
        for u in &s.unexpected {
            outline(u, Stroke::new(1.5, Color32::from_rgb(255, 150, 40)));
        }
        for (m, p) in &s.movers {
            let placed = Solid {
                center: [p.x, p.y, m.center[2]],
                yaw: p.yaw,
                ..m.clone()
            };
            outline(&placed, Stroke::new(1.5, Color32::from_rgb(255, 210, 60)));
        }
        // The plan and the goal.
        if s.plan.len() >= 2 {
            let pts: Vec<Pos2> = s.plan.iter().map(|p| to(*p)).collect();
            painter.add(Shape::line(
                pts,
                Stroke::new(2.0, Color32::from_rgb(60, 220, 110)),
            ));
        }
        for (k, wp) in s.waypoints.iter().enumerate() {
            let last = k + 1 == s.waypoints.len();
            let r = if last {
                (self.world.mission.goal_tolerance as f32 * scale).max(4.0)
            } else {
                3.0
            };
            painter.circle_stroke(
                to(*wp),
                r,
                Stroke::new(2.0, Color32::from_rgb(60, 220, 110)),
            );
        }
        // Moving objects the stack follows, and where they will be in 2 s.
        for o in &s.objects {
            let p = to(o.position);
            painter.circle_stroke(
                p,
                (o.radius as f32 * scale).max(3.0),
                Stroke::new(1.5, Color32::from_rgb(230, 80, 230)),
            );
            let ahead = [
                o.position[0] + 2.0 * o.velocity[0],
                o.position[1] + 2.0 * o.velocity[1],
            ];
            painter.arrow(
                p,
                to(ahead) - p,
                Stroke::new(1.5, Color32::from_rgb(230, 80, 230)),
            );
        }
        // The robots: the truth white, the estimate cyan with its 2-sigma ellipse.
        let (xmin, xmax, hy) = self.robot.footprint();
        let robot_at = |pose: &Pose2, stroke: Stroke| {
            let pts: Vec<Pos2> = [[xmin, -hy], [xmax, -hy], [xmax, hy], [xmin, hy]]
                .iter()
                .map(|c| to(pose.transform_point(*c)))
                .collect();
            painter.add(Shape::closed_line(pts, stroke));
            let nose = pose.transform_point([xmax + 0.25, 0.0]);
            painter.line_segment([to([pose.x, pose.y]), to(nose)], stroke);
        };
        // The estimate broad and under, the truth thin on top: both show where they agree.
        let cyan = Color32::from_rgb(80, 220, 255);
        robot_at(&s.estimate, Stroke::new(3.0, cyan));
        robot_at(&s.truth, Stroke::new(1.0, Color32::WHITE));
        let ellipse = ellipse_points(s.covariance, 2.0)
            .into_iter()
            .map(|d| to([s.estimate.x + d[0], s.estimate.y + d[1]]))
            .collect();
        painter.add(Shape::closed_line(ellipse, Stroke::new(1.0, cyan)));
        // The tool: what a click would do, and doing it.
        if let Some(p) = resp.hover_pos() {
            let at = from(p);
            match self.tool {
                Tool::DropBox => {
                    let b = Solid {
                        kind: crate::world::SolidKind::Box(crate::world::BoxKind::Crate),
                        center: [at[0], at[1], 0.5 * self.box_size[2]],
                        half: self.box_size.map(|v| 0.5 * v),
                        yaw: 0.0,
                        material: "cardboard".into(),
                    };
                    outline(&b, Stroke::new(1.0, Color32::from_rgb(255, 150, 40)));
                }
                Tool::SetGoal => {
                    painter.circle_stroke(
                        p,
                        6.0,
                        Stroke::new(1.0, Color32::from_rgb(60, 220, 110)),
                    );
                }
                Tool::Look => {}
            }
            painter.text(
                rect.left_bottom() + vec2(6.0, -6.0),
                Align2::LEFT_BOTTOM,
                format!("({:.2}, {:.2}) m", at[0], at[1]),
                FontId::monospace(11.0),
                Color32::from_gray(200),
            );
        }
        if resp.clicked()
            && let Some(p) = resp.interact_pointer_pos()
        {
            let at = from(p);
            match self.tool {
                Tool::DropBox => self.session.send(Command::DropBox(at, self.box_size)),
                Tool::SetGoal => self.session.send(Command::SetGoal(at)),
                Tool::Look => {}
            }
            self.message = None;
        }
    }

    /// The 3-D view from the orbit camera: drag to orbit, scroll to move in and out.
    pub fn world_view(&mut self, ui: &mut egui::Ui) {
        ui.horizontal(|ui| {
            ui.checkbox(&mut self.show_scene, "3-D view");
            ui.checkbox(&mut self.orbit.follow, "follow the robot");
        });
        if !self.show_scene {
            return;
        }
        let avail = ui.available_size();
        let scene = self.scene.get_or_insert_with(|| {
            Scene::new(&self.world, &self.robot, 480, 300).map_err(|e| e.to_string())
        });
        let scene = match scene {
            Ok(s) => s,
            Err(e) => {
                ui.colored_label(Color32::LIGHT_RED, format!("no 3-D view: {e}"));
                return;
            }
        };
        let [w, h] = scene.size;
        let fit = (avail.x / w as f32).min(avail.y / h as f32).max(0.1);
        let (resp, painter) = ui.allocate_painter(vec2(w as f32, h as f32) * fit, Sense::drag());
        if resp.dragged() {
            let d = resp.drag_delta();
            self.orbit.yaw -= d.x as f64 * 0.01;
            self.orbit.pitch = (self.orbit.pitch + d.y as f64 * 0.01).clamp(0.05, 1.5);
        }
        if resp.hovered() {
            let scroll = ui.input(|i| i.smooth_scroll_delta.y);
            self.orbit.distance =
                (self.orbit.distance * (-(scroll as f64) * 0.002).exp()).clamp(1.0, 60.0);
        }
        let Some(s) = self.shown.clone() else {
            return;
        };
        // Following, the camera keeps its place behind the robot as it turns.
        let mut eye = self.orbit;
        if self.orbit.follow {
            self.orbit.target = [s.truth.x, s.truth.y, 0.4];
            eye.target = self.orbit.target;
            eye.yaw += s.truth.yaw;
        }
        let key = (s.tick, self.orbit);
        if self.scene_key != Some(key) {
            let added = &s.unexpected[self.world.unexpected.len().min(s.unexpected.len())..];
            match scene.render(&eye, &s.truth, &s.movers, added) {
                Ok(gray) => {
                    let img = egui::ColorImage::from_gray([w as usize, h as usize], &gray);
                    match &mut self.scene_tex {
                        Some(t) => t.set(img, egui::TextureOptions::LINEAR),
                        None => {
                            self.scene_tex = Some(ui.ctx().load_texture(
                                "scene",
                                img,
                                egui::TextureOptions::LINEAR,
                            ))
                        }
                    }
                }
                Err(e) => self.message = Some(format!("3-D view: {e}")),
            }
            self.scene_key = Some(key);
        }
        if let Some(t) = &self.scene_tex {
            painter.image(
                t.id(),
                resp.rect,
                Rect::from_min_max(pos2(0.0, 0.0), pos2(1.0, 1.0)),
                Color32::WHITE,
            );
        }
    }

    /// The left and right images of the newest processed frame, with the marks chosen.
    pub fn cameras(&mut self, ui: &mut egui::Ui) {
        ui.heading("Cameras");
        let Some(fv) = self.shown.as_ref().and_then(|s| s.frame.clone()) else {
            ui.label("no frame processed yet");
            return;
        };
        let Some(img) = fv.images.clone() else {
            ui.label("the frame's images were not kept");
            return;
        };
        let size = [img.width as usize, img.height as usize];
        if self.cam_tex.as_ref().is_none_or(|(s, _, _)| *s != fv.step) {
            let l = egui::ColorImage::from_gray(size, &img.left);
            let r = egui::ColorImage::from_gray(size, &img.right);
            let ctx = ui.ctx();
            self.cam_tex = Some((
                fv.step,
                ctx.load_texture("left", l, egui::TextureOptions::LINEAR),
                ctx.load_texture("right", r, egui::TextureOptions::LINEAR),
            ));
        }
        let Some((_, lt, rt)) = &self.cam_tex else {
            return;
        };
        let (lt, rt) = (lt.id(), rt.id());
        let times = if self.show_times {
            format!(
                "; stereo {:.0} ms, flow {:.0} ms, DROID {:.0} ms, τ {:.0} ms",
                fv.times.stereo_ms, fv.times.flow_ms, fv.times.droid_ms, fv.times.ttc_ms
            )
        } else {
            String::new()
        };
        ui.small(format!(
            "pair of {:.2} s: {} + {} corners, {} matches{times}",
            fv.step as f64 / self.world.step_hz,
            fv.left_corners.len(),
            fv.right_corners.len(),
            fv.matches.len(),
        ));
        let width = ui.available_width();
        let k = width / size[0] as f32;
        for (tex, left) in [(lt, true), (rt, false)] {
            let (resp, painter) =
                ui.allocate_painter(vec2(width, size[1] as f32 * k), Sense::hover());
            let r = resp.rect;
            painter.image(
                tex,
                r,
                Rect::from_min_max(pos2(0.0, 0.0), pos2(1.0, 1.0)),
                Color32::WHITE,
            );
            let at = |p: [f32; 2]| r.min + vec2((p[0] + 0.5) * k, (p[1] + 0.5) * k);
            draw_marks(&painter, &fv, &self.overlays, left, &at);
            ui.add_space(4.0);
        }
    }

    /// Localisation error, clearance, stage times and the real-time factor against sim time.
    pub fn plots(&mut self, ui: &mut egui::Ui) {
        use egui_plot::{Legend, Line, Plot, PlotPoints};
        let rows = &self.history;
        let series = |f: &dyn Fn(&PlotRow) -> f64| -> PlotPoints<'static> {
            rows.iter()
                .map(|r| [r.time, f(r)])
                .filter(|p| p[1].is_finite())
                .collect::<Vec<_>>()
                .into()
        };
        let h = ui.available_height() - 20.0;
        ui.columns(4, |cols| {
            cols[0].label("localisation error (m)");
            Plot::new("loc").height(h).show(&mut cols[0], |p| {
                p.line(Line::new("error", series(&|r| r.localisation_error)));
            });
            cols[1].label("true clearance (m)");
            Plot::new("clear").height(h).show(&mut cols[1], |p| {
                p.line(Line::new("clearance", series(&|r| r.clearance.min(5.0))));
            });
            cols[2].label("stage times (ms)");
            Plot::new("stages")
                .height(h)
                .legend(Legend::default())
                .show(&mut cols[2], |p| {
                    for (k, name) in ["stereo", "flow", "DROID", "τ"].iter().enumerate() {
                        p.line(Line::new(*name, series(&|r| r.stage_ms[k])));
                    }
                });
            cols[3].label("real-time factor");
            Plot::new("rtf").height(h).show(&mut cols[3], |p| {
                // From 1 s of sim time on: before, the ratio of two small times says little.
                let rtf = |r: &PlotRow| {
                    if r.time >= 1.0 {
                        r.real_time_factor
                    } else {
                        f64::NAN
                    }
                };
                p.line(Line::new("× real time", series(&rtf)));
            });
        });
    }
}

impl eframe::App for Viewer {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        self.show(ui);
    }
}

/// Start a session on the settings.
fn start(ctx: &egui::Context, world: &World, robot: &Robot, s: &Settings) -> Session {
    let c = ctx.clone();
    Session::start(
        world.clone(),
        robot.clone(),
        s.options(robot),
        // A new snapshot is drawn within a frame period: at most FRAME_HZ frames a second while
        // the loop runs, so that the window leaves the cores to the loop (on a CPU renderer a
        // frame of this window costs tens of milliseconds).
        Box::new(move || {
            c.request_repaint_after(std::time::Duration::from_secs_f64(1.0 / FRAME_HZ))
        }),
    )
}

/// Write an egui image as a PNG.
fn save_png(path: &Path, img: &egui::ColorImage) -> Result<(), String> {
    let [w, h] = img.size;
    let bytes: Vec<u8> = img.pixels.iter().flat_map(|c| c.to_array()).collect();
    image::RgbaImage::from_raw(w as u32, h as u32, bytes)
        .ok_or_else(|| "the screenshot has the wrong size".to_string())?
        .save(path)
        .map_err(|e| format!("{}: cannot write the screenshot: {e}", path.display()))
}

fn name_of(p: &Path) -> String {
    p.file_stem().map_or_else(
        || p.display().to_string(),
        |s| s.to_string_lossy().into_owned(),
    )
}

/// The `k`-sigma ellipse of a 2 x 2 covariance, as 48 offsets from its centre.
pub fn ellipse_points(c: [[f64; 2]; 2], k: f64) -> Vec<[f64; 2]> {
    let (a, b, d) = (c[0][0], 0.5 * (c[0][1] + c[1][0]), c[1][1]);
    let tr = 0.5 * (a + d);
    let disc = (0.25 * (a - d) * (a - d) + b * b).sqrt();
    let (l1, l2) = ((tr + disc).max(0.0), (tr - disc).max(0.0));
    let theta = 0.5 * (2.0 * b).atan2(a - d);
    let (r1, r2) = (k * l1.sqrt(), k * l2.sqrt());
    (0..48)
        .map(|i| {
            let t = i as f64 / 48.0 * std::f64::consts::TAU;
            let (x, y) = (r1 * t.cos(), r2 * t.sin());
            [
                x * theta.cos() - y * theta.sin(),
                x * theta.sin() + y * theta.cos(),
            ]
        })
        .collect()
}

/// A depth's colour: red near, blue far, over 0.5 .. 10 m (as the recording's).
fn depth_colour(depth: f64) -> Color32 {
    let t = if depth.is_finite() {
        ((depth - 0.5) / 9.5).clamp(0.0, 1.0)
    } else {
        1.0
    };
    Color32::from_rgb(
        (255.0 * (1.0 - t)) as u8,
        (80.0 + 100.0 * (1.0 - (2.0 * t - 1.0).abs())) as u8,
        (255.0 * t) as u8,
    )
}

/// One camera image's marks.
fn draw_marks(
    painter: &egui::Painter,
    fv: &FrameView,
    o: &Overlays,
    left: bool,
    at: &dyn Fn([f32; 2]) -> Pos2,
) {
    let yellow = Color32::from_rgb(255, 200, 0);
    if o.corners {
        let cs = if left {
            &fv.left_corners
        } else {
            &fv.right_corners
        };
        for c in cs {
            painter.circle_stroke(at(*c), 2.0, Stroke::new(1.0, yellow));
        }
    }
    if !left {
        return;
    }
    if o.matches {
        for (p, d, z) in &fv.matches {
            painter.line_segment(
                [at(*p), at([p[0] - d, p[1]])],
                Stroke::new(1.0, depth_colour(*z)),
            );
        }
    }
    if o.flow {
        let blue = Color32::from_rgb(80, 150, 255);
        for (p, f) in &fv.flow {
            let a = at(*p);
            let b = at([p[0] + 3.0 * f[0], p[1] + 3.0 * f[1]]);
            painter.arrow(a, b - a, Stroke::new(1.0, blue));
        }
    }
    if o.droid {
        // The surface's edges: green drivable, amber near the floor, red off it (as recorded).
        for (q, class) in &fv.droid_facets {
            let c = match class {
                2 => Color32::from_rgba_unmultiplied(60, 200, 80, 160),
                1 => Color32::from_rgba_unmultiplied(230, 170, 40, 160),
                _ => Color32::from_rgba_unmultiplied(220, 60, 50, 160),
            };
            let pts = q.iter().map(|p| at(*p)).collect();
            painter.add(Shape::closed_line(pts, Stroke::new(1.0, c)));
        }
        for (p, stereo) in &fv.droid {
            let c = if *stereo {
                Color32::from_rgb(60, 220, 90)
            } else {
                Color32::from_rgb(60, 220, 220)
            };
            painter.circle_filled(at([p[0] as f32, p[1] as f32]), 2.0, c);
        }
    }
    if o.ttc {
        for (b, tau) in &fv.ttc {
            let [r, g, bl] = crate::perception::ttc::tau_colour(*tau, 0.5);
            let c = Color32::from_rgb(r, g, bl);
            let rect =
                Rect::from_two_pos(at([b[0] - 2.0, b[1] - 2.0]), at([b[2] + 2.0, b[3] + 2.0]));
            painter.rect_stroke(rect, 0.0, Stroke::new(1.5, c), egui::StrokeKind::Middle);
            let text = match tau {
                Some(s) => format!("τ {s:.1} s"),
                None => "receding".into(),
            };
            painter.text(
                rect.left_top(),
                Align2::LEFT_BOTTOM,
                text,
                FontId::proportional(10.0),
                c,
            );
        }
    }
}
