//! Where the motion segmentation's false moving objects come from: drive a world with
//! `run::live::Live` and, for every processed frame, sort each corner found moving by the truth
//! (on a mover or not), print their figures, and draw frames with false objects as PNGs (the
//! left image; green: moving corners on a mover, red: on nothing, a line to where the static
//! prediction put it; yellow circles: false objects).
//!
//! `cargo run --example motion_probe -- worlds/crossing_trolley.toml 0 /tmp/probe`

use agv::robot::Robot;
use agv::run::RunOptions;
use agv::run::live::Live;
use agv::world::World;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let world_path = args
        .get(1)
        .cloned()
        .unwrap_or("worlds/crossing_trolley.toml".into());
    let seed: u64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(0);
    let out = PathBuf::from(args.get(3).cloned().unwrap_or("/tmp/probe".into()));
    let max_png: usize = args.get(4).and_then(|s| s.parse().ok()).unwrap_or(12);
    std::fs::create_dir_all(&out).unwrap();
    let robot = Robot::load(&Robot::default_path()).unwrap();
    let world = World::load(Path::new(&world_path)).unwrap();
    let opts = RunOptions {
        seed,
        ..RunOptions::default()
    };
    let mut live = Live::new(&world, &robot, &opts).unwrap();
    let step_hz = live.step_hz();
    let mut images: BTreeMap<u64, Vec<u8>> = BTreeMap::new();
    let (mut frames, mut tested, mut true_c, mut false_c) = (0u64, 0u64, 0u64, 0u64);
    let (mut false_obj, mut true_obj) = (0u64, 0u64);
    let mut written = 0usize;
    // Per false corner: residual, range.
    let mut false_rows: Vec<(f64, f64)> = Vec::new();
    let mut true_rows: Vec<(f64, f64)> = Vec::new();
    let (mut w, mut h) = (0u32, 0u32);
    let mut corrections: Vec<[f64; 2]> = Vec::new();
    while !live.settled() && live.time() < 45.0 {
        live.tick().unwrap();
        if let Some(p) = live.take_pair() {
            w = p.width;
            h = p.height;
            images.insert(p.step, p.left);
        }
        let Some(rep) = live.last() else { continue };
        let vis = rep.vision.clone();
        for v in &vis {
            let Some(seg) = &v.motion else { continue };
            frames += 1;
            tested += seg.tested as u64;
            corrections.push(seg.correction);
            let t_now = v.step as f64 / step_hz;
            let then = t_now - v.frame_dt;
            let movers = &live.world().movers;
            let on_mover = |p: [f64; 2]| {
                movers.iter().any(|m| {
                    let q = m.pose_at(then);
                    let reach = m.solid.half[0].hypot(m.solid.half[1]) + 0.3;
                    (p[0] - q.x).hypot(p[1] - q.y) <= reach
                })
            };
            let eye = v.world_from_left.translation.vector;
            let mut flags = Vec::new();
            for c in &seg.moving {
                let on = on_mover([c.world[0], c.world[1]]);
                let r = c.residual[0].hypot(c.residual[1]);
                let range = (c.world[0] - eye.x).hypot(c.world[1] - eye.y);
                if on {
                    true_c += 1;
                    true_rows.push((r, range));
                } else {
                    false_c += 1;
                    false_rows.push((r, range));
                }
                flags.push(on);
            }
            let mut any_false = false;
            for o in &seg.objects {
                let on = movers.iter().any(|m| {
                    let q = m.pose_at(then);
                    let reach = m.solid.half[0].hypot(m.solid.half[1]) + 0.5;
                    (o.centroid[0] - q.x).hypot(o.centroid[1] - q.y) <= reach
                });
                if on {
                    true_obj += 1;
                } else {
                    false_obj += 1;
                    any_false = true;
                    println!(
                        "t {t_now:5.2} false object at ({:.2}, {:.2}) r {:.2} m, {} corners, residuals {:?}",
                        o.centroid[0],
                        o.centroid[1],
                        o.radius,
                        o.corners.len(),
                        o.corners
                            .iter()
                            .map(|&i| {
                                let c = &seg.moving[i];
                                format!(
                                    "{:.1}@{:.1}m z{:.2}",
                                    c.residual[0].hypot(c.residual[1]),
                                    (c.world[0] - eye.x).hypot(c.world[1] - eye.y),
                                    c.world[2]
                                )
                            })
                            .collect::<Vec<_>>()
                    );
                }
            }
            if any_false
                && written < max_png
                && let Some(img) = images.get(&v.step)
            {
                let mut rgb = image::RgbImage::new(w, h);
                for (i, px) in rgb.pixels_mut().enumerate() {
                    let g = img[i];
                    *px = image::Rgb([g, g, g]);
                }
                for (c, &on) in seg.moving.iter().zip(&flags) {
                    let col = if on { [0, 255, 0] } else { [255, 0, 0] };
                    let pred = [
                        c.to[0] as f64 - c.residual[0],
                        c.to[1] as f64 - c.residual[1],
                    ];
                    line(
                        &mut rgb,
                        [c.to[0] as f64, c.to[1] as f64],
                        pred,
                        [0, 128, 255],
                    );
                    square(&mut rgb, c.to[0] as f64, c.to[1] as f64, 2, col);
                }
                let name = out.join(format!("false_{:05}.png", v.step));
                rgb.save(&name).unwrap();
                written += 1;
            }
        }
        images.retain(|&s, _| s + 200 > rep.vision.last().map_or(0, |v| v.step));
    }
    let pct = |rows: &[(f64, f64)], f: &dyn Fn(&(f64, f64)) -> f64| {
        let mut v: Vec<f64> = rows.iter().map(f).collect();
        v.sort_by(f64::total_cmp);
        if v.is_empty() {
            return "-".to_string();
        }
        format!(
            "p10 {:.1} p50 {:.1} p90 {:.1}",
            v[v.len() / 10],
            v[v.len() / 2],
            v[v.len() * 9 / 10]
        )
    };
    println!(
        "{world_path} seed {seed}: {frames} frames, {tested} corners tested; moving on a mover {true_c}, on nothing {false_c}; objects on a mover {true_obj}, false {false_obj} ({:.2} a frame)",
        false_obj as f64 / frames.max(1) as f64
    );
    println!(
        "residual px: true {} | false {}",
        pct(&true_rows, &|r| r.0),
        pct(&false_rows, &|r| r.0)
    );
    let cr: Vec<(f64, f64)> = corrections.iter().map(|c| (c[0], c[1] * 1e3)).collect();
    println!(
        "motion refined by: {} deg | {} mm",
        pct(&cr, &|r| r.0),
        pct(&cr, &|r| r.1)
    );
    println!(
        "range m:     true {} | false {}",
        pct(&true_rows, &|r| r.1),
        pct(&false_rows, &|r| r.1)
    );
}

fn square(img: &mut image::RgbImage, x: f64, y: f64, r: i64, col: [u8; 3]) {
    for dy in -r..=r {
        for dx in -r..=r {
            if dx.abs() == r || dy.abs() == r {
                put(img, x as i64 + dx, y as i64 + dy, col);
            }
        }
    }
}

fn line(img: &mut image::RgbImage, a: [f64; 2], b: [f64; 2], col: [u8; 3]) {
    let n = ((b[0] - a[0]).abs().max((b[1] - a[1]).abs()) as usize).clamp(1, 2000);
    for k in 0..=n {
        let t = k as f64 / n as f64;
        put(
            img,
            (a[0] + (b[0] - a[0]) * t) as i64,
            (a[1] + (b[1] - a[1]) * t) as i64,
            col,
        );
    }
}

fn put(img: &mut image::RgbImage, x: i64, y: i64, col: [u8; 3]) {
    if x >= 0 && y >= 0 && (x as u32) < img.width() && (y as u32) < img.height() {
        img.put_pixel(x as u32, y as u32, image::Rgb(col));
    }
}
