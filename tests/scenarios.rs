//! Every world in `worlds/` is a regression scenario: run it and hold it to its expectations.

mod common;

use agv::nav::NavStatus;
use agv::observation::Observation;
use agv::perception::corners::DetectorKind;
use agv::run::{
    Autonomy, Outcome, RunOptions, SeedRange, TrueReach, run, run_with_autonomy, scenarios,
};
use agv::stack::{Command, Stack, TickReport};

/// The seeds every shipped world is run on in the suite (the README documents `0..4`).
const SUITE_SEEDS: &str = "0..2";

#[test]
fn every_world_meets_its_expectations_on_three_seeds() {
    let robot = common::robot();
    let files = common::world_files();
    assert!(
        files.len() >= 4,
        "expected at least four worlds, found {}",
        files.len()
    );
    let seeds: SeedRange = SUITE_SEEDS.parse().expect("seed range");
    let jobs = std::thread::available_parallelism().map_or(2, |n| n.get());
    let table = scenarios(&files, &robot, seeds, jobs, &|line| println!("{line}"));
    println!("{}", table.render());
    assert_eq!(table.results.len(), files.len() * 3);
    assert_eq!(table.failed(), 0, "{}", table.render());
    // The collision monitor, scored on truth as Nav2 scores its own, on the same runs.
    let mut entries = 0;
    for r in &table.results {
        let Some(m) = &r.monitor else {
            continue;
        };
        println!(
            "monitor {} seed {}: {} entries, worst time to stop {:?} s, held {:.0} % of {} ticks, false stops {:.2} % of {} ticks",
            r.world,
            r.seed,
            m.times_to_stop.len(),
            m.worst_time_to_stop(),
            100.0 * m.held_share(),
            m.in_zone_ticks,
            100.0 * m.false_stop_share(),
            m.localised_ticks
        );
        entries += m.times_to_stop.len();
        assert!(
            m.false_stop_share() <= 0.05,
            "{} seed {}: the monitor stopped for nothing on {:.1} % of the run",
            r.world,
            r.seed,
            100.0 * m.false_stop_share()
        );
        if let Some(t) = m.worst_time_to_stop() {
            assert!(
                t <= 0.6,
                "{} seed {}: {t:.2} s to stop after something entered the stop zone",
                r.world,
                r.seed
            );
        } else {
            panic!(
                "{} seed {}: something entered the stop zone and the robot never stopped for it",
                r.world, r.seed
            );
        }
        assert!(
            m.held_share() >= 0.9,
            "{} seed {}: the stop held on only {:.0} % of the ticks something was in the zone",
            r.world,
            r.seed,
            100.0 * m.held_share()
        );
    }
    println!("{entries} entries of the stop zone while driving, over every world and seed");
    // What moves, scored on the movers' truth on the same runs: the motion segmentation may
    // see a moving object where nothing moves on at most 0.08 frames in one (it saw 0.2-0.5 a
    // frame before its corners were tracked again from their predicted places; now at most
    // 0.02 on the runs measured).
    for r in &table.results {
        let Some(d) = &r.detection else {
            continue;
        };
        println!(
            "movers {} seed {}: {} in-view mover-frames, {:.0} % with an object on the mover ({} of the {} moving, {} of the {} of those along the line of sight), {:.3} objects on nothing a frame over {} frames, velocity error median {:?} m/s",
            r.world,
            r.seed,
            d.in_view,
            100.0 * d.recall(),
            d.moving[1],
            d.moving[0],
            d.along_sight[1],
            d.along_sight[0],
            d.false_per_frame(),
            d.frames,
            d.median_speed_error()
        );
        assert!(
            d.false_per_frame() <= 0.08,
            "{} seed {}: {:.3} moving objects on nothing a frame",
            r.world,
            r.seed,
            d.false_per_frame()
        );
    }
}

/// A navigator that lies: the real stack underneath drives (or not), but the status it reports
/// is made up. The verdict must see through it, since it is judged on truth.
struct Liar {
    stack: Stack,
    lie: Lie,
}

