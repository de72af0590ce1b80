//! The sweep spec (`SPEC.toml`): worlds, seeds and a grid of overrides; and its expansion into
//! runs, each with a stable id.
//!
//! ```toml
//! worlds = ["worlds/pallet_in_aisle.toml", "worlds/"]   # files or folders, from the spec's folder
//! seeds = "0..19"                                        # inclusive
//! robot = "robot/agv.toml"                               # optional; else --robot or the default
//! [set]                                                  # optional: every run, not in the ids
//! "yielding.enabled" = false
//! [grid]
//! "camera_model.focal_error" = [0.0, 0.02, 0.05]
//! "perception.detector" = ["harris", "susan"]
//! ```
//!
//! `[[grid]]` (an array of grids) runs the union of their combinations: one error kind at a
//! time, say, each crossed with the same pipelines. An override that writes the value a file
//! already holds changes nothing: it is left out of the run's id, so the combinations that
//! differ only by such overrides are one run (the baseline of every kind's zero level), which
//! keeps them all for the report's groups.
//!
//! `[set]` holds values every run takes, before its grid's: the spec's own robot and worlds,
//! as `robot =` names a file. Like the robot file's name, they are not part of a run's id, so a
//! spec can pin what a later default changed and keep the runs it already has. A key may not be
//! both set and swept.

use std::collections::BTreeMap;
use std::path::{Component, Path, PathBuf};

use serde::Deserialize;

use super::overrides::{Override, Target, inline, load_robot, load_world};
use crate::error::{FileError, from_toml, line_col};
use crate::run::SeedRange;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct SpecFile {
    worlds: Vec<String>,
    seeds: toml::Value,
    robot: Option<String>,
    #[serde(default)]
    set: toml::Table,
    #[serde(default)]
    grid: Option<toml::Value>,
}

/// A sweep spec as loaded: paths resolved against the spec's folder, the grid checked.
#[derive(Debug, Clone)]
pub struct SweepSpec {
    /// The spec file.
    pub file: PathBuf,
    /// The world files, each once, in the order the spec names them (a folder's files sorted).
    pub worlds: Vec<PathBuf>,
    /// The seeds every combination runs on.
    pub seeds: SeedRange,
    /// The robot file the spec names, if it names one.
    pub robot: Option<PathBuf>,
    /// `[set]`: what every run takes before its grid's overrides (not in the ids).
    pub set: Vec<Override>,
    /// Each swept key with its values, keys in sorted order: the union over `grids`.
    pub grid: Vec<(String, Vec<toml::Value>)>,
    /// The grids whose combinations are run (one for a `[grid]` table, one per `[[grid]]`).
    pub grids: Vec<Vec<(String, Vec<toml::Value>)>>,
}

impl SweepSpec {
    /// Load a spec file; errors name the file, the line and the field.
    pub fn load(path: &Path) -> Result<SweepSpec, FileError> {
        let text = std::fs::read_to_string(path).map_err(|e| {
            FileError::new(
                path,
                format!("cannot read the sweep spec: {e} (check the path)"),
            )
        })?;
        SweepSpec::from_str(&text, path)
    }

