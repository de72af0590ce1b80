//! The physical world: rapier bodies built from a [`World`] and a [`Robot`] as it truly is, the wheel
//! motors, scripted movers, contacts, and the ground truth that only evaluation and the recorder
//! may read.
//!
//! The chassis is a dynamic body; each drive wheel is a dynamic body on a revolute joint whose
//! velocity motor is limited to the wheel's torque. The casters are frictionless spheres on the
//! chassis. Nothing is teleported: the robot moves because its wheels push on the floor.

pub mod truth;

use std::sync::mpsc::{Receiver, channel};

use nalgebra::{Isometry3, Vector3};
use rapier3d::prelude::*;

use crate::math::glam_conv::{pose_to_na, vec_to_na};
use crate::math::{Pose2, wrap_angle};
use crate::robot::Robot;
use crate::world::{Solid, World};
pub use truth::{Collision, Truth};

/// Caster spring: stiffness (N/m), damping (N s/m) and how far below its mount the spring would
/// push the caster if unloaded (m): 300 kN/m x 0.5 mm = 150 N of preload per caster.
const CASTER_STIFFNESS: f64 = 300_000.0;
const CASTER_DAMPING: f64 = 3_000.0;
const CASTER_PRELOAD_TRAVEL: f64 = 0.0005;

/// Edge rounding of the wheel colliders, metres.
const WHEEL_ROUNDING: f64 = 0.01;

/// What a collider is, kept in its `user_data`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Tag {
    /// The floor.
    Floor,
    /// A part of the robot (chassis, wheel or caster).
    Robot,
    /// Index into [`Sim::things`].
    Thing(usize),
}

impl Tag {
    fn encode(self) -> u128 {
        match self {
            Tag::Floor => 0,
            Tag::Robot => 1,
            Tag::Thing(i) => 2 + i as u128,
        }
    }
    fn decode(v: u128) -> Tag {
        match v {
            0 => Tag::Floor,
            1 => Tag::Robot,
            i => Tag::Thing((i - 2) as usize),
        }
    }
}

/// Where a thing in the world comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Origin {
    /// Part of the factory model the robot knows.
    Factory,
    /// A static obstacle the factory model does not know.
    Unexpected,
    /// A scripted mover.
    Mover,
}

/// Where the movers were at one moment (their colliders' poses, by thing index): truth for
/// judging a capture after the stack has processed it.
#[derive(Debug, Clone, Default)]
pub struct Scene {
    movers: Vec<(usize, Pose)>,
}

/// One solid of the world as the simulator holds it.
#[derive(Debug, Clone)]
pub struct Thing {
    /// A name for reports ("wall", "rack", ...).
    pub label: String,
    /// Whether the robot's map knows it.
    pub origin: Origin,
    /// Its box, as placed at the start (world frame).
    pub solid: Solid,
    /// Its rapier collider.
    pub collider: ColliderHandle,
    /// Its kinematic body for movers; None for fixed things.
    pub body: Option<RigidBodyHandle>,
}

struct Drive {
    joint: ImpulseJointHandle,
    prev_angle: f32,
    /// Unwrapped angle of the wheel relative to the chassis, radians.
    angle: f64,
}

/// The rapier simulation of one world with the robot as it truly is, stepped at a fixed rate.
pub struct Sim {
    /// Physics time step, seconds (1 / the world's `step_hz`).
    pub dt: f64,
    step_index: u64,
    gravity: Vector,
    params: IntegrationParameters,
    pipeline: PhysicsPipeline,
    islands: IslandManager,
    broad_phase: BroadPhaseBvh,
    narrow_phase: NarrowPhase,
    bodies: RigidBodySet,
    colliders: ColliderSet,
    impulse_joints: ImpulseJointSet,
    multibody_joints: MultibodyJointSet,
    soft_bodies: SoftBodySet,
    ccd: CCDSolver,
    events: ChannelEventCollector,
    collision_rx: Receiver<CollisionEvent>,
    _force_rx: Receiver<ContactForceEvent>,
    _tear_rx: Receiver<SoftBodyTearEvent>,
    chassis: RigidBodyHandle,
    chassis_collider: ColliderHandle,
    left: Drive,
    right: Drive,
    movers: Vec<(usize, crate::world::Mover)>,
    /// Every solid of the world, indexed by [`Tag::Thing`].
    pub things: Vec<Thing>,
    collisions: Vec<Collision>,
    /// Robot collider and thing currently in contact, to count each contact episode once.
    touching: Vec<(ColliderHandle, usize)>,
    /// Things put into the running world ([`Sim::add_box`]), by thing index, after the movers.
    added: Vec<usize>,
}

