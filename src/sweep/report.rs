//! `agv sweep-report`: the shards of a sweep merged, and what a reader wants of them: the
//! success rate with a confidence interval, collisions, failures grouped by reason, the
//! figures' percentiles, all per world and per override value, plots of each figure against
//! each swept parameter, and the failing runs with the command that repeats each one alone.

use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write as _;
use std::path::Path;

use serde_json::{Value, json};

use super::overrides::shell_word;
use super::plot::{self, XAxis};
use super::results::{RunResult, read_results};

/// The results of a sweep's folder, merged.
#[derive(Debug, Clone, Default)]
pub struct Merged {
    /// Every run's result once, by world (in the plan's order), overrides, then seed.
    pub results: Vec<RunResult>,
    /// Runs the plan (`sweep.json`) holds, when there is one.
    pub planned: Option<usize>,
    /// Ids of planned runs with no result yet.
    pub missing: Vec<String>,
    /// Results of runs no longer in the plan (the spec changed), left out.
    pub unplanned: usize,
    /// The robot file of the plan.
    pub robot: Option<String>,
    /// The plan's `[set]`: what every run took before its own overrides.
    pub set: BTreeMap<String, Value>,
    /// The swept keys, in the plan's order.
    pub grid: Vec<(String, Vec<Value>)>,
    /// Ids found twice with different results (two builds wrote into one folder?).
    pub conflicts: Vec<String>,
    /// The results files read.
    pub files: Vec<String>,
    /// Per run id, the keys of its overrides that change a file (from the plan; absent
    /// without one, where every override counts).
    pub varied: BTreeMap<String, Vec<String>>,
}

/// Read every `results-*.jsonl` of `dir` (and its `sweep.json`, when it is there).
pub fn merge(dir: &Path) -> Result<Merged, String> {
    let rd = std::fs::read_dir(dir)
        .map_err(|e| format!("{}: cannot list the sweep's folder: {e}", dir.display()))?;
    let mut files: Vec<std::path::PathBuf> = rd
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.starts_with("results-") && n.ends_with(".jsonl"))
        })
        .collect();
    files.sort();
    let plan: Option<Value> = match std::fs::read_to_string(dir.join("sweep.json")) {
        Ok(t) => Some(serde_json::from_str(&t).map_err(|e| {
            format!(
                "{}: not a sweep plan: {e}",
                dir.join("sweep.json").display()
            )
        })?),
        Err(_) => None,
    };
    if files.is_empty() && plan.is_none() {
        return Err(format!(
            "{}: no results-*.jsonl and no sweep.json here: is this the --out folder of `agv sweep`?",
            dir.display()
        ));
    }
    let mut by_id: BTreeMap<String, RunResult> = BTreeMap::new();
    let mut m = Merged::default();
    for f in &files {
        m.files.push(f.display().to_string());
        for r in read_results(f)?.0 {
            match by_id.get(&r.id) {
                Some(old) if old.deterministic() != r.deterministic() => {
                    m.conflicts.push(r.id.clone());
                }
                Some(_) => {}
                None => {
                    by_id.insert(r.id.clone(), r);
                }
            }
        }
    }
    let mut order: BTreeMap<String, usize> = BTreeMap::new();
    if let Some(p) = &plan {
        let runs = p["runs"].as_array().cloned().unwrap_or_default();
        m.planned = Some(runs.len());
        for (i, r) in runs.iter().enumerate() {
            if let Some(id) = r["id"].as_str() {
                order.insert(id.to_string(), i);
                if let Some(v) = r["varied"].as_array() {
                    m.varied.insert(
                        id.to_string(),
                        v.iter()
                            .filter_map(|k| k.as_str().map(str::to_string))
                            .collect(),
                    );
                }
                if !by_id.contains_key(id) {
                    m.missing.push(id.to_string());
                }
            }
        }
        m.robot = p["robot"].as_str().map(str::to_string);
        if let Some(s) = p["set"].as_object() {
            m.set = s.iter().map(|(k, v)| (k.clone(), v.clone())).collect();
        }
        if let Some(g) = p["grid"].as_object() {
            m.grid = g
                .iter()
                .map(|(k, v)| (k.clone(), v.as_array().cloned().unwrap_or_default()))
                .collect();
        }
        let before = by_id.len();
        by_id.retain(|id, _| order.contains_key(id));
        m.unplanned = before - by_id.len();
    } else {
        let mut keys: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
        for r in by_id.values() {
            for (k, v) in &r.overrides {
                keys.entry(k.clone()).or_default().insert(v.to_string());
            }
        }
        m.grid = keys
            .into_iter()
            .map(|(k, vs)| {
                let vals = vs
                    .iter()
                    .filter_map(|s| serde_json::from_str(s).ok())
                    .collect();
                (k, vals)
            })
            .collect();
    }
    let mut results: Vec<RunResult> = by_id.into_values().collect();
    results.sort_by_key(|r| {
        (
            order.get(&r.id).copied().unwrap_or(usize::MAX),
            r.world.clone(),
            serde_json::to_string(&r.overrides).unwrap_or_default(),
            r.seed,
        )
    });
    m.results = results;
    Ok(m)
}

