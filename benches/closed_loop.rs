//! Scene-level benchmarks of the closed loop, as rapier publishes its own: sim seconds per wall
//! second for each shipped world, and the cost of one planning call.
//!
//!     cargo bench --bench closed_loop

// `criterion_group!` defines a `pub fn benches` that cannot carry a doc comment (the macro takes
// no attributes for it, and one on the invocation is unused).
#![allow(missing_docs)]

use std::path::PathBuf;

use criterion::{Criterion, criterion_group, criterion_main};

use agv::nav::Navigator;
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
}

criterion_group!(benches, bench_worlds, bench_plan);
criterion_main!(benches);