fn cuboid_of(s: &Solid) -> ColliderBuilder {
    ColliderBuilder::cuboid(s.half[0] as f32, s.half[1] as f32, s.half[2] as f32)
        .position(Pose::from_parts(
            Vector::new(s.center[0] as f32, s.center[1] as f32, s.center[2] as f32),
            Rotation::from_rotation_z(s.yaw as f32),
        ))
        .friction(0.6)
}

/// Collision events asked of every robot collider.
const ROBOT_EVENTS: ActiveEvents = ActiveEvents::COLLISION_EVENTS;

/// Where the robot's parts hang: the chassis body and the start pose of its base_link frame.
struct Mount {
    chassis: RigidBodyHandle,
    base: Vector,
    rot: Rotation,
}

/// The solver settings for `world`'s step rate.
fn integration_parameters(world: &World) -> IntegrationParameters {
    IntegrationParameters {
        dt: (1.0 / world.step_hz) as f32,
        // Coulomb friction per contact point. The default simplified model adds a "twist"
        // constraint that resists a wheel pivoting on its contact patch, which stole 10 % of
        // every turn on the spot from what the encoders measured.
        friction_model: FrictionModel::Coulomb,
        // Three stabilisation passes per solver iteration instead of one: with one, the
        // robot standing still wandered sideways at up to 6 cm/s (10 cm in 9 s, the wheels
        // not turning), which no encoder sees; with three it creeps 2 mm in 9 s
        // (`examples/creep_probe.rs`). The cost is not measurable beside the cameras.
        num_internal_stabilization_iterations: 3,
        ..IntegrationParameters::default()
    }
}

/// Insert the floor collider.
fn insert_floor(colliders: &mut ColliderSet, world: &World) {
    // The floor: a thick slab whose top face is z = 0.
    let fl = &world.factory.floor;
    let (cx, cy) = ((fl.min[0] + fl.max[0]) / 2.0, (fl.min[1] + fl.max[1]) / 2.0);
    let (hx, hy) = (
        (fl.max[0] - fl.min[0]) / 2.0 + 1.0,
        (fl.max[1] - fl.min[1]) / 2.0 + 1.0,
    );
    colliders.insert(
        ColliderBuilder::cuboid(hx as f32, hy as f32, 0.5)
            .translation(Vector::new(cx as f32, cy as f32, -0.5))
            .friction(1.0)
            .user_data(Tag::Floor.encode()),
    );
}

/// Insert one fixed solid as the next thing.
fn add_fixed(
    things: &mut Vec<Thing>,
    colliders: &mut ColliderSet,
    s: &Solid,
    origin: Origin,
    label: String,
) {
    let idx = things.len();
    let h = colliders.insert(cuboid_of(s).user_data(Tag::Thing(idx).encode()));
    things.push(Thing {
        label,
        origin,
        solid: s.clone(),
        collider: h,
        body: None,
    });
}

/// Insert the fixed things: the factory's solids, then the unexpected ones.
fn insert_fixed_things(things: &mut Vec<Thing>, colliders: &mut ColliderSet, world: &World) {
    for (i, s) in world.factory.solids.iter().enumerate() {
        add_fixed(
            things,
            colliders,
            s,
            Origin::Factory,
            format!("{}#{i}", s.kind.name()),
        );
    }
    for (i, s) in world.unexpected.iter().enumerate() {
        add_fixed(
            things,
            colliders,
            s,
            Origin::Unexpected,
            format!("unexpected {}#{i}", s.kind.name()),
        );
    }
}