    /// Parse spec text; `path` places relative paths and names the file in messages.
    pub fn from_str(text: &str, path: &Path) -> Result<SweepSpec, FileError> {
        let f: SpecFile = toml::from_str(text).map_err(|e| from_toml(path, text, &e))?;
        let here = path.parent().unwrap_or(Path::new(""));
        let at = |needle: &str| text.find(needle).map(|o| line_col(text, o));
        let err = |field: &str, needle: &str, msg: String| {
            FileError::new(path, msg).at(at(needle)).field(field)
        };
        if f.worlds.is_empty() {
            return Err(err(
                "worlds",
                "worlds",
                "names no world: list world files or folders of them".into(),
            ));
        }
        let mut worlds: Vec<PathBuf> = Vec::new();
        for (i, w) in f.worlds.iter().enumerate() {
            let p = normalise(&here.join(w));
            let found = if p.is_dir() {
                let mut v: Vec<PathBuf> = std::fs::read_dir(&p)
                    .map_err(|e| {
                        err(
                            &format!("worlds[{i}]"),
                            w,
                            format!("cannot list `{w}`: {e}"),
                        )
                    })?
                    .filter_map(|e| e.ok().map(|e| e.path()))
                    .filter(|p| p.extension().is_some_and(|x| x == "toml"))
                    .map(|p| normalise(&p))
                    .collect();
                v.sort();
                if v.is_empty() {
                    return Err(err(
                        &format!("worlds[{i}]"),
                        w,
                        format!("the folder `{}` holds no .toml world files", p.display()),
                    ));
                }
                v
            } else if p.is_file() {
                vec![p]
            } else {
                return Err(err(
                    &format!("worlds[{i}]"),
                    w,
                    format!(
                        "`{}` is neither a world file nor a folder (paths are relative to the spec's folder)",
                        p.display()
                    ),
                ));
            };
            for p in found {
                if !worlds.contains(&p) {
                    worlds.push(p);
                }
            }
        }
        let seeds = match &f.seeds {
            toml::Value::String(s) => s.parse::<SeedRange>(),
            toml::Value::Integer(n) if *n >= 0 => Ok(SeedRange {
                first: *n as u64,
                last: *n as u64,
            }),
            v => Err(format!(
                "`{v}` is not a seed range: write \"A..B\" (inclusive) or N"
            )),
        }
        .map_err(|m| err("seeds", "seeds", m))?;
        let tables: Vec<(String, toml::Table)> = match f.grid {
            None => vec![("grid".to_string(), toml::Table::new())],
            Some(toml::Value::Table(t)) => vec![("grid".to_string(), t)],
            Some(toml::Value::Array(a)) => a
                .into_iter()
                .enumerate()
                .map(|(i, v)| match v {
                    toml::Value::Table(t) => Ok((format!("grid[{i}]"), t)),
                    v => Err(err(
                        &format!("grid[{i}]"),
                        "grid",
                        format!("must be a table of keys and values, got {}", inline(&v)),
                    )),
                })
                .collect::<Result<_, _>>()?,
            Some(v) => {
                return Err(err(
                    "grid",
                    "grid",
                    format!(
                        "must be a [grid] table or [[grid]] tables, got {}",
                        inline(&v)
                    ),
                ));
            }
        };
        let mut grids = Vec::new();
        let mut union: BTreeMap<String, Vec<toml::Value>> = BTreeMap::new();
        for (name, table) in &tables {
            let mut grid = Vec::new();
            for (k, v) in table {
                let field = format!("{name}.\"{k}\"");
                let quoted = format!("\"{k}\"");
                let values = match v {
                    toml::Value::Array(a) if !a.is_empty() => a.clone(),
                    _ => {
                        return Err(err(
                            &field,
                            &quoted,
                            format!(
                                "must be a non-empty array of the values to sweep, got {}",
                                inline(v)
                            ),
                        ));
                    }
                };
                Override::new(k, values[0].clone()).map_err(|m| err(&field, &quoted, m))?;
                let all = union.entry(k.clone()).or_default();
                for v in &values {
                    if !all.contains(v) {
                        all.push(v.clone());
                    }
                }
                grid.push((k.clone(), values));
            }
            grids.push(grid);
        }
        let mut set = Vec::new();
        for (k, v) in &f.set {
            let field = format!("set.\"{k}\"");
            let quoted = format!("\"{k}\"");
            if union.contains_key(k) {
                return Err(err(
                    &field,
                    &quoted,
                    format!("`{k}` is both set and swept: keep it in one of [set] and the grid"),
                ));
            }
            set.push(Override::new(k, v.clone()).map_err(|m| err(&field, &quoted, m))?);
        }
        let grid: Vec<(String, Vec<toml::Value>)> = union.into_iter().collect();
        Ok(SweepSpec {
            file: path.to_path_buf(),
            worlds,
            seeds,
            robot: f.robot.map(|r| normalise(&here.join(r))),
            set,
            grid,
            grids,
        })
    }