#[derive(Clone, Copy)]
enum Lie {
    /// "Reached" from the first tick, standing still at the start.
    ReachedAtStart,
    /// Drives as the stack does, then at `t` stops and reports the goal unreachable.
    UnreachableAt(f64),
}

impl Autonomy for Liar {
    fn tick(&mut self, obs: &Observation) -> TickReport {
        let mut r = self.stack.tick(obs);
        match self.lie {
            Lie::ReachedAtStart => {
                r.status = NavStatus::Reached;
                r.command = Command {
                    left: 0.0,
                    right: 0.0,
                };
            }
            Lie::UnreachableAt(t) if obs.time >= t => {
                r.status = NavStatus::Unreachable("a lie: no path".into());
                r.command = Command {
                    left: 0.0,
                    right: 0.0,
                };
            }
            Lie::UnreachableAt(_) => {}
        }
        r
    }
}

fn lying_run(world: &str, lie: Lie) -> agv::run::RunReport {
    let opts = RunOptions {
        blind: true,
        ..RunOptions::default()
    };
    run_with_autonomy(
        &common::world(world),
        &common::robot(),
        &opts,
        None,
        &|stack| Box::new(Liar { stack, lie }),
    )
    .expect("run")
}

#[test]
fn a_navigator_that_claims_the_goal_at_the_start_fails() {
    let r = lying_run("open_hall", Lie::ReachedAtStart);
    println!("{}", r.verdict);
    assert!(!r.verdict.pass);
    assert!(
        matches!(r.metrics.outcome, Outcome::AtRest { .. }),
        "{:?}",
        r.metrics.outcome
    );
    assert_eq!(r.metrics.status, NavStatus::Reached);
    assert!(r.verdict.to_string().contains("expected to reach the goal"));
    // It sat still: the run ended once it had been at rest long enough, not at the deadline.
    assert!(r.metrics.sim_time < 8.0, "{}", r.metrics.sim_time);
}

#[test]
fn a_navigator_that_gives_up_on_a_reachable_goal_fails() {
    // On the blocked aisle, giving up before the crates are seen: from where it stops, the
    // goal is still cut off, so the claim holds and is not a lie...
    let honest = lying_run("blocked_aisle", Lie::UnreachableAt(8.0));
    assert_eq!(
        honest.metrics.true_reach,
        TrueReach::Unreachable,
        "{}",
        honest.verdict
    );
    // ... but the same claim in the open hall is.
    let r = lying_run("open_hall", Lie::UnreachableAt(8.0));
    println!("{}", r.verdict);
    assert!(!r.verdict.pass);
    assert!(
        matches!(r.metrics.true_reach, TrueReach::Path(l) if l > 1.0),
        "{:?}",
        r.metrics.true_reach
    );
    assert!(
        r.verdict
            .to_string()
            .contains("gave up on a reachable goal")
    );
}

/// The honest stack on the same worlds, for contrast: blind in the open hall it reaches the
/// goal, and the truth search measures its path's efficiency.
#[test]
fn the_truth_judged_verdict_passes_an_honest_blind_run() {
    let opts = RunOptions {
        blind: true,
        ..RunOptions::default()
    };
    let r = run(&common::world("open_hall"), &common::robot(), &opts).expect("run");
    assert!(r.verdict.pass, "{}", r.verdict);
    let Outcome::Reached { at } = r.metrics.outcome else {
        panic!("{:?}", r.metrics.outcome)
    };
    assert!(at < 60.0);
    let e = r.metrics.path_efficiency().expect("efficiency");
    println!(
        "open_hall blind: reached at {at:.1} s, {:.1} m against the shortest {:.1} m: efficiency {e:.3}",
        r.metrics.path_length,
        r.metrics.shortest_path.unwrap_or(f64::NAN)
    );
    assert!((1.0..1.3).contains(&e), "efficiency {e}");
}

