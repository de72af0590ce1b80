//! Every world in `worlds/` is a regression scenario: run it and hold it to its expectations.

mod common;

use agv::run::{RunOptions, run};
use agv::world::World;

#[test]
fn every_world_meets_its_expectations() {
    let robot = common::robot();
    let files = common::world_files();
    assert!(
        files.len() >= 4,
        "expected at least four worlds, found {}",
        files.len()
    );
    let results: Vec<(String, Result<String, String>)> = std::thread::scope(|s| {
        let handles: Vec<_> = files
            .iter()
            .map(|f| {
                let robot = &robot;
                s.spawn(move || {
                    let name = f.display().to_string();
                    let world = match World::load(f) {
                        Ok(w) => w,
                        Err(e) => return (name, Err(e.to_string())),
                    };
                    let r = run(&world, robot, &RunOptions::default());
                    (
                        name,
                        match r {
                            Ok(r) if r.verdict.pass => Ok(format!(
                                "{} in {:.1} s, clearance {:.2} m, pos max {:.1} mm",
                                r.metrics.status.name(),
                                r.metrics.end_time.unwrap_or(f64::NAN),
                                r.metrics.min_clearance,
                                r.metrics.position_max * 1e3
                            )),
                            Ok(r) => Err(r.verdict.to_string()),
                            Err(e) => Err(e.to_string()),
                        },
                    )
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().expect("scenario thread"))
            .collect()
    });
    let mut failed = Vec::new();
    for (name, r) in &results {
        match r {
            Ok(s) => println!("PASS {name}: {s}"),
            Err(e) => {
                println!("FAIL {name}: {e}");
                failed.push(name.clone());
            }
        }
    }
    assert!(failed.is_empty(), "scenarios failed: {failed:?}");
}

/// The corner detector comes from the run's options, else the world's `[perception]`, else the
/// robot file; the closed loop runs each (the worlds hold boxes_in_aisle to SUSAN and
/// parked_trolley to Wang–Brady, the rest use the robot's Harris).
#[test]
fn the_detector_is_chosen_by_run_then_world_then_robot() {
    let robot = common::robot();
    assert_eq!(robot.perception.detector, "harris");
    let world = common::world("boxes_in_aisle");
    assert_eq!(world.detector.as_deref(), Some("susan"));
    let short = |detector: Option<&str>| RunOptions {
        max_time: Some(0.6),
        detector: detector.map(str::to_string),
        ..RunOptions::default()
    };
    let r = run(&world, &robot, &short(None)).expect("run");
    assert_eq!(r.vision.detector, "susan");
    assert!(
        r.vision.frames > 0 && r.vision.mean_corners > 20.0,
        "{:?}",
        r.vision
    );
    let r = run(&world, &robot, &short(Some("wang-brady"))).expect("run");
    assert_eq!(r.vision.detector, "wang-brady");
    assert!(r.vision.mean_corners > 20.0, "{:?}", r.vision);
    let r = run(&common::world("pallet_in_aisle"), &robot, &short(None)).expect("run");
    assert_eq!(r.vision.detector, "harris");
}

/// The obstacle sources come from the run's options, else the world's `[perception]`, else
/// the robot file (both). `droid_pallet` asks for DROID alone: stereo matching does not run
/// (no match in any frame), DROID's points are the only evidence, and the cells it marks are on
/// the pallet, which the robot then goes round (the scenario itself is in
/// `every_world_meets_its_expectations`; `agv run worlds/droid_pallet.toml --blind` collides).
#[test]
fn droid_alone_finds_the_pallet_and_sources_are_chosen_by_run_then_world_then_robot() {
    let robot = common::robot();
    assert_eq!(robot.perception.sources.name(), "both");
    let world = common::world("droid_pallet");
    assert_eq!(world.obstacle_sources.map(|s| s.name()), Some("droid"));
    let r = run(&world, &robot, &RunOptions::default()).expect("run");
    assert!(r.verdict.pass, "{}", r.verdict);
    let v = &r.vision;
    assert_eq!(v.sources, "droid");
    assert_eq!(v.mean_matches, 0.0, "stereo matching ran");
    assert!(
        v.droid_frames > 50 && v.droid_obstacle_points > 1.0,
        "{v:?}"
    );
    let pallet = &world.unexpected[0];
    let pose = agv::math::Pose2::new(pallet.center[0], pallet.center[1], pallet.yaw);
    let near = |c: &[f64; 2]| {
        let l = pose.inverse_transform_point(*c);
        (l[0].abs() - pallet.half[0]).max(l[1].abs() - pallet.half[1]) < 0.3
    };
    let on = v.final_cells.iter().filter(|c| near(c)).count();
    println!(
        "DROID alone: {} occupied cells at the end, {on} on the pallet; {:.0} points, {:.1} obstacle points a frame",
        v.final_cells.len(),
        v.droid_points,
        v.droid_obstacle_points
    );
    assert!(on >= 3, "the pallet is not in the obstacle layer");
    assert!(on * 10 >= v.final_cells.len() * 7, "cells off the pallet");
    let short = |s: &str| RunOptions {
        max_time: Some(0.6),
        obstacle_sources: Some(s.into()),
        ..RunOptions::default()
    };
    let r = run(&world, &robot, &short("stereo")).expect("run");
    assert_eq!(r.vision.sources, "stereo");
    let r = run(
        &common::world("pallet_in_aisle"),
        &robot,
        &RunOptions {
            max_time: Some(0.6),
            ..RunOptions::default()
        },
    )
    .expect("run");
    assert_eq!(r.vision.sources, "both");
    assert!(run(&world, &robot, &short("sonar")).is_err());
}