    /// Every combination of each grid's values, grid after grid, the first key varying
    /// slowest (one empty combination when there is no grid).
    pub fn combinations(&self) -> Vec<Vec<Override>> {
        let mut all = Vec::new();
        for grid in &self.grids {
            let mut out: Vec<Vec<Override>> = vec![Vec::new()];
            for (k, values) in grid {
                out = out
                    .into_iter()
                    .flat_map(|c| {
                        values.iter().filter_map(move |v| {
                            let o = Override::new(k, v.clone()).ok()?;
                            let mut c = c.clone();
                            c.push(o);
                            Some(c)
                        })
                    })
                    .collect();
            }
            all.extend(out);
        }
        all
    }
}

/// `a/./b/../c` as `a/c`, without touching the file system (so a missing file is still named
/// as the user wrote it).
pub fn normalise(p: &Path) -> PathBuf {
    let mut out = PathBuf::new();
    for c in p.components() {
        match c {
            Component::CurDir => {}
            Component::ParentDir => {
                if matches!(out.components().next_back(), Some(Component::Normal(_))) {
                    out.pop();
                } else {
                    out.push("..");
                }
            }
            c => out.push(c),
        }
    }
    if out.as_os_str().is_empty() {
        out.push(".");
    }
    out
}

/// One run of a sweep.
#[derive(Debug, Clone, PartialEq)]
pub struct RunSpec {
    /// Stable: the world's name, the seed and a hash of the overrides
    /// (`pallet_in_aisle.s3.1f2e...`); the same whatever else the spec holds.
    pub id: String,
    /// The world's name.
    pub world: String,
    /// Its file.
    pub world_file: PathBuf,
    /// The seed.
    pub seed: u64,
    /// The overrides of its grid combination (none without a grid).
    pub overrides: Vec<Override>,
    /// The keys of the overrides that change a file (the others write the value it holds).
    pub varied: Vec<String>,
}

/// A spec expanded: every run, checked to load.
#[derive(Debug, Clone)]
pub struct Plan {
    /// The spec.
    pub spec: SweepSpec,
    /// The robot file every run uses (before its overrides).
    pub robot: PathBuf,
    /// Every run, by world (in spec order), combination, then seed.
    pub runs: Vec<RunSpec>,
}

/// FNV-1a, 64 bits: a hash that is the same on every machine and every build.
pub fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ *b as u64).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

/// The id of a run: `world.sSEED`, and a hash of the overrides sorted by key when there are any.
pub fn run_id(world: &str, seed: u64, overrides: &[Override]) -> String {
    if overrides.is_empty() {
        return format!("{world}.s{seed}");
    }
    let mut canon: Vec<String> = overrides
        .iter()
        .map(|o| format!("{}={}", o.key, o.value_text()))
        .collect();
    canon.sort();
    format!("{world}.s{seed}.{:016x}", fnv1a(canon.join(";").as_bytes()))
}

