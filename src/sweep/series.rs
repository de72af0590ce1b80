//! A sweep reported by series (`agv sweep-report DIR --series KEY`): every other swept key
//! against the chosen one, one line per value of the series (the obstacle sources, say), on
//! the runs that vary that key alone (the others at the files' own values); and a table of the
//! runs that vary several at once. For studies run one factor at a time, as the calibration
//! study of `docs/CALIBRATION.md`.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use serde_json::Value;

use super::plot::{self, XAxis};
use super::report::{Merged, wilson};
use super::results::RunResult;

/// The series' plots, (file stem, title, SVG), and its tables as Markdown.
pub struct SeriesReport {
    /// Per other key: success rate, and the median placement error, against it.
    pub plots: Vec<(String, String, String)>,
    /// The tables, one per other key and one of the runs varying several.
    pub markdown: String,
}

fn label(v: &Value) -> String {
    match v {
        Value::String(s) => s.clone(),
        v => v.to_string(),
    }
}

fn slug(s: &str) -> String {
    s.chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
        .collect()
}

fn median(mut v: Vec<f64>) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    Some(0.5 * (v[(n - 1) / 2] + v[n / 2]))
}

/// The table row of some runs: passed of n with the interval, collisions, the worst false-stop
/// share, the least clearance, the median of the runs' median and 90th-percentile placement.
fn row(runs: &[&RunResult]) -> String {
    let n = runs.len();
    let k = runs.iter().filter(|r| r.passed()).count();
    let (lo, hi) = wilson(k, n);
    let figs: Vec<_> = runs.iter().filter_map(|r| r.figures.as_ref()).collect();
    let coll: usize = figs.iter().map(|f| f.collisions).sum();
    let false_stop = figs
        .iter()
        .map(|f| f.monitor_false_stop_share)
        .fold(0.0f64, f64::max);
    let clear = figs
        .iter()
        .filter_map(|f| f.min_clearance_m)
        .fold(f64::INFINITY, f64::min);
    let p50 = median(figs.iter().filter_map(|f| f.placement_p50_m).collect());
    let p90 = median(figs.iter().filter_map(|f| f.placement_p90_m).collect());
    let m = |v: Option<f64>| v.map_or_else(|| "-".into(), |x| format!("{x:.3}"));
    format!(
        "{k}/{n} ({:.0} %, {:.0}–{:.0}) | {coll} | {:.1} % | {} | {} | {} |",
        100.0 * k as f64 / n.max(1) as f64,
        100.0 * lo,
        100.0 * hi,
        100.0 * false_stop,
        if clear.is_finite() {
            format!("{clear:.3}")
        } else {
            "-".into()
        },
        m(p50),
        m(p90),
    )
}

const HEADER: &str = "passed (95 % interval) | collisions | worst false stops | least clearance (m) | placement p50 (m) | placement p90 (m) |";

