//! Closed outlines from open contours: the faces of the contour graph.
//!
//! The area estimator of the time to contact ([`super::area`]) needs a closed image curve, but
//! the edge linking breaks contours at junctions (T, Y, X: see [`crate::perception::edges`]), so
//! the outline of an object against its background is almost never one closed contour: it is a
//! ring of contours that meet where the object's edges meet the background's. Here the contours
//! are the edges of a planar graph whose nodes are their ends (the ends within `join_px` of each
//! other are one node: a junction's contours all end on its pixel, and a short link between
//! two junctions is below the linking's least length), and every bounded face of that graph is
//! an image region enclosed by edges: a closed outline. A contour that ends where nothing goes
//! on from it is first continued straight on to a nearby end (low contrast leaves such gaps in
//! an outline, as where a dark object meets a dark background); contours that then still bound
//! no face (a dangling edge, a free end) are pruned; and what hangs into a face on a bridge (a
//! texture blob joined to the outline by one short contour) is cut from the face's walk.
//!
//! An outline is one surface's only where its boundary moves as one plane does; a face between
//! an object and the background behind it is bounded by both. That is for the caller to test
//! (the time-to-contact stage fits the boundary's normal flow with one affine motion and asks
//! the area rate and the affine divergence to agree).

use crate::perception::edges::{Contour, Edgel, End};

/// Settings of [`outlines`].
#[derive(Debug, Clone, PartialEq)]
pub struct OutlineParams {
    /// Contour ends within this of each other are one node, pixels.
    pub join_px: f32,
    /// A contour that ends where nothing goes on from it is joined to the nearest end of
    /// another node at most this far away, pixels, that lies within `gap_angle_deg` of the
    /// contour continued straight on (good continuation across the gap that low contrast
    /// leaves in an outline).
    pub max_gap_px: f32,
    /// See `max_gap_px`, degrees.
    pub gap_angle_deg: f32,
    /// Faces of more contours and gaps than this are not outlines (a face that winds round
    /// many contours is a region of clutter, not an object's face).
    pub max_parts: usize,
    /// Faces enclosing less than this are left out, pixels²: the area rate's error grows as
    /// the perimeter over the area (against render truth, `tests/ttc.rs`, outlines under
    /// 500 px² were 37 % out at the median, those of 500 px² and more 12 %).
    pub min_area: f64,
    /// Faces enclosing more than this share of the image are left out.
    pub max_area_share: f64,
}

impl Default for OutlineParams {
    fn default() -> Self {
        OutlineParams {
            join_px: 2.5,
            max_gap_px: 16.0,
            gap_angle_deg: 30.0,
            max_parts: 48,
            min_area: 1000.0,
            max_area_share: 0.25,
        }
    }
}

/// A closed outline: a face of the contour graph.
#[derive(Debug, Clone, PartialEq)]
pub struct Outline {
    /// The boundary as one closed contour (its edgels in order round the face).
    pub contour: Contour,
    /// Where each of the boundary's points comes from: (contour index, edgel index), None for
    /// a point filled in across a gap.
    pub source: Vec<Option<(u32, u32)>>,
    /// The contours round the face, in order, each with whether it is walked backwards.
    pub parts: Vec<(usize, bool)>,
    /// Gaps bridged round the face.
    pub gaps: usize,
}

/// Union-find root with path halving.
fn root(parent: &mut [usize], mut i: usize) -> usize {
    while parent[i] != i {
        parent[i] = parent[parent[i]];
        i = parent[i];
    }
    i
}

/// The point `dist` pixels of arclength in from one end of `c` (the first end for `from_first`),
/// or the contour's middle where it is shorter than twice that.
fn inward(c: &Contour, from_first: bool, dist: f32) -> Edgel {
    let n = c.edgels.len();
    let len = c.length();
    let d = dist.min(0.5 * len);
    if from_first {
        let k = c.arclength.partition_point(|&s| s < d).min(n - 1);
        c.edgels[k]
    } else {
        let k = c.arclength.partition_point(|&s| s <= len - d);
        c.edgels[k.saturating_sub(1).min(n - 1)]
    }
}