/// Expand a spec into its runs, with `robot` (the spec's, else the command line's or the
/// default) as the robot file. Every world is loaded with every combination first, and the
/// robot with every combination, so a bad file or override fails here, before anything runs.
pub fn plan(spec: SweepSpec, robot: PathBuf) -> Result<Plan, FileError> {
    let combos = spec.combinations();
    // `[set]` comes first in every load: the files as the spec takes them.
    let set = spec.set.clone();
    let with = |c: &[Override]| -> Vec<Override> { set.iter().chain(c).cloned().collect() };
    let mut names: BTreeMap<String, PathBuf> = BTreeMap::new();
    let mut world_names = Vec::new();
    for w in &spec.worlds {
        let name = load_world(w, &set)?.name;
        if let Some(other) = names.insert(name.clone(), w.clone()) {
            return Err(FileError::new(
                w,
                format!(
                    "has the world name `{name}`, as {} does: run ids are made of world names, so give each world its own",
                    other.display()
                ),
            )
            .field("name"));
        }
        world_names.push(name);
    }
    // Each world loaded alone above; the robot alone here; then each file again only under
    // the combinations that override it.
    load_robot(&robot, &set)?;
    let touches = |c: &[Override], t: Target| c.iter().any(|o| o.target() == t);
    for c in &combos {
        if touches(c, Target::Robot) {
            load_robot(&robot, &with(c))?;
        }
        if touches(c, Target::World) {
            for w in &spec.worlds {
                load_world(w, &with(c))?;
            }
        }
    }
    // Which single overrides change nothing in the file they go to (the robot's, or this
    // world's): those are left out of the ids, so combinations differing only by them are one
    // run. The run keeps every such override for the report's groups (they change nothing).
    let base_robot = load_robot(&robot, &set)?;
    let mut robot_noop: BTreeMap<String, bool> = BTreeMap::new();
    let mut runs: Vec<RunSpec> = Vec::new();
    let mut at: BTreeMap<String, usize> = BTreeMap::new();
    for (w, name) in spec.worlds.iter().zip(&world_names) {
        let base_world = load_world(w, &set)?;
        let mut world_noop: BTreeMap<String, bool> = BTreeMap::new();
        for c in &combos {
            let mut effective = Vec::new();
            for o in c {
                let key = format!("{}={}", o.key, o.value_text());
                let noop = match o.target() {
                    Target::Robot => *robot_noop.entry(key).or_insert_with(|| {
                        load_robot(&robot, &with(std::slice::from_ref(o)))
                            .is_ok_and(|r| r == base_robot)
                    }),
                    Target::World => *world_noop.entry(key).or_insert_with(|| {
                        load_world(w, &with(std::slice::from_ref(o))).is_ok_and(|x| x == base_world)
                    }),
                };
                if !noop {
                    effective.push(o.clone());
                }
            }
            for seed in spec.seeds.seeds() {
                let id = run_id(name, seed, &effective);
                match at.get(&id) {
                    Some(&i) => {
                        let r: &mut RunSpec = &mut runs[i];
                        for o in c {
                            if !r.overrides.iter().any(|x| x.key == o.key) {
                                r.overrides.push(o.clone());
                            }
                        }
                    }
                    None => {
                        at.insert(id.clone(), runs.len());
                        runs.push(RunSpec {
                            id,
                            world: name.clone(),
                            world_file: w.clone(),
                            seed,
                            overrides: c.clone(),
                            varied: effective.iter().map(|o| o.key.clone()).collect(),
                        });
                    }
                }
            }
        }
    }
    Ok(Plan { spec, robot, runs })
}

/// Which runs a process takes: those whose id hashes to `index` modulo `count`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    /// This shard, from 0.
    pub index: u64,
    /// Shards in all (at least 1).
    pub count: u64,
}

impl Shard {
    /// One shard that takes every run.
    pub const ALL: Shard = Shard { index: 0, count: 1 };

    /// `I/N`, with 0 <= I < N.
    pub fn parse(s: &str) -> Result<Shard, String> {
        let bad = || format!("`{s}` is not a shard: write I/N with 0 <= I < N (for example 2/8)");
        let (i, n) = s.split_once('/').ok_or_else(bad)?;
        let index = i.trim().parse::<u64>().map_err(|_| bad())?;
        let count = n.trim().parse::<u64>().map_err(|_| bad())?;
        Shard::new(index, count).ok_or_else(bad)
    }

    /// Shard `index` of `count`, if `index < count`.
    pub fn new(index: u64, count: u64) -> Option<Shard> {
        (index < count).then_some(Shard { index, count })
    }

