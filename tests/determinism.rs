//! Same world, same seed, same build: the same run, bit for bit (the trajectory, the optic flow
//! of every frame, and DROID's every point, run in the loop beside stereo as an obstacle
//! source). A different seed must differ
//! (otherwise the noise is not reaching the run and the first check proves nothing).

mod common;

use agv::run::{RunOptions, run};

/// The trajectory's bits, and the digests of every optic-flow vector and every DROID point
/// state and covariance of the run.
fn trajectory_bits(seed: u64) -> (Vec<[u64; 7]>, u64, u64) {
    let world = common::world("aisle_loop");
    let robot = common::robot();
    let opts = RunOptions {
        seed,
        max_time: Some(25.0),
        obstacle_sources: Some("both".parse().expect("sources")),
        ..RunOptions::default()
    };
    let r = run(&world, &robot, &opts).expect("run");
    assert!(
        r.trajectory.len() > 400,
        "the run must be long enough to drive ({} ticks)",
        r.trajectory.len()
    );
    assert!(
        r.vision.flow_frames > 100 && r.vision.mean_flow_edgels > 1000.0,
        "the flow ran ({} frames)",
        r.vision.flow_frames
    );
    assert!(
        r.vision.droid_frames > 100 && r.vision.droid_points > 50.0,
        "DROID ran ({} frames, {:.0} points)",
        r.vision.droid_frames,
        r.vision.droid_points
    );
    let bits = r
        .trajectory
        .iter()
        .map(|row| {
            [
                row.t.to_bits(),
                row.truth.x.to_bits(),
                row.truth.y.to_bits(),
                row.truth.yaw.to_bits(),
                row.estimate.x.to_bits(),
                row.estimate.y.to_bits(),
                row.estimate.yaw.to_bits(),
            ]
        })
        .collect();
    (bits, r.vision.flow_digest, r.vision.droid_digest)
}

#[test]
fn same_seed_same_trajectory_bit_for_bit() {
    let (a, fa, da) = trajectory_bits(7);
    let (b, fb, db) = trajectory_bits(7);
    assert_eq!(a.len(), b.len());
    let first_diff = a.iter().zip(&b).position(|(x, y)| x != y);
    assert_eq!(first_diff, None, "runs diverge at tick {first_diff:?}");
    assert_eq!(
        fa, fb,
        "the optic flow differs between two runs of one seed"
    );
    assert_eq!(da, db, "DROID differs between two runs of one seed");
    let (c, fc, dc) = trajectory_bits(8);
    assert_ne!(fa, fc, "a different seed gave the identical flow");
    assert_ne!(da, dc, "a different seed gave the identical DROID points");
    assert_ne!(
        a, c,
        "a different seed gave the identical run: the seed does not reach the noise"
    );
}
