//! Which tracked corners anchor which stretches of which contours (seed §6: the flow is
//! propagated "along the edge between such locations"), and the seed's point about occlusion:
//! a moving object's flow must not be carried onto the background it occludes.

use crate::perception::corners::Corner;
use crate::perception::edges::{Contour, End};

/// For each contour, the (corner index, nearest edgel index) of every corner within `radius`
/// of one of its edgels (a corner at a junction lies on each contour that meets there).
/// Corners are binned on a grid of `radius`-sized cells, so each edgel looks at nine cells
/// (at one where no corner is near).
pub(super) fn on_contours(
    contours: &[Contour],
    corners: &[Corner],
    radius: f32,
) -> Vec<Vec<(usize, usize)>> {
    // No corner lies on anything (and the grid below would have no extent).
    if corners.is_empty() {
        return vec![Vec::new(); contours.len()];
    }
    let cell = radius.max(0.5);
    // Corners binned on a grid of cells (a flat table over the corners' bounding box).
    let (mut x0, mut y0, mut x1, mut y1) = (f32::INFINITY, f32::INFINITY, 0.0f32, 0.0f32);
    for c in corners {
        (x0, y0, x1, y1) = (x0.min(c.x), y0.min(c.y), x1.max(c.x), y1.max(c.y));
    }
    let (gw, gh) = if corners.is_empty() {
        (0, 0)
    } else {
        (
            ((x1 - x0) / cell) as usize + 1,
            ((y1 - y0) / cell) as usize + 1,
        )
    };
    let cell_of = |x: f32, y: f32| -> (i64, i64) {
        (
            ((x - x0) / cell).floor() as i64,
            ((y - y0) / cell).floor() as i64,
        )
    };
    let mut start = vec![0u32; gw * gh + 1];
    for c in corners {
        let (i, j) = cell_of(c.x, c.y);
        start[j as usize * gw + i as usize + 1] += 1;
    }
    for k in 1..start.len() {
        start[k] += start[k - 1];
    }
    let mut fill = start.clone();
    let mut order = vec![0u32; corners.len()];
    for (k, c) in corners.iter().enumerate() {
        let (i, j) = cell_of(c.x, c.y);
        let slot = &mut fill[j as usize * gw + i as usize];
        order[*slot as usize] = k as u32;
        *slot += 1;
    }
    let in_cell = |i: i64, j: i64| -> &[u32] {
        if i < 0 || j < 0 || i as usize >= gw || j as usize >= gh {
            return &[];
        }
        let c = j as usize * gw + i as usize;
        &order[start[c] as usize..start[c + 1] as usize]
    };
    // Per cell, with a ring of cells round the grid: whether a corner lies in it or one of its
    // eight neighbours. Most edgels have none near, and one look here spares them the nine
    // cells' (the same corners are found, in the same order, where there are some).
    let (nw, nh) = (gw + 2, gh + 2);
    let mut near = vec![false; nw * nh];
    for c in corners {
        let (i, j) = cell_of(c.x, c.y);
        let (i, j) = (i as usize + 1, j as usize + 1);
        for row in near[(j - 1) * nw..(j + 2) * nw].chunks_exact_mut(nw) {
            row[i - 1..i + 2].fill(true);
        }
    }
    let any_near = |i: i64, j: i64| -> bool {
        let (i, j) = (i.saturating_add(1), j.saturating_add(1));
        i >= 0
            && j >= 0
            && (i as usize) < nw
            && (j as usize) < nh
            && near[j as usize * nw + i as usize]
    };
    let r2 = radius * radius;
    contours
        .iter()
        .map(|c| {
            // Nearest edgel per corner, in the order corners are first met.
            let mut best: Vec<(usize, usize, f32)> = Vec::new();
            for (i, e) in c.edgels.iter().enumerate() {
                let (gx, gy) = cell_of(e.x, e.y);
                if !any_near(gx, gy) {
                    continue;
                }
                for dy in -1..=1 {
                    for dx in -1..=1 {
                        for &k in in_cell(gx.saturating_add(dx), gy.saturating_add(dy)) {
                            let k = k as usize;
                            let d2 = (corners[k].x - e.x).powi(2) + (corners[k].y - e.y).powi(2);
                            if d2 > r2 {
                                continue;
                            }
                            match best.iter_mut().find(|b| b.0 == k) {
                                Some(b) if d2 < b.2 => *b = (k, i, d2),
                                Some(_) => {}
                                None => best.push((k, i, d2)),
                            }
                        }
                    }
                }
            }
            let mut on: Vec<(usize, usize)> = best.into_iter().map(|(k, i, _)| (k, i)).collect();
            on.sort_by_key(|&(_, i)| i);
            on
        })
        .collect()
}