    /// The shard of `--shards N` (N from Slurm's array size when not given), with the index
    /// from the engine that started this process: Kubernetes Indexed Jobs
    /// (`JOB_COMPLETION_INDEX`) or Slurm job arrays (`SLURM_ARRAY_TASK_ID`, counted from
    /// `SLURM_ARRAY_TASK_MIN`). `env` looks a variable up.
    pub fn from_env(
        count: Option<u64>,
        env: &dyn Fn(&str) -> Option<String>,
    ) -> Result<Shard, String> {
        let num = |name: &str| -> Result<Option<u64>, String> {
            env(name)
                .map(|v| {
                    v.trim()
                        .parse::<u64>()
                        .map_err(|_| format!("{name}=`{v}` is not a whole number"))
                })
                .transpose()
        };
        let (index, from) = if let Some(i) = num("JOB_COMPLETION_INDEX")? {
            (i, "JOB_COMPLETION_INDEX")
        } else if let Some(i) = num("SLURM_ARRAY_TASK_ID")? {
            let min = num("SLURM_ARRAY_TASK_MIN")?.unwrap_or(0);
            let i = i.checked_sub(min).ok_or_else(|| {
                format!("SLURM_ARRAY_TASK_ID {i} is below SLURM_ARRAY_TASK_MIN {min}")
            })?;
            (i, "SLURM_ARRAY_TASK_ID")
        } else {
            return Err(
                "--shards needs the shard's index from its engine: neither JOB_COMPLETION_INDEX (a Kubernetes Indexed Job) nor SLURM_ARRAY_TASK_ID (a Slurm job array) is set; use --shard I/N to give it by hand".into(),
            );
        };
        let count = match count {
            Some(n) => n,
            None => num("SLURM_ARRAY_TASK_COUNT")?.ok_or(
                "--shards N: the number of shards is needed (only a Slurm job array says it, in SLURM_ARRAY_TASK_COUNT)",
            )?,
        };
        Shard::new(index, count)
            .ok_or_else(|| format!("{from} is {index}, not below the {count} shards"))
    }

