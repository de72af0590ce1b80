//! Synthetic images with known corners, for testing a detector on its own (`tests/corners.rs`)
//! and for timing it: junctions of straight edges meeting at one point (L, T, Y, X), a
//! checkerboard, rotated squares, and images with no corner at all (straight edges, ramps).
//!
//! Every image is anti-aliased by 8 x 8 supersampling of each pixel, as a camera integrates light
//! over its pixel; pixel centres are at integer coordinates, so a junction at (10.0, 10.0) sits on
//! the centre of pixel (10, 10).

use crate::perception::image::ImageF32;

const SS: usize = 8;

/// The mean of `f` over the pixel centred at (x, y), sampled on an 8 x 8 grid.
fn pixel(x: usize, y: usize, f: &impl Fn(f32, f32) -> f32) -> f32 {
    let mut acc = 0.0;
    for sy in 0..SS {
        for sx in 0..SS {
            let px = x as f32 - 0.5 + (sx as f32 + 0.5) / SS as f32;
            let py = y as f32 - 0.5 + (sy as f32 + 0.5) / SS as f32;
            acc += f(px, py);
        }
    }
    acc / (SS * SS) as f32
}

/// An image whose pixels integrate the intensity function `f(x, y)`.
pub fn render(width: usize, height: usize, f: impl Fn(f32, f32) -> f32) -> ImageF32 {
    let mut img = ImageF32::new(width, height);
    for y in 0..height {
        for x in 0..width {
            img.data[y * width + x] = pixel(x, y, &f);
        }
    }
    img
}

/// A junction: straight rays leaving `apex` at the angles `rays` (radians, image axes: x right,
/// y down, counter-clockwise order not required), the sector from each ray to the next (turning
/// the way the angles increase) filled with the matching entry of `values`. Two rays make an
/// L (a wedge), three a T or Y, four an X.
pub fn junction(
    width: usize,
    height: usize,
    apex: (f32, f32),
    rays: &[f32],
    values: &[f32],
) -> ImageF32 {
    assert_eq!(rays.len(), values.len(), "one value per sector");
    let tau = std::f32::consts::TAU;
    // Sectors as (start angle relative to the first ray in [0, 2π), value), sorted.
    let mut sectors: Vec<(f32, f32)> = rays
        .iter()
        .zip(values)
        .map(|(&a, &v)| ((a - rays[0]).rem_euclid(tau), v))
        .collect();
    sectors.sort_by(|a, b| a.0.total_cmp(&b.0));
    render(width, height, |x, y| {
        let a = ((y - apex.1).atan2(x - apex.0) - rays[0]).rem_euclid(tau);
        let mut v = sectors[sectors.len() - 1].1;
        for &(start, value) in &sectors {
            if a >= start {
                v = value;
            }
        }
        v
    })
}

/// An L-junction: a wedge of opening `angle` whose bisector points along `orientation`, value
/// `inside` in the wedge and `outside` elsewhere.
pub fn l_junction(
    size: usize,
    apex: (f32, f32),
    angle: f32,
    orientation: f32,
    inside: f32,
    outside: f32,
) -> ImageF32 {
    junction(
        size,
        size,
        apex,
        &[orientation - angle / 2.0, orientation + angle / 2.0],
        &[inside, outside],
    )
}

/// A T-junction: a straight edge along `orientation` with a stem meeting it at right angles;
/// three values (the two sides of the stem, then the far side of the bar).
pub fn t_junction(size: usize, apex: (f32, f32), orientation: f32, values: [f32; 3]) -> ImageF32 {
    let h = std::f32::consts::FRAC_PI_2;
    junction(
        size,
        size,
        apex,
        &[orientation, orientation + h, orientation + 2.0 * h],
        &values,
    )
}

/// A Y-junction: three rays at `orientation`, `orientation + a1` and `orientation + a1 + a2`.
pub fn y_junction(
    size: usize,
    apex: (f32, f32),
    orientation: f32,
    a1: f32,
    a2: f32,
    values: [f32; 3],
) -> ImageF32 {
    junction(
        size,
        size,
        apex,
        &[orientation, orientation + a1, orientation + a1 + a2],
        &values,
    )
}