/// A stretch of one contour between tracked corners (or a corner and the contour's end, or a
/// whole contour without corners), as a contour of its own for the propagation schemes.
pub(super) struct Stretch {
    /// The contour it is part of, and the indices of its edgels there, in order (the anchoring
    /// corners' edgels included at its ends).
    pub of: usize,
    pub idx: Vec<usize>,
    pub contour: Contour,
    /// (edgel index within the stretch, flow) of the corners it takes.
    pub fixed: Vec<(usize, (f32, f32))>,
    /// Whether its start and end are at a junction where it does not take the corner's flow:
    /// the contour's own end at a junction without a tracked corner, or the stem of a T.
    pub junction: [bool; 2],
}

impl Stretch {
    /// The corners' flow interpolated along the stretch by arclength (constant from a single
    /// corner; None without one): where to start measuring the normal flow.
    pub fn interpolated(&self) -> Vec<Option<(f32, f32)>> {
        let al = &self.contour.arclength;
        let len = al.last().copied().unwrap_or(0.0).max(1e-6);
        let at = |i: usize| self.fixed.iter().find(|f| f.0 == i).map(|f| f.1);
        let last = al.len().saturating_sub(1);
        match (at(0), at(last)) {
            (Some(a), Some(b)) => al
                .iter()
                .map(|&s| {
                    let t = s / len;
                    Some((a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1)))
                })
                .collect(),
            (Some(a), None) | (None, Some(a)) => vec![Some(a); al.len()],
            (None, None) => vec![None; al.len()],
        }
    }
}

