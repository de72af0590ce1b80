//! Scene-level benchmarks of the closed loop, as rapier publishes its own: sim seconds per wall
//! second for each shipped world, and the cost of one planning call (the costmap's build, and
//! one plan of the default world's mission for each footprint model).
//!
//!     cargo bench --bench closed_loop

// `criterion_group!` defines a `pub fn benches` that cannot carry a doc comment (the macro takes
// no attributes for it, and one on the invocation is unused).
#![allow(missing_docs)]

use std::path::PathBuf;

use criterion::{Criterion, criterion_group, criterion_main};

use agv::nav::Navigator;
use agv::nav::costmap::Costmap;
use agv::nav::planner::{FootprintModel, Planner};
use agv::robot::Robot;
use agv::run::{RunOptions, run};
use agv::world::World;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn bench_worlds(c: &mut Criterion) {
    let robot = Robot::load(&Robot::default_path()).expect("robot");
    let mut g = c.benchmark_group("closed_loop");
    g.sample_size(10);
    for name in ["aisle_loop", "open_hall", "loading_bay"] {
        let world = World::load(&root().join(format!("worlds/{name}.toml"))).expect("world");
        // 20 sim seconds of the mission, so every world measures the same amount of driving.
        let opts = RunOptions {
            max_time: Some(20.0),
            ..RunOptions::default()
        };
        g.bench_function(format!("{name}_20s_sim"), |b| {
            b.iter(|| run(&world, &robot, &opts).expect("run"))
        });
    }
    g.finish();
}

fn bench_plan(c: &mut Criterion) {
    let robot = Robot::load(&Robot::default_path()).expect("robot");
    let world = World::load(&root().join("worlds/aisle_loop.toml")).expect("world");
    c.bench_function("costmap_build_aisle_loop", |b| {
        b.iter(|| Navigator::new(&world.factory, &robot, &world.mission))
    });
    // One plan from the start through every waypoint of the mission on the factory map alone
    // (what the first plan of a run does), for each model of the robot.
    let inflation = agv::nav::inflation(&robot);
    let map = Costmap::from_factory(&world.factory, agv::nav::RESOLUTION, inflation);
    for model in [FootprintModel::Circle, FootprintModel::Rectangle] {
        let mut planner = Planner::new(&robot, &inflation, model);
        let legs = |planner: &mut Planner| {
            let mut from = world.start;
            let mut expanded = 0;
            for wp in &world.mission.waypoints {
                let leg = planner.plan(&map, from, *wp, 0.3).expect("a path");
                expanded += planner.expanded;
                from = leg.end;
            }
            expanded
        };
        println!(
            "plan_aisle_loop_{}: {} expanded over {} legs",
            model.name(),
            legs(&mut planner),
            world.mission.waypoints.len()
        );
        c.bench_function(&format!("plan_aisle_loop_{}", model.name()), |b| {
            b.iter(|| legs(&mut planner))
        });
    }
}

criterion_group!(benches, bench_worlds, bench_plan);
criterion_main!(benches);
