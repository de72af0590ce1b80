//! A run's yielding tick by tick: the true pose, the true clearance, the movers' true places,
//! the navigator's status, its moving objects and the conflict it yields to. For looking into
//! a mover world's failure.
//!
//! `MOVERS=1 cargo run --example yield_probe -- worlds/goal_occupied.toml 1 [FROM_S TO_S]`

use agv::robot::Robot;
use agv::run::RunOptions;
use agv::run::live::Live;
use agv::world::World;
use std::path::Path;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let world_path = args
        .get(1)
        .cloned()
        .unwrap_or("worlds/goal_occupied.toml".into());
    let seed: u64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(0);
    let from: f64 = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(0.0);
    let to: f64 = args.get(4).and_then(|s| s.parse().ok()).unwrap_or(60.0);
    let mut robot = Robot::load(&Robot::default_path()).unwrap();
    // `MOVERS=1`: with yielding on (`[yielding] enabled`).
    robot.model.yielding.enabled |= std::env::var_os("MOVERS").is_some();
    let world = World::load(Path::new(&world_path)).unwrap();
    let opts = RunOptions {
        seed,
        ..RunOptions::default()
    };
    let mut live = Live::new(&world, &robot, &opts).unwrap();
    let mut least = (f64::INFINITY, 0.0);
    while !live.settled() && live.time() < to {
        live.tick().unwrap();
        let c = live.clearance();
        let t = live.time();
        if c < least.0 {
            least = (c, t);
        }
        if t < from || !live.ticks().is_multiple_of(4) {
            continue;
        }
        let truth = live.truth();
        let movers: Vec<String> = live
            .movers()
            .iter()
            .map(|(_, p)| format!("({:.2},{:.2})", p.x, p.y))
            .collect();
        let status = live.last().map(|r| r.status.name()).unwrap_or("-");
        let (objs, conflict, cap) = match live.stack() {
            Some(s) => {
                let nav = s.navigator();
                (
                    nav.yielding
                        .objects
                        .iter()
                        .map(|o| {
                            format!(
                                "#{} ({:.2},{:.2}) v({:.2},{:.2}) r{:.2}",
                                o.id,
                                o.position[0],
                                o.position[1],
                                o.velocity[0],
                                o.velocity[1],
                                o.radius
                            )
                        })
                        .collect::<Vec<_>>()
                        .join(" "),
                    nav.yielding
                        .conflict
                        .map(|c| format!("#{} in {:.1} s at {:.2} m", c.id, c.in_s, c.along))
                        .unwrap_or_default(),
                    nav.follower.speed_cap,
                )
            }
            None => (String::new(), String::new(), None),
        };
        let goal = live.world().mission.goal();
        let near_goal = live
            .obstacle_cells()
            .iter()
            .filter(|c| (c[0] - goal[0]).hypot(c[1] - goal[1]) < 1.5)
            .count();
        println!(
            "t {t:5.2} cells near goal {near_goal:3} robot ({:.2},{:.2},{:5.1}deg) clear {c:.2} {status:10} movers {} | objects {objs} | conflict {conflict} cap {cap:?}",
            truth.pose.x,
            truth.pose.y,
            truth.pose.yaw.to_degrees(),
            movers.join(" ")
        );
    }
    println!("least clearance {:.3} m at {:.2} s", least.0, least.1);
}
