//! The tracked corners' flow carried to any point of the image by its nearest corners: a local
//! first-order (affine) fit of their flow, weighted by distance. It starts the normal-flow
//! measurement of an edgel that no stretch of contour links to a corner (on a textured
//! photograph most contours are short pieces between junctions), and gives such an edgel the
//! tangential component its normal flow cannot (the aperture problem), so that every edgel with
//! a measured normal flow also has a full flow. Along a contour the fit is evaluated at knots a
//! few pixels apart and interpolated between them where it is smooth ([`CornerGrid::along`]).

use crate::perception::edges::Contour;

/// The tracked corners in a grid of square cells, for nearest-neighbour queries: sorted by cell
/// (rows of cells in turn, each cell's corners in their order), so that the cells a query looks
/// at in one row of the grid are one run of memory.
pub(super) struct CornerGrid {
    cell: f32,
    cols: usize,
    rows: usize,
    /// Where each cell's corners start in `pts` (one more entry at the end).
    starts: Vec<u32>,
    /// (x, y, u, v) of each corner in the grid, by cell.
    pts: Vec<[f32; 4]>,
    /// Each one's index among the corners given, which breaks ties in distance.
    ids: Vec<u32>,
}

/// Corners used by one fit, and the radius beyond which none is used (pixels).
const NEAREST: usize = 8;

impl CornerGrid {
    /// A grid over a `width` × `height` image of the corners (x, y) with their flow (u, v); a
    /// corner is used within `radius` pixels of a query.
    pub(super) fn new(width: usize, height: usize, radius: f32, pts: Vec<[f32; 4]>) -> CornerGrid {
        let cell = radius.max(4.0);
        let cols = (width as f32 / cell).ceil().max(1.0) as usize;
        let rows = (height as f32 / cell).ceil().max(1.0) as usize;
        let cell_of = |p: &[f32; 4]| {
            let (cx, cy) = ((p[0] / cell) as usize, (p[1] / cell) as usize);
            (p[0] >= 0.0 && p[1] >= 0.0 && cx < cols && cy < rows).then_some(cy * cols + cx)
        };
        let mut counts = vec![0u32; cols * rows + 1];
        for p in &pts {
            if let Some(c) = cell_of(p) {
                counts[c + 1] += 1;
            }
        }
        for c in 0..cols * rows {
            counts[c + 1] += counts[c];
        }
        let starts = counts;
        let mut fill = starts.clone();
        let n = starts[cols * rows] as usize;
        let (mut sorted, mut ids) = (vec![[0.0f32; 4]; n], vec![0u32; n]);
        for (k, p) in pts.iter().enumerate() {
            if let Some(c) = cell_of(p) {
                let at = fill[c] as usize;
                sorted[at] = *p;
                ids[at] = k as u32;
                fill[c] += 1;
            }
        }
        CornerGrid {
            cell,
            cols,
            rows,
            starts,
            pts: sorted,
            ids,
        }
    }

    /// The nearest corners to (x, y) within the radius, at most eight, into `near` as (squared
    /// distance, id, place in `pts`), nearest first and of two as near the one given first;
    /// returns how many.
    fn nearest(&self, x: f32, y: f32, near: &mut [(f32, u32, u32); NEAREST]) -> usize {
        let mut len = 0;
        let r2 = self.cell * self.cell;
        let (cx, cy) = ((x / self.cell) as isize, (y / self.cell) as isize);
        let (gx0, gx1) = ((cx - 1).max(0), (cx + 1).min(self.cols as isize - 1));
        if gx0 > gx1 {
            return 0;
        }
        for gy in (cy - 1).max(0)..=(cy + 1).min(self.rows as isize - 1) {
            let row = gy as usize * self.cols;
            let (a, b) = (
                self.starts[row + gx0 as usize] as usize,
                self.starts[row + gx1 as usize + 1] as usize,
            );
            for (j, p) in self.pts[a..b].iter().enumerate() {
                let d2 = (p[0] - x).powi(2) + (p[1] - y).powi(2);
                // Beyond the radius (or not a number: a query off any image) keeps it out.
                if d2.is_nan() || d2 > r2 {
                    continue;
                }
                let id = self.ids[a + j];
                // (distance, id) ordered as a pair: nearer, or as near and given first. No
                // distance here is NaN, so this is the pair's comparison, spelt out.
                let before = |e: &(f32, u32, u32)| e.0 < d2 || (e.0 == d2 && e.1 < id);
                // A full list whose farthest is nearer than this one keeps it out.
                if len == NEAREST && before(&near[NEAREST - 1]) {
                    continue;
                }
                // Insert in order, the farthest falling off a full list.
                let mut i = len.min(NEAREST - 1);
                while i > 0 && !before(&near[i - 1]) {
                    near[i] = near[i - 1];
                    i -= 1;
                }
                near[i] = (d2, id, (a + j) as u32);
                len = (len + 1).min(NEAREST);
            }
        }
        len
    }