/// The report of `m` by the series `key`; with `split` (another swept key, or `world`), every
/// table and plot once per value of that too, and a run varying it counts as varying nothing
/// else (so a key a world file sets, as `closed_door` sets the reflex, is compared like the
/// others' runs instead of falling out of the one-at-a-time tables).
pub fn series(m: &Merged, key: &str, split: Option<&str>) -> Result<SeriesReport, String> {
    let keys = || {
        m.grid
            .iter()
            .map(|(k, _)| k.as_str())
            .collect::<Vec<_>>()
            .join(", ")
    };
    let Some((_, svalues)) = m.grid.iter().find(|(k, _)| k == key) else {
        return Err(format!(
            "--series {key}: not a swept key of this sweep; its keys are: {}",
            keys()
        ));
    };
    // The split's values and each run's place among them: a swept key's values, or the worlds
    // in the order their results come.
    let split_values: Vec<Value> = match split {
        None => vec![Value::Null],
        Some(s) if s == key => {
            return Err(format!(
                "--split {s}: the series itself; split by another key"
            ));
        }
        Some("world") => {
            let mut w: Vec<Value> = Vec::new();
            for r in &m.results {
                let v = Value::String(r.world.clone());
                if !w.contains(&v) {
                    w.push(v);
                }
            }
            w
        }
        Some(s) => match m.grid.iter().find(|(k, _)| k == s) {
            Some((_, v)) => v.clone(),
            None => {
                return Err(format!(
                    "--split {s}: not a swept key of this sweep nor `world`; its keys are: {}",
                    keys()
                ));
            }
        },
    };
    let split_of = |r: &RunResult| -> Option<usize> {
        match split {
            None => Some(0),
            Some("world") => split_values
                .iter()
                .position(|v| v.as_str() == Some(r.world.as_str())),
            Some(s) => {
                let v = r.overrides.get(s)?;
                split_values.iter().position(|x| x == v)
            }
        }
    };
    let free = |v: &String| v == key || Some(v.as_str()) == split;
    let varied = |r: &RunResult| -> Vec<String> {
        m.varied
            .get(&r.id)
            .cloned()
            .unwrap_or_else(|| r.overrides.keys().cloned().collect())
    };
    let sindex = |r: &RunResult| -> Option<usize> {
        let v = r.overrides.get(key)?;
        svalues.iter().position(|x| x == v)
    };
    // A table's split column, and a plot's or line's name for a split value.
    let split_col = split.map(|s| format!(" `{s}` |")).unwrap_or_default();
    let split_cell = |i: usize| {
        split
            .map(|_| format!(" {} |", label(&split_values[i])))
            .unwrap_or_default()
    };
    let rule = format!(
        "|---|---|{}---|---|---|---|---|---|",
        if split.is_some() { "---|" } else { "" }
    );
    let mut plots = Vec::new();
    let mut md = String::new();
    let _ = writeln!(
        md,
        "Runs by `{key}`{} ({} results). Each table holds the runs that vary its key alone (the other keys at the files' own values{}); passed with Wilson's 95 % interval; least clearance over the runs; placement: the median over the runs of each run's median and 90th percentile distance, along the ray from where the camera truly was, between each obstacle point sent to the map and the first true surface.\n",
        split.map(|s| format!(" and `{s}`")).unwrap_or_default(),
        m.results.len(),
        split
            .map(|s| format!("; `{s}` at each of its values"))
            .unwrap_or_default(),
    );
    for (k, values) in m
        .grid
        .iter()
        .filter(|(k, _)| k != key && Some(k.as_str()) != split)
    {
        let of_k: Vec<&RunResult> = m
            .results
            .iter()
            .filter(|r| {
                r.overrides.contains_key(k)
                    && varied(r).iter().all(|v| v == k || free(v))
                    && sindex(r).is_some()
                    && split_of(r).is_some()
            })
            .collect();
        if of_k.is_empty() {
            continue;
        }
        let axis = XAxis::new(k, values.iter().map(label).collect());
        let kindex = |r: &RunResult| values.iter().position(|x| Some(x) == r.overrides.get(k));
        let _ = writeln!(md, "### `{k}`\n\n| `{k}` |{split_col} `{key}` | {HEADER}");
        let _ = writeln!(md, "{rule}");
        for (pi, pv) in split_values.iter().enumerate() {
            let mut success = Vec::new();
            let mut placement = Vec::new();
            for (si, sv) in svalues.iter().enumerate() {
                let mut rates = Vec::new();
                let mut place = Vec::new();
                for (ki, kv) in values.iter().enumerate() {
                    let runs: Vec<&RunResult> = of_k
                        .iter()
                        .copied()
                        .filter(|r| {
                            split_of(r) == Some(pi)
                                && sindex(r) == Some(si)
                                && kindex(r) == Some(ki)
                        })
                        .collect();
                    if runs.is_empty() {
                        continue;
                    }
                    let pass = runs.iter().filter(|r| r.passed()).count();
                    rates.push((ki, pass as f64 / runs.len() as f64));
                    if let Some(p) = median(
                        runs.iter()
                            .filter_map(|r| r.figures.as_ref()?.placement_p50_m)
                            .collect(),
                    ) {
                        place.push((ki, p));
                    }
                    let _ = writeln!(
                        md,
                        "| {} |{} {} | {}",
                        label(kv),
                        split_cell(pi),
                        label(sv),
                        row(&runs)
                    );
                }
                success.push((label(sv), rates));
                placement.push((label(sv), place));
            }
            if success.iter().all(|s| s.1.is_empty()) {
                continue;
            }
            // With a split, each value's plots are their own files: `...-success-reflex-true`.
            let (stem, of) = match split {
                Some(s) => (
                    format!("-{}-{}", slug(s), slug(&label(pv))),
                    format!(", {s} = {}", label(pv)),
                ),
                None => (String::new(), String::new()),
            };
            // The x axis names k; with a split, the caption names the split's value instead
            // (both would not fit).
            let caption = |what: &str| match split {
                Some(s) => format!("{what}, {s} = {}", label(pv)),
                None => format!("{what} against {k}"),
            };
            plots.push((
                format!("series-{}-{}-success{stem}", slug(key), slug(k)),
                format!("success rate against {k}, by {key}{of}"),
                plot::lines(
                    &axis,
                    &caption("success rate"),
                    "passed",
                    Some(0.0..1.05),
                    &success,
                )?,
            ));
            if placement.iter().any(|s| !s.1.is_empty()) {
                plots.push((
                    format!("series-{}-{}-placement{stem}", slug(key), slug(k)),
                    format!("placement error against {k}, by {key}{of}"),
                    plot::lines(
                        &axis,
                        &caption("placement p50"),
                        "median distance to the true surface (m)",
                        None,
                        &placement,
                    )?,
                ));
            }
        }
        md.push('\n');
    }
    // The runs that vary several keys at once, by what they vary.
    let mut combos: BTreeMap<String, Vec<&RunResult>> = BTreeMap::new();
    for r in &m.results {
        let v = varied(r);
        if sindex(r).is_none() || split_of(r).is_none() || v.iter().filter(|x| !free(x)).count() < 2
        {
            continue;
        }
        let mut parts: Vec<String> = v
            .iter()
            .filter(|x| !free(x))
            .filter_map(|x| Some(format!("{x} = {}", label(r.overrides.get(x)?))))
            .collect();
        parts.sort();
        combos.entry(parts.join(", ")).or_default().push(r);
    }
    if !combos.is_empty() {
        let _ = writeln!(
            md,
            "### Several at once\n\n| varied |{split_col} `{key}` | {HEADER}\n{rule}"
        );
        for (what, runs) in &combos {
            for pi in 0..split_values.len() {
                for (si, sv) in svalues.iter().enumerate() {
                    let rs: Vec<&RunResult> = runs
                        .iter()
                        .copied()
                        .filter(|r| split_of(r) == Some(pi) && sindex(r) == Some(si))
                        .collect();
                    if !rs.is_empty() {
                        let _ = writeln!(
                            md,
                            "| {what} |{} {} | {}",
                            split_cell(pi),
                            label(sv),
                            row(&rs)
                        );
                    }
                }
            }
        }
        md.push('\n');
    }
    Ok(SeriesReport {
        plots,
        markdown: md,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    /// The calibration study's kept runs, merged with its plan as `agv sweep-report` does.
    fn study() -> Merged {
        let root = Path::new(env!("CARGO_MANIFEST_DIR"));
        let spec =
            super::super::SweepSpec::load(&root.join("deploy/sweeps/calibration.toml")).unwrap();
        let p = super::super::plan(spec, crate::robot::Robot::default_path()).unwrap();
        let kept =
            std::fs::read_to_string(root.join("docs/calibration/runs/results-0.jsonl")).unwrap();
        Merged {
            results: kept
                .lines()
                .map(|l| serde_json::from_str(l).unwrap())
                .collect(),
            grid: p
                .spec
                .grid
                .iter()
                .map(|(k, v)| {
                    (
                        k.clone(),
                        v.iter().map(|x| serde_json::to_value(x).unwrap()).collect(),
                    )
                })
                .collect(),
            varied: p
                .runs
                .iter()
                .map(|r| (r.id.clone(), r.varied.clone()))
                .collect(),
            ..Merged::default()
        }
    }

    /// The runs counted in each row of a table (`k/n` in its passed column).
    fn counts(md: &str, table: &str) -> Vec<usize> {
        let at = md.find(&format!("### `{table}`")).unwrap();
        md[at..]
            .lines()
            .skip(4)
            .take_while(|l| l.starts_with('|'))
            .map(|l| {
                let passed = l
                    .split('|')
                    .find(|c| c.contains(" (") && c.contains('/'))
                    .unwrap();
                passed
                    .split('/')
                    .nth(1)
                    .unwrap()
                    .split(' ')
                    .next()
                    .unwrap()
                    .parse()
                    .unwrap()
            })
            .collect()
    }

    #[test]
    fn a_split_keeps_the_runs_of_a_world_that_sets_the_split_key_itself() {
        let m = study();
        // closed_door's world file sets the reflex on, so its reflex-on runs vary nothing and
        // the other worlds' vary the reflex either way: by the series alone, a one-error table
        // holds closed_door's 5 seeds and nothing else.
        let alone = series(&m, "perception.obstacle_sources", None).unwrap();
        let n = counts(&alone.markdown, "camera_model.baseline_error");
        assert_eq!(n.len(), 3 * 4);
        assert!(n.iter().all(|&n| n == 5), "{n:?}");
        // Split by the reflex, each row holds its three worlds' five seeds: 3 levels x 4
        // pipelines x 2 reflex settings.
        let split = series(&m, "perception.obstacle_sources", Some("perception.reflex")).unwrap();
        let n = counts(&split.markdown, "camera_model.baseline_error");
        assert_eq!(n.len(), 3 * 4 * 2);
        assert!(n.iter().all(|&n| n == 15), "{n:?}");
        // One success and one placement plot per error kind and reflex setting.
        assert_eq!(split.plots.len(), 6 * 2 * 2);
        assert!(split.plots.iter().any(|(stem, _, _)| stem
            == "series-perception_obstacle_sources-camera_model_baseline_error-success-perception_reflex-true"));
        // By world: every row one world's 5 seeds.
        let worlds = series(&m, "perception.obstacle_sources", Some("world")).unwrap();
        let n = counts(&worlds.markdown, "camera_model.focal_error");
        assert!(!n.is_empty() && n.iter().all(|&n| n == 5), "{n:?}");
        // A split by the series itself, or by a key the sweep did not vary, is refused by name.
        let e = series(
            &m,
            "perception.obstacle_sources",
            Some("perception.obstacle_sources"),
        );
        assert!(e.is_err_and(|e| e.contains("the series itself")));
        let e = series(
            &m,
            "perception.obstacle_sources",
            Some("perception.detector"),
        );
        assert!(e.is_err_and(|e| e.contains("not a swept key")));
    }
}
