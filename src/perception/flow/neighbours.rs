//! The tracked corners' flow carried to any point of the image by its nearest corners: a local
//! first-order (affine) fit of their flow, weighted by distance. It starts the normal-flow
//! measurement of an edgel that no stretch of contour links to a corner (on a textured
//! photograph most contours are short pieces between junctions), and gives such an edgel the
//! tangential component its normal flow cannot (the aperture problem), so that every edgel with
//! a measured normal flow also has a full flow.

/// The tracked corners in a grid of square cells, for nearest-neighbour queries.
pub(super) struct CornerGrid {
    cell: f32,
    cols: usize,
    rows: usize,
    /// Per cell, the indices of its corners into `pts`.
    cells: Vec<Vec<u32>>,
    /// (x, y, u, v) of each tracked corner.
    pts: Vec<[f32; 4]>,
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
        let mut cells = vec![Vec::new(); cols * rows];
        for (k, p) in pts.iter().enumerate() {
            let (cx, cy) = ((p[0] / cell) as usize, (p[1] / cell) as usize);
            if p[0] >= 0.0 && p[1] >= 0.0 && cx < cols && cy < rows {
                cells[cy * cols + cx].push(k as u32);
            }
        }
        CornerGrid {
            cell,
            cols,
            rows,
            cells,
            pts,
        }
    }

    /// The flow at (x, y) from the nearest corners within the radius: their affine fit weighted
    /// by a Gaussian of the distance (σ half the radius) where at least three span an area,
    /// their weighted mean where fewer do; None with none in reach.
    pub(super) fn flow_at(&self, x: f32, y: f32, near: &mut Vec<(f32, u32)>) -> Option<(f32, f32)> {
        near.clear();
        let r2 = self.cell * self.cell;
        let (cx, cy) = ((x / self.cell) as isize, (y / self.cell) as isize);
        for gy in (cy - 1).max(0)..=(cy + 1).min(self.rows as isize - 1) {
            for gx in (cx - 1).max(0)..=(cx + 1).min(self.cols as isize - 1) {
                for &k in &self.cells[gy as usize * self.cols + gx as usize] {
                    let p = &self.pts[k as usize];
                    let d2 = (p[0] - x).powi(2) + (p[1] - y).powi(2);
                    if d2 <= r2 {
                        near.push((d2, k));
                    }
                }
            }
        }
        if near.is_empty() {
            return None;
        }
        if near.len() > NEAREST {
            near.select_nth_unstable_by(NEAREST - 1, |a, b| {
                a.0.total_cmp(&b.0).then(a.1.cmp(&b.1))
            });
            near.truncate(NEAREST);
        }
        let s2 = 2.0 * (0.5 * self.cell).powi(2);
        // Weighted sums for the affine fit about (x, y): [1, dx, dy] per flow component.
        let (mut m, mut bu, mut bv) = ([[0.0f64; 3]; 3], [0.0f64; 3], [0.0f64; 3]);
        let (mut sw, mut su, mut sv) = (0.0f64, 0.0f64, 0.0f64);
        for &(d2, k) in near.iter() {
            let p = &self.pts[k as usize];
            let w = f64::from((-d2 / s2).exp());
            let row = [1.0, f64::from(p[0] - x), f64::from(p[1] - y)];
            for i in 0..3 {
                for j in 0..3 {
                    m[i][j] += w * row[i] * row[j];
                }
                bu[i] += w * row[i] * f64::from(p[2]);
                bv[i] += w * row[i] * f64::from(p[3]);
            }
            sw += w;
            su += w * f64::from(p[2]);
            sv += w * f64::from(p[3]);
        }
        if near.len() >= 3
            && let Some((u, v)) = solve3_constant(&m, &bu, &bv)
        {
            return Some((u as f32, v as f32));
        }
        (sw > 0.0).then(|| ((su / sw) as f32, (sv / sw) as f32))
    }
}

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
        let mut near = Vec::new();
        for (x, y) in [(30.0, 25.0), (45.0, 30.0), (20.0, 20.0)] {
            let (u, v) = grid.flow_at(x, y, &mut near).expect("corners in reach");
            let t = field(x, y);
            assert!(
                (u - t.0).abs() < 1e-3 && (v - t.1).abs() < 1e-3,
                "{u} {v} vs {t:?}"
            );
        }
        let lone = CornerGrid::new(100, 80, 20.0, vec![[50.0, 40.0, 1.5, -0.5]]);
        assert_eq!(lone.flow_at(55.0, 45.0, &mut near), Some((1.5, -0.5)));
        assert_eq!(lone.flow_at(5.0, 5.0, &mut near), None);
    }
}
