//! Generates the gray material textures in `assets/textures/` (256 x 256, 8-bit), once, from a
//! fixed seed: `cargo run --example make_textures`. The renderer embeds the PNGs; rerun this only
//! to change a material. Each is built to look like its material at the scale it is mapped at
//! (`render::materials`), with real structure (edges, corners, texture) rather than noise alone.

use std::path::Path;

const N: usize = 256;

/// Integer hash to [0, 1).
fn hash(x: i64, y: i64, seed: u64) -> f64 {
    let mut h = (x as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ (y as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F)
        ^ seed.wrapping_mul(0x1656_67B1_9E37_79F9);
    h ^= h >> 33;
    h = h.wrapping_mul(0xFF51_AFD7_ED55_8CCD);
    h ^= h >> 33;
    h = h.wrapping_mul(0xC4CE_B9FE_1A85_EC53);
    h ^= h >> 33;
    (h >> 11) as f64 / (1u64 << 53) as f64
}

/// Tileable value noise with `cells` lattice cells across the texture.
fn value_noise(u: f64, v: f64, cells: i64, seed: u64) -> f64 {
    let x = u * cells as f64;
    let y = v * cells as f64;
    let (x0, y0) = (x.floor() as i64, y.floor() as i64);
    let (fx, fy) = (x - x0 as f64, y - y0 as f64);
    let s = |t: f64| t * t * (3.0 - 2.0 * t);
    let g = |i: i64, j: i64| hash(i.rem_euclid(cells), j.rem_euclid(cells), seed);
    let a = g(x0, y0) + s(fx) * (g(x0 + 1, y0) - g(x0, y0));
    let b = g(x0, y0 + 1) + s(fx) * (g(x0 + 1, y0 + 1) - g(x0, y0 + 1));
    a + s(fy) * (b - a)
}

/// Fractal noise in [0, 1), tileable.
fn fbm(u: f64, v: f64, base: i64, octaves: u32, seed: u64) -> f64 {
    let (mut sum, mut amp, mut norm) = (0.0, 1.0, 0.0);
    for o in 0..octaves {
        sum += amp * value_noise(u, v, base << o, seed + o as u64);
        norm += amp;
        amp *= 0.5;
    }
    sum / norm
}

fn save(name: &str, f: impl Fn(f64, f64, usize, usize) -> f64) {
    let mut img = image::GrayImage::new(N as u32, N as u32);
    for j in 0..N {
        for i in 0..N {
            let (u, v) = ((i as f64 + 0.5) / N as f64, (j as f64 + 0.5) / N as f64);
            let g = f(u, v, i, j).clamp(0.0, 255.0);
            img.put_pixel(i as u32, j as u32, image::Luma([g.round() as u8]));
        }
    }
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("assets/textures")
        .join(format!("{name}.png"));
    img.save(&p)
        .unwrap_or_else(|e| panic!("cannot write {}: {e}", p.display()));
    println!("wrote {}", p.display());
}

fn main() {
    // Concrete floor, 4 m tile: aggregate, stains, speckles, a painted bay line at the tile edge.
    save("floor_concrete", |u, v, i, j| {
        let mut g = 135.0 + 40.0 * (fbm(u, v, 8, 5, 1) - 0.5) + 25.0 * (fbm(u, v, 3, 2, 2) - 0.5);
        let sp = hash(i as i64, j as i64, 3);
        if sp > 0.985 {
            g -= 45.0
        } else if sp < 0.01 {
            g += 35.0
        }
        if u < 0.02 || v < 0.02 {
            g = 225.0 - 20.0 * fbm(u, v, 16, 2, 4)
        }
        g
    });
    // Epoxy floor, 4 m tile: smooth, scuffed, with a lane line and wear along it.
    save("floor_epoxy", |u, v, _, _| {
        let mut g = 110.0 + 14.0 * (fbm(u, v, 6, 4, 5) - 0.5);
        let scuff = fbm(u, v, 24, 3, 6);
        if scuff > 0.72 {
            g -= 30.0 * (scuff - 0.72) / 0.28
        }
        if (0.48..0.52).contains(&v) {
            g = 215.0 - 45.0 * fbm(u, v, 32, 3, 7).powi(2)
        }
        g
    });
    // Matte paint, flat: for truth scenes in which every corner is a 3-D vertex.
    save("matte_light", |_, _, _, _| 200.0);
    save("matte_dark", |_, _, _, _| 90.0);
    // Painted wall, 3 m tile (v = 1 at the floor): mottled paint, dark skirting, a conduit.
    save("wall_paint", |u, v, _, _| {
        let mut g = 185.0 + 12.0 * (fbm(u, v, 4, 4, 8) - 0.5);
        if v > 0.93 {
            g = 70.0 + 10.0 * fbm(u, v, 16, 2, 9)
        }
        if (0.30..0.32).contains(&v) {
            g = 120.0
        }
        if (0.7..0.72).contains(&u) && v < 0.93 {
            g = 95.0
        }
        g
    });
    // Brick, 2 m tile: 250 x 75 mm courses, per-brick shade, mortar.
    save("wall_brick", |u, v, _, _| {
        let rows = 26.0;
        let r = (v * rows).floor();
        let off = if (r as i64) % 2 == 0 { 0.0 } else { 0.5 };
        let c = (u * 8.0 + off).floor();
        let (fu, fv) = ((u * 8.0 + off).fract(), (v * rows).fract());
        if fu < 0.05 || fv < 0.12 {
            return 170.0;
        }
        95.0 + 50.0 * hash(c as i64, r as i64, 10) + 15.0 * (fbm(u, v, 32, 2, 11) - 0.5)
    });
    // Pallet racking face, 2.5 m tile: perforated uprights at the edges, two beam levels, cartons.
    save("racking", |u, v, i, j| {
        let upright = !(0.06..=0.94).contains(&u);
        if upright {
            let hole = (j % 12) < 5 && (u - if u < 0.5 { 0.03 } else { 0.97 }).abs() < 0.012;
            return if hole {
                20.0
            } else {
                60.0 + 10.0 * fbm(u, v, 16, 2, 12)
            };
        }
        for beam in [0.30, 0.66, 0.98] {
            if (v - beam).abs() < 0.035 {
                return 205.0 - 15.0 * fbm(u, v, 16, 2, 13);
            }
        }
        // Cartons on the shelves: columns of boxes with printed labels.
        let shelf = if v < 0.30 {
            0
        } else if v < 0.66 {
            1
        } else {
            2
        };
        let col = ((u - 0.06) / 0.88 * 3.0).floor() as i64;
        let top = [0.04, 0.36, 0.72][shelf];
        let fu = ((u - 0.06) / 0.88 * 3.0).fract();
        if v < top || !(0.04..=0.96).contains(&fu) {
            return 30.0;
        }
        let shade = 120.0 + 60.0 * hash(col, shelf as i64, 14);
        let label = (0.35..0.65).contains(&fu) && (v - top - 0.08).abs() < 0.03;
        if label {
            235.0 - if (i / 3) % 2 == 0 { 120.0 } else { 0.0 }
        } else {
            shade + 10.0 * (fbm(u, v, 16, 2, 15) - 0.5)
        }
    });
    // Pallet wood, 1.2 m tile: planks across u with gaps, grain streaks, nail heads.
    save("pallet_wood", |u, v, i, j| {
        let plank = (v * 5.0).floor();
        let fv = (v * 5.0).fract();
        if fv < 0.14 {
            return 25.0;
        }
        let grain = fbm(u * 0.2 + plank * 0.37, v * 3.0, 4, 3, 16);
        let mut g = 150.0 + 50.0 * hash(plank as i64, 0, 17) - 40.0 * (grain - 0.5).abs() * 2.0;
        if ((i % 64) as i64 - 8).abs() < 2 && (fv - 0.55).abs() < 0.05 && j % 2 == 0 {
            g = 50.0
        }
        g
    });
    // Cardboard, 1 m tile: kraft shade, tape band, a printed label with text lines and arrows.
    save("cardboard", |u, v, i, _| {
        let mut g = 150.0 + 12.0 * (fbm(u, v, 12, 3, 18) - 0.5);
        if (0.47..0.53).contains(&u) {
            g = 180.0
        }
        if (0.1..0.4).contains(&u) && (0.1..0.35).contains(&v) {
            g = 235.0;
            let line = ((v - 0.1) / 0.25 * 6.0).fract();
            if line < 0.45 && (i / 4) % 3 != 0 && u > 0.13 && u < 0.37 {
                g = 40.0
            }
        }
        if (0.65..0.85).contains(&u)
            && (0.6..0.8).contains(&v)
            && ((u - 0.75).abs() < 0.02 || (v - 0.6 - 2.0 * (u - 0.75).abs()).abs() < 0.02)
        {
            g = 50.0
        }
        g
    });
    // Concrete column, 2 m tile: formwork panel seams and tie holes.
    save("concrete", |u, v, _, _| {
        let mut g = 160.0 + 30.0 * (fbm(u, v, 10, 4, 19) - 0.5);
        if (u * 2.0).fract() < 0.01 || (v * 2.0).fract() < 0.01 {
            g -= 50.0
        }
        let (fu, fv) = ((u * 4.0).fract(), (v * 4.0).fract());
        if (fu - 0.5).hypot(fv - 0.5) < 0.04 {
            g = 60.0
        }
        g
    });
    // Painted / brushed metal, 1 m tile: horizontal brushing, panel seams, rivets.
    save("metal", |u, v, _, _| {
        let mut g = 140.0
            + 25.0 * (value_noise(u * 0.05, v, 128, 20) - 0.5)
            + 8.0 * (fbm(u, v, 8, 2, 21) - 0.5);
        if (u * 2.0).fract() < 0.015 {
            g = 60.0
        }
        let (fu, fv) = ((u * 8.0).fract(), (v * 8.0).fract());
        if (fu - 0.5).hypot(fv - 0.15) < 0.08 && fu > 0.0 {
            g = 200.0
        }
        g
    });
    // Plastic crate, 0.6 m tile: a grid of vent slots.
    save("plastic_crate", |u, v, _, _| {
        let (fu, fv) = ((u * 6.0).fract(), (v * 10.0).fract());
        if fu > 0.2 && fu < 0.8 && fv > 0.3 && fv < 0.7 {
            35.0
        } else {
            100.0 + 10.0 * fbm(u, v, 8, 2, 22)
        }
    });
    // Bar-code target: white quiet zone, bars of 1-4 modules, a retroreflective border.
    save("barcode", |u, v, _, _| {
        if !(0.05..0.95).contains(&u) || !(0.05..0.95).contains(&v) {
            return 240.0;
        }
        let modules = 48.0;
        let m = ((u - 0.05) / 0.9 * modules).floor() as i64;
        // Bars change every few modules, by a fixed hash: black or white runs.
        let run = m / 3 + (hash(m / 3, 0, 23) * 2.0) as i64;
        if hash(run, 1, 24) > 0.5 { 20.0 } else { 235.0 }
    });
}