/// Wilson's 95 % interval of a success rate of `k` in `n`.
pub fn wilson(k: usize, n: usize) -> (f64, f64) {
    if n == 0 {
        return (0.0, 1.0);
    }
    let (k, n, z) = (k as f64, n as f64, 1.959_964);
    let p = k / n;
    let d = 1.0 + z * z / n;
    let c = (p + z * z / (2.0 * n)) / d;
    let h = z / d * (p * (1.0 - p) / n + z * z / (4.0 * n * n)).sqrt();
    ((c - h).max(0.0), (c + h).min(1.0))
}

/// The figures the report summarises: a name with its unit, and how to read it off a result.
type Figure = (&'static str, fn(&RunResult) -> Option<f64>);

/// Every summarised figure.
pub const FIGURES: &[Figure] = &[
    ("time to goal (s)", |r| r.figures.as_ref()?.reached_at_s),
    ("declared at (s)", |r| r.figures.as_ref()?.declared_at_s),
    ("path (m)", |r| r.figures.as_ref().map(|f| f.path_m)),
    ("path efficiency", |r| r.figures.as_ref()?.path_efficiency),
    ("min clearance (m)", |r| r.figures.as_ref()?.min_clearance_m),
    ("collisions", |r| {
        r.figures.as_ref().map(|f| f.collisions as f64)
    }),
    ("position rms (m)", |r| r.figures.as_ref()?.position_rms_m),
    ("position max (m)", |r| r.figures.as_ref()?.position_max_m),
    ("heading rms (deg)", |r| r.figures.as_ref()?.heading_rms_deg),
    ("monitor stop (s)", |r| {
        r.figures.as_ref().map(|f| f.monitor_stop_s)
    }),
    ("false stops (share)", |r| {
        r.figures.as_ref().map(|f| f.monitor_false_stop_share)
    }),
    ("reflex fired", |r| {
        r.figures.as_ref().map(|f| f.reflex_fired as f64)
    }),
    ("yielded (s)", |r| r.figures.as_ref()?.yielded_s),
    ("pulled aside", |r| {
        r.figures.as_ref()?.pull_asides.map(f64::from)
    }),
    ("placement p50 (m)", |r| r.figures.as_ref()?.placement_p50_m),
    ("placement p90 (m)", |r| r.figures.as_ref()?.placement_p90_m),
    ("placed far (share)", |r| {
        r.figures.as_ref()?.placement_far_share
    }),
    ("wall time (s)", |r| Some(r.timing.wall_s)),
    ("real-time factor", |r| Some(r.timing.real_time_factor)),
    ("stereo (ms/frame)", |r| Some(r.timing.stereo_ms)),
    ("flow (ms/frame)", |r| Some(r.timing.flow_ms)),
    ("DROID (ms/frame)", |r| Some(r.timing.droid_ms)),
];

/// The figures plotted against each parameter.
const PLOTTED: &[&str] = &[
    "time to goal (s)",
    "min clearance (m)",
    "path efficiency",
    "position rms (m)",
    "heading rms (deg)",
    "monitor stop (s)",
    "placement p50 (m)",
    "wall time (s)",
];

/// The nearest-rank percentile `q` (0..100) of sorted values.
fn percentile(sorted: &[f64], q: f64) -> f64 {
    let k = ((q / 100.0) * sorted.len() as f64).ceil() as usize;
    sorted[k.clamp(1, sorted.len()) - 1]
}

fn stats(vals: &[f64]) -> Option<Value> {
    if vals.is_empty() {
        return None;
    }
    let mut v = vals.to_vec();
    v.sort_by(f64::total_cmp);
    Some(json!({
        "n": v.len(),
        "min": v[0],
        "p5": percentile(&v, 5.0),
        "p50": percentile(&v, 50.0),
        "p95": percentile(&v, 95.0),
        "max": v[v.len() - 1],
    }))
}

/// A reason with its numbers blanked, so that "collided 2 times" and "collided 3 times" group.
pub fn reason_kind(reason: &str) -> String {
    let mut out = String::new();
    let mut in_num = false;
    for c in reason.chars() {
        let numeric = c.is_ascii_digit() || (in_num && c == '.');
        if numeric {
            if !in_num {
                out.push('#');
            }
            in_num = true;
        } else {
            in_num = false;
            out.push(c);
        }
    }
    out
}

/// A group of runs (a world, or one value of one override): its counts.
fn group(label: &str, runs: &[&RunResult]) -> Value {
    let n = runs.len();
    let k = runs.iter().filter(|r| r.passed()).count();
    let (lo, hi) = wilson(k, n);
    let col: usize = runs
        .iter()
        .map(|r| r.figures.as_ref().map_or(0, |f| f.collisions))
        .sum();
    let fig = |name: &str| -> Vec<f64> {
        let f = FIGURES.iter().find(|f| f.0 == name).map(|f| f.1);
        runs.iter().filter_map(|r| f.and_then(|f| f(r))).collect()
    };
    let mut clear = fig("min clearance (m)");
    clear.sort_by(f64::total_cmp);
    json!({
        "label": label,
        "runs": n,
        "passed": k,
        "failed": n - k,
        "success_rate": if n > 0 { k as f64 / n as f64 } else { 0.0 },
        "ci95": [lo, hi],
        "collisions": col,
        "time_to_goal_s": stats(&fig("time to goal (s)")),
        "min_clearance_m": clear.first(),
        "wall_s": stats(&fig("wall time (s)")),
    })
}

/// The command that repeats one run alone, with a recording: the plan's robot file and
/// `[set]`, then the run's overrides.
pub fn reproduce(r: &RunResult, robot: Option<&str>, set: &BTreeMap<String, Value>) -> String {
    let mut cmd = String::from("agv");
    let default = crate::robot::Robot::default_path();
    if let Some(rb) = robot.filter(|rb| Path::new(rb) != default) {
        let _ = write!(cmd, " --robot {}", shell_word(rb));
    }
    let _ = write!(cmd, " run {} --seed {}", shell_word(&r.world_file), r.seed);
    for (k, v) in set.iter().chain(&r.overrides) {
        let value = serde_json::from_value::<toml::Value>(v.clone()).ok();
        match value.and_then(|v| super::Override::new(k, v).ok()) {
            Some(o) => {
                let _ = write!(cmd, " --set {}", o.as_set_arg());
            }
            None => {
                let _ = write!(cmd, " --set {}", shell_word(&format!("{k}={v}")));
            }
        }
    }
    let _ = write!(cmd, " --record {}.rrd", r.id);
    cmd
}

/// The report as JSON: `runs`, `passed`, `failed`, the rate and its interval, collisions,
/// failures by reason, groups per world and per override value, percentiles of every figure,
/// the failing runs with their commands, and every merged result.
pub fn summary(m: &Merged) -> Value {
    let all: Vec<&RunResult> = m.results.iter().collect();
    let mut doc = group("all", &all);
    let mut reasons: BTreeMap<String, Vec<String>> = BTreeMap::new();
    for r in all.iter().filter(|r| !r.passed()) {
        let kinds: BTreeSet<String> = r.reasons.iter().map(|s| reason_kind(s)).collect();
        for k in kinds {
            reasons.entry(k).or_default().push(r.id.clone());
        }
    }
    let mut by_reason: Vec<(String, Vec<String>)> = reasons.into_iter().collect();
    by_reason.sort_by(|a, b| b.1.len().cmp(&a.1.len()).then(a.0.cmp(&b.0)));
    let worlds: Vec<String> = {
        let mut seen = Vec::new();
        for r in &m.results {
            if !seen.contains(&r.world) {
                seen.push(r.world.clone());
            }
        }
        seen
    };
    let by_world: Vec<Value> = worlds
        .iter()
        .map(|w| {
            let runs: Vec<&RunResult> = all.iter().copied().filter(|r| &r.world == w).collect();
            group(w, &runs)
        })
        .collect();
    let mut by_override = serde_json::Map::new();
    for (k, values) in &m.grid {
        let groups: Vec<Value> = values
            .iter()
            .map(|v| {
                let runs: Vec<&RunResult> = all
                    .iter()
                    .copied()
                    .filter(|r| r.overrides.get(k) == Some(v))
                    .collect();
                group(&label(v), &runs)
            })
            .collect();
        by_override.insert(k.clone(), Value::Array(groups));
    }
    let mut percentiles = serde_json::Map::new();
    for (name, f) in FIGURES {
        let vals: Vec<f64> = all.iter().filter_map(|r| f(r)).collect();
        if let Some(s) = stats(&vals) {
            percentiles.insert(name.to_string(), s);
        }
    }
    let failing: Vec<Value> = all
        .iter()
        .filter(|r| !r.passed())
        .map(|r| {
            json!({
                "id": r.id,
                "reasons": r.reasons,
                "recording": r.recording,
                "command": reproduce(r, m.robot.as_deref(), &m.set),
            })
        })
        .collect();
    let mut slowest: Vec<&RunResult> = all.clone();
    slowest.sort_by(|a, b| b.timing.wall_s.total_cmp(&a.timing.wall_s));
    doc["planned"] = json!(m.planned);
    doc["missing"] = json!(m.missing.len());
    doc["unplanned"] = json!(m.unplanned);
    doc["conflicts"] = json!(m.conflicts);
    doc["runs_with_collisions"] = json!(
        all.iter()
            .filter(|r| r.figures.as_ref().is_some_and(|f| f.collisions > 0))
            .count()
    );
    doc["failures_by_reason"] = Value::Array(
        by_reason
            .iter()
            .map(|(k, ids)| json!({"reason": k, "runs": ids.len(), "ids": ids}))
            .collect(),
    );
    doc["by_world"] = Value::Array(by_world);
    doc["by_override"] = Value::Object(by_override);
    doc["percentiles"] = Value::Object(percentiles);
    doc["failing"] = Value::Array(failing);
    doc["slowest"] = Value::Array(
        slowest
            .iter()
            .take(5)
            .map(|r| json!({"id": r.id, "wall_s": r.timing.wall_s, "sim_time_s": r.figures.as_ref().map(|f| f.sim_time_s)}))
            .collect(),
    );
    doc["results"] = serde_json::to_value(&m.results).unwrap_or(Value::Null);
    doc
}

/// The percentiles of the figures, in the order of [`FIGURES`].
fn in_figure_order(doc: &Value) -> Vec<(&'static str, &Value)> {
    FIGURES
        .iter()
        .filter_map(|(name, _)| Some((*name, doc["percentiles"].get(*name)?)))
        .collect()
}

/// The strings of a JSON array (none when it is not one).
fn strs(v: &Value) -> Vec<&str> {
    v.as_array()
        .into_iter()
        .flatten()
        .filter_map(Value::as_str)
        .collect()
}

fn pct(v: &Value) -> String {
    format!("{:.1} %", v.as_f64().unwrap_or(0.0) * 100.0)
}

fn group_row(out: &mut String, g: &Value, width: usize) {
    let _ = writeln!(
        out,
        "  {:<width$} {:>5} {:>5} {:>8}  [{:>7}, {:>7}] {:>5}  {:>9}  {:>9}",
        g["label"].as_str().unwrap_or(""),
        g["runs"].to_string(),
        g["passed"].to_string(),
        pct(&g["success_rate"]),
        pct(&g["ci95"][0]),
        pct(&g["ci95"][1]),
        g["collisions"].to_string(),
        g["time_to_goal_s"]["p50"]
            .as_f64()
            .map_or("-".into(), |t| format!("{t:.1}")),
        g["min_clearance_m"]
            .as_f64()
            .map_or("-".into(), |t| format!("{t:.3}")),
    );
}

fn group_header(out: &mut String, what: &str, width: usize) {
    let _ = writeln!(
        out,
        "  {what:<width$} {:>5} {:>5} {:>8}  {:>18} {:>5}  {:>9}  {:>9}",
        "runs", "pass", "rate", "95 % interval", "coll.", "time p50", "min clear"
    );
}

/// The report as text, for the terminal.
pub fn render_text(doc: &Value) -> String {
    let mut out = String::new();
    let runs = doc["runs"].as_u64().unwrap_or(0);
    let _ = writeln!(
        out,
        "runs       {runs}{}",
        match doc["planned"].as_u64() {
            Some(p) if p != runs => format!(" of {p} planned ({} not run yet)", doc["missing"]),
            Some(_) => " (every planned run)".into(),
            None => String::new(),
        }
    );
    let _ = writeln!(
        out,
        "passed     {} ({}, 95 % interval {} to {}), failed {}",
        doc["passed"],
        pct(&doc["success_rate"]),
        pct(&doc["ci95"][0]),
        pct(&doc["ci95"][1]),
        doc["failed"]
    );
    let _ = writeln!(
        out,
        "collisions {} in {} run(s)",
        doc["collisions"], doc["runs_with_collisions"]
    );
    if let Some(c) = doc["conflicts"].as_array().filter(|c| !c.is_empty()) {
        let _ = writeln!(
            out,
            "warning    {} id(s) have two different results in this folder (first kept): {}",
            c.len(),
            c.iter()
                .filter_map(Value::as_str)
                .take(5)
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    if doc["unplanned"].as_u64().unwrap_or(0) > 0 {
        let _ = writeln!(
            out,
            "note       {} result(s) of runs no longer in the plan left out",
            doc["unplanned"]
        );
    }
    let _ = writeln!(out, "\nper world");
    let width = doc["by_world"]
        .as_array()
        .map(|a| {
            a.iter()
                .filter_map(|g| g["label"].as_str())
                .map(str::len)
                .max()
                .unwrap_or(5)
        })
        .unwrap_or(5)
        .max(8);
    group_header(&mut out, "world", width);
    for g in doc["by_world"].as_array().into_iter().flatten() {
        group_row(&mut out, g, width);
    }
    for (k, groups) in doc["by_override"].as_object().into_iter().flatten() {
        let _ = writeln!(out, "\nper {k}");
        group_header(&mut out, "value", width);
        for g in groups.as_array().into_iter().flatten() {
            group_row(&mut out, g, width);
        }
    }
    let _ = writeln!(
        out,
        "\nfigures over all runs (min / p5 / p50 / p95 / max, n)"
    );
    for (name, s) in in_figure_order(doc) {
        let f = |k: &str| s[k].as_f64().map_or("-".into(), |v| format!("{v:.3}"));
        let _ = writeln!(
            out,
            "  {name:<20} {} / {} / {} / {} / {}  ({})",
            f("min"),
            f("p5"),
            f("p50"),
            f("p95"),
            f("max"),
            s["n"]
        );
    }
    let _ = writeln!(out, "\nslowest runs (wall s)");
    for s in doc["slowest"].as_array().into_iter().flatten() {
        let _ = writeln!(
            out,
            "  {} {:.1} s",
            s["id"].as_str().unwrap_or(""),
            s["wall_s"].as_f64().unwrap_or(0.0)
        );
    }
    let reasons = doc["failures_by_reason"]
        .as_array()
        .cloned()
        .unwrap_or_default();
    if !reasons.is_empty() {
        let _ = writeln!(out, "\nfailures by reason");
        for g in &reasons {
            let ids: Vec<&str> = strs(&g["ids"]);
            let _ = writeln!(
                out,
                "  {:>4}  {}  (e.g. {})",
                g["runs"].to_string(),
                g["reason"].as_str().unwrap_or(""),
                ids.iter().take(3).copied().collect::<Vec<_>>().join(", ")
            );
        }
        let _ = writeln!(out, "\nfailing runs, each repeated alone by its command");
        for f in doc["failing"].as_array().into_iter().flatten() {
            let _ = writeln!(
                out,
                "  {}: {}\n    {}",
                f["id"].as_str().unwrap_or(""),
                strs(&f["reasons"]).join("; "),
                f["command"].as_str().unwrap_or("")
            );
        }
    }
    out
}

/// The swept parameters as plot axes: the world when there are several, then every grid key.
fn axes(m: &Merged) -> Vec<(String, Vec<Value>)> {
    let mut out = Vec::new();
    let mut worlds: Vec<Value> = Vec::new();
    for r in &m.results {
        let w = Value::String(r.world.clone());
        if !worlds.contains(&w) {
            worlds.push(w);
        }
    }
    if worlds.len() > 1 {
        out.push(("world".to_string(), worlds));
    }
    out.extend(m.grid.iter().filter(|(_, v)| !v.is_empty()).cloned());
    out
}

fn label(v: &Value) -> String {
    match v {
        Value::String(s) => s.clone(),
        v => v.to_string(),
    }
}

/// Every plot: (file stem, title, SVG). Per swept parameter, the success rate and each
/// plotted figure against it.
pub fn plots(m: &Merged) -> Result<Vec<(String, String, String)>, String> {
    let mut out = Vec::new();
    for (key, values) in axes(m) {
        let axis = XAxis::new(&key, values.iter().map(label).collect());
        let index = |r: &RunResult| -> Option<usize> {
            if key == "world" {
                values
                    .iter()
                    .position(|v| v.as_str() == Some(r.world.as_str()))
            } else {
                let v = r.overrides.get(&key)?;
                values.iter().position(|x| x == v)
            }
        };
        let slug: String = key
            .chars()
            .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
            .collect();
        let rates: Vec<(usize, f64, f64, f64)> = (0..values.len())
            .filter_map(|i| {
                let runs: Vec<&RunResult> =
                    m.results.iter().filter(|r| index(r) == Some(i)).collect();
                if runs.is_empty() {
                    return None;
                }
                let k = runs.iter().filter(|r| r.passed()).count();
                let (lo, hi) = wilson(k, runs.len());
                Some((i, k as f64 / runs.len() as f64, lo, hi))
            })
            .collect();
        out.push((
            format!("{slug}-success"),
            format!("success rate against {key}"),
            plot::success(&axis, &rates)?,
        ));
        for name in PLOTTED {
            let Some(f) = FIGURES.iter().find(|f| f.0 == *name).map(|f| f.1) else {
                continue;
            };
            let points: Vec<(usize, f64)> = m
                .results
                .iter()
                .filter_map(|r| Some((index(r)?, f(r)?)))
                .collect();
            if points.is_empty() {
                continue;
            }
            let fslug: String = name
                .split(" (")
                .next()
                .unwrap_or(name)
                .chars()
                .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
                .collect();
            out.push((
                format!("{slug}-{fslug}"),
                format!("{name} against {key}"),
                plot::scatter(&axis, name, &points)?,
            ));
        }
    }
    Ok(out)
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// The report as one self-contained HTML page: the text report's tables, then every plot.
pub fn render_html(doc: &Value, plots: &[(String, String, String)], title: &str) -> String {
    let mut h = String::new();
    let _ = write!(
        h,
        "<!doctype html>\n<html><head><meta charset=\"utf-8\"><title>{t}</title>\n<style>body{{font-family:sans-serif;margin:2em;max-width:1100px}}table{{border-collapse:collapse;margin:1em 0}}td,th{{border:1px solid #ccc;padding:3px 8px;text-align:right}}td:first-child,th:first-child{{text-align:left}}.fail{{color:#b00}}code{{font-size:90%}}.plots{{display:flex;flex-wrap:wrap;gap:8px}}</style></head><body>\n<h1>{t}</h1>\n",
        t = esc(title)
    );
    let _ = writeln!(
        h,
        "<p><b>{}</b> runs, <b>{}</b> passed ({}; 95 % interval {} to {}), <b>{}</b> failed, {} collision(s) in {} run(s).{}</p>",
        doc["runs"],
        doc["passed"],
        pct(&doc["success_rate"]),
        pct(&doc["ci95"][0]),
        pct(&doc["ci95"][1]),
        doc["failed"],
        doc["collisions"],
        doc["runs_with_collisions"],
        match doc["missing"].as_u64() {
            Some(n) if n > 0 => format!(" {n} planned run(s) have no result yet."),
            _ => String::new(),
        }
    );
    let table = |h: &mut String, name: &str, groups: &Value| {
        let _ = writeln!(
            h,
            "<table><tr><th>{}</th><th>runs</th><th>passed</th><th>rate</th><th>95 % interval</th><th>collisions</th><th>time to goal p50 (s)</th><th>min clearance (m)</th></tr>",
            esc(name)
        );
        for g in groups.as_array().into_iter().flatten() {
            let cls = if g["failed"].as_u64().unwrap_or(0) > 0 {
                " class=\"fail\""
            } else {
                ""
            };
            let _ = writeln!(
                h,
                "<tr{cls}><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{} – {}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
                esc(g["label"].as_str().unwrap_or("")),
                g["runs"],
                g["passed"],
                pct(&g["success_rate"]),
                pct(&g["ci95"][0]),
                pct(&g["ci95"][1]),
                g["collisions"],
                g["time_to_goal_s"]["p50"]
                    .as_f64()
                    .map_or("-".into(), |t| format!("{t:.1}")),
                g["min_clearance_m"]
                    .as_f64()
                    .map_or("-".into(), |t| format!("{t:.3}")),
            );
        }
        h.push_str("</table>\n");
    };
    h.push_str("<h2>Per world</h2>\n");
    table(&mut h, "world", &doc["by_world"]);
    for (k, groups) in doc["by_override"].as_object().into_iter().flatten() {
        let _ = writeln!(h, "<h2>Per <code>{}</code></h2>", esc(k));
        table(&mut h, "value", groups);
    }
    h.push_str("<h2>Figures over all runs</h2>\n<table><tr><th>figure</th><th>n</th><th>min</th><th>p5</th><th>p50</th><th>p95</th><th>max</th></tr>\n");
    for (name, s) in in_figure_order(doc) {
        let f = |k: &str| s[k].as_f64().map_or("-".into(), |v| format!("{v:.3}"));
        let _ = writeln!(
            h,
            "<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
            esc(name),
            s["n"],
            f("min"),
            f("p5"),
            f("p50"),
            f("p95"),
            f("max")
        );
    }
    h.push_str("</table>\n");
    let reasons = doc["failures_by_reason"]
        .as_array()
        .cloned()
        .unwrap_or_default();
    if !reasons.is_empty() {
        h.push_str("<h2>Failures by reason</h2>\n<table><tr><th>reason</th><th>runs</th></tr>\n");
        for g in &reasons {
            let _ = writeln!(
                h,
                "<tr><td>{}</td><td>{}</td></tr>",
                esc(g["reason"].as_str().unwrap_or("")),
                g["runs"]
            );
        }
        h.push_str("</table>\n<h2>Failing runs</h2>\n<ul>\n");
        for f in doc["failing"].as_array().into_iter().flatten() {
            let reasons: Vec<&str> = strs(&f["reasons"]);
            let _ = writeln!(
                h,
                "<li><b>{}</b>: {}<br><code>{}</code>{}</li>",
                esc(f["id"].as_str().unwrap_or("")),
                esc(&reasons.join("; ")),
                esc(f["command"].as_str().unwrap_or("")),
                f["recording"].as_str().map_or(String::new(), |r| format!(
                    " (recording <code>{}</code>)",
                    esc(r)
                ))
            );
        }
        h.push_str("</ul>\n");
    }
    if !plots.is_empty() {
        h.push_str("<h2>Plots</h2>\n<div class=\"plots\">\n");
        for (_, title, svg) in plots {
            let _ = writeln!(h, "<figure title=\"{}\">{svg}</figure>", esc(title));
        }
        h.push_str("</div>\n");
    }
    h.push_str("</body></html>\n");
    h
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wilson_intervals_match_published_values() {
        // 8 of 10: Wilson 95 % is 0.490 to 0.943 (Newcombe 1998, table I style figures).
        let (lo, hi) = wilson(8, 10);
        assert!(
            (lo - 0.4902).abs() < 1e-3 && (hi - 0.9433).abs() < 1e-3,
            "{lo} {hi}"
        );
        let (lo, hi) = wilson(20, 20);
        assert!((lo - 0.8389).abs() < 1e-3 && hi == 1.0, "{lo} {hi}");
        assert_eq!(wilson(0, 0), (0.0, 1.0));
    }

    #[test]
    fn reasons_group_by_their_words() {
        assert_eq!(
            reason_kind("collided 2 times (at 12.5 s)"),
            reason_kind("collided 3 times (at 7.25 s)")
        );
        assert_ne!(reason_kind("collided 2 times"), reason_kind("reached late"));
        let p = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0];
        assert_eq!(percentile(&p, 50.0), 5.0);
        assert_eq!(percentile(&p, 95.0), 10.0);
        assert_eq!(percentile(&p, 5.0), 1.0);
    }
}