    /// Does this shard take the run with this id?
    pub fn owns(&self, id: &str) -> bool {
        fnv1a(id.as_bytes()) % self.count == self.index
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(text: &str) -> Result<SweepSpec, FileError> {
        SweepSpec::from_str(
            text,
            &Path::new(env!("CARGO_MANIFEST_DIR")).join("sweep.toml"),
        )
    }

    #[test]
    fn a_spec_expands_into_runs_with_stable_ids() {
        let s = spec(
            r#"worlds = ["worlds/pallet_in_aisle.toml", "worlds/", "./worlds/open_hall.toml"]
seeds = "3..4"
[grid]
"camera_model.focal_error" = [0.0, 0.02, 0.05]
"perception.detector" = ["harris", "susan"]
"#,
        )
        .unwrap();
        let n_worlds = std::fs::read_dir(Path::new(env!("CARGO_MANIFEST_DIR")).join("worlds"))
            .unwrap()
            .count();
        assert_eq!(s.worlds.len(), n_worlds, "each world once");
        assert!(s.worlds[0].ends_with("worlds/pallet_in_aisle.toml"));
        assert_eq!(s.combinations().len(), 6);
        let p = plan(s, crate::robot::Robot::default_path()).unwrap();
        assert_eq!(p.runs.len(), n_worlds * 6 * 2);
        let mut ids: Vec<&str> = p.runs.iter().map(|r| r.id.as_str()).collect();
        ids.sort();
        ids.dedup();
        assert_eq!(ids.len(), p.runs.len(), "ids are unique");
        // The id depends on the world, seed and overrides only, not on their order.
        let a = Override::parse("perception.detector=susan").unwrap();
        let b = Override::parse("camera_model.focal_error=0.02").unwrap();
        assert_eq!(
            run_id("w", 1, &[a.clone(), b.clone()]),
            run_id("w", 1, &[b, a.clone()])
        );
        assert_ne!(
            run_id("w", 1, std::slice::from_ref(&a)),
            run_id("w", 2, &[a])
        );
        assert_eq!(run_id("w", 7, &[]), "w.s7");
        // FNV-1a's published test vector: the hash is the same on every machine.
        assert_eq!(fnv1a(b"a"), 0xaf63_dc4c_8601_ec8c);
    }

    #[test]
    fn grids_run_their_union_and_overrides_that_change_nothing_are_one_run() {
        let s = spec(
            r#"worlds = ["worlds/pallet_in_aisle.toml"]
seeds = 1
[[grid]]
"camera_model.focal_error" = [0.0, 0.05]
"perception.obstacle_sources" = ["stereo", "observables"]
[[grid]]
"camera_model.baseline_error" = [0.0, 0.01]
"perception.obstacle_sources" = ["stereo", "observables"]
"#,
        )
        .unwrap();
        assert_eq!(s.grids.len(), 2);
        assert_eq!(s.combinations().len(), 8);
        assert_eq!(
            s.grid
                .iter()
                .map(|(k, v)| (k.as_str(), v.len()))
                .collect::<Vec<_>>(),
            vec![
                ("camera_model.baseline_error", 2),
                ("camera_model.focal_error", 2),
                ("perception.obstacle_sources", 2)
            ]
        );
        let p = plan(s, crate::robot::Robot::default_path()).unwrap();
        // The zero errors are the robot file's own values: each pipeline's baseline is one run
        // (2), with the focal error (2) and the baseline error (2).
        assert_eq!(
            p.runs.len(),
            6,
            "{:?}",
            p.runs.iter().map(|r| &r.id).collect::<Vec<_>>()
        );
        let base = p
            .runs
            .iter()
            .find(|r| {
                r.overrides
                    .iter()
                    .any(|o| o.value_text() == "\"observables\"")
                    && r.overrides
                        .iter()
                        .all(|o| o.key == "perception.obstacle_sources" || o.value_text() == "0.0")
            })
            .expect("the observables baseline");
        // It carries both zero levels, for the groups of each kind.
        assert_eq!(base.overrides.len(), 3, "{:?}", base.overrides);
        assert_eq!(
            base.id,
            run_id(
                "pallet_in_aisle",
                1,
                &[Override::parse("perception.obstacle_sources=observables").unwrap()]
            )
        );
        let e = spec("worlds = [\"worlds/\"]\nseeds = 1\ngrid = 3\n").unwrap_err();
        assert_eq!(e.field.as_deref(), Some("grid"), "{e}");
    }

    #[test]
    fn shards_split_the_runs_disjointly_and_completely() {
        let ids: Vec<String> = (0..500).map(|i| format!("w.s{i}")).collect();
        let shards: Vec<Shard> = (0..4).map(|i| Shard::new(i, 4).unwrap()).collect();
        for id in &ids {
            assert_eq!(shards.iter().filter(|s| s.owns(id)).count(), 1);
            assert!(Shard::ALL.owns(id));
        }
        for s in &shards {
            let n = ids.iter().filter(|id| s.owns(id)).count();
            assert!((90..160).contains(&n), "shard {} holds {n} of 500", s.index);
        }
        assert_eq!(Shard::parse("2/8"), Ok(Shard { index: 2, count: 8 }));
        for bad in ["8/8", "1", "a/2", "0/0"] {
            assert!(Shard::parse(bad).is_err(), "{bad}");
        }
        let env = |vars: &'static [(&'static str, &'static str)]| {
            move |k: &str| {
                vars.iter()
                    .find(|(n, _)| *n == k)
                    .map(|(_, v)| v.to_string())
            }
        };
        assert_eq!(
            Shard::from_env(Some(5), &env(&[("JOB_COMPLETION_INDEX", "3")])),
            Ok(Shard { index: 3, count: 5 })
        );
        assert_eq!(
            Shard::from_env(
                None,
                &env(&[
                    ("SLURM_ARRAY_TASK_ID", "4"),
                    ("SLURM_ARRAY_TASK_MIN", "1"),
                    ("SLURM_ARRAY_TASK_COUNT", "4")
                ])
            ),
            Ok(Shard { index: 3, count: 4 })
        );
        assert!(Shard::from_env(Some(4), &env(&[])).is_err());
        assert!(Shard::from_env(None, &env(&[("JOB_COMPLETION_INDEX", "0")])).is_err());
        assert!(Shard::from_env(Some(2), &env(&[("JOB_COMPLETION_INDEX", "2")])).is_err());
    }