/// `--perception off`, the simulator's benchmark: every pair is rendered and degraded but none
/// reaches the stack, which drives the benchmark hall on the factory map alone (its 60 seeded
/// crates are in the map) and reaches the goal with no vision frame.
#[test]
fn perception_off_renders_every_pair_and_hands_none_to_the_stack() {
    let opts = RunOptions {
        perception_off: true,
        ..RunOptions::default()
    };
    let r = run(&common::world("bench_hall"), &common::robot(), &opts).expect("run");
    assert!(r.verdict.pass, "{}", r.verdict);
    assert_eq!(r.vision.frames, 0);
    let expected = (r.metrics.sim_time * 10.0) as u64;
    assert!(
        r.captures + 1 >= expected && r.captures <= expected + 1,
        "{} pairs rendered in {:.1} s at 10 Hz",
        r.captures,
        r.metrics.sim_time
    );
}

/// The corner detector comes from the run's options, else the world's `[perception]`, else the
/// robot file; the closed loop runs each (the worlds hold boxes_in_aisle to SUSAN and
/// parked_trolley to Wang–Brady, the rest use the robot's Harris).
#[test]
fn the_detector_is_chosen_by_run_then_world_then_robot() {
    let robot = common::robot();
    assert_eq!(robot.perception.detector, DetectorKind::Harris);
    let world = common::world("boxes_in_aisle");
    assert_eq!(world.detector, Some(DetectorKind::Susan));
    let short = |detector: Option<&str>| RunOptions {
        max_time: Some(0.6),
        detector: detector.map(|d| d.parse().expect("a detector")),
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
    // The layer when it held the most (evidence decays by age, so the pallet, passed more than
    // 10 s before the goal, has faded by the end of the run).
    let on = v.peak_cells.iter().filter(|c| near(c)).count();
    println!(
        "DROID alone: {} occupied cells at the most, {on} on the pallet; {:.0} points, {:.1} obstacle points a frame",
        v.peak_cells.len(),
        v.droid_points,
        v.droid_obstacle_points
    );
    assert!(on >= 3, "the pallet is not in the obstacle layer");
    assert!(on * 10 >= v.peak_cells.len() * 7, "cells off the pallet");
    let short = |s: &str| RunOptions {
        max_time: Some(0.6),
        obstacle_sources: Some(s.parse().expect("sources")),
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
    assert!("sonar".parse::<agv::perception::ObstacleSources>().is_err());
}

#[test]
fn yielding_lets_the_crossing_trolley_by_and_loses_less_time_than_reacting_to_it() {
    // crossing_trolley: the trolley crosses the route just as the robot arrives. Reacting to it
    // only where it is seen, the robot meets it, brakes and waits; yielding to where it will
    // be, the robot slows early and passes behind it.
    let world = common::world("crossing_trolley");
    let mut robot = common::robot();
    let opts = RunOptions {
        seed: 0,
        ..RunOptions::default()
    };
    let arrival = |r: &agv::run::RunReport| {
        assert!(r.verdict.pass, "{}: {:?}", r.world, r.verdict.failures);
        let Outcome::Reached { at } = r.metrics.outcome else {
            panic!("not reached: {:?}", r.metrics.outcome);
        };
        (at, r.metrics.min_clearance)
    };
    // The time yielded, as a sweep's result line records it.
    let yielded = |r: &agv::run::RunReport| {
        let spec = agv::sweep::RunSpec {
            id: "crossing_trolley.s0".into(),
            world: r.world.clone(),
            world_file: "worlds/crossing_trolley.toml".into(),
            seed: 0,
            overrides: Vec::new(),
            varied: Vec::new(),
        };
        let line = agv::sweep::RunResult::from_report(&spec, r);
        line.figures
            .and_then(|f| f.yielded_s)
            .expect("the time yielded")
    };
    assert!(robot.model.yielding.enabled, "yielding is on by default");
    let rep = run(&world, &robot, &opts).expect("run");
    let (yield_at, yield_clear) = arrival(&rep);
    let yield_s = yielded(&rep);
    robot.model.yielding.enabled = false;
    let rep = run(&world, &robot, &opts).expect("run");
    let (react_at, react_clear) = arrival(&rep);
    assert_eq!(yielded(&rep), 0.0, "yielding off, nothing is yielded to");
    assert!(
        yield_s > 0.5,
        "yielded {yield_s:.1} s to the crossing trolley"
    );
    println!(
        "crossing_trolley seed 0: reacting reached at {react_at:.1} s (clearance {react_clear:.2} m), yielding at {yield_at:.1} s ({yield_clear:.2} m, {yield_s:.1} s yielded)"
    );
    assert!(
        yield_at + 3.0 <= react_at,
        "yielding reached at {yield_at:.1} s, reacting at {react_at:.1} s"
    );
    assert!(
        yield_clear >= 0.5,
        "yielding came within {yield_clear:.2} m"
    );
}

#[test]
fn the_robot_pulls_aside_for_a_trolley_that_comes_head_on_and_does_not_give_way() {
    // head_on_trolley: the trolley comes down the AGV's lane and keeps to it. Stopping for it
    // (yielding without pulling aside) leaves the robot standing in its way, and it is hit;
    // pulling aside, the robot lets it by with room to spare and drives on.
    let world = common::world("head_on_trolley");
    let mut robot = common::robot();
    assert!(
        robot.model.yielding.pull_aside,
        "pulling aside is on by default"
    );
    let opts = RunOptions {
        seed: 1,
        ..RunOptions::default()
    };
    let rep = run(&world, &robot, &opts).expect("run");
    assert!(rep.verdict.pass, "{:?}", rep.verdict.failures);
    assert_eq!(rep.nav.pull_asides, 1, "{:?}", rep.nav.events);
    let clear = rep.metrics.min_clearance;
    assert!(clear >= 0.3, "pulled aside, it came within {clear:.2} m");
    robot.model.yielding.pull_aside = false;
    let stood = run(&world, &robot, &opts).expect("run");
    assert_eq!(stood.nav.pull_asides, 0);
    println!(
        "head_on_trolley seed 1: pulling aside, clearance {clear:.2} m; standing: {} collision(s), clearance {:.2} m",
        stood.metrics.collisions.len(),
        stood.metrics.min_clearance
    );
    assert!(
        !stood.metrics.collisions.is_empty(),
        "standing in its way, the trolley should hit the robot: {:?}",
        stood.verdict.failures
    );
}

#[test]
fn the_stack_says_reached_only_at_rest_within_the_tolerance() {
    // goal_occupied, seed 4 (yielding on, the default): the jack leaves the goal and the robot, held back by
    // it until then, comes in along a curve at about 0.6 m/s. Declared reached as soon as it was
    // within the 0.25 m, it then stopped 0.28 m from the goal and the verdict failed; now the
    // stack stops, sees that it rests outside the tolerance, and drives on to it.
    let world = common::world("goal_occupied");
    let robot = common::robot();
    assert!(robot.model.yielding.enabled);
    let opts = RunOptions {
        seed: 4,
        ..RunOptions::default()
    };
    let r = run(&world, &robot, &opts).expect("run");
    assert!(r.verdict.pass, "{:?}", r.verdict.failures);
    let Outcome::Reached { at } = r.metrics.outcome else {
        panic!("not reached: {:?}", r.metrics.outcome);
    };
    let declared = r.metrics.declared_at.expect("the stack declared");
    println!(
        "goal_occupied seed 4 with yielding: truly reached at {at:.2} s, declared at {declared:.2} s, {:.3} m from the goal",
        r.metrics.final_goal_distance
    );
    assert!(r.metrics.final_goal_distance <= world.mission.goal_tolerance);
    // Declared at rest: not before the truth saw the robot stop within the tolerance (the
    // truth's time is the start of that rest, to its 0.05 s step).
    assert!(
        declared + 0.051 >= at,
        "declared at {declared:.2} s, at rest from {at:.2} s"
    );
}
