//! One fuzz input = a robot file and its URDF, separated by a NUL byte (without one, the input
//! is the robot file and the shipped URDF is used). A malformed pair must give an error, never a
//! panic.
const URDF: &str = include_str!("../../../robot/agv.urdf");

fn main() {
    afl::fuzz!(|data: &[u8]| {
        let (toml, urdf) = match data.iter().position(|&b| b == 0) {
            Some(i) => (&data[..i], &data[i + 1..]),
            None => (data, URDF.as_bytes()),
        };
        if let (Ok(t), Ok(u)) = (std::str::from_utf8(toml), std::str::from_utf8(urdf)) {
            let _ = agv::robot::Robot::from_strs(
                t,
                std::path::Path::new("agv.toml"),
                u,
                std::path::Path::new("agv.urdf"),
            );
        }
    });
}
