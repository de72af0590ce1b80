//! Overrides by dotted key into a world file or a robot file: `camera_model.focal_error = 0.02`,
//! `unexpected.boxes[0].center = [9.0, 0.4]`. A sweep's grid is made of them, and `agv run --set`
//! takes them one by one, so that any run of a sweep can be repeated alone.
//!
//! Which file a key goes into is decided by its first part: the sections a world file has go to
//! the world (`[perception] detector`, `obstacle_sources` and `reflex` too, where the world's
//! word stands over the robot's), every other section a robot file has goes to the robot, and a
//! key may say which with a `world.` or `robot.` prefix. The file is loaded on its own first, so
//! that its own mistakes point at its own lines; then the overrides are written into it and it is
//! validated again, as a whole, so an override gets exactly the checks the file's own line gets.

use std::fmt;
use std::path::Path;

use crate::error::{FileError, from_toml};
use crate::robot::Robot;
use crate::world::World;

/// The file an override goes into.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Target {
    /// The world file.
    World,
    /// The robot file (`agv.toml`).
    Robot,
}

/// One override: a dotted key and the TOML value it is set to.
#[derive(Debug, Clone, PartialEq)]
pub struct Override {
    /// The key as written, with its `world.` or `robot.` prefix if it had one.
    pub key: String,
    /// The value it is set to.
    pub value: toml::Value,
    target: Target,
    steps: Vec<Step>,
}

#[derive(Debug, Clone, PartialEq)]
enum Step {
    Key(String),
    Index(usize),
}

/// The top-level keys of a world file.
pub const WORLD_SECTIONS: &[&str] = &[
    "name",
    "description",
    "sim",
    "floor",
    "factory",
    "unexpected",
    "start",
    "mission",
    "expect",
    "perception",
    "navigation",
];
/// The keys of a world file's `[perception]`; the robot file's other `[perception]` keys go to
/// the robot.
pub const WORLD_PERCEPTION: &[&str] = &["detector", "obstacle_sources", "reflex"];
/// The top-level keys of a robot file.
pub const ROBOT_SECTIONS: &[&str] = &[
    "urdf",
    "drive",
    "control",
    "odometry",
    "localiser",
    "cameras",
    "camera_model",
    "truth",
    "perception",
    "reflex",
    "observables",
    "rectification",
    "safety",
    "recovery",
    "yielding",
    "planner",
];

impl Override {
    /// An override of `key` (dotted, with `[n]` to index an array) to `value`; an error that
    /// says what is wrong with the key.
    pub fn new(key: &str, value: toml::Value) -> Result<Override, String> {
        let (target, path) = resolve(key)?;
        let steps = steps(path).map_err(|m| format!("override key `{key}`: {m}"))?;
        Ok(Override {
            key: key.to_string(),
            value,
            target,
            steps,
        })
    }

    /// Parse `KEY=VALUE`: the value as TOML (`0.02`, `[0, 0.5, 0]`, `"susan"`, `true`), or as a
    /// string when it is not TOML (`susan`).
    pub fn parse(assignment: &str) -> Result<Override, String> {
        let Some((k, v)) = assignment.split_once('=') else {
            return Err(format!(
                "`{assignment}` is not an override: write KEY=VALUE, for example camera_model.focal_error=0.02"
            ));
        };
        let v = v.trim();
        let value = format!("v = {v}")
            .parse::<toml::Table>()
            .ok()
            .and_then(|mut t| t.remove("v"))
            .unwrap_or_else(|| toml::Value::String(v.to_string()));
        Override::new(k.trim(), value)
    }

    /// The file this override goes into.
    pub fn target(&self) -> Target {
        self.target
    }

    /// The value as inline TOML (`0.02`, `"susan"`).
    pub fn value_text(&self) -> String {
        inline(&self.value)
    }