/// A face's walk (half-edges, the twin of h being h ^ 1) without what hangs into the face on
/// a bridge: the walk runs out along the bridge, round what hangs on it, and back along the
/// bridge's twin, and all of that encloses nothing. None where nothing is left (a tree).
fn without_spurs(walk: &[usize]) -> Option<Vec<usize>> {
    // Start where an edge is walked one way only, so that no spur is cut in two.
    let start = walk.iter().position(|&h| !walk.contains(&(h ^ 1)))?;
    let mut kept: Vec<usize> = Vec::with_capacity(walk.len());
    for k in 0..walk.len() {
        let h = walk[(start + k) % walk.len()];
        match kept.iter().rposition(|&g| g == (h ^ 1)) {
            Some(at) => kept.truncate(at),
            None => kept.push(h),
        }
    }
    (!kept.is_empty()).then_some(kept)
}

/// The bounded faces of the graph of the open `contours` (closed contours are left out: they
/// are their own outlines), each with at least three edgels and enclosing between
/// `params.min_area` and `params.max_area_share` of an image of `size`.
pub fn outlines(
    contours: &[Contour],
    size: (usize, usize),
    params: &OutlineParams,
) -> Vec<Outline> {
    // The open contours that can bound a face, and their two ends.
    let open: Vec<usize> = contours
        .iter()
        .enumerate()
        .filter(|(_, c)| !c.closed && c.edgels.len() >= 2)
        .map(|(i, _)| i)
        .collect();
    let m = open.len();
    if m == 0 {
        return Vec::new();
    }
    // End k of open contour j is endpoint 2j + k.
    let end_at = |p: usize| {
        let c = &contours[open[p / 2]];
        if p.is_multiple_of(2) {
            c.edgels[0]
        } else {
            *c.edgels.last().expect("two edgels")
        }
    };
    // The direction each end leaves its node along its contour, towards a point a few pixels in.
    // Half-edge h = 2j + k leaves from end k, so this is also each contour half-edge's angle.
    let mut angle: Vec<f32> = (0..2 * m)
        .map(|p| {
            let (e, q) = (end_at(p), inward(&contours[open[p / 2]], p % 2 == 0, 4.0));
            (q.y - e.y).atan2(q.x - e.x)
        })
        .collect();
    let pts: Vec<[f32; 2]> = (0..2 * m)
        .map(|p| {
            let e = end_at(p);
            [e.x, e.y]
        })
        .collect();
    let d2 = |p: usize, q: usize| (pts[p][0] - pts[q][0]).powi(2) + (pts[p][1] - pts[q][1]).powi(2);
    // Nodes: the ends joined within `join_px`.
    let mut parent: Vec<usize> = (0..2 * m).collect();
    let join2 = params.join_px * params.join_px;
    let grid = Grid::new(&pts, params.join_px, size);
    for (p, &at) in pts.iter().enumerate() {
        for q in grid.near(at) {
            if q > p && d2(p, q) <= join2 {
                let (rp, rq) = (root(&mut parent, p), root(&mut parent, q));
                if rp != rq {
                    parent[rp.max(rq)] = rp.min(rq);
                }
            }
        }
    }
    let node_of: Vec<usize> = (0..2 * m).map(|p| root(&mut parent, p)).collect();
    // Edges: the contours (edge j < m is open[j], from the node of its end 0 to that of its
    // end 1), then the gaps bridged. Half-edge 2j runs edge j from its first node, 2j + 1 back.
    let mut ends: Vec<[usize; 2]> = (0..m)
        .map(|j| [node_of[2 * j], node_of[2 * j + 1]])
        .collect();
    // Gaps: a contour that ends where nothing goes on from it (its node has no other edge, a
    // loop on the node apart) is continued straight on to the nearest end of another node
    // within `max_gap_px` and `gap_angle_deg` of its direction.
    let mut others = vec![0usize; 2 * m];
    for e in &ends {
        if e[0] != e[1] {
            others[e[0]] += 1;
            others[e[1]] += 1;
        }
    }
    let tol = params.gap_angle_deg.to_radians();
    let off = |a: f32, b: f32| {
        let d = (a - b).rem_euclid(std::f32::consts::TAU);
        d.min(std::f32::consts::TAU - d)
    };
    let mut best: Vec<Option<(f32, usize)>> = vec![None; 2 * m];
    let max2 = params.max_gap_px * params.max_gap_px;
    let grid = Grid::new(&pts, params.max_gap_px, size);
    for p in (0..2 * m).filter(|&p| others[node_of[p]] == 1) {
        for q in grid.near(pts[p]) {
            let dd = d2(p, q);
            if dd > max2 || node_of[p] == node_of[q] {
                continue;
            }
            // Continued beyond its end, a contour runs opposite to the way it leaves its node.
            let towards = (pts[q][1] - pts[p][1]).atan2(pts[q][0] - pts[p][0]);
            let dev = off(angle[p] + std::f32::consts::PI, towards);
            if dev > tol {
                continue;
            }
            let score = dd.sqrt() * (1.0 + dev);
            if best[p].is_none_or(|(s, b)| score < s || (score == s && q < b)) {
                best[p] = Some((score, q));
            }
        }
    }
    // Each pair of nodes bridged once (two ends may each pick the other).
    let mut bridges: Vec<(usize, usize, usize, usize)> = (0..2 * m)
        .filter_map(|p| {
            let (_, q) = best[p]?;
            let (a, b) = (node_of[p], node_of[q]);
            Some((a.min(b), a.max(b), p, q))
        })
        .collect();
    bridges.sort_unstable();
    bridges.dedup_by_key(|b| (b.0, b.1));
    for (_, _, p, q) in bridges {
        let ([px, py], [qx, qy]) = (pts[p], pts[q]);
        ends.push([node_of[p], node_of[q]]);
        angle.push((qy - py).atan2(qx - px));
        angle.push((py - qy).atan2(px - qx));
    }
    let edges = ends.len();
    let origin = |h: usize| ends[h / 2][h % 2];
    let target = |h: usize| ends[h / 2][1 - h % 2];
    // The half-edges by the node they leave, each node's in the order of increasing angle
    // atan2(y, x): node n's are `by_node[at[n]..at[n + 1]]`.
    let nodes = 2 * m;
    let mut by_node: Vec<usize> = (0..2 * edges).collect();
    by_node.sort_unstable_by(|&g, &h| {
        origin(g)
            .cmp(&origin(h))
            .then(angle[g].total_cmp(&angle[h]))
            .then(g.cmp(&h))
    });
    let mut at = vec![0usize; nodes + 1];
    for &h in &by_node {
        at[origin(h) + 1] += 1;
    }
    for n in 0..nodes {
        at[n + 1] += at[n];
    }
    // Prune the edges at nodes of degree one until none is left (they bound no face).
    let mut degree: Vec<usize> = (0..nodes).map(|n| at[n + 1] - at[n]).collect();
    let mut alive = vec![true; edges];
    let mut stack: Vec<usize> = (0..nodes).filter(|&n| degree[n] == 1).collect();
    while let Some(n) = stack.pop() {
        if degree[n] != 1 {
            continue;
        }
        let Some(&h) = by_node[at[n]..at[n + 1]].iter().find(|&&h| alive[h / 2]) else {
            continue;
        };
        alive[h / 2] = false;
        for o in ends[h / 2] {
            degree[o] -= 1;
            if degree[o] == 1 {
                stack.push(o);
            }
        }
    }
    // The live half-edges, in the same order, and where each stands in its node's list.
    let mut live: Vec<usize> = Vec::with_capacity(by_node.len());
    let mut live_at = vec![0usize; nodes + 1];
    let mut pos = vec![usize::MAX; 2 * edges];
    for n in 0..nodes {
        live_at[n] = live.len();
        for &h in &by_node[at[n]..at[n + 1]] {
            if alive[h / 2] {
                pos[h] = live.len() - live_at[n];
                live.push(h);
            }
        }
    }
    live_at[nodes] = live.len();
    // The face to the right of each half-edge: arriving at a node along h, leave along the
    // half-edge next after h's twin in the order of increasing angle.
    let next = |h: usize| {
        let v = target(h);
        let len = live_at[v + 1] - live_at[v];
        live[live_at[v] + (pos[h ^ 1] + 1) % len]
    };
    let max_area = params.max_area_share * (size.0 * size.1) as f64;
    // Each open contour's shoelace sum along it, forward (twice its signed area's share).
    let shoe: Vec<f64> = open
        .iter()
        .map(|&i| {
            contours[i]
                .edgels
                .windows(2)
                .map(|w| {
                    f64::from(w[0].x) * f64::from(w[1].y) - f64::from(w[1].x) * f64::from(w[0].y)
                })
                .sum()
        })
        .collect();
    let mut seen = vec![false; 2 * edges];
    let mut faces = Vec::new();
    for start in (0..2 * edges).filter(|&h| alive[h / 2]) {
        if seen[start] {
            continue;
        }
        let mut walk = Vec::new();
        let mut h = start;
        let mut ok = true;
        loop {
            if seen[h] {
                // Ran into another face's half-edge: cannot happen on a consistent rotation
                // system; drop the walk rather than loop.
                ok = false;
                break;
            }
            seen[h] = true;
            walk.push(h);
            h = next(h);
            if h == start {
                break;
            }
        }
        // A walk far longer than the longest outline is some component's outer boundary, or
        // clutter: not worth cutting its spurs.
        if !ok || walk.len() > 4 * params.max_parts {
            continue;
        }
        let Some(walk) = without_spurs(&walk) else {
            continue;
        };
        if walk.len() > params.max_parts {
            continue;
        }
        // Its area from the contours' own shoelace sums and the joins between them, before
        // any of it is built: most walks enclose too little, or are outer boundaries.
        let parts: Vec<usize> = walk.iter().copied().filter(|h| h / 2 < m).collect();
        if parts.is_empty() {
            continue;
        }
        let mut twice = 0.0;
        for (k, &h) in parts.iter().enumerate() {
            let g = parts[(k + 1) % parts.len()];
            twice += if h % 2 == 0 {
                shoe[h / 2]
            } else {
                -shoe[h / 2]
            };
            let (a, b) = (end_at(h ^ 1), end_at(g));
            twice += f64::from(a.x) * f64::from(b.y) - f64::from(b.x) * f64::from(a.y);
        }
        if -0.5 * twice < 0.9 * params.min_area || -0.5 * twice > 1.1 * max_area {
            continue;
        }
        faces.extend(face(contours, &open, &walk, m, (params.min_area, max_area)));
    }
    faces
}

