//! A short, deterministic mutation run over the input parsers, in the test suite: every shipped
//! world file, the robot file and its URDF, mutated by a seeded generator (bytes flipped, cut
//! and repeated, lines dropped and duplicated, numbers replaced by extreme values, tokens
//! swapped), must load or fail with an error that names the file — never panic. The
//! coverage-guided fuzzing figures are in docs/BENCHMARKS.md.

mod common;

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::Path;

use agv::robot::Robot;
use agv::world::World;

/// SplitMix64: a tiny seeded generator, so the run is the same everywhere.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

const EXTREMES: &[&str] = &[
    "0",
    "-0",
    "-1",
    "1e308",
    "-1e308",
    "1e-320",
    "nan",
    "inf",
    "-inf",
    "4294967296",
    "18446744073709551616",
    "0.0",
    "999999",
    "\"\"",
    "[]",
    "{}",
    "true",
    "[1.0]",
    "[1.0, 2.0, 3.0, 4.0]",
];

/// One mutation of `text`, by kind.
fn mutate(text: &str, rng: &mut Rng) -> String {
    let mut b = text.as_bytes().to_vec();
    if b.is_empty() {
        // A stacked mutation that truncated the file to nothing: nothing left to mutate.
        return String::new();
    }
    match rng.below(8) {
        0 => {
            // Flip a few bytes.
            for _ in 0..1 + rng.below(4) {
                let i = rng.below(b.len());
                b[i] ^= 1 << rng.below(8);
            }
        }
        1 => {
            // Cut a span.
            let i = rng.below(b.len());
            let n = rng.below(64).min(b.len() - i);
            b.drain(i..i + n);
        }
        2 => {
            // Repeat a span.
            let i = rng.below(b.len());
            let n = rng.below(64).min(b.len() - i);
            let span: Vec<u8> = b[i..i + n].to_vec();
            let at = rng.below(b.len());
            b.splice(at..at, span);
        }
        3 | 4 => {
            // Replace a number by an extreme value.
            let s = String::from_utf8_lossy(&b).to_string();
            let starts: Vec<usize> = s
                .char_indices()
                .filter(|(i, c)| {
                    c.is_ascii_digit()
                        && !s[..*i]
                            .chars()
                            .last()
                            .is_some_and(|p| p.is_ascii_alphanumeric() || p == '.')
                })
                .map(|(i, _)| i)
                .collect();
            if starts.is_empty() {
                return s;
            }
            let i = starts[rng.below(starts.len())];
            let end = s[i..]
                .find(|c: char| !(c.is_ascii_digit() || c == '.' || c == 'e' || c == '-'))
                .map_or(s.len(), |k| i + k);
            return format!(
                "{}{}{}",
                &s[..i],
                EXTREMES[rng.below(EXTREMES.len())],
                &s[end..]
            );
        }
        5 => {
            // Drop a line.
            let s = String::from_utf8_lossy(&b).to_string();
            let mut lines: Vec<&str> = s.lines().collect();
            if !lines.is_empty() {
                lines.remove(rng.below(lines.len()));
            }
            return lines.join("\n");
        }
        6 => {
            // Duplicate a line elsewhere (repeated keys and tables).
            let s = String::from_utf8_lossy(&b).to_string();
            let mut lines: Vec<&str> = s.lines().collect();
            if !lines.is_empty() {
                let l = lines[rng.below(lines.len())];
                let at = rng.below(lines.len());
                lines.insert(at, l);
            }
            return lines.join("\n");
        }
        _ => {
            // Truncate.
            b.truncate(rng.below(b.len()));
        }
    }
    String::from_utf8_lossy(&b).to_string()
}

/// Run `parse` on `n` mutations of `text` (mutations stack up to three deep); count the loads
/// and the errors, and fail on any panic or error that does not name the file.
fn survive(
    name: &str,
    text: &str,
    n: usize,
    seed: u64,
    parse: &dyn Fn(&str) -> Result<(), String>,
) {
    let mut rng = Rng(seed);
    let (mut ok, mut err) = (0, 0);
    for k in 0..n {
        let mut m = mutate(text, &mut rng);
        for _ in 0..rng.below(3) {
            m = mutate(&m, &mut rng);
        }
        match catch_unwind(AssertUnwindSafe(|| parse(&m))) {
            Ok(Ok(())) => ok += 1,
            Ok(Err(e)) => {
                // A URDF error may be reported on the robot file's field that uses it (the
                // camera links' rectification is checked as `cameras`): either file will do.
                let named = e.contains(name) || (name.ends_with(".urdf") && e.contains("agv.toml"));
                assert!(
                    named,
                    "mutation {k} of {name}: error without the file name: {e}"
                );
                err += 1;
            }
            Err(_) => panic!("mutation {k} of {name} panicked; the input was:\n{m}"),
        }
    }
    println!("{name}: {n} mutations, {ok} loaded, {err} clear errors, 0 panics");
    assert!(
        err > n / 4,
        "{name}: too few mutations were rejected ({err} of {n}): is the mutator working?"
    );
}

#[test]
fn mutated_world_files_load_or_fail_clearly() {
    for (i, f) in common::world_files().iter().enumerate() {
        let text = std::fs::read_to_string(f).expect("read");
        let name = f
            .file_name()
            .and_then(|s| s.to_str())
            .unwrap_or("world")
            .to_string();
        survive(&name, &text, 600, i as u64, &|t| {
            World::from_str(t, Path::new(&name))
                .map(|_| ())
                .map_err(|e| e.to_string())
        });
    }
}

#[test]
fn mutated_robot_files_load_or_fail_clearly() {
    let dir = common::root().join("robot");
    let toml = std::fs::read_to_string(dir.join("agv.toml")).expect("read");
    let urdf = std::fs::read_to_string(dir.join("agv.urdf")).expect("read");
    let (tp, up) = (Path::new("agv.toml"), Path::new("agv.urdf"));
    survive("agv.toml", &toml, 1500, 100, &|t| {
        Robot::from_strs(t, tp, &urdf, up)
            .map(|_| ())
            .map_err(|e| e.to_string())
    });
    survive("agv.urdf", &urdf, 1500, 200, &|u| {
        Robot::from_strs(&toml, tp, u, up)
            .map(|_| ())
            .map_err(|e| e.to_string())
    });
}
