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

/// The report of `m` by the series `key`.
pub fn series(m: &Merged, key: &str) -> Result<SeriesReport, String> {
    let Some((_, svalues)) = m.grid.iter().find(|(k, _)| k == key) else {
        return Err(format!(
            "--series {key}: not a swept key of this sweep; its keys are: {}",
            m.grid
                .iter()
                .map(|(k, _)| k.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        ));
    };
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
    let mut plots = Vec::new();
    let mut md = String::new();
    let _ = writeln!(
        md,
        "Runs by `{key}` ({} results). Each table holds the runs that vary its key alone (the other keys at the files' own values); passed with Wilson's 95 % interval; least clearance over the runs; placement: the median over the runs of each run's median and 90th percentile distance, along the ray from where the camera truly was, between each obstacle point sent to the map and the first true surface.\n",
        m.results.len()
    );
    for (k, values) in m.grid.iter().filter(|(k, _)| k != key) {
        let of_k: Vec<&RunResult> = m
            .results
            .iter()
            .filter(|r| {
                r.overrides.contains_key(k)
                    && varied(r).iter().all(|v| v == k || v == key)
                    && sindex(r).is_some()
            })
            .collect();
        if of_k.is_empty() {
            continue;
        }
        let axis = XAxis::new(k, values.iter().map(label).collect());
        let kindex = |r: &RunResult| values.iter().position(|x| Some(x) == r.overrides.get(k));
        let _ = writeln!(md, "### `{k}`\n\n| `{k}` | `{key}` | {HEADER}");
        let _ = writeln!(md, "|---|---|---|---|---|---|---|---|");
        let mut success = Vec::new();
        let mut placement = Vec::new();
        for (si, sv) in svalues.iter().enumerate() {
            let mut rates = Vec::new();
            let mut place = Vec::new();
            for (ki, kv) in values.iter().enumerate() {
                let runs: Vec<&RunResult> = of_k
                    .iter()
                    .copied()
                    .filter(|r| sindex(r) == Some(si) && kindex(r) == Some(ki))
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
                let _ = writeln!(md, "| {} | {} | {}", label(kv), label(sv), row(&runs));
            }
            success.push((label(sv), rates));
            placement.push((label(sv), place));
        }
        md.push('\n');
        plots.push((
            format!("series-{}-{}-success", slug(key), slug(k)),
            format!("success rate against {k}, by {key}"),
            plot::lines(
                &axis,
                &format!("success rate against {k}"),
                "passed",
                Some(0.0..1.05),
                &success,
            )?,
        ));
        if placement.iter().any(|s| !s.1.is_empty()) {
            plots.push((
                format!("series-{}-{}-placement", slug(key), slug(k)),
                format!("placement error against {k}, by {key}"),
                plot::lines(
                    &axis,
                    &format!("placement p50 against {k}"),
                    "median distance to the true surface (m)",
                    None,
                    &placement,
                )?,
            ));
        }
    }
    // The runs that vary several keys at once, by what they vary.
    let mut combos: BTreeMap<String, Vec<&RunResult>> = BTreeMap::new();
    for r in &m.results {
        let v = varied(r);
        if sindex(r).is_none() || v.iter().filter(|x| *x != key).count() < 2 {
            continue;
        }
        let mut parts: Vec<String> = v
            .iter()
            .filter(|x| *x != key)
            .filter_map(|x| Some(format!("{x} = {}", label(r.overrides.get(x)?))))
            .collect();
        parts.sort();
        combos.entry(parts.join(", ")).or_default().push(r);
    }
    if !combos.is_empty() {
        let _ = writeln!(
            md,
            "### Several at once\n\n| varied | `{key}` | {HEADER}\n|---|---|---|---|---|---|---|---|"
        );
        for (what, runs) in &combos {
            for (si, sv) in svalues.iter().enumerate() {
                let rs: Vec<&RunResult> = runs
                    .iter()
                    .copied()
                    .filter(|r| sindex(r) == Some(si))
                    .collect();
                if !rs.is_empty() {
                    let _ = writeln!(md, "| {what} | {} | {}", label(sv), row(&rs));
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
