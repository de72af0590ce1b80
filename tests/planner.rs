//! The planner's two models of the robot on small maps: where the rectangle differs from the
//! circle (a turn on the spot beside a box, a corner too tight to turn in); and the navigator
//! through a corner the robot passes wide of.

use agv::math::Pose2;
use agv::nav::costmap::Costmap;
use agv::nav::follow::{Follower, FollowerParams};
use agv::nav::planner::{FootprintModel, PlanError, Planner, length};
use agv::nav::{NavStatus, Navigator, WAYPOINT_RADIUS};
use agv::robot::{Robot, RobotModel};
use agv::world::{FactoryModel, Floor, Mission, Solid, SolidKind};

fn robot() -> Robot {
    Robot::load(&RobotModel::default_path()).expect("the shipped robot")
}

fn solid(center: [f64; 2], half: [f64; 2]) -> Solid {
    Solid {
        kind: SolidKind::Wall,
        center: [center[0], center[1], 1.0],
        half: [half[0], half[1], 1.0],
        yaw: 0.0,
        material: "rack_steel".into(),
    }
}

/// The navigator's costmap and planner on a 10 x 6 m floor holding these boxes.
fn setup(solids: Vec<Solid>) -> (Costmap, Planner, Robot) {
    let r = robot();
    let model = FactoryModel {
        floor: Floor {
            min: [0.0, 0.0],
            max: [10.0, 6.0],
            material: "floor_concrete".into(),
        },
        solids,
        targets: Vec::new(),
    };
    let inflation = agv::nav::inflation(&r);
    let map = Costmap::from_factory(&model, 0.05, inflation);
    let planner = Planner::new(&r, &inflation, FootprintModel::Rectangle);
    (map, planner, r)
}

/// The least distance from the chassis at `pose` to the box (exact, outline every 1 cm).
fn exact_clearance(r: &RobotModel, pose: Pose2, b: &Solid) -> f64 {
    let (xmin, xmax, hy) = r.footprint();
    let corners = [[xmin, -hy], [xmax, -hy], [xmax, hy], [xmin, hy]];
    let mut least = f64::INFINITY;
    for k in 0..4 {
        let (a, c) = (corners[k], corners[(k + 1) % 4]);
        for i in 0..100 {
            let f = i as f64 / 100.0;
            let q = pose.transform_point([a[0] + f * (c[0] - a[0]), a[1] + f * (c[1] - a[1])]);
            let dx = ((q[0] - b.center[0]).abs() - b.half[0]).max(0.0);
            let dy = ((q[1] - b.center[1]).abs() - b.half[1]).max(0.0);
            least = least.min(dx.hypot(dy));
        }
    }
    least
}

#[test]
fn a_turn_on_the_spot_beside_a_box_is_made_only_where_the_rectangle_clears_it() {
    // The robot (1.0 x 0.7 m about its axle's midpoint) faces +x with a box ahead and to
    // its left, 0.15 m beside its left side; the goal is 2 m to its left. Turning left on
    // the spot would swing the front-right corner into the box.
    let b = solid([3.55, 3.75], [0.25, 0.25]);
    let (map, mut planner, r) = setup(vec![b.clone()]);
    let start = Pose2::new(3.0, 3.0, 0.0);
    assert!(exact_clearance(&r, start, &b) > 0.14);
    let left = (1..=18)
        .map(|i| {
            let yaw = (5.0 * i as f64).to_radians();
            exact_clearance(&r, Pose2::new(3.0, 3.0, yaw), &b)
        })
        .fold(f64::INFINITY, f64::min);
    assert!(left < 0.02, "the naive left turn clears the box by {left}");
    let plan = planner.plan(&map, start, [3.0, 5.0], 0.1).expect("a path");
    // Drive it with the follower (with its footprint check) on a unicycle, and hold the
    // chassis off the box all the way.
    let mut f = Follower::new(FollowerParams::new(&r.control));
    let (foot, margin) = planner.footprint();
    f.footprint = Some((foot.clone(), margin));
    f.reset_path(plan.spins.clone());
    let mut pose = start;
    let dt = 0.05;
    let mut least = f64::INFINITY;
    let mut reached = false;
    for _ in 0..1200 {
        let (v, w) = f.command(&pose, &plan.points, &map, dt);
        pose = Pose2::new(
            pose.x + v * dt * pose.yaw.cos(),
            pose.y + v * dt * pose.yaw.sin(),
            pose.yaw + w * dt,
        );
        least = least.min(exact_clearance(&r, pose, &b));
        if pose.distance_to([3.0, 5.0]) < 0.1 {
            reached = true;
            break;
        }
    }
    assert!(reached, "never reached the goal: ended at {pose:?}");
    assert!(least > 0.08, "the chassis came {least:.3} m from the box");
}