    /// `KEY=VALUE` as `agv run --set` takes it back (quoted for a POSIX shell where needed).
    pub fn as_set_arg(&self) -> String {
        let text = match &self.value {
            toml::Value::String(s)
                if s.chars()
                    .all(|c| c.is_ascii_alphanumeric() || "-_.".contains(c)) =>
            {
                s.clone()
            }
            _ => self.value_text(),
        };
        shell_word(&format!("{}={text}", self.key))
    }

    fn set(&self, root: &mut toml::Value) -> Result<(), String> {
        let mut cur = root;
        let mut at = String::new();
        for (i, step) in self.steps.iter().enumerate() {
            let last = i + 1 == self.steps.len();
            match step {
                Step::Key(k) => {
                    let Some(t) = cur.as_table_mut() else {
                        return Err(format!("`{at}` is not a table, so it has no key `{k}`"));
                    };
                    if last {
                        t.insert(k.clone(), self.value.clone());
                        return Ok(());
                    }
                    if !at.is_empty() {
                        at.push('.');
                    }
                    at.push_str(k);
                    cur = t
                        .entry(k.clone())
                        .or_insert_with(|| toml::Value::Table(toml::Table::new()));
                }
                Step::Index(n) => {
                    let Some(a) = cur.as_array_mut() else {
                        return Err(format!("`{at}` is not an array, so it has no [{n}]"));
                    };
                    let len = a.len();
                    let Some(slot) = a.get_mut(*n) else {
                        return Err(format!(
                            "`{at}` has {len} entr{}, so there is no [{n}] (they count from 0)",
                            if len == 1 { "y" } else { "ies" }
                        ));
                    };
                    if last {
                        *slot = self.value.clone();
                        return Ok(());
                    }
                    at.push_str(&format!("[{n}]"));
                    cur = slot;
                }
            }
        }
        Ok(())
    }
}

impl fmt::Display for Override {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} = {}", self.key, self.value_text())
    }
}

/// Overrides as JSON, key to value: a result line's `overrides` and the plan's `set`.
pub fn to_json(overrides: &[Override]) -> std::collections::BTreeMap<String, serde_json::Value> {
    overrides
        .iter()
        .map(|o| {
            (
                o.key.clone(),
                serde_json::to_value(&o.value).unwrap_or(serde_json::Value::Null),
            )
        })
        .collect()
}

/// `s` as one word for a POSIX shell: as it is when it holds only characters a shell leaves
/// alone, else in single quotes.
pub fn shell_word(s: &str) -> String {
    if !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || "-_./=,:+".contains(c))
    {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', r"'\''"))
    }
}

/// A TOML value written inline, on one line.
pub fn inline(v: &toml::Value) -> String {
    let mut t = toml::Table::new();
    t.insert("v".into(), v.clone());
    toml::to_string(&t)
        .ok()
        .and_then(|s| s.strip_prefix("v = ").map(|s| s.trim_end().to_string()))
        .unwrap_or_else(|| v.to_string())
}

fn resolve(key: &str) -> Result<(Target, &str), String> {
    if let Some(rest) = key.strip_prefix("world.") {
        return Ok((Target::World, rest));
    }
    if let Some(rest) = key.strip_prefix("robot.") {
        return Ok((Target::Robot, rest));
    }
    let head = key.split(['.', '[']).next().unwrap_or("");
    if head == "perception" {
        let sub = key["perception".len()..]
            .trim_start_matches('.')
            .split(['.', '['])
            .next()
            .unwrap_or("");
        return Ok(if WORLD_PERCEPTION.contains(&sub) {
            (Target::World, key)
        } else {
            (Target::Robot, key)
        });
    }
    if WORLD_SECTIONS.contains(&head) {
        Ok((Target::World, key))
    } else if ROBOT_SECTIONS.contains(&head) {
        Ok((Target::Robot, key))
    } else {
        Err(format!(
            "override key `{key}`: `{head}` is a section of neither file; a world file has {}, a robot file has {} (prefix the key with world. or robot. to say which)",
            WORLD_SECTIONS.join(", "),
            ROBOT_SECTIONS.join(", ")
        ))
    }
}

