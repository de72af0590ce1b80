//! The renderer: one stereo step (two 640 x 480 renders with readback) of the default world,
//! with and without the truth targets, against a bare clear + readback of the same size.
//!
//!     WGPU_BACKEND=vulkan cargo bench --bench render

// `criterion_group!` defines a `pub fn benches` that cannot carry a doc comment (the macro takes
// no attributes for it, and one on the invocation is unused).
#![allow(missing_docs)]

use std::path::PathBuf;

use criterion::{Criterion, criterion_group, criterion_main};

use agv::math::Pose2;
use agv::render::Renderer;
use agv::robot::Robot;
use agv::sensors::camera::CameraModel;
use agv::world::World;

fn bench(c: &mut Criterion) {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let robot = Robot::load(&Robot::default_path()).expect("robot");
    let world = World::load(&root.join("worlds/aisle_loop.toml")).expect("world");
    let (k, l, r) = CameraModel::ideal().true_rig(&robot.cameras);
    let pose = Pose2::new(8.0, 3.75, 0.05).to_isometry3(0.0);
    let cams = [(pose * l).inverse(), (pose * r).inverse()];
    let mut scene = Renderer::new(&world, &k, 2).expect("renderer");
    let mut bare = Renderer::bare(&k, 2).expect("renderer");
    let mut g = c.benchmark_group("render");
    g.sample_size(30);
    g.bench_function("stereo_step_gray", |b| {
        b.iter(|| scene.render_with(&cams, &[], false).expect("render"))
    });
    g.bench_function("stereo_step_with_truth", |b| {
        b.iter(|| scene.render_with(&cams, &[], true).expect("render"))
    });
    g.bench_function("bare_clear_readback_with_truth", |b| {
        b.iter(|| bare.render_with(&cams, &[], true).expect("render"))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
