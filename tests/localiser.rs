//! Localiser accuracy over the 40 m aisle loop against ground truth. The seed's figure for the
//! fielded system is better than 1 cm and a few degrees; the target here is 5 mm and 0.2 deg RMS.

mod common;

use agv::localise::Ekf;
use agv::math::{Pose2, wrap_angle};
use agv::observation::BearingReading;
use agv::run::{RunOptions, run};
use agv::world::Target;

#[test]
fn bearing_ekf_meets_the_accuracy_target_over_the_loop() {
    let world = common::world("aisle_loop");
    let robot = common::robot();
    for seed in [1, 2] {
        let r = run(
            &world,
            &robot,
            &RunOptions {
                seed,
                // The localiser does not use the cameras; blind runs are 50 times faster.
                blind: true,
                ..RunOptions::default()
            },
        )
        .expect("run");
        let m = &r.metrics;
        println!(
            "seed {seed}: position RMS {:.2} mm max {:.2} mm, heading RMS {:.4} deg max {:.4} deg over {:.1} m",
            m.position_rms * 1e3,
            m.position_max * 1e3,
            m.heading_rms.to_degrees(),
            m.heading_max.to_degrees(),
            m.path_length
        );
        assert!(
            m.path_length > 38.0,
            "the loop was not driven: {:.1} m",
            m.path_length
        );
        assert!(
            m.position_rms < 0.005,
            "position RMS {:.2} mm",
            m.position_rms * 1e3
        );
        assert!(
            m.heading_rms.to_degrees() < 0.2,
            "heading RMS {:.3} deg",
            m.heading_rms.to_degrees()
        );
        assert!(
            m.bearings_accepted > 1000,
            "too few bearings used: {}",
            m.bearings_accepted
        );
    }
}

fn targets() -> Vec<Target> {
    [[0.0, 0.0], [10.0, 0.0], [10.0, 8.0], [0.0, 8.0], [5.0, 8.0]]
        .iter()
        .enumerate()
        .map(|(i, p)| Target {
            id: i as u32 + 1,
            position: *p,
            height: 1.5,
        })
        .collect()
}

/// Every target's bearing from the scanner of a robot truly at `truth` (noise-free: the gate
/// is what counts), stamped `step`.
fn readings(scanner: [f64; 2], truth: &Pose2, step: u64) -> Vec<BearingReading> {
    let s = truth.transform_point(scanner);
    targets()
        .iter()
        .map(|t| BearingReading {
            step,
            id: t.id,
            bearing: wrap_angle((t.position[1] - s[1]).atan2(t.position[0] - s[0]) - truth.yaw),
        })
        .collect()
}

#[test]
fn a_kidnapped_filter_finds_itself_lost_and_re_localises_from_the_ids() {
    let robot = common::robot();
    let scanner = [robot.localiser.position.x, robot.localiser.position.y];
    let start = Pose2::new(3.0, 4.0, 0.3);
    let mut ekf = Ekf::new(&robot, &targets(), start, [0.05, 0.02], 200.0);
    // At rest: one reading of each target every 25 steps (8 revolutions per second).
    let mut step = 0;
    let mut feed = |ekf: &mut Ekf, truth: &Pose2, revs: u64| {
        for _ in 0..revs {
            step += 25;
            ekf.process(&[], &readings(scanner, truth, step));
        }
    };
    feed(&mut ekf, &start, 4);
    assert!(ekf.initialised);
    assert!(ekf.pose().distance_to([start.x, start.y]) < 1e-3);
    // Carried 3.4 m off and turned 40 degrees with the wheels still (the encoders saw
    // nothing): every bearing now fails the gate, and the old estimate is too far off for
    // Gauss-Newton alone to find the way back.
    let kidnapped = Pose2::new(6.0, 1.5, 0.3 + 40f64.to_radians());
    feed(&mut ekf, &kidnapped, 7);
    assert_eq!(ekf.relocalisations, 1, "never found itself lost");
    let events = ekf.take_events();
    assert!(
        events.iter().any(|e| e.contains("localiser lost")),
        "{events:?}"
    );
    // It fixes the new pose from the ids within a few more revolutions.
    feed(&mut ekf, &kidnapped, 6);
    assert!(ekf.initialised, "no resection");
    let p = ekf.pose();
    println!("re-localised at {p:?}, truly at {kidnapped:?}");
    assert!(
        p.distance_to([kidnapped.x, kidnapped.y]) < 0.01
            && wrap_angle(p.yaw - kidnapped.yaw).abs() < 0.2f64.to_radians(),
        "re-localised at {p:?}, truly at {kidnapped:?}"
    );
    let events = ekf.take_events();
    assert!(
        events.iter().any(|e| e.contains("re-localised")),
        "{events:?}"
    );
    // And stays right: no second loss.
    feed(&mut ekf, &kidnapped, 10);
    assert_eq!(ekf.relocalisations, 1);
}