    #[test]
    fn bad_specs_name_the_field() {
        let e = spec("worlds = []\nseeds = \"0..1\"\n").unwrap_err();
        assert_eq!(e.field.as_deref(), Some("worlds"));
        let e = spec("worlds = [\"worlds/nope.toml\"]\nseeds = \"0..1\"\n").unwrap_err();
        assert!(e.to_string().contains("neither a world file"), "{e}");
        let e = spec("worlds = [\"worlds/\"]\nseeds = \"5..1\"\n").unwrap_err();
        assert_eq!(e.field.as_deref(), Some("seeds"));
        assert_eq!(e.line, Some((2, 1)));
        let e = spec("worlds = [\"worlds/\"]\nseeds = 1\n[grid]\n\"camera.focal\" = [1]\n")
            .unwrap_err();
        assert!(e.to_string().contains("neither file"), "{e}");
        assert_eq!(e.line, Some((4, 1)));
        let e =
            spec("worlds = [\"worlds/\"]\nseeds = 1\n[grid]\n\"camera_model.focal_error\" = 0.1\n")
                .unwrap_err();
        assert!(e.to_string().contains("non-empty array"), "{e}");
        let e = spec("worlds = [\"worlds/\"]\nseed = 1\n").unwrap_err();
        assert!(e.to_string().contains("seed"), "{e}");
        // A value the robot file refuses stops the plan before anything runs.
        let s = spec(
            "worlds = [\"worlds/open_hall.toml\"]\nseeds = 1\n[grid]\n\"camera_model.focal_error\" = [0.0, 7.0]\n",
        )
        .unwrap();
        let e = plan(s, crate::robot::Robot::default_path()).unwrap_err();
        assert!(e.to_string().contains("focal_error"), "{e}");
    }