/// Insert the movers as kinematic bodies with their colliders; returns them by thing index.
fn insert_movers(
    things: &mut Vec<Thing>,
    bodies: &mut RigidBodySet,
    colliders: &mut ColliderSet,
    world: &World,
) -> Vec<(usize, crate::world::Mover)> {
    let mut movers = Vec::new();
    for (i, m) in world.movers.iter().enumerate() {
        let p = m.pose_at(0.0);
        let body = bodies.insert(RigidBodyBuilder::kinematic_position_based().pose(
            Pose::from_parts(
                Vector::new(p.x as f32, p.y as f32, m.solid.center[2] as f32),
                Rotation::from_rotation_z(p.yaw as f32),
            ),
        ));
        let idx = things.len();
        let h = colliders.insert_with_parent(
            ColliderBuilder::cuboid(
                m.solid.half[0] as f32,
                m.solid.half[1] as f32,
                m.solid.half[2] as f32,
            )
            .friction(0.6)
            .user_data(Tag::Thing(idx).encode()),
            body,
            bodies,
        );
        things.push(Thing {
            label: format!("mover {}#{i}", m.solid.kind.name()),
            origin: Origin::Mover,
            solid: m.solid.clone(),
            collider: h,
            body: Some(body),
        });
        movers.push((idx, m.clone()));
    }
    movers
}

/// Insert the chassis body at `base`, `rot` with its chassis and body box colliders; returns the
/// body and the chassis box's collider.
fn insert_chassis(
    bodies: &mut RigidBodySet,
    colliders: &mut ColliderSet,
    robot: &Robot,
    base: Vector,
    rot: Rotation,
) -> (RigidBodyHandle, ColliderHandle) {
    let chassis = bodies.insert(
        RigidBodyBuilder::dynamic()
            .pose(Pose::from_parts(base, rot))
            .can_sleep(false)
            .angular_damping(0.5)
            .linear_damping(0.05),
    );
    let c = &robot.chassis;
    let chassis_collider = colliders.insert_with_parent(
        ColliderBuilder::cuboid(c.half.x as f32, c.half.y as f32, c.half.z as f32)
            .translation(Vector::new(
                c.center.x as f32,
                c.center.y as f32,
                c.center.z as f32,
            ))
            .mass(c.mass as f32)
            .friction(0.3)
            .active_events(ROBOT_EVENTS)
            .user_data(Tag::Robot.encode()),
        chassis,
        bodies,
    );
    for b in &robot.body {
        colliders.insert_with_parent(
            ColliderBuilder::cuboid(b.half.x as f32, b.half.y as f32, b.half.z as f32)
                .translation(Vector::new(
                    b.center.x as f32,
                    b.center.y as f32,
                    b.center.z as f32,
                ))
                .mass(b.mass as f32)
                .friction(0.3)
                .active_events(ROBOT_EVENTS)
                .user_data(Tag::Robot.encode()),
            chassis,
            bodies,
        );
    }
    (chassis, chassis_collider)
}

/// Insert the casters, each a ball body on a sprung prismatic joint to the chassis.
fn insert_casters(
    bodies: &mut RigidBodySet,
    colliders: &mut ColliderSet,
    impulse_joints: &mut ImpulseJointSet,
    mount: &Mount,
    robot: &Robot,
) {
    let (chassis, base, rot) = (mount.chassis, mount.base, mount.rot);
    // Casters on stiff preloaded springs (vertical prismatic joints): a rigid four-point stance
    // is statically indeterminate and let the casters take the load off the drive wheels,
    // which then slipped in every turn. Sprung, they carry a set share and the chassis stays
    // within a milliradian of level.
    for k in &robot.casters {
        let anchor = Vector::new(k.center.x as f32, k.center.y as f32, k.center.z as f32);
        let body = bodies.insert(
            RigidBodyBuilder::dynamic()
                .pose(Pose::from_parts(base + rot * anchor, rot))
                .can_sleep(false),
        );
        colliders.insert_with_parent(
            ColliderBuilder::ball(k.radius as f32)
                .mass(3.0)
                .friction(0.0)
                // Min, not the default average with the floor's 1.0: a caster must not drag.
                .friction_combine_rule(CoefficientCombineRule::Min)
                .active_events(ROBOT_EVENTS)
                .user_data(Tag::Robot.encode()),
            body,
            bodies,
        );
        let spring = PrismaticJointBuilder::new(Vector::Z)
            .local_anchor1(anchor)
            .local_anchor2(Vector::ZERO)
            .limits([-0.02, 0.02])
            .motor_model(MotorModel::ForceBased)
            .motor_position(
                -CASTER_PRELOAD_TRAVEL as f32,
                CASTER_STIFFNESS as f32,
                CASTER_DAMPING as f32,
            )
            .contacts_enabled(false);
        impulse_joints.insert(chassis, body, spring, true);
    }
}

