//! The claim of the seed's §7, as a test: navigating from observables holds where the
//! calibration of depth is wrong. On the detour world, the observables pipeline (no calibrated
//! focal length, principal point or baseline in any depth) keeps 0 collisions and its success
//! rate with a 0.5° right-camera yaw and with a baseline 3 cm long, on the seeds below, and
//! places what it sends to the map within 0.1 m of the true surface along its ray (the median).
//! A focal error is not among them: it turns every bearing, which this pipeline takes from the
//! nominal focal length as stereo does (at +5 % seed 1 passed the pallet with 0.035 m of
//! clearance, below the world's 0.2 m; docs/CALIBRATION.md). The depth pipelines' figures under
//! the same errors are the study's, as they come out.

mod common;

use agv::perception::ObstacleSources;
use agv::run::{RunOptions, run};

const SEEDS: [u64; 3] = [0, 1, 2];

/// A calibration error, by what it does to the robot as it truly is.
type Condition = (&'static str, fn(&mut agv::robot::Robot));

#[test]
fn observables_hold_under_the_calibration_errors_they_are_claimed_robust_to() {
    let world = common::world("pallet_in_aisle");
    let base = common::robot();
    let conditions: [Condition; 3] = [
        ("none", |_| {}),
        ("right-camera yaw 0.5 deg", |r| {
            r.truth.camera_model.right_rotation_error[2] = 0.5f64.to_radians();
        }),
        ("baseline +3 cm", |r| {
            r.truth.camera_model.baseline_error = 0.03
        }),
    ];
    let mut passes = Vec::new();
    for (what, apply) in conditions {
        {
            let sources = "observables";
            let mut robot = base.clone();
            apply(&mut robot);
            let mut n = 0;
            for seed in SEEDS {
                let opts = RunOptions {
                    seed,
                    obstacle_sources: ObstacleSources::by_name(sources),
                    ..Default::default()
                };
                let r = run(&world, &robot, &opts).expect("the run completes");
                let p = &r.placement;
                println!(
                    "{what:<26} {sources:<12} seed {seed}: {} ({} collision(s), least clearance {:.3} m, placement p50 {:.3} m p90 {:.3} m of {} points)",
                    if r.verdict.pass { "PASS" } else { "FAIL" },
                    r.metrics.collisions.len(),
                    r.metrics.min_clearance,
                    p.p50.unwrap_or(f64::NAN),
                    p.p90.unwrap_or(f64::NAN),
                    p.points
                );
                {
                    assert!(
                        r.metrics.collisions.is_empty(),
                        "{what}, seed {seed}: the observables pipeline collided: {:?}",
                        r.verdict.failures
                    );
                    // It placed what it sent where something is.
                    assert!(
                        p.p50.is_some_and(|x| x < 0.1),
                        "{what}, seed {seed}: median placement error {:?} m",
                        p.p50
                    );
                    n += usize::from(r.verdict.pass);
                }
            }
            passes.push((what, n));
        }
    }
    let baseline = passes[0].1;
    for (what, n) in &passes[1..] {
        assert!(
            *n >= baseline,
            "{what}: the observables pipeline passed {n} of {} seeds, without the error {baseline}",
            SEEDS.len()
        );
    }
}

/// The rectification's self-calibration in the loop (issue 18 part 3): with the right camera
/// pitched and rolled enough that the calibrated epipolar band matches nothing true (1° of
/// pitch is about 10 px of vertical disparity; 0.25° already blinds stereo, docs/CALIBRATION.md),
/// or yawed by 1° (every disparity 10 px off), stereo alone drives the detour with 0 collisions
/// once `[rectification] self_calibrate` is on, estimates each angle within 0.05° by the end of
/// the drive, and places what it maps within 0.05 m of the true surface (the median). The same
/// pitch without it collides: the test could not pass on a pipeline that ignores the estimate.
#[test]
fn self_calibration_restores_stereo_under_right_camera_rotation() {
    let world = common::world("pallet_in_aisle");
    let base = common::robot();
    let cases: [(&str, [f64; 3], u64, bool); 3] = [
        ("pitch 1 deg, roll 0.5 deg", [0.5, 1.0, 0.0], 3, true),
        ("yaw 1 deg", [0.0, 0.0, 1.0], 4, true),
        ("pitch 1 deg, roll 0.5 deg", [0.5, 1.0, 0.0], 3, false),
    ];
    for (what, rpy, seed, on) in cases {
        let mut robot = base.clone();
        robot.truth.camera_model.right_rotation_error = rpy.map(f64::to_radians);
        robot.model.perception.self_calibration = on.then(Default::default);
        let opts = RunOptions {
            seed,
            obstacle_sources: ObstacleSources::by_name("stereo"),
            ..Default::default()
        };
        let r = run(&world, &robot, &opts).expect("the run completes");
        let cal = &r.calibration;
        let residual = cal.last.map(|e| cal.residual_deg(&e));
        println!(
            "{what:<26} self-calibration {on}, seed {seed}: {} ({} collision(s), least clearance {:.3} m, placement p50 {:?} m), residual roll/pitch/yaw {residual:?} deg",
            if r.verdict.pass { "PASS" } else { "FAIL" },
            r.metrics.collisions.len(),
            r.metrics.min_clearance,
            r.placement.p50,
        );
        if on {
            assert!(
                r.metrics.collisions.is_empty() && r.verdict.pass,
                "{what}, seed {seed}: {:?}",
                r.verdict.failures
            );
            let res = residual.expect("the self-calibration reports");
            assert!(res.iter().all(|e| e.abs() < 0.05), "{what}: {res:?}");
            assert!(r.placement.p50.is_some_and(|p| p < 0.05), "{what}");
        } else {
            assert!(residual.is_none());
            assert!(
                !r.metrics.collisions.is_empty(),
                "{what} without the self-calibration did not collide: the test does not test it"
            );
        }
    }
}
