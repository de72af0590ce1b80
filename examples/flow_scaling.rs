//! The seed's claim about propagating the corners' flow along a contour (§6): Hildreth's scheme
//! needs iterations growing with the square of the distance between corners, the wave–diffusion
//! scheme steps growing with the distance itself.
//!
//! The same contours for both: straight, open, of n edgels (50 to 5000) one pixel apart, a
//! translation's full flow known at the two corners at their ends and its normal flow along
//! them. Hildreth's sweeps run until every edgel is within 0.01 px of the true flow; the waves
//! run until they have died out (and the largest error is reported). Prints a table, fits the
//! exponents of iterations and wall time against n (log-log least squares), and writes the rows
//! as CSV for `benches/plot_flow_scaling.py`:
//!
//!     cargo run --release --example flow_scaling -- [--csv OUT.csv] [--max-hildreth N]
//!
//! Hildreth at 5000 edgels takes minutes (about 10^7 sweeps); `--max-hildreth` stops it earlier.

use std::time::Instant;

use agv::perception::edges::{Contour, Edgel, End};
use agv::perception::flow::{Hildreth, Measured, Propagation, WaveDiffusion};

/// One row of the table: edgels, Hildreth's sweeps and ms (if run), wave steps, ms, worst error.
type Row = (usize, Option<usize>, Option<f64>, usize, f64, f32);

fn contour(n: usize) -> Contour {
    let edgels: Vec<Edgel> = (0..n)
        .map(|i| Edgel {
            x: 10.0 + i as f32,
            y: 20.0,
            nx: 0.0,
            ny: 1.0,
            strength: 50.0,
        })
        .collect();
    Contour {
        arclength: (0..n).map(|i| i as f32).collect(),
        edgels,
        closed: false,
        ends: [End::Junction; 2],
    }
}

/// Least-squares slope of log y against log x.
fn exponent(pts: &[(f64, f64)]) -> f64 {
    let l: Vec<(f64, f64)> = pts.iter().map(|&(x, y)| (x.ln(), y.ln())).collect();
    let k = l.len() as f64;
    let (mx, my) = (
        l.iter().map(|p| p.0).sum::<f64>() / k,
        l.iter().map(|p| p.1).sum::<f64>() / k,
    );
    l.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum::<f64>()
        / l.iter().map(|p| (p.0 - mx).powi(2)).sum::<f64>()
}

fn main() -> Result<(), String> {
    let mut csv: Option<String> = None;
    let mut max_hildreth = 5000usize;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--csv" => csv = Some(args.next().ok_or("--csv needs a file")?),
            "--max-hildreth" => {
                max_hildreth = args
                    .next()
                    .and_then(|v| v.parse().ok())
                    .ok_or("--max-hildreth needs a number of edgels")?
            }
            other => return Err(format!("unknown argument `{other}`")),
        }
    }
    let (u, v) = (0.6f32, -0.35f32);
    let lengths = [50usize, 100, 200, 500, 1000, 2000, 5000];
    let mut rows: Vec<Row> = Vec::new();
    println!(
        "| edgels | Hildreth sweeps | Hildreth ms | wave steps | wave ms | wave worst error px |"
    );
    println!("| --- | --- | --- | --- | --- | --- |");
    for &n in &lengths {
        let c = contour(n);
        let normal: Vec<f32> = c.edgels.iter().map(|e| e.nx * u + e.ny * v).collect();
        let fixed = [(0usize, (u, v)), (n - 1, (u, v))];
        let err = |mu: &[(f32, f32)]| {
            mu.iter()
                .map(|m| (m.0 - u).hypot(m.1 - v))
                .fold(0.0f32, f32::max)
        };
        let err64 = |mu: &[(f64, f64)]| {
            let (u, v) = (u as f64, v as f64);
            mu.iter()
                .map(|m| (m.0 - u).powi(2) + (m.1 - v).powi(2))
                .fold(0.0f64, f64::max)
                .sqrt()
        };
        let wave = WaveDiffusion::default();
        // The wave's time: the median of a few runs (one is a few milliseconds at most).
        let mut wave_ms = Vec::new();
        let mut out = (Vec::new(), 0);
        for _ in 0..5 {
            let t = Instant::now();
            out = wave.propagate(&c, Measured::normal(&normal), &fixed);
            wave_ms.push(t.elapsed().as_secs_f64() * 1e3);
        }
        wave_ms.sort_by(f64::total_cmp);
        let (wflow, steps) = out;
        let wworst = err(&wflow);
        let (sweeps, hms) = if n <= max_hildreth {
            let h = Hildreth {
                max_iterations: usize::MAX,
                ..Hildreth::default()
            };
            let t = Instant::now();
            let (_, it) = h.sweep(&c, &normal, &fixed, |mu, _| err64(mu) < 0.01);
            (Some(it), Some(t.elapsed().as_secs_f64() * 1e3))
        } else {
            (None, None)
        };
        let show = |x: Option<f64>, p: usize| x.map_or("-".to_string(), |v| format!("{v:.p$}"));
        println!(
            "| {n} | {} | {} | {steps} | {:.3} | {wworst:.5} |",
            sweeps.map_or("-".into(), |s| s.to_string()),
            show(hms, 1),
            wave_ms[2]
        );
        rows.push((n, sweeps, hms, steps, wave_ms[2], wworst));
    }
    let fit = |f: &dyn Fn(&Row) -> Option<f64>| {
        let pts: Vec<(f64, f64)> = rows
            .iter()
            .filter_map(|r| Some((r.0 as f64, f(r)?)))
            .collect();
        exponent(&pts)
    };
    println!(
        "exponents against edgels: Hildreth sweeps {:.2}, time {:.2}; wave steps {:.2}, time {:.2}",
        fit(&|r| r.1.map(|s| s as f64)),
        fit(&|r| r.2),
        fit(&|r| Some(r.3 as f64)),
        fit(&|r| Some(r.4)),
    );
    if let Some(p) = csv {
        let mut text =
            String::from("edgels,hildreth_sweeps,hildreth_ms,wave_steps,wave_ms,wave_worst_px\n");
        for (n, s, h, w, wm, we) in &rows {
            text += &format!(
                "{n},{},{},{w},{wm:.4},{we:.6}\n",
                s.map_or(String::new(), |s| s.to_string()),
                h.map_or(String::new(), |h| format!("{h:.3}"))
            );
        }
        std::fs::write(&p, text).map_err(|e| format!("{p}: cannot write: {e}"))?;
        println!("rows written to {p}");
    }
    Ok(())
}
