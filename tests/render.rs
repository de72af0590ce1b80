//! The renderer against geometry: projection, depth against ray casts, flow by warping, stereo
//! truth, determinism. Runs on lavapipe where there is no GPU (scripts/setup.sh installs it).

mod common;

use std::path::Path;

use agv::math::Pose2;
use agv::render::mesh::ID_TARGET_BIT;
use agv::render::truth::{self, unproject};
use agv::render::{Renderer, View};
use agv::robot::Intrinsics;
use agv::sensors::camera::CameraModel;
use agv::sim::Sim;
use agv::world::World;
use nalgebra::{Isometry3, Point3};

fn rig() -> (
    agv::robot::Robot,
    Intrinsics,
    Isometry3<f64>,
    Isometry3<f64>,
) {
    let robot = common::robot();
    let (k, l, r) = CameraModel::ideal().true_rig(&robot.cameras);
    (robot, k, l, r)
}

fn cams(pose: Pose2, l: &Isometry3<f64>, r: &Isometry3<f64>) -> [Isometry3<f64>; 2] {
    let w = pose.to_isometry3(0.0);
    [(w * l).inverse(), (w * r).inverse()]
}

fn bilinear(v: &View, x: f64, y: f64) -> Option<f64> {
    let (w, h) = (v.width as usize, v.height as usize);
    if x < 0.0 || y < 0.0 || x >= (w - 1) as f64 || y >= (h - 1) as f64 {
        return None;
    }
    let (x0, y0) = (x.floor() as usize, y.floor() as usize);
    let (fx, fy) = (x - x0 as f64, y - y0 as f64);
    let g = |u: usize, v2: usize| v.gray[v2 * w + u] as f64;
    Some(
        (1.0 - fy) * ((1.0 - fx) * g(x0, y0) + fx * g(x0 + 1, y0))
            + fy * ((1.0 - fx) * g(x0, y0 + 1) + fx * g(x0 + 1, y0 + 1)),
    )
}

const WALL_WORLD: &str = r#"name = "wall"
[floor]
min = [0.0, 0.0]
max = [12.0, 8.0]
[[factory.walls]]
from = [10.0, 0.0]
to = [10.0, 8.0]
[[factory.targets]]
id = 7
position = [8.0, 4.3]
height = 1.2
[start]
pose = [2.0, 4.0, 0.0]
[mission]
waypoints = [[8.0, 4.0]]
[expect]
outcome = "reached"
within_s = 30.0
"#;

#[test]
fn a_known_point_lands_where_the_intrinsics_say() {
    let world = World::from_str(WALL_WORLD, Path::new("wall.toml")).expect("world");
    let (_, k, l, r) = rig();
    let mut rd = Renderer::new(&world, &k, 2)
        .expect("renderer (install mesa-vulkan-drivers: scripts/setup.sh)");
    // The target is a 0.1 m square column; its front face (x = 7.95) faces the camera. The
    // projections of the face's four edge midpoints must fall exactly where the rasterised face
    // starts and ends: a known 3-D point lands where the intrinsics predict, to the pixel-centre
    // sampling rule (well within 0.5 px).
    for yaw in [0.0, 0.015, -0.02] {
        let pose = Pose2::new(3.0, 4.0, yaw);
        let c = cams(pose, &l, &r);
        let v = rd.render(&c, &[]).expect("render").remove(0);
        let (mut rmin, mut rmax, mut cmin, mut cmax) = (usize::MAX, 0, usize::MAX, 0);
        for y in 0..v.height as usize {
            for x in 0..v.width as usize {
                let (_, d, id) = v.at(x, y);
                let pw = c[0].inverse() * Point3::from(unproject(&k, x as f64, y as f64, d as f64));
                if id == (ID_TARGET_BIT | 7) && (pw.x - 7.95).abs() < 0.01 {
                    (rmin, rmax, cmin, cmax) = (rmin.min(y), rmax.max(y), cmin.min(x), cmax.max(x));
                }
            }
        }
        let px = |x: f64, y: f64, z: f64| {
            truth::project(&k, &(c[0] * Point3::new(x, y, z)).coords).expect("in front")
        };
        let (top, bottom) = (px(7.95, 4.3, 1.35)[1], px(7.95, 4.3, 1.05)[1]);
        let (left, right) = (px(7.95, 4.35, 1.2)[0], px(7.95, 4.25, 1.2)[0]);
        println!(
            "yaw {yaw}: rows {rmin}..{rmax} for edges {top:.2}..{bottom:.2}, cols {cmin}..{cmax} for {left:.2}..{right:.2}"
        );
        // A pixel is covered when its centre is inside the face: each edge lies between the
        // centre of the last covered pixel and that of the first uncovered one.
        for (edge, first) in [(top, rmin), (left, cmin)] {
            let d = first as f64 - edge;
            assert!(
                (0.0..1.0).contains(&d),
                "edge at {edge:.3}, first covered pixel {first}"
            );
        }
        for (edge, last) in [(bottom, rmax), (right, cmax)] {
            let d = edge - last as f64;
            assert!(
                (0.0..1.0).contains(&d),
                "edge at {edge:.3}, last covered pixel {last}"
            );
        }
    }
}