    /// The flow at (x, y) from the nearest corners within the radius (at most eight, nearest
    /// first; of two as near, the one given first): their affine fit weighted by a Gaussian of
    /// the distance (σ half the radius) where at least three span an area, their weighted mean
    /// where fewer do; None with none in reach.
    pub(super) fn flow_at(&self, x: f32, y: f32) -> Option<(f32, f32)> {
        let mut near = [(0.0f32, 0u32, 0u32); NEAREST];
        let len = self.nearest(x, y, &mut near);
        if len == 0 {
            return None;
        }
        let s2 = 2.0 * (0.5 * self.cell).powi(2);
        // Weighted sums for the affine fit about (x, y): [1, dx, dy] per flow component. The
        // normal matrix is symmetric: its upper triangle is summed and mirrored. Its first
        // entry is the total weight, and the first entries of the right-hand sides the weighted
        // sums of the flow, which the mean needs.
        let (mut m, mut bu, mut bv) = ([[0.0f64; 3]; 3], [0.0f64; 3], [0.0f64; 3]);
        for &(d2, _, at) in &near[..len] {
            let p = &self.pts[at as usize];
            let w = f64::from((-d2 / s2).exp());
            let (dx, dy) = (f64::from(p[0] - x), f64::from(p[1] - y));
            let (wx, wy) = (w * dx, w * dy);
            m[0][0] += w;
            m[0][1] += wx;
            m[0][2] += wy;
            m[1][1] += wx * dx;
            m[1][2] += wx * dy;
            m[2][2] += wy * dy;
            let (u, v) = (f64::from(p[2]), f64::from(p[3]));
            bu[0] += w * u;
            bu[1] += wx * u;
            bu[2] += wy * u;
            bv[0] += w * v;
            bv[1] += wx * v;
            bv[2] += wy * v;
        }
        (m[1][0], m[2][0], m[2][1]) = (m[0][1], m[0][2], m[1][2]);
        if len >= 3
            && let Some((u, v)) = solve3_constant(&m, &bu, &bv)
        {
            return Some((u as f32, v as f32));
        }
        let sw = m[0][0];
        (sw > 0.0).then(|| ((bu[0] / sw) as f32, (bv[0] / sw) as f32))
    }

    /// [`CornerGrid::flow_at`] along `contour` at the edgels where `wanted` (None at the
    /// others): the field is smooth on the scale of its weights (σ half the radius, 24 px), so
    /// along each run of wanted edgels it is evaluated at knots [`KNOT`] pixels of arclength
    /// apart (and at the run's ends) and interpolated linearly between them by arclength.
    /// Between two knots of which one has no corner in reach, or whose flows differ by more
    /// than [`JUMP`], every edgel is evaluated.
    pub(super) fn along(
        &self,
        contour: &Contour,
        wanted: impl Fn(usize) -> bool,
    ) -> Vec<Option<(f32, f32)>> {
        let (es, al) = (&contour.edgels, &contour.arclength);
        let n = es.len();
        let mut out = vec![None; n];
        let at = |i: usize| self.flow_at(es[i].x, es[i].y);
        let mut i = 0;
        while i < n {
            if !wanted(i) {
                i += 1;
                continue;
            }
            // The run of wanted edgels from i.
            let mut end = i;
            while end + 1 < n && wanted(end + 1) {
                end += 1;
            }
            let (mut k, mut fk) = (i, at(i));
            out[i] = fk;
            while k < end {
                // The next knot: KNOT along, or the run's end.
                let mut j = k + 1;
                while j < end && al[j] - al[k] < KNOT {
                    j += 1;
                }
                let fj = at(j);
                out[j] = fj;
                match (fk, fj) {
                    (Some(a), Some(b)) if (a.0 - b.0).abs().max((a.1 - b.1).abs()) <= JUMP => {
                        let span = (al[j] - al[k]).max(1e-6);
                        for m in k + 1..j {
                            let t = (al[m] - al[k]) / span;
                            out[m] = Some((a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1)));
                        }
                    }
                    _ => {
                        for (m, o) in out.iter_mut().enumerate().take(j).skip(k + 1) {
                            *o = at(m);
                        }
                    }
                }
                (k, fk) = (j, fj);
            }
            i = end + 1;
        }
        out
    }
}

