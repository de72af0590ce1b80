//! Localiser accuracy over the 40 m aisle loop against ground truth. The seed's figure for the
//! fielded system is better than 1 cm and a few degrees; the target here is 5 mm and 0.2 deg RMS.

mod common;

use agv::run::{RunOptions, run};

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