    #[test]
    fn the_calibration_study_plans_its_runs() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR"));
        // 6 kinds x 2 non-zero levels + all at once + the baseline = 14 conditions, x 4
        // pipelines, x 2 reflex settings in the whole study, x 5 seeds, x its worlds.
        for (file, runs) in [
            ("calibration.toml", 14 * 4 * 2 * 5 * 3),
            ("calibration_pilot.toml", 14 * 4 * 5),
            // 5 rotations (none shared by the two grids) x 3 pipelines x off and on, x 5 seeds
            // x 2 worlds; every shipped world on 3 seeds.
            ("selfcal.toml", 5 * 3 * 2 * 5 * 2),
            ("selfcal_scenarios.toml", 16 * 3),
        ] {
            let s = SweepSpec::load(&root.join("deploy/sweeps").join(file)).unwrap();
            let p = plan(s, crate::robot::Robot::default_path()).unwrap();
            assert_eq!(p.runs.len(), runs, "{file}");
            if file == "calibration.toml" {
                // The kept runs (docs/calibration/runs/) are runs of this plan, every one: a
                // change to the spec or to how ids are made would orphan them.
                let ids: std::collections::BTreeSet<&str> =
                    p.runs.iter().map(|r| r.id.as_str()).collect();
                let kept =
                    std::fs::read_to_string(root.join("docs/calibration/runs/results-0.jsonl"))
                        .unwrap();
                let mut n = 0;
                for line in kept.lines() {
                    let v: serde_json::Value = serde_json::from_str(line).unwrap();
                    let id = v["id"].as_str().unwrap();
                    assert!(ids.contains(id), "the kept run {id} is not in the plan");
                    n += 1;
                }
                assert!(n > 0);
                // They were run with yielding off, the circle planner, no shadow and a monitor
                // blind to where movers go, and the spec pins all four so.
                let robot = load_robot(&p.robot, &p.spec.set).unwrap();
                assert!(!robot.yielding.enabled);
                assert_eq!(robot.planner, crate::nav::planner::FootprintModel::Circle);
                assert_eq!(robot.perception.obstacles.shadow_depth, 0.0);
                assert!(!robot.safety.predict_movers);
            }
        }
    }

    #[test]
    fn a_set_applies_to_every_run_and_stays_out_of_the_ids() {
        let grid = "[grid]\n\"perception.obstacle_sources\" = [\"stereo\", \"observables\"]\n";
        let head = "worlds = [\"worlds/pallet_in_aisle.toml\"]\nseeds = \"0..1\"\n";
        let bare = spec(&format!("{head}{grid}")).unwrap();
        let set = spec(&format!(
            "{head}[set]\n\"yielding.enabled\" = false\n\"camera_model.focal_error\" = 0.05\n{grid}"
        ))
        .unwrap();
        assert_eq!(set.set.len(), 2);
        let ids = |s: SweepSpec| -> Vec<String> {
            plan(s, crate::robot::Robot::default_path())
                .unwrap()
                .runs
                .into_iter()
                .map(|r| r.id)
                .collect()
        };
        let p = plan(set.clone(), crate::robot::Robot::default_path()).unwrap();
        assert_eq!(ids(bare), ids(set));
        let robot = load_robot(&p.robot, &p.spec.set).unwrap();
        assert!(!robot.yielding.enabled);
        assert_eq!(robot.truth.camera_model.focal_error, 0.05);
        // A key both set and swept, or one no file has, is refused by name.
        let e = spec(&format!(
            "{head}[set]\n\"perception.obstacle_sources\" = \"droid\"\n{grid}"
        ))
        .unwrap_err();
        assert_eq!(
            e.field.as_deref(),
            Some("set.\"perception.obstacle_sources\""),
            "{e}"
        );
        assert!(e.to_string().contains("both set and swept"), "{e}");
        let e = spec(&format!("{head}[set]\n\"camera.focal\" = 1\n")).unwrap_err();
        assert_eq!(e.field.as_deref(), Some("set.\"camera.focal\""), "{e}");
        assert_eq!(e.line, Some((4, 1)));
    }

    #[test]
    fn the_shipped_cluster_spec_plans_every_world() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR"));
        let s = SweepSpec::load(&root.join("deploy/sweeps/every_world.toml")).unwrap();
        let n = std::fs::read_dir(root.join("worlds")).unwrap().count();
        assert_eq!(s.worlds.len(), n);
        assert_eq!(s.seeds.len(), 20);
        let p = plan(s, crate::robot::Robot::default_path()).unwrap();
        assert_eq!(p.runs.len(), n * 20);
        // The Kubernetes Job's shard count is the one its pods are told.
        let job = std::fs::read_to_string(root.join("deploy/k8s/sweep-job.yaml")).unwrap();
        let field = |k: &str| {
            job.lines()
                .find_map(|l| l.trim().strip_prefix(k).map(|v| v.trim().to_string()))
                .unwrap()
        };
        let shards = job
            .lines()
            .map(str::trim)
            .skip_while(|l| *l != "- --shards")
            .nth(1)
            .unwrap()
            .trim_start_matches("- ")
            .trim_matches('"')
            .to_string();
        assert_eq!(field("completions:"), shards);
        assert_eq!(field("parallelism:"), shards);
        assert_eq!(field("completionMode:"), "Indexed");
        assert!(job.contains("/opt/agv/deploy/sweeps/every_world.toml"));
    }

    #[test]
    fn paths_normalise_lexically() {
        assert_eq!(normalise(Path::new("a/./b/../c")), PathBuf::from("a/c"));
        assert_eq!(normalise(Path::new("../x/./y")), PathBuf::from("../x/y"));
        assert_eq!(normalise(Path::new("./")), PathBuf::from("."));
    }
}