/// The stretches of `contours` between the tracked corners on them (`on` from [`on_contours`],
/// `flow_of` each corner's tracked flow). A stretch takes the flow of the corner at each of its
/// ends, except where that end is the stem of a T-junction: where two stretches meeting at a
/// corner continue each other (their directions from it within 30° of opposite), they are the
/// bar of a T, one surface's edge; any other stretch ending there without a continuation is
/// the occluded edge, whose end is no point of its own surface, and the tracked flow there is
/// the occluder's. Splitting at the corners changes nothing for the schemes themselves (a
/// fixed edgel decouples the two sides in each of them); it is what lets the two sides of a
/// corner be told apart.
pub(super) fn stretches(
    contours: &[Contour],
    on: &[Vec<(usize, usize)>],
    flow_of: &[Option<(f32, f32)>],
    radius: f32,
) -> Vec<Stretch> {
    // Per contour, the anchoring corners in edgel order (one per edgel).
    let mut out: Vec<Stretch> = Vec::new();
    // Per stretch end at a corner: (corner, stretch, which end (0 start, 1 end), direction).
    let mut ends: Vec<(usize, usize, usize, [f32; 2])> = Vec::new();
    let reach = (2.0 * radius).ceil() as usize + 4;
    for (ci, c) in contours.iter().enumerate() {
        let n = c.edgels.len();
        let mut anchors: Vec<(usize, usize)> = on[ci]
            .iter()
            .copied()
            .filter(|&(k, _)| flow_of[k].is_some())
            .collect();
        anchors.dedup_by_key(|a| a.1);
        let mut spans: Vec<(Option<usize>, Vec<usize>, Option<usize>)> = Vec::new();
        if anchors.is_empty() {
            spans.push((None, (0..n).collect(), None));
        } else {
            let m = anchors.len();
            if !c.closed {
                spans.push((None, (0..=anchors[0].1).collect(), Some(anchors[0].0)));
            }
            for j in 0..m {
                let (k, a) = anchors[j];
                if j + 1 < m {
                    let (k2, b) = anchors[j + 1];
                    spans.push((Some(k), (a..=b).collect(), Some(k2)));
                } else if c.closed {
                    let (k2, b) = anchors[0];
                    let idx: Vec<usize> = (a..n).chain(0..=b).collect();
                    spans.push((Some(k), idx, Some(k2)));
                } else {
                    spans.push((Some(k), (a..n).collect(), None));
                }
            }
        }
        let whole = anchors.is_empty() && c.closed;
        for (start, idx, end) in spans {
            if idx.len() < 2 && !(start.is_none() && end.is_none()) {
                continue;
            }
            let s = out.len();
            let dir = |from: usize, to: usize| {
                let (a, b) = (&c.edgels[idx[from]], &c.edgels[idx[to]]);
                let (dx, dy) = (b.x - a.x, b.y - a.y);
                let l = dx.hypot(dy).max(1e-6);
                [dx / l, dy / l]
            };
            let last = idx.len() - 1;
            if let Some(k) = start {
                ends.push((k, s, 0, dir(0, reach.min(last))));
            }
            if let Some(k) = end {
                ends.push((k, s, 1, dir(last, last.saturating_sub(reach))));
            }
            let edgels: Vec<_> = idx.iter().map(|&i| c.edgels[i]).collect();
            let mut arclength = Vec::with_capacity(edgels.len());
            let mut acc = 0.0f32;
            for (j, e) in edgels.iter().enumerate() {
                if j > 0 {
                    let p = &edgels[j - 1];
                    acc += (e.x - p.x).hypot(e.y - p.y);
                }
                arclength.push(acc);
            }
            let fixed = [(start, 0usize), (end, last)]
                .into_iter()
                .filter_map(|(k, at)| Some((at, flow_of[k?]?)))
                .collect();
            out.push(Stretch {
                of: ci,
                contour: Contour {
                    edgels,
                    arclength,
                    closed: whole,
                    ends: [
                        if start.is_some() {
                            End::Junction
                        } else {
                            c.ends[0]
                        },
                        if end.is_some() {
                            End::Junction
                        } else {
                            c.ends[1]
                        },
                    ],
                },
                junction: [
                    start.is_none() && idx[0] == 0 && c.ends[0] == End::Junction,
                    end.is_none() && idx[last] == n - 1 && c.ends[1] == End::Junction,
                ],
                idx,
                fixed,
            });
        }
    }
    // The stems: per corner, the stretch ends that no other end there continues, where some
    // pair does.
    ends.sort_by_key(|e| (e.0, e.1, e.2));
    let continues = |a: [f32; 2], b: [f32; 2]| a[0] * b[0] + a[1] * b[1] < -0.866;
    let mut i = 0;
    while i < ends.len() {
        let mut j = i;
        while j < ends.len() && ends[j].0 == ends[i].0 {
            j += 1;
        }
        let group = &ends[i..j];
        let paired: Vec<bool> = group
            .iter()
            .enumerate()
            .map(|(a, ea)| {
                group
                    .iter()
                    .enumerate()
                    .any(|(b, eb)| a != b && continues(ea.3, eb.3))
            })
            .collect();
        if group.len() >= 3 && paired.iter().any(|&p| p) {
            for (e, p) in group.iter().zip(&paired) {
                if !p {
                    let st = &mut out[e.1];
                    let at = if e.2 == 0 { 0 } else { st.idx.len() - 1 };
                    st.fixed.retain(|f| f.0 != at);
                    st.junction[e.2] = true;
                }
            }
        }
        i = j;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::perception::edges::Edgel;

    fn contour(pts: &[(f32, f32)]) -> Contour {
        Contour {
            edgels: pts
                .iter()
                .map(|&(x, y)| Edgel {
                    x,
                    y,
                    nx: 1.0,
                    ny: 0.0,
                    strength: 10.0,
                })
                .collect(),
            arclength: (0..pts.len()).map(|i| i as f32).collect(),
            closed: false,
            ends: [End::Free; 2],
        }
    }

    #[test]
    fn contours_without_corners_take_none_and_far_edgels_are_safe() {
        let c = contour(&[(10.0, 10.0), (11.0, 10.0), (12.0, 10.0)]);
        // A frame whose corners are all gone: once an overflow of the empty grid's cell index.
        assert_eq!(
            on_contours(std::slice::from_ref(&c), &[], 2.0),
            vec![vec![]]
        );
        let corner = Corner {
            x: 11.2,
            y: 10.5,
            score: 1.0,
        };
        let far = contour(&[(1e30, -1e30), (f32::MAX, 5.0)]);
        let on = on_contours(&[c, far], &[corner], 2.0);
        assert_eq!(on, vec![vec![(0, 1)], vec![]]);
    }
}
