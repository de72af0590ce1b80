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
