//! Same world, same seed, same build: the same run, bit for bit. A different seed must differ
//! (otherwise the noise is not reaching the run and the first check proves nothing).

mod common;

use agv::run::{RunOptions, run};

fn trajectory_bits(seed: u64) -> Vec<[u64; 7]> {
    let world = common::world("aisle_loop");
    let robot = common::robot();
    let opts = RunOptions {
        seed,
        max_time: Some(25.0),
        ..RunOptions::default()
    };
    let r = run(&world, &robot, &opts).expect("run");
    assert!(
        r.trajectory.len() > 400,
        "the run must be long enough to drive ({} ticks)",
        r.trajectory.len()
    );
    r.trajectory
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
        .collect()
}

#[test]
fn same_seed_same_trajectory_bit_for_bit() {
    let a = trajectory_bits(7);
    let b = trajectory_bits(7);
    assert_eq!(a.len(), b.len());
    let first_diff = a.iter().zip(&b).position(|(x, y)| x != y);
    assert_eq!(first_diff, None, "runs diverge at tick {first_diff:?}");
    let c = trajectory_bits(8);
    assert_ne!(
        a, c,
        "a different seed gave the identical run: the seed does not reach the noise"
    );
}