/// Insert the left and then the right drive wheel as they truly are.
fn insert_wheels(
    bodies: &mut RigidBodySet,
    colliders: &mut ColliderSet,
    impulse_joints: &mut ImpulseJointSet,
    mount: &Mount,
    robot: &Robot,
) -> (Drive, Drive) {
    // The wheels as they truly are: their rolling radii and the track differ from the
    // nominal values the stack uses (a few tenths of a percent, as on a real robot).
    let track_scale = robot.truth.track / robot.track();
    let truly = |w: &crate::robot::Wheel, radius: f64| {
        let mut w = w.clone();
        w.radius = radius;
        w.position.y *= track_scale;
        w
    };
    let left = insert_wheel(
        bodies,
        colliders,
        impulse_joints,
        mount,
        robot,
        &truly(&robot.left_wheel, robot.truth.left_wheel_radius),
    );
    let right = insert_wheel(
        bodies,
        colliders,
        impulse_joints,
        mount,
        robot,
        &truly(&robot.right_wheel, robot.truth.right_wheel_radius),
    );
    (left, right)
}

/// Insert one drive wheel `w`: a rounded cylinder body on a revolute joint with a velocity motor
/// limited to the wheel torque.
fn insert_wheel(
    bodies: &mut RigidBodySet,
    colliders: &mut ColliderSet,
    impulse_joints: &mut ImpulseJointSet,
    mount: &Mount,
    robot: &Robot,
    w: &crate::robot::Wheel,
) -> Drive {
    let (chassis, base, rot) = (mount.chassis, mount.base, mount.rot);
    let max_torque = robot.drive.max_wheel_torque as f32;
    let anchor = Vector::new(
        w.position.x as f32,
        w.position.y as f32,
        w.position.z as f32,
    );
    let body = bodies.insert(
        RigidBodyBuilder::dynamic()
            .pose(Pose::from_parts(base + rot * anchor, rot))
            .can_sleep(false),
    );
    colliders.insert_with_parent(
        // A rounded cylinder rolls smoothly; a sharp one's polyhedral contact is bumpy.
        ColliderBuilder::round_cylinder(
            (w.width / 2.0 - WHEEL_ROUNDING) as f32,
            (w.radius - WHEEL_ROUNDING) as f32,
            WHEEL_ROUNDING as f32,
        )
        .mass(w.mass as f32)
        .friction(robot.drive.wheel_friction as f32)
        .active_events(ROBOT_EVENTS)
        .user_data(Tag::Robot.encode()),
        body,
        bodies,
    );
    let joint = RevoluteJointBuilder::new(Vector::Y)
        .local_anchor1(anchor)
        .local_anchor2(Vector::ZERO)
        .motor_model(MotorModel::ForceBased)
        .motor_velocity(0.0, 200.0)
        .motor_max_force(max_torque)
        .contacts_enabled(false);
    let joint = impulse_joints.insert(chassis, body, joint, true);
    Drive {
        joint,
        prev_angle: 0.0,
        angle: 0.0,
    }
}