#[test]
fn rendered_depth_equals_ray_cast_distance() {
    let world = World::from_str(WALL_WORLD, Path::new("wall.toml")).expect("world");
    let (robot, k, l, r) = rig();
    let mut rd = Renderer::new(&world, &k, 2).expect("renderer");
    // The left camera about 5 m from the wall (inner face at x = 9.9).
    let pose = Pose2::new(4.5, 4.0, 0.1);
    let [cl, _] = cams(pose, &l, &r);
    let v = rd
        .render(&cams(pose, &l, &r), &[])
        .expect("render")
        .remove(0);
    let mut sim = Sim::new(&world, &robot);
    sim.step(); // the query structures are built by a step
    let world_from_cam = cl.inverse();
    let origin = world_from_cam.translation.vector;
    let (mut worst, mut n) = (0.0f64, 0);
    for y in (0..v.height as usize).step_by(17) {
        for x in (0..v.width as usize).step_by(23) {
            let (_, d, id) = v.at(x, y);
            if id == 0 || id == agv::render::mesh::ID_FLOOR || id & ID_TARGET_BIT != 0 {
                continue;
            }
            let dir_cam = unproject(&k, x as f64, y as f64, 1.0);
            let dir = world_from_cam.rotation * dir_cam.normalize();
            let Some(hit) = sim.ray_hit(origin, origin + dir * 30.0) else {
                continue;
            };
            let z = hit * dir_cam.normalize().z;
            worst = worst.max((z - d as f64).abs());
            n += 1;
        }
    }
    assert!(n > 100, "too few wall pixels: {n}");
    println!(
        "{n} wall pixels, worst |depth - ray cast| {:.3} mm",
        worst * 1e3
    );
    assert!(worst < 1e-3, "depth off by {:.3} mm", worst * 1e3);
}

#[test]
fn warping_by_the_true_flow_reproduces_the_next_frame() {
    let world = common::world("aisle_loop");
    let (_, k, l, r) = rig();
    let mut rd = Renderer::new(&world, &k, 2).expect("renderer");
    let p0 = Pose2::new(8.0, 3.75, 0.05);
    let p1 = Pose2::new(8.1, 3.76, 0.07); // 10 cm forward, turning: what 0.1 s of driving does
    let c0 = cams(p0, &l, &r);
    let c1 = cams(p1, &l, &r);
    let v0 = rd.render(&c0, &[]).expect("render").remove(0);
    let v1 = rd.render(&c1, &[]).expect("render").remove(0);
    let flow = truth::flow(&k, &v0, &c0[0], &c1[0], &[], &[]);
    let (mut warped, mut unwarped, mut n) = (0.0, 0.0, 0.0);
    let w = v0.width as usize;
    for y in 10..v0.height as usize - 10 {
        for x in 10..w - 10 {
            let f = flow[y * w + x];
            if !f[0].is_finite() {
                continue;
            }
            let (tx, ty) = (x as f64 + f[0] as f64, y as f64 + f[1] as f64);
            let Some(g1) = bilinear(&v1, tx, ty) else {
                continue;
            };
            // Skip points occluded in the next frame: their depth there is not theirs.
            let (_, d0, _) = v0.at(x, y);
            let pw = c0[0].inverse() * Point3::from(unproject(&k, x as f64, y as f64, d0 as f64));
            let z1 = (c1[0] * pw).z;
            let (_, d1, _) = v1.at(tx.round() as usize, ty.round() as usize);
            if (d1 as f64 - z1).abs() > 0.02 * z1 {
                continue;
            }
            let g0 = v0.gray[y * w + x] as f64;
            warped += (g1 - g0).abs();
            unwarped += (v1.gray[y * w + x] as f64 - g0).abs();
            n += 1.0;
        }
    }
    let (warped, unwarped) = (warped / n, unwarped / n);
    println!(
        "mean |I1(x + flow) - I0(x)| = {warped:.2}, without flow {unwarped:.2} gray levels over {n} px"
    );
    assert!(n > 100_000.0);
    assert!(warped < 3.0, "warped residual {warped:.2}");
    assert!(
        warped < 0.3 * unwarped,
        "flow explains too little: {warped:.2} vs {unwarped:.2}"
    );
}

