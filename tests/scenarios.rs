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