/// Points sorted into a grid of square cells (a counting sort), for the points near one.
struct Grid {
    cell: f32,
    w: usize,
    h: usize,
    /// Cell c holds `order[start[c]..start[c + 1]]`.
    start: Vec<usize>,
    order: Vec<usize>,
}

impl Grid {
    /// `pts` in cells of `cell` pixels over an image of `size` (points outside it go to the
    /// border cells).
    fn new(pts: &[[f32; 2]], cell: f32, size: (usize, usize)) -> Grid {
        let cell = cell.max(0.5);
        let w = (size.0 as f32 / cell).ceil() as usize + 1;
        let h = (size.1 as f32 / cell).ceil() as usize + 1;
        let mut g = Grid {
            cell,
            w,
            h,
            start: vec![0; w * h + 1],
            order: vec![0; pts.len()],
        };
        let cells: Vec<usize> = pts.iter().map(|&p| g.cell_of(p)).collect();
        for &c in &cells {
            g.start[c + 1] += 1;
        }
        for c in 0..w * h {
            g.start[c + 1] += g.start[c];
        }
        let mut fill = g.start.clone();
        for (p, &c) in cells.iter().enumerate() {
            g.order[fill[c]] = p;
            fill[c] += 1;
        }
        g
    }

    fn xy(&self, p: [f32; 2]) -> (usize, usize) {
        let x = ((p[0] / self.cell).floor().max(0.0) as usize).min(self.w - 1);
        let y = ((p[1] / self.cell).floor().max(0.0) as usize).min(self.h - 1);
        (x, y)
    }