#[test]
fn true_corners_obey_the_stereo_geometry_and_renders_repeat() {
    let world = common::world("loading_bay");
    let (robot, k, l, r) = rig();
    let mut rd = Renderer::new(&world, &k, 2).expect("renderer");
    let pose = Pose2::new(2.5, 6.0, 0.0);
    let c = cams(pose, &l, &r);
    let views = rd.render(&c, &[]).expect("render");
    let again = rd.render(&c, &[]).expect("render");
    assert_eq!(views, again, "the same frame rendered twice differs");
    // Begun, then finished later (the render the loop overlaps with the physics): the same
    // views; a second begin before the finish is refused, and leaves the first to finish.
    rd.begin(&c, &[], true).expect("begin");
    assert!(rd.begin(&c, &[], true).is_err(), "two renders in flight");
    assert_eq!(
        rd.finish().expect("finish"),
        views,
        "begun and finished apart"
    );
    assert!(rd.finish().expect("nothing in flight").is_empty());
    let solids: Vec<_> = world
        .factory
        .solids
        .iter()
        .chain(&world.unexpected)
        .cloned()
        .enumerate()
        .collect();
    let corners = truth::corners(&k, &solids, (&views[0], &c[0]), (&views[1], &c[1]));
    assert!(
        corners.len() >= 10,
        "only {} corners visible",
        corners.len()
    );
    let fb = k.fx * robot.cameras.baseline;
    for t in &corners {
        let predicted = t.left[0] - fb / t.depth;
        assert!(
            (t.right[0] - predicted).abs() < 0.1,
            "{t:?}: right u {} vs {}",
            t.right[0],
            predicted
        );
        assert!(
            (t.right[1] - t.left[1]).abs() < 0.1,
            "{t:?}: not on the same row"
        );
    }
    println!(
        "{} true corners, all on their epipolar rows at the predicted disparity",
        corners.len()
    );
}

#[test]
fn agv_render_writes_the_same_bytes_twice_and_a_complete_frames_json() {
    let dir = common::scratch("render-cli");
    let run = |out: &Path| {
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_agv"))
            .args([
                "render",
                "worlds/loading_bay.toml",
                "--frames",
                "4",
                "--seed",
                "3",
                "--out",
            ])
            .arg(out)
            .current_dir(common::root())
            .output()
            .expect("agv runs");
        let text = String::from_utf8_lossy(&o.stdout).to_string();
        assert!(
            o.status.success(),
            "{text}{}",
            String::from_utf8_lossy(&o.stderr)
        );
        assert!(
            text.contains("ms per stereo step") && text.contains("ratio"),
            "{text}"
        );
    };
    let (a, b) = (dir.join("a"), dir.join("b"));
    run(&a);
    run(&b);
    let mut names: Vec<_> = std::fs::read_dir(&a)
        .expect("out")
        .filter_map(|e| e.ok())
        .map(|e| e.file_name())
        .collect();
    names.sort();
    for kind in ["left", "right", "depth", "ids"] {
        assert_eq!(
            names
                .iter()
                .filter(|n| n.to_string_lossy().starts_with(kind))
                .count(),
            4,
            "{kind} files: {names:?}"
        );
    }
    assert_eq!(
        names
            .iter()
            .filter(|n| n.to_string_lossy().ends_with(".flo"))
            .count(),
        3
    );
    for n in &names {
        let (x, y) = (
            std::fs::read(a.join(n)).expect("a"),
            std::fs::read(b.join(n)).expect("b"),
        );
        assert!(
            x == y,
            "{n:?} differs between two renders with the same seed"
        );
    }
    let doc: serde_json::Value =
        serde_json::from_slice(&std::fs::read(a.join("frames.json")).expect("json"))
            .expect("valid json");
    for key in ["fx", "fy", "cx", "cy", "baseline", "width", "height"] {
        assert!(doc["camera"][key].is_number(), "camera.{key} missing");
    }
    let frames = doc["frames"].as_array().expect("frames");
    assert_eq!(frames.len(), 4);
    let c = &frames[0]["corners"][0];
    assert!(
        c["left"].is_array() && c["right"].is_array() && c["depth"].is_number(),
        "{c}"
    );
    // The true time to contact of each instance in view: none on the first frame (no previous
    // one), then each instance with its percentiles, seconds = frames x the frame interval.
    assert_eq!(frames[0]["surfaces"].as_array().map(Vec::len), Some(0));
    let dt = frames[3]["t"].as_f64().expect("t") - frames[2]["t"].as_f64().expect("t");
    let surfaces = frames[3]["surfaces"].as_array().expect("surfaces");
    assert!(surfaces.len() >= 3, "{surfaces:?}");
    for sf in surfaces {
        assert!(sf["id"].is_u64() && sf["pixels"].as_u64().is_some_and(|p| p >= 50));
        for q in 0..3 {
            if let Some(f) = sf["tau_frames"][q].as_f64() {
                let s = sf["tau_s"][q].as_f64().expect("seconds where frames");
                assert!(f > 0.0 && (s - f * dt).abs() <= 1e-9 * f.max(1.0), "{sf}");
            }
        }
    }
    // The flow file is a Middlebury .flo of the image size.
    let flo = std::fs::read(a.join("flow_0000.flo")).expect("flo");
    assert_eq!(&flo[..4], b"PIEH");
    assert_eq!(flo.len(), 12 + 640 * 480 * 8);
}