/// Knots of [`CornerGrid::along`] this far apart along a contour, pixels.
const KNOT: f32 = 6.0;

/// Two knots whose flows differ by more than this (either component, pixels) are not
/// interpolated between: the field jumps there (the nearest eight change, or a fit of nearly
/// collinear corners extrapolates), and every edgel between is evaluated.
const JUMP: f32 = 0.25;

/// The constant terms of the two 3 × 3 systems `m` a = `bu` and `m` b = `bv` (Cramer's rule);
/// None when the corners are (nearly) collinear and the fit would extrapolate along a line.
fn solve3_constant(m: &[[f64; 3]; 3], bu: &[f64; 3], bv: &[f64; 3]) -> Option<(f64, f64)> {
    let det = |a: &[[f64; 3]; 3]| {
        a[0][0] * (a[1][1] * a[2][2] - a[1][2] * a[2][1])
            - a[0][1] * (a[1][0] * a[2][2] - a[1][2] * a[2][0])
            + a[0][2] * (a[1][0] * a[2][1] - a[1][1] * a[2][0])
    };
    let d = det(m);
    // The spread of the corners about their weighted centre: the 2 × 2 block's determinant
    // relative to the total weight squared, in pixels⁴.
    let spread = m[1][1] * m[2][2] - m[1][2] * m[1][2];
    if !(d.abs() > 1e-9 && spread > 1.0 * m[0][0] * m[0][0]) {
        return None;
    }
    let first = |b: &[f64; 3]| {
        let mut a = *m;
        for (row, &bi) in a.iter_mut().zip(b) {
            row[0] = bi;
        }
        det(&a) / d
    };
    Some((first(bu), first(bv)))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The grid's answer is the fit over the nearest eight within the radius, nearest first
    /// and the first given of two as near, found by looking at every corner: the same bits, on
    /// scattered corners with ties, at queries everywhere including off the image.
    #[test]
    fn the_grid_finds_the_corners_a_search_of_all_of_them_finds() {
        let mut seed = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = |m: u64| {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            seed % m
        };
        let (w, h, radius) = (320usize, 240usize, 48.0f32);
        let mut pts: Vec<[f32; 4]> = (0..150)
            .map(|_| {
                [
                    next(3200) as f32 / 10.0,
                    next(2400) as f32 / 10.0,
                    next(400) as f32 / 100.0 - 2.0,
                    next(400) as f32 / 100.0 - 2.0,
                ]
            })
            .collect();
        // Ties: the same point given twice with different flows, and corners off the image.
        pts.push(pts[7]);
        pts[150][2] += 1.0;
        pts.push([-5.0, 10.0, 1.0, 1.0]);
        pts.push([400.0, 10.0, 1.0, 1.0]);
        let grid = CornerGrid::new(w, h, radius, pts.clone());
        let brute = |x: f32, y: f32| {
            let r2 = radius * radius;
            let mut near: Vec<(f32, u32)> = pts
                .iter()
                .enumerate()
                .filter(|(_, p)| {
                    let (cx, cy) = ((p[0] / radius) as usize, (p[1] / radius) as usize);
                    p[0] >= 0.0 && p[1] >= 0.0 && cx < grid.cols && cy < grid.rows
                })
                .map(|(k, p)| ((p[0] - x).powi(2) + (p[1] - y).powi(2), k as u32))
                .filter(|&(d2, _)| d2 <= r2)
                .collect();
            near.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            near.truncate(NEAREST);
            near
        };
        let mut fits = 0;
        for _ in 0..4000 {
            let (x, y) = (
                next(3600) as f32 / 10.0 - 20.0,
                next(2800) as f32 / 10.0 - 20.0,
            );
            let want = brute(x, y);
            let mut near = [(0.0f32, 0u32, 0u32); NEAREST];
            let len = grid.nearest(x, y, &mut near);
            let got: Vec<(f32, u32)> = near[..len].iter().map(|&(d2, id, _)| (d2, id)).collect();
            assert_eq!(got, want, "at ({x}, {y})");
            assert_eq!(grid.flow_at(x, y).is_none(), want.is_empty());
            fits += usize::from(want.len() >= 3);
        }
        assert!(fits > 1000, "{fits} queries with three corners or more");
    }

    /// An affine field sampled at scattered corners is carried exactly to points between them
    /// (and a little beyond); a lone corner gives its own flow; none in reach gives None.
    #[test]
    fn an_affine_field_is_carried_exactly() {
        let field = |x: f32, y: f32| (0.5 + 0.03 * (x - 50.0), -0.2 + 0.02 * (y - 40.0));
        let pts: Vec<[f32; 4]> = [(10.0, 12.0), (40.0, 8.0), (25.0, 40.0), (60.0, 50.0)]
            .iter()
            .map(|&(x, y)| {
                let (u, v) = field(x, y);
                [x, y, u, v]
            })
            .collect();
        let grid = CornerGrid::new(100, 80, 48.0, pts);
        for (x, y) in [(30.0, 25.0), (45.0, 30.0), (20.0, 20.0)] {
            let (u, v) = grid.flow_at(x, y).expect("corners in reach");
            let t = field(x, y);
            assert!(
                (u - t.0).abs() < 1e-3 && (v - t.1).abs() < 1e-3,
                "{u} {v} vs {t:?}"
            );
        }
        let lone = CornerGrid::new(100, 80, 20.0, vec![[50.0, 40.0, 1.5, -0.5]]);
        assert_eq!(lone.flow_at(55.0, 45.0), Some((1.5, -0.5)));
        assert_eq!(lone.flow_at(5.0, 5.0), None);
    }

    /// A contour of `n` edgels from (x0, y) one pixel apart along x.
    fn line(x0: f32, y: f32, n: usize) -> Contour {
        use crate::perception::edges::{Edgel, End};
        Contour {
            edgels: (0..n)
                .map(|i| Edgel {
                    x: x0 + i as f32,
                    y,
                    nx: 0.0,
                    ny: 1.0,
                    strength: 10.0,
                })
                .collect(),
            arclength: (0..n).map(|i| i as f32).collect(),
            closed: false,
            ends: [End::Free; 2],
        }
    }

    /// Along a contour, the knots' interpolation is the fit itself where the corners' flow is
    /// an affine field (which the weighted affine fit reproduces, so the field is linear between
    /// knots), the fit's own value at every edgel where the field jumps between two knots, and
    /// None where the edgel is not wanted or no corner is in reach. (What it saves is counted by
    /// `benches/flow_instructions.sh`.)
    #[test]
    fn along_a_contour_the_knots_give_the_fit() {
        let affine = |x: f32, y: f32| (0.5 + 0.01 * x - 0.004 * y, -0.3 + 0.002 * x + 0.008 * y);
        let mut pts = Vec::new();
        for j in 0..6 {
            for i in 0..8 {
                let (x, y) = (
                    20.0 + 37.0 * i as f32 + 3.0 * j as f32,
                    15.0 + 41.0 * j as f32,
                );
                let (u, v) = affine(x, y);
                pts.push([x, y, u, v]);
            }
        }
        let grid = CornerGrid::new(320, 240, 48.0, pts.clone());
        // Inside the corners' spread, where every fit has corners on three rows.
        let c = line(40.0, 100.0, 240);
        let wanted = |i: usize| !(100..110).contains(&i);
        let got = grid.along(&c, wanted);
        for (i, (e, g)) in c.edgels.iter().zip(&got).enumerate() {
            if !wanted(i) {
                assert_eq!(*g, None, "edgel {i} not wanted");
                continue;
            }
            let (a, b) = (
                g.expect("corners in reach"),
                grid.flow_at(e.x, e.y).expect("in reach"),
            );
            assert!(
                (a.0 - b.0).abs() < 1e-4 && (a.1 - b.1).abs() < 1e-4,
                "edgel {i}: {a:?} against the fit's {b:?}"
            );
        }
        // Two groups of corners with flows 2 px apart: the field jumps where the nearest eight
        // change sides, and there every edgel is the fit's own value.
        let split: Vec<[f32; 4]> = pts
            .iter()
            .map(|p| [p[0], p[1], if p[0] < 160.0 { 1.0 } else { 3.0 }, 0.0])
            .collect();
        let grid = CornerGrid::new(320, 240, 48.0, split);
        let got = grid.along(&c, |_| true);
        let worst = c
            .edgels
            .iter()
            .zip(&got)
            .filter_map(|(e, g)| {
                let (a, b) = (g.as_ref()?, grid.flow_at(e.x, e.y)?);
                Some((a.0 - b.0).abs().max((a.1 - b.1).abs()))
            })
            .fold(0.0f32, f32::max);
        assert!(worst <= JUMP, "{worst} px from the fit across the jump");
        // Off every corner's reach: nothing.
        let far = line(10.0, 235.0, 5);
        let grid = CornerGrid::new(320, 240, 48.0, vec![[10.0, 10.0, 1.0, 1.0]]);
        assert!(grid.along(&far, |_| true).iter().all(Option::is_none));
    }
}