    fn cell_of(&self, p: [f32; 2]) -> usize {
        let (x, y) = self.xy(p);
        y * self.w + x
    }

    /// The points in the 3 × 3 cells round `p`: every point within one cell's size of it, and
    /// some farther.
    fn near(&self, p: [f32; 2]) -> impl Iterator<Item = usize> + '_ {
        let (cx, cy) = self.xy(p);
        (cy.saturating_sub(1)..(cy + 2).min(self.h)).flat_map(move |y| {
            (cx.saturating_sub(1)..(cx + 2).min(self.w)).flat_map(move |x| {
                let c = y * self.w + x;
                self.order[self.start[c]..self.start[c + 1]].iter().copied()
            })
        })
    }
}

/// The outline of one face's walk: the edgels of its contours in order round it, and where the
/// walk crosses a gap (a bridged one, or between ends joined at a node) a point a pixel with no
/// edgel behind it. None where it has fewer than three points, does not run round its face (a
/// walk anticlockwise in x, y: an outer boundary) or encloses an area outside `area` (least,
/// most; pixels²).
fn face(
    contours: &[Contour],
    open: &[usize],
    walk: &[usize],
    m: usize,
    area: (f64, f64),
) -> Option<Outline> {
    let mut edgels: Vec<Edgel> = Vec::new();
    let mut source: Vec<Option<(u32, u32)>> = Vec::new();
    let mut parts = Vec::new();
    let mut gaps = 0;
    for &h in walk {
        if h / 2 >= m {
            gaps += 1;
            continue;
        }
        let i = open[h / 2];
        let c = &contours[i];
        let n = c.edgels.len();
        let backward = h % 2 == 1;
        parts.push((i, backward));
        for t in 0..n {
            let k = if backward { n - 1 - t } else { t };
            let e = c.edgels[k];
            // A junction's pixel ends both contours that meet there: once only.
            if edgels
                .last()
                .is_some_and(|l: &Edgel| l.x == e.x && l.y == e.y)
            {
                continue;
            }
            edgels.push(e);
            source.push(Some((i as u32, k as u32)));
        }
    }
    if edgels.len() > 1 {
        let (a, b) = (edgels[0], edgels[edgels.len() - 1]);
        if a.x == b.x && a.y == b.y {
            edgels.pop();
            source.pop();
        }
    }
    if edgels.len() < 3 {
        return None;
    }
    // Fill every jump of more than a pixel and a half with points a pixel apart, unmeasured.
    let n = edgels.len();
    let mut filled = Vec::with_capacity(n);
    let mut from = Vec::with_capacity(n);
    for i in 0..n {
        let (a, b) = (edgels[i], edgels[(i + 1) % n]);
        filled.push(a);
        from.push(source[i]);
        let len = (b.x - a.x).hypot(b.y - a.y);
        if len > 1.5 {
            let steps = len.round() as usize;
            let (tx, ty) = ((b.x - a.x) / len, (b.y - a.y) / len);
            for k in 1..steps {
                let t = k as f32 / steps as f32;
                filled.push(Edgel {
                    x: a.x + t * (b.x - a.x),
                    y: a.y + t * (b.y - a.y),
                    nx: -ty,
                    ny: tx,
                    strength: 0.0,
                });
                from.push(None);
            }
        }
    }
    let mut arclength = Vec::with_capacity(filled.len());
    let mut s = 0.0;
    for i in 0..filled.len() {
        if i > 0 {
            s += (filled[i].x - filled[i - 1].x).hypot(filled[i].y - filled[i - 1].y);
        }
        arclength.push(s);
    }
    let o = Outline {
        contour: Contour {
            edgels: filled,
            arclength,
            closed: true,
            ends: [End::Free, End::Free],
        },
        source: from,
        parts,
        gaps,
    };
    // A bounded face runs round with the face on the walk's right, so its signed area is
    // negative; each component's outer boundary runs the other way.
    let enclosed = -o.signed_area();
    (enclosed >= area.0 && enclosed <= area.1).then_some(o)
}