#[test]
fn a_corner_too_tight_for_the_rectangle_to_turn_in_has_no_path() {
    // An L-shaped corridor: along +x at y in [2, 2 + w], then up +y at x in [7, 7 + w]. The
    // inflated circle passes both widths; the rectangle, 1 m long, can turn only where a
    // circle of its circumscribed radius plus the margin is clear.
    let corridor = |w: f64| {
        vec![
            // Below the horizontal leg, and right of the vertical one.
            solid([4.0, 1.0], [4.0, 1.0]),
            solid([7.0 + w + 1.0, 3.0], [1.0, 3.0]),
            // Above the horizontal leg, left of the vertical one.
            solid([3.5, 2.0 + w + 1.5], [3.5, 1.5]),
        ]
    };
    let (map, mut planner, r) = setup(corridor(1.0));
    let start = Pose2::new(1.0, 2.5, 0.0);
    let goal = [7.5, 4.5];
    // The circle of the old planner fits everywhere along the lane's centre.
    assert!(r.inscribed_radius() + 0.1 < 0.5);
    assert_eq!(
        planner.plan(&map, start, goal, 0.1),
        Err(PlanError::NoPath),
        "a 1.0 m corner"
    );
    let (map, mut planner, _) = setup(corridor(1.8));
    let start = Pose2::new(1.0, 2.9, 0.0);
    let plan = planner
        .plan(&map, start, [7.9, 4.8], 0.1)
        .expect("a 1.8 m corner");
    let margin = planner.footprint().1;
    assert!(
        plan.clearance.iter().skip(1).all(|&c| c > margin),
        "{:?}",
        plan.clearance
    );
    assert!(length(&plan.points) < 12.0);
}

/// One navigator tick at `pose`, then the pose moved by the wheel command (exactly, over `dt`).
fn step(nav: &mut Navigator, r: &RobotModel, pose: Pose2, t: f64, dt: f64) -> Pose2 {
    let (wl, wr) = nav.tick(&pose, true, t, dt);
    let v = 0.5 * r.wheel_radius() * (wl + wr);
    let w = r.wheel_radius() * (wr - wl) / r.track();
    let mid = pose.yaw + 0.5 * w * dt;
    Pose2::new(
        pose.x + v * dt * mid.cos(),
        pose.y + v * dt * mid.sin(),
        agv::math::wrap_angle(pose.yaw + w * dt),
    )
}

#[test]
fn a_waypoint_the_robot_passes_wide_of_is_passed_and_not_driven_back_to() {
    // A right-angle corner at (7, 1) on an empty 10 x 8 m floor. The robot drives from (1, 1)
    // to 0.6 m short of it, then stands inside the corner by the next leg, 0.6 m from the
    // waypoint (as a follower cutting the corner at speed leaves it, 0.74 m in loading_bay, or a
    // swerve round something), and drives on.
    let r = robot();
    let model = FactoryModel {
        floor: Floor {
            min: [0.0, 0.0],
            max: [10.0, 8.0],
            material: "floor_concrete".into(),
        },
        solids: Vec::new(),
        targets: Vec::new(),
    };
    let corner = [7.0, 1.0];
    let mission = Mission {
        waypoints: vec![corner, [7.0, 5.0], [3.0, 6.5]],
        goal_tolerance: 0.3,
    };
    let mut nav = Navigator::new(&model, &r, &mission);
    let (dt, mut t) = (0.02, 0.0);
    let mut pose = Pose2::new(1.0, 1.0, 0.0);
    while pose.x <= 6.4 {
        assert!(t < 30.0, "never came near the corner: at {pose:?}");
        pose = step(&mut nav, &r, pose, t, dt);
        t += dt;
    }
    pose = Pose2::new(6.75, 1.55, 1.0);
    assert!(pose.distance_to(corner) > WAYPOINT_RADIUS + 0.1);
    for _ in 0..5 {
        pose = step(&mut nav, &r, pose, t, dt);
        t += dt;
    }
    // A plan made now (new evidence may ask for one at any time) leads on, not back to the
    // corner.
    nav.path.clear();
    pose = step(&mut nav, &r, pose, t, dt);
    t += dt;
    assert!(!nav.path.is_empty());
    let back = nav
        .path
        .iter()
        .take(20)
        .map(|q| pose.inverse_transform_point(*q)[0])
        .fold(f64::INFINITY, f64::min);
    assert!(
        back > -0.3,
        "the new plan goes {back:.2} m back, to the corner"
    );
    // And the drive reaches the goal without coming back to the corner.
    let mut least = f64::INFINITY;
    while nav.status != NavStatus::Reached {
        assert!(t < 60.0, "not reached: {:?} at {pose:?}", nav.status);
        least = least.min(pose.distance_to(corner));
        pose = step(&mut nav, &r, pose, t, dt);
        t += dt;
    }
    assert!(least > WAYPOINT_RADIUS, "drove back to the corner");
}
