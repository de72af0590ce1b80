//! One fuzz input = the text of a world file. A malformed file must give an error, never a
//! panic (AFL counts a panic as a crash).
fn main() {
    afl::fuzz!(|data: &[u8]| {
        if let Ok(text) = std::str::from_utf8(data) {
            let _ = agv::world::World::from_str(text, std::path::Path::new("fuzz.toml"));
        }
    });
}
