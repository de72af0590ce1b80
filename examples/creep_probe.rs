//! The robot standing still after a short drive: how far it creeps on the floor with its wheels
//! stopped (the physics should hold it; the encoders cannot see a slide). Prints the drift from
//! 3 s to 12 s. `cargo run --example creep_probe`.

use agv::robot::Robot;
use agv::sim::Sim;
use agv::world::World;
fn main() {
    let robot = Robot::load(&Robot::default_path()).unwrap();
    let world = World::load(std::path::Path::new("worlds/blocked_aisle.toml")).unwrap();
    let mut sim = Sim::new(&world, &robot);
    let mut at = None;
    let mut vmax: f64 = 0.0;
    for i in 0..(200 * 12) {
        let t = i as f64 / 200.0;
        let (l, r) = if t > 0.5 && t < 2.0 {
            (5.0, 5.0)
        } else {
            (0.0, 0.0)
        };
        sim.set_wheel_speeds(l, r);
        sim.step();
        let tr = sim.truth();
        if t >= 3.0 {
            at.get_or_insert(tr.pose);
            vmax = vmax.max(tr.linvel.xy().norm());
        }
    }
    let (a, b) = (at.unwrap(), sim.truth().pose);
    println!(
        "drift 3..12 s: {:.1} mm, yaw {:.3} deg, speed max {:.4} m/s",
        a.distance_to([b.x, b.y]) * 1e3,
        (b.yaw - a.yaw).to_degrees(),
        vmax
    );
}