impl Sim {
    /// Build the physics of `world` with `robot` at the world's true start pose.
    pub fn new(world: &World, robot: &Robot) -> Sim {
        let mut bodies = RigidBodySet::new();
        let mut colliders = ColliderSet::new();
        let params = integration_parameters(world);
        insert_floor(&mut colliders, world);
        let mut things = Vec::new();
        insert_fixed_things(&mut things, &mut colliders, world);
        let movers = insert_movers(&mut things, &mut bodies, &mut colliders, world);

        // The robot, with its base_link frame on the floor at the start pose.
        let start = world.start;
        let rot = Rotation::from_rotation_z(start.yaw as f32);
        let base = Vector::new(start.x as f32, start.y as f32, 0.002);
        let (chassis, chassis_collider) =
            insert_chassis(&mut bodies, &mut colliders, robot, base, rot);
        let mount = Mount { chassis, base, rot };
        let mut impulse_joints = ImpulseJointSet::new();
        insert_casters(
            &mut bodies,
            &mut colliders,
            &mut impulse_joints,
            &mount,
            robot,
        );
        let (left, right) = insert_wheels(
            &mut bodies,
            &mut colliders,
            &mut impulse_joints,
            &mount,
            robot,
        );

        let (cs, collision_rx) = channel();
        let (fs, force_rx) = channel();
        let (ts, tear_rx) = channel();
        Sim {
            dt: 1.0 / world.step_hz,
            step_index: 0,
            gravity: Vector::new(0.0, 0.0, -9.81),
            params,
            pipeline: PhysicsPipeline::new(),
            islands: IslandManager::new(),
            broad_phase: BroadPhaseBvh::new(),
            narrow_phase: NarrowPhase::new(),
            bodies,
            colliders,
            impulse_joints,
            multibody_joints: MultibodyJointSet::new(),
            soft_bodies: SoftBodySet::new(),
            ccd: CCDSolver::new(),
            events: ChannelEventCollector::new(cs, fs, ts),
            collision_rx,
            _force_rx: force_rx,
            _tear_rx: tear_rx,
            chassis,
            chassis_collider,
            left,
            right,
            movers,
            things,
            collisions: Vec::new(),
            touching: Vec::new(),
            added: Vec::new(),
        }
    }

    /// Put a fixed box into the running world (the viewer's "drop a box"), unknown to the
    /// robot's map: from the next step it collides and blocks the scanner's rays, and the
    /// cameras render it from their next frame. Returns its thing index.
    pub fn add_box(&mut self, s: &Solid) -> usize {
        let idx = self.things.len();
        add_fixed(
            &mut self.things,
            &mut self.colliders,
            s,
            Origin::Unexpected,
            format!("dropped {}#{}", s.kind.name(), self.added.len()),
        );
        self.added.push(idx);
        idx
    }

    /// The things put into the running world, by thing index, in the order they came.
    pub fn added(&self) -> &[usize] {
        &self.added
    }

    /// Sim time in seconds.
    pub fn time(&self) -> f64 {
        self.step_index as f64 * self.dt
    }

    /// Physics steps taken so far.
    pub fn step_index(&self) -> u64 {
        self.step_index
    }

    /// Set the wheel motors' target angular velocities (rad/s, positive drives forward).
    pub fn set_wheel_speeds(&mut self, left: f64, right: f64) {
        for (d, w) in [(&self.left, left), (&self.right, right)] {
            if let Some(j) = self.impulse_joints.get_mut(d.joint, true) {
                j.data.set_motor_velocity(JointAxis::AngX, w as f32, 200.0);
            }
        }
    }