/// An X-junction: two straight lines crossing at `apex` at `angle`, four sectors.
pub fn x_junction(
    size: usize,
    apex: (f32, f32),
    orientation: f32,
    angle: f32,
    values: [f32; 4],
) -> ImageF32 {
    let pi = std::f32::consts::PI;
    junction(
        size,
        size,
        apex,
        &[
            orientation,
            orientation + angle,
            orientation + pi,
            orientation + pi + angle,
        ],
        &values,
    )
}

/// A checkerboard of `cell`-pixel squares with dark and light values, its grid offset by
/// `origin`: the X-junctions lie at origin + (i, j) · cell.
pub fn checkerboard(
    width: usize,
    height: usize,
    cell: f32,
    origin: (f32, f32),
    dark: f32,
    light: f32,
) -> ImageF32 {
    render(width, height, |x, y| {
        let i = ((x - origin.0) / cell).floor() as i64;
        let j = ((y - origin.1) / cell).floor() as i64;
        if (i + j).rem_euclid(2) == 0 {
            dark
        } else {
            light
        }
    })
}

/// The checkerboard's inner junctions that lie at least `margin` pixels inside the image.
pub fn checkerboard_corners(
    width: usize,
    height: usize,
    cell: f32,
    origin: (f32, f32),
    margin: f32,
) -> Vec<(f32, f32)> {
    let mut out = Vec::new();
    let (ni, nj) = (
        (width as f32 / cell) as i64 + 2,
        (height as f32 / cell) as i64 + 2,
    );
    for j in -1..=nj {
        for i in -1..=ni {
            let (x, y) = (origin.0 + i as f32 * cell, origin.1 + j as f32 * cell);
            if x >= margin
                && y >= margin
                && x <= width as f32 - 1.0 - margin
                && y <= height as f32 - 1.0 - margin
            {
                out.push((x, y));
            }
        }
    }
    out
}

/// Filled squares of side `side` centred at `centres`, each rotated by `angle`, value `inside`
/// on `outside`; returns the image and the squares' vertices.
pub fn rotated_squares(
    width: usize,
    height: usize,
    centres: &[(f32, f32)],
    side: f32,
    angle: f32,
    inside: f32,
    outside: f32,
) -> (ImageF32, Vec<(f32, f32)>) {
    let (s, c) = angle.sin_cos();
    let h = side / 2.0;
    let img = render(width, height, |x, y| {
        for &(cx, cy) in centres {
            // Into the square's frame.
            let (dx, dy) = (x - cx, y - cy);
            let (u, v) = (c * dx + s * dy, -s * dx + c * dy);
            if u.abs() <= h && v.abs() <= h {
                return inside;
            }
        }
        outside
    });
    let mut vertices = Vec::new();
    for &(cx, cy) in centres {
        for (u, v) in [(h, h), (-h, h), (-h, -h), (h, -h)] {
            vertices.push((cx + c * u - s * v, cy + s * u + c * v));
        }
    }
    (img, vertices)
}

/// A straight edge through `point` at `angle`, with a soft profile: `a` on one side, `b` on the
/// other, the transition a logistic of width `blur` pixels (0 = a sharp, anti-aliased step).
pub fn straight_edge(
    size: usize,
    point: (f32, f32),
    angle: f32,
    a: f32,
    b: f32,
    blur: f32,
) -> ImageF32 {
    let (s, c) = angle.sin_cos();
    render(size, size, |x, y| {
        let d = -(x - point.0) * s + (y - point.1) * c;
        if blur > 0.0 {
            a + (b - a) / (1.0 + (-d / blur).exp())
        } else if d >= 0.0 {
            b
        } else {
            a
        }
    })
}

/// A smooth intensity ramp, `base + gx x + gy y`.
pub fn ramp(size: usize, base: f32, gx: f32, gy: f32) -> ImageF32 {
    render(size, size, |x, y| base + gx * x + gy * y)
}