fn steps(path: &str) -> Result<Vec<Step>, String> {
    let name_ok = |s: &str| {
        !s.is_empty()
            && s.chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
    };
    let mut out = Vec::new();
    for part in path.split('.') {
        let (name, mut rest) = part.split_at(part.find('[').unwrap_or(part.len()));
        if !name_ok(name) {
            return Err(format!(
                "`{part}` is not a key: use letters, digits, `_` and `-`, parts joined by `.`, and [n] to index an array"
            ));
        }
        out.push(Step::Key(name.to_string()));
        while !rest.is_empty() {
            let Some(close) = rest.find(']').filter(|_| rest.starts_with('[')) else {
                return Err(format!("`{part}`: an index is written [n]"));
            };
            let n = rest[1..close].parse::<usize>().map_err(|_| {
                format!(
                    "`{part}`: `{}` is not an index (0, 1, ...)",
                    &rest[1..close]
                )
            })?;
            out.push(Step::Index(n));
            rest = &rest[close + 1..];
        }
    }
    Ok(out)
}

/// The file's text with the overrides that go into `target` written in; `path` names the file
/// in messages.
pub fn apply(
    text: &str,
    path: &Path,
    target: Target,
    overrides: &[Override],
) -> Result<String, FileError> {
    let mut root = toml::Value::Table(
        toml::from_str::<toml::Table>(text).map_err(|e| from_toml(path, text, &e))?,
    );
    for o in overrides.iter().filter(|o| o.target == target) {
        o.set(&mut root).map_err(|m| {
            FileError::new(path, format!("the override `{o}`: {m}")).field(o.key.clone())
        })?;
    }
    toml::to_string(&root).map_err(|e| {
        FileError::new(
            path,
            format!("cannot write the file back with its overrides: {e}"),
        )
    })
}

fn read(path: &Path, what: &str) -> Result<String, FileError> {
    std::fs::read_to_string(path).map_err(|e| {
        FileError::new(
            path,
            format!("cannot read the {what} file: {e} (check the path)"),
        )
    })
}

/// A validation error of the file with overrides in it: its line numbers are those of the
/// rewritten text, so they go, and the message names the overrides.
fn with_overrides(mut e: FileError, target: Target, overrides: &[Override]) -> FileError {
    let mine: Vec<String> = overrides
        .iter()
        .filter(|o| o.target == target)
        .map(ToString::to_string)
        .collect();
    e.line = None;
    e.message = format!(
        "{} (with the override{} {})",
        e.message,
        if mine.len() == 1 { "" } else { "s" },
        mine.join(", ")
    );
    e
}

/// Load a world file with the overrides that go into worlds.
pub fn load_world(path: &Path, overrides: &[Override]) -> Result<World, FileError> {
    let text = read(path, "world")?;
    let world = World::from_str(&text, path)?;
    if !overrides.iter().any(|o| o.target == Target::World) {
        return Ok(world);
    }
    let text = apply(&text, path, Target::World, overrides)?;
    World::from_str(&text, path).map_err(|e| with_overrides(e, Target::World, overrides))
}