impl Outline {
    /// The shoelace area of the boundary, positive for a walk anticlockwise in x, y, pixels².
    pub fn signed_area(&self) -> f64 {
        let e = &self.contour.edgels;
        let n = e.len();
        (0..n)
            .map(|i| {
                let (a, b) = (&e[i], &e[(i + 1) % n]);
                f64::from(a.x) * f64::from(b.y) - f64::from(b.x) * f64::from(a.y)
            })
            .sum::<f64>()
            * 0.5
    }

    /// The area enclosed, pixels².
    pub fn area(&self) -> f64 {
        self.signed_area().abs()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A contour along the polyline `pts`, an edgel every pixel of length, gradient to the left.
    fn polyline(pts: &[[f32; 2]]) -> Contour {
        let mut edgels = Vec::new();
        for w in pts.windows(2) {
            let ([x0, y0], [x1, y1]) = (w[0], w[1]);
            let len = (x1 - x0).hypot(y1 - y0);
            let steps = len.round().max(1.0) as usize;
            for k in 0..steps {
                let t = k as f32 / steps as f32;
                edgels.push(Edgel {
                    x: x0 + t * (x1 - x0),
                    y: y0 + t * (y1 - y0),
                    nx: -(y1 - y0) / len,
                    ny: (x1 - x0) / len,
                    strength: 10.0,
                });
            }
        }
        let last = pts[pts.len() - 1];
        let e = *edgels.last().expect("a segment");
        edgels.push(Edgel {
            x: last[0],
            y: last[1],
            ..e
        });
        let mut arclength = vec![0.0];
        for i in 1..edgels.len() {
            let s = arclength[i - 1]
                + (edgels[i].x - edgels[i - 1].x).hypot(edgels[i].y - edgels[i - 1].y);
            arclength.push(s);
        }
        Contour {
            edgels,
            arclength,
            closed: false,
            ends: [End::Junction, End::Junction],
        }
    }

    fn areas(faces: &[Outline]) -> Vec<f64> {
        let mut a: Vec<f64> = faces
            .iter()
            .map(|f| {
                let e = &f.contour.edgels;
                let n = e.len();
                ((0..n)
                    .map(|i| {
                        let (p, q) = (e[i], e[(i + 1) % n]);
                        f64::from(p.x * q.y - q.x * p.y)
                    })
                    .sum::<f64>()
                    * 0.5)
                    .abs()
            })
            .collect();
        a.sort_by(f64::total_cmp);
        a
    }

    /// A square of side 40 split by its diagonal, each side a contour of its own and in mixed
    /// directions: two triangles of 800 px², and not the square round both (the outer face).
    #[test]
    fn a_square_with_its_diagonal_has_two_faces() {
        let (a, b, c, d) = ([10.0, 10.0], [50.0, 10.0], [50.0, 50.0], [10.0, 50.0]);
        let cs = vec![
            polyline(&[a, b]),
            polyline(&[c, b]),
            polyline(&[c, d]),
            polyline(&[a, d]),
            polyline(&[a, c]),
        ];
        let p = OutlineParams {
            min_area: 150.0,
            ..OutlineParams::default()
        };
        let faces = outlines(&cs, (64, 64), &p);
        let got = areas(&faces);
        assert_eq!(got.len(), 2, "{got:?}");
        for g in got {
            assert!((g - 800.0).abs() < 1.0, "{g}");
        }
        // Each triangle is walked round three contours, each once.
        for f in &faces {
            assert_eq!(f.parts.len(), 3);
            assert_eq!(f.source.len(), f.contour.edgels.len());
        }
    }

    /// An object's outline against a background edge: a box whose top meets a long horizontal
    /// edge behind it at two T-junctions, whose ends are a pixel or two apart (the linking's
    /// gaps), and a dangling edge into the box that bounds nothing. The box's face comes out
    /// whole; the free ends and the dangling edge close nothing.
    #[test]
    fn an_outline_closes_across_junction_gaps_and_ignores_dangling_edges() {
        let cs = vec![
            // The background edge, broken at the box's top corners.
            polyline(&[[0.0, 20.0], [29.0, 20.0]]),
            polyline(&[[31.0, 20.0], [69.0, 20.0]]),
            polyline(&[[71.0, 20.5], [100.0, 20.5]]),
            // The box: sides and bottom, the sides from a pixel below the junctions.
            polyline(&[[30.0, 21.5], [30.0, 60.0]]),
            polyline(&[[30.0, 60.0], [70.0, 60.0]]),
            polyline(&[[70.0, 60.0], [70.0, 21.5]]),
            // A dangling edge from the bottom into the box.
            polyline(&[[50.0, 60.0], [50.0, 45.0]]),
        ];
        let faces = outlines(&cs, (128, 96), &OutlineParams::default());
        let got = areas(&faces);
        assert_eq!(got.len(), 1, "{got:?}");
        assert!((got[0] - 40.0 * 40.0).abs() < 60.0, "{got:?}");
        let mut parts: Vec<usize> = faces[0].parts.iter().map(|p| p.0).collect();
        parts.sort_unstable();
        assert_eq!(parts, vec![1, 3, 4, 5]);
    }

    /// A small loop hanging into a box on a short contour (a texture blob joined to the box's
    /// side at a junction): the box's face walks out along the contour, round the loop and back;
    /// without that spur it is the box's outline, and the loop is a face of its own.
    #[test]
    fn what_hangs_into_a_face_on_a_bridge_is_cut_from_its_walk() {
        let (a, b, c, d) = ([10.0, 10.0], [50.0, 10.0], [50.0, 50.0], [10.0, 50.0]);
        let cs = vec![
            polyline(&[a, b]),
            polyline(&[b, c]),
            polyline(&[c, [10.0, 50.0]]),
            polyline(&[d, [10.0, 30.0]]),
            polyline(&[[10.0, 30.0], a]),
            // The bridge from the left side in, and a loop of 8 × 8 at its end.
            polyline(&[[10.0, 30.0], [20.0, 30.0]]),
            polyline(&[
                [20.0, 30.0],
                [20.0, 26.0],
                [28.0, 26.0],
                [28.0, 34.0],
                [20.0, 34.0],
                [20.0, 30.0],
            ]),
        ];
        let p = OutlineParams {
            min_area: 30.0,
            ..OutlineParams::default()
        };
        let faces = outlines(&cs, (100, 100), &p);
        let got = areas(&faces);
        assert_eq!(got.len(), 2, "{got:?}");
        assert!((got[0] - 64.0).abs() < 2.0, "{got:?}");
        assert!((got[1] - 1600.0).abs() < 2.0, "{got:?}");
        let mut box_parts: Vec<usize> = faces
            .iter()
            .find(|f| f.parts.len() > 1)
            .expect("the box")
            .parts
            .iter()
            .map(|p| p.0)
            .collect();
        box_parts.sort_unstable();
        assert_eq!(box_parts, vec![0, 1, 2, 3, 4]);
    }

    /// Faces outside the area limits, and faces of more contours than `max_parts`, are left
    /// out; closed contours are not in the graph.
    #[test]
    fn limits_leave_faces_out() {
        let (a, b, c, d) = ([10.0, 10.0], [50.0, 10.0], [50.0, 50.0], [10.0, 50.0]);
        let cs = vec![
            polyline(&[a, b]),
            polyline(&[b, c]),
            polyline(&[c, d]),
            polyline(&[d, a]),
        ];
        let p = OutlineParams::default();
        assert_eq!(outlines(&cs, (100, 100), &p).len(), 1);
        let small = OutlineParams {
            min_area: 1700.0,
            ..p.clone()
        };
        assert!(outlines(&cs, (100, 100), &small).is_empty());
        // 1600 px² is more than a quarter of a 70 × 70 image.
        assert!(outlines(&cs, (70, 70), &p).is_empty());
        let few = OutlineParams {
            max_parts: 3,
            ..p.clone()
        };
        assert!(outlines(&cs, (100, 100), &few).is_empty());
        let mut closed = cs.clone();
        for c in &mut closed {
            c.closed = true;
        }
        assert!(outlines(&closed, (100, 100), &p).is_empty());
    }
}