    /// Advance physics by one fixed step.
    pub fn step(&mut self) {
        let t_next = (self.step_index + 1) as f64 * self.dt;
        for (idx, m) in &self.movers {
            let p = m.pose_at(t_next);
            if let Some(b) = self.things[*idx].body.and_then(|h| self.bodies.get_mut(h)) {
                b.set_next_kinematic_position(Pose::from_parts(
                    Vector::new(p.x as f32, p.y as f32, m.solid.center[2] as f32),
                    Rotation::from_rotation_z(p.yaw as f32),
                ));
            }
        }
        self.pipeline.step(
            self.gravity,
            &self.params,
            &mut self.islands,
            &mut self.broad_phase,
            &mut self.narrow_phase,
            &mut self.bodies,
            &mut self.colliders,
            &mut self.impulse_joints,
            &mut self.multibody_joints,
            &mut self.soft_bodies,
            &mut self.ccd,
            &(),
            &self.events,
        );
        self.step_index += 1;
        for d in [&mut self.left, &mut self.right] {
            let a = self
                .impulse_joints
                .get(d.joint)
                .and_then(|j| {
                    j.data.as_revolute().map(|r| {
                        r.angle(
                            self.bodies[j.body1()].rotation(),
                            self.bodies[j.body2()].rotation(),
                        )
                    })
                })
                .unwrap_or(0.0);
            d.angle += wrap_angle((a - d.prev_angle) as f64);
            d.prev_angle = a;
        }
        while let Ok(ev) = self.collision_rx.try_recv() {
            self.handle_collision(ev);
        }
    }

    fn handle_collision(&mut self, ev: CollisionEvent) {
        let (h1, h2) = (ev.collider1(), ev.collider2());
        let tag = |h: ColliderHandle| self.colliders.get(h).map(|c| Tag::decode(c.user_data));
        let (robot_c, thing) = match (tag(h1), tag(h2)) {
            (Some(Tag::Robot), Some(Tag::Thing(i))) => (h1, i),
            (Some(Tag::Thing(i)), Some(Tag::Robot)) => (h2, i),
            _ => return,
        };
        if ev.started() {
            // Count a contact episode once per thing, however many robot colliders touch it.
            if !self.touching.iter().any(|(_, i)| *i == thing) {
                let t = &self.things[thing];
                self.collisions.push(Collision {
                    time: self.time(),
                    with: t.label.clone(),
                    origin: t.origin,
                });
            }
            self.touching.push((robot_c, thing));
        } else {
            self.touching
                .retain(|(c, i)| !(*c == robot_c && *i == thing));
        }
    }

    /// Unwrapped wheel angles relative to the chassis (left, right), radians. For sensors.
    pub fn wheel_angles(&self) -> (f64, f64) {
        (self.left.angle, self.right.angle)
    }

    /// The robot's pose (base_link) in the world, from the physics state.
    pub fn world_from_robot(&self) -> Isometry3<f64> {
        pose_to_na(self.bodies[self.chassis].position())
    }

    /// Cast a ray (queries see the world as of the last step) from `from` to `to` (world, metres) and return the distance to the first hit on
    /// anything but the robot and the floor, if closer than the end point.
    pub fn ray_hit(&self, from: Vector3<f64>, to: Vector3<f64>) -> Option<f64> {
        self.cast(None, from, to)
    }

    /// Where the movers' colliders are now: the scene as a capture saw it, for judging later
    /// what the stack made of that capture ([`Sim::ray_hit_in`], [`Sim::surface_distance_in`]).
    pub fn scene(&self) -> Scene {
        Scene {
            movers: self
                .movers
                .iter()
                .map(|(idx, _)| (*idx, *self.colliders[self.things[*idx].collider].position()))
                .collect(),
        }
    }

    /// [`Sim::ray_hit`] in the world as it was at `scene`: fixed things as they stand, movers
    /// where they were then.
    pub fn ray_hit_in(&self, scene: &Scene, from: Vector3<f64>, to: Vector3<f64>) -> Option<f64> {
        self.cast(Some(scene), from, to)
    }