/// Load a robot file (and the URDF it names) with the overrides that go into robots.
pub fn load_robot(path: &Path, overrides: &[Override]) -> Result<Robot, FileError> {
    let text = read(path, "robot")?;
    let robot = Robot::from_toml_text(path, &text)?;
    if !overrides.iter().any(|o| o.target == Target::Robot) {
        return Ok(robot);
    }
    let text = apply(&text, path, Target::Robot, overrides)?;
    Robot::from_toml_text(path, &text).map_err(|e| with_overrides(e, Target::Robot, overrides))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn repo(p: &str) -> std::path::PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join(p)
    }

    #[test]
    fn keys_go_to_the_file_that_has_them() {
        let t = |k: &str| Override::new(k, toml::Value::Integer(1)).map(|o| o.target());
        assert_eq!(t("camera_model.focal_error"), Ok(Target::Robot));
        assert_eq!(t("perception.detector"), Ok(Target::World));
        assert_eq!(t("perception.flow"), Ok(Target::Robot));
        assert_eq!(t("robot.perception.detector"), Ok(Target::Robot));
        assert_eq!(t("unexpected.boxes[0].center"), Ok(Target::World));
        assert_eq!(t("world.expect.within_s"), Ok(Target::World));
        let e = t("camera.focal").unwrap_err();
        assert!(
            e.contains("neither file") && e.contains("camera_model"),
            "{e}"
        );
        for bad in ["", "a..b", "boxes[x]", "expect.within s", "factory.boxes[0"] {
            assert!(
                Override::new(bad, toml::Value::Integer(1)).is_err(),
                "{bad}"
            );
        }
    }

    #[test]
    fn the_section_lists_match_the_shipped_files() {
        let robot: toml::Table =
            toml::from_str(&std::fs::read_to_string(repo("robot/agv.toml")).unwrap()).unwrap();
        for k in robot.keys() {
            assert!(ROBOT_SECTIONS.contains(&k.as_str()), "robot key {k}");
        }
        for f in std::fs::read_dir(repo("worlds")).unwrap() {
            let p = f.unwrap().path();
            let w: toml::Table = toml::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
            for k in w.keys() {
                assert!(WORLD_SECTIONS.contains(&k.as_str()), "{}: {k}", p.display());
            }
            if let Some(toml::Value::Table(perc)) = w.get("perception") {
                for k in perc.keys() {
                    assert!(WORLD_PERCEPTION.contains(&k.as_str()), "{k}");
                }
            }
        }
    }

    #[test]
    fn assignments_parse_as_toml_or_as_a_bare_string() {
        let o = Override::parse("camera_model.focal_error=0.02").unwrap();
        assert_eq!(o.value, toml::Value::Float(0.02));
        let o = Override::parse("perception.detector=susan").unwrap();
        assert_eq!(o.value, toml::Value::String("susan".into()));
        assert_eq!(o.as_set_arg(), "perception.detector=susan");
        let o = Override::parse("camera_model.right_rotation_error_deg = [0, 0.5, 0]").unwrap();
        assert_eq!(o.value_text(), "[0, 0.5, 0]");
        assert_eq!(
            o.as_set_arg(),
            "'camera_model.right_rotation_error_deg=[0, 0.5, 0]'"
        );
        assert!(Override::parse("no_equals_sign").is_err());
    }

    #[test]
    fn overrides_change_the_loaded_files_and_bad_ones_are_named() {
        let world = repo("worlds/pallet_in_aisle.toml");
        let robot = repo("robot/agv.toml");
        let set = |a: &str| Override::parse(a).unwrap();
        let w = load_world(
            &world,
            &[
                set("expect.within_s=99"),
                set("camera_model.focal_error=0.05"),
            ],
        )
        .unwrap();
        assert_eq!(w.expect.within_s, 99.0);
        let r = load_robot(&robot, &[set("camera_model.focal_error=0.05")]).unwrap();
        let plain = load_robot(&robot, &[]).unwrap();
        assert_ne!(r.truth.camera_model, plain.truth.camera_model);
        // Into an array of tables, by index; past its end is an error that says how many.
        let w = load_world(&world, &[set("unexpected.boxes[0].yaw_deg=30")]).unwrap();
        let plain = load_world(&world, &[]).unwrap();
        assert_ne!(
            format!("{:?}", w.unexpected),
            format!("{:?}", plain.unexpected)
        );
        let e = load_world(&world, &[set("unexpected.boxes[7].yaw_deg=30")]).unwrap_err();
        assert!(e.to_string().contains("no [7]"), "{e}");
        // A value the file's own checks refuse names the field and the override.
        let e = load_world(&world, &[set("expect.within_s=\"soon\"")]).unwrap_err();
        let msg = e.to_string();
        assert!(
            msg.contains("within_s") && msg.contains("override"),
            "{msg}"
        );
        assert!(e.line.is_none());
        let e = load_robot(&robot, &[set("camera_model.focal_err=0.05")]).unwrap_err();
        assert!(e.to_string().contains("focal_err"), "{e}");
    }
}