    /// The ray cast of [`Sim::ray_hit`], with the movers where `scene` has them (each cast on
    /// its own) or, without one, where they are (in the query pipeline with the rest).
    fn cast(&self, scene: Option<&Scene>, from: Vector3<f64>, to: Vector3<f64>) -> Option<f64> {
        let d = to - from;
        let len = d.norm();
        if len < 1e-9 {
            return None;
        }
        let dir = d / len;
        let pred = |_h: ColliderHandle, c: &Collider| match Tag::decode(c.user_data) {
            Tag::Robot | Tag::Floor => false,
            Tag::Thing(i) => scene.is_none_or(|s| !s.movers.iter().any(|m| m.0 == i)),
        };
        let filter = QueryFilter::default().predicate(&pred);
        let qp = self.broad_phase.as_query_pipeline(
            self.narrow_phase.query_dispatcher(),
            &self.bodies,
            &self.colliders,
            filter,
        );
        let ray = Ray::new(
            Vector::new(from.x as f32, from.y as f32, from.z as f32),
            Vector::new(dir.x as f32, dir.y as f32, dir.z as f32),
        );
        let fixed = qp.cast_ray(&ray, len as f32, true).map(|(_, toi)| toi);
        scene
            .into_iter()
            .flat_map(|s| &s.movers)
            .filter_map(|(i, pose)| {
                self.colliders[self.things[*i].collider]
                    .shape()
                    .cast_ray(pose, &ray, len as f32, true)
            })
            .chain(fixed)
            .min_by(f32::total_cmp)
            .map(|toi| toi as f64)
    }

    /// Smallest distance between the chassis box and any thing in the world (the floor excluded).
    pub fn clearance(&self) -> (f64, Option<usize>) {
        let a = &self.colliders[self.chassis_collider];
        let pa = vec_to_na(a.position().translation);
        let ra = a.shape().compute_local_bounding_sphere().radius as f64;
        let mut best = (f64::INFINITY, None);
        for (i, t) in self.things.iter().enumerate() {
            let b = &self.colliders[t.collider];
            let pb = vec_to_na(b.position().translation);
            let rb = b.shape().compute_local_bounding_sphere().radius as f64;
            if (pa - pb).norm() - ra - rb > best.0 {
                continue;
            }
            if let Ok(d) =
                rapier3d::parry::query::distance(a.position(), a.shape(), b.position(), b.shape())
            {
                let d = d.distance as f64;
                if d < best.0 {
                    best = (d, Some(i));
                }
            }
        }
        best
    }

    /// Distance from a world point to the nearest true surface of any thing (the floor
    /// excluded), metres, with the movers where `scene` has them; 0 inside one. Evaluation
    /// only: how far perception placed a point from what was really there.
    pub fn surface_distance_in(&self, scene: &Scene, p: [f64; 3]) -> f64 {
        let pt = Vector::new(p[0] as f32, p[1] as f32, p[2] as f32);
        let mut best = f64::INFINITY;
        for (i, t) in self.things.iter().enumerate() {
            let c = &self.colliders[t.collider];
            let at = scene
                .movers
                .iter()
                .find(|m| m.0 == i)
                .map_or(c.position(), |m| &m.1);
            let centre = vec_to_na(at.translation);
            let r = c.shape().compute_local_bounding_sphere().radius as f64;
            let far =
                ((centre.x - p[0]).powi(2) + (centre.y - p[1]).powi(2) + (centre.z - p[2]).powi(2))
                    .sqrt()
                    - r;
            if far > best {
                continue;
            }
            let d = c.shape().distance_to_point(at, pt, true) as f64;
            best = best.min(d);
        }
        best
    }

    /// Poses of the movers now, by thing index.
    pub fn mover_poses(&self) -> Vec<(usize, Pose2)> {
        self.movers
            .iter()
            .filter_map(|(idx, _)| {
                let b = self.bodies.get(self.things[*idx].body?)?;
                Some((*idx, Pose2::from_isometry3(&pose_to_na(b.position()))))
            })
            .collect()
    }

    /// Ground truth of the robot now.
    pub fn truth(&self) -> Truth {
        let b = &self.bodies[self.chassis];
        let iso = pose_to_na(b.position());
        Truth {
            time: self.time(),
            world_from_robot: iso,
            pose: Pose2::from_isometry3(&iso),
            linvel: vec_to_na(b.linvel()),
            angvel: vec_to_na(b.angvel()),
        }
    }

    /// Every contact episode of the robot so far, oldest first.
    pub fn collisions(&self) -> &[Collision] {
        &self.collisions
    }
}
