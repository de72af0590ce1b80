//! Coplanar groups of tracked corners without knowing the observer's motion, the seed's current
//! work (§7): five coplanar points have two projective invariants, ratios of determinants of
//! their homogeneous coordinates, that no camera motion changes; points off the plane change
//! them. Four points of a plane fix the homography of its motion between the frames, and a fifth
//! keeps both invariants exactly when the homography carries it onto where it was tracked, so the
//! test of a point against a group's four basis points is the pixel distance between its tracked
//! position and its transfer (the invariants' equality measured in the image, where the
//! tracker's error is known). The invariants themselves are reported per group.

/// Two views of one tracked point: (x, y) in frame 0 and in frame 1, pixels.
pub type Pair = ([f64; 2], [f64; 2]);

/// The two projective invariants of five coplanar points (no three collinear), I1 =
/// |m431||m521| / (|m421||m531|) and I2 = |m421||m532| / (|m432||m521|), m_ijk the matrix of
/// the homogeneous points i, j, k (1-based). None where a determinant vanishes.
pub fn five_point_invariants(p: &[[f64; 2]; 5]) -> Option<[f64; 2]> {
    let m = |i: usize, j: usize, k: usize| {
        let (a, b, c) = (p[i - 1], p[j - 1], p[k - 1]);
        a[0] * (b[1] - c[1]) - b[0] * (a[1] - c[1]) + c[0] * (a[1] - b[1])
    };
    let (d421, d531, d432, d521) = (m(4, 2, 1), m(5, 3, 1), m(4, 3, 2), m(5, 2, 1));
    let tiny = 1e-9;
    if d421.abs() < tiny || d531.abs() < tiny || d432.abs() < tiny || d521.abs() < tiny {
        return None;
    }
    Some([
        m(4, 3, 1) * d521 / (d421 * d531),
        d421 * m(5, 3, 2) / (d432 * d521),
    ])
}

/// A 3 × 3 homography, row-major, mapping frame 0 to frame 1.
pub type Homography = [[f64; 3]; 3];

/// `h` applied to p.
pub fn transfer(h: &Homography, p: [f64; 2]) -> Option<[f64; 2]> {
    let w = h[2][0] * p[0] + h[2][1] * p[1] + h[2][2];
    (w.abs() > 1e-12).then(|| {
        [
            (h[0][0] * p[0] + h[0][1] * p[1] + h[0][2]) / w,
            (h[1][0] * p[0] + h[1][1] * p[1] + h[1][2]) / w,
        ]
    })
}

/// The homography of four or more pairs by least squares (h33 = 1, about their centroid and
/// scaled, for conditioning); None when degenerate.
pub fn homography(pairs: &[Pair]) -> Option<Homography> {
    use nalgebra::{DMatrix, DVector};
    if pairs.len() < 4 {
        return None;
    }
    let n = pairs.len() as f64;
    let norm = |k: usize| {
        let c = pairs.iter().fold([0.0; 2], |a, p| {
            let q = if k == 0 { p.0 } else { p.1 };
            [a[0] + q[0] / n, a[1] + q[1] / n]
        });
        let s = pairs
            .iter()
            .map(|p| {
                let q = if k == 0 { p.0 } else { p.1 };
                (q[0] - c[0]).hypot(q[1] - c[1])
            })
            .sum::<f64>()
            / n;
        (c, if s > 1e-9 { 1.0 / s } else { 1.0 })
    };
    let ((c0, s0), (c1, s1)) = (norm(0), norm(1));
    if pairs.len() == 4 {
        return exact4(pairs, (c0, s0), (c1, s1));
    }
    let mut a = DMatrix::<f64>::zeros(2 * pairs.len(), 8);
    let mut b = DVector::<f64>::zeros(2 * pairs.len());
    for (k, pair) in pairs.iter().enumerate() {
        let (rows, rhs) = dlt_rows(pair, (c0, s0), (c1, s1));
        for (i, (row, r)) in rows.iter().zip(rhs).enumerate() {
            for (j, &val) in row.iter().enumerate() {
                a[(2 * k + i, j)] = val;
            }
            b[2 * k + i] = r;
        }
    }
    let svd = a.svd(true, true);
    let sv = &svd.singular_values;
    if sv.iter().copied().fold(f64::INFINITY, f64::min) < 1e-8 * sv.max() {
        return None;
    }
    let h = svd.solve(&b, 1e-12).ok()?;
    Some(denormalise(
        [h[0], h[1], h[2], h[3], h[4], h[5], h[6], h[7]],
        (c0, s0),
        (c1, s1),
    ))
}

/// A normalisation of one frame's points: their centroid and the scale that makes their mean
/// distance from it one.
type Norm = ([f64; 2], f64);

/// The two rows (and right-hand sides) a pair gives the homography's eight unknowns (h33 = 1),
/// in the normalised coordinates of each frame.
fn dlt_rows(&(p, q): &Pair, n0: Norm, n1: Norm) -> ([[f64; 8]; 2], [f64; 2]) {
    let (x, y) = ((p[0] - n0.0[0]) * n0.1, (p[1] - n0.0[1]) * n0.1);
    let (u, v) = ((q[0] - n1.0[0]) * n1.1, (q[1] - n1.0[1]) * n1.1);
    (
        [
            [x, y, 1.0, 0.0, 0.0, 0.0, -u * x, -u * y],
            [0.0, 0.0, 0.0, x, y, 1.0, -v * x, -v * y],
        ],
        [u, v],
    )
}

/// The homography of exactly four pairs (an 8 × 8 solve on the stack: the grouping tries many).
fn exact4(pairs: &[Pair], n0: Norm, n1: Norm) -> Option<Homography> {
    let mut a = nalgebra::SMatrix::<f64, 8, 8>::zeros();
    let mut b = nalgebra::SVector::<f64, 8>::zeros();
    for (k, pair) in pairs.iter().enumerate() {
        let (rows, rhs) = dlt_rows(pair, n0, n1);
        for (i, (row, r)) in rows.iter().zip(rhs).enumerate() {
            for (j, &val) in row.iter().enumerate() {
                a[(2 * k + i, j)] = val;
            }
            b[2 * k + i] = r;
        }
    }
    let h = a.lu().solve(&b)?;
    h.iter()
        .all(|v| v.is_finite())
        .then(|| denormalise([h[0], h[1], h[2], h[3], h[4], h[5], h[6], h[7]], n0, n1))
}

/// The homography between the points themselves of one between their normalised forms:
/// H = T1⁻¹ Hn T0.
fn denormalise(h: [f64; 8], (c0, s0): Norm, (c1, s1): Norm) -> Homography {
    let hn = [[h[0], h[1], h[2]], [h[3], h[4], h[5]], [h[6], h[7], 1.0]];
    let t0 = [
        [s0, 0.0, -s0 * c0[0]],
        [0.0, s0, -s0 * c0[1]],
        [0.0, 0.0, 1.0],
    ];
    let t1i = [
        [1.0 / s1, 0.0, c1[0]],
        [0.0, 1.0 / s1, c1[1]],
        [0.0, 0.0, 1.0],
    ];
    let mul = |a: &Homography, b: &Homography| {
        let mut m = [[0.0; 3]; 3];
        for i in 0..3 {
            for j in 0..3 {
                m[i][j] = (0..3).map(|k| a[i][k] * b[k][j]).sum();
            }
        }
        m
    };
    mul(&t1i, &mul(&hn, &t0))
}

/// Settings of the grouping.
#[derive(Debug, Clone, PartialEq)]
pub struct GroupParams {
    /// A point belongs to a group when its transfer by the group's homography lies this close
    /// to where it was tracked, pixels.
    pub transfer_px: f64,
    /// Basis points are drawn from a seed's neighbours within this radius, pixels.
    pub radius: f64,
    /// Fewest points in a group (four fix it; more test it).
    pub min_points: usize,
    /// Random bases tried per seed (a fixed seed: deterministic).
    pub bases: usize,
}

impl Default for GroupParams {
    fn default() -> Self {
        GroupParams {
            transfer_px: 0.25,
            radius: 90.0,
            min_points: 7,
            bases: 40,
        }
    }
}

/// A coplanar group: indices into the pairs, and the spread of its invariants.
#[derive(Debug, Clone, PartialEq)]
pub struct Group {
    /// The pairs in the group.
    pub members: Vec<usize>,
    /// The homography of the group's plane from frame 0 to frame 1.
    pub homography: Homography,
    /// Median over the members beyond the basis of the largest relative change of the two
    /// five-point invariants (with the basis) between the frames.
    pub invariant_change: f64,
    /// Root-mean-square transfer error of the members, pixels.
    pub rms_px: f64,
}

/// Groups of coplanar points among `pairs`: each seed in turn (of the points not yet grouped)
/// tries bases of itself and three neighbours, keeps the homography most of the ungrouped points
/// near it obey, refits it to them, and makes a group of at least `min_points`.
pub fn coplanar_groups(pairs: &[Pair], params: &GroupParams) -> Vec<Group> {
    let mut free = vec![true; pairs.len()];
    let mut groups = Vec::new();
    let mut rng = 0x2545_F491_4F6C_DD1Du64 ^ pairs.len() as u64;
    let mut next = |n: usize| {
        rng ^= rng << 13;
        rng ^= rng >> 7;
        rng ^= rng << 17;
        (rng % n as u64) as usize
    };
    let dist2 = |a: [f64; 2], b: [f64; 2]| (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2);
    let t2 = params.transfer_px * params.transfer_px;
    let obeys = |h: &Homography, k: usize| {
        transfer(h, pairs[k].0).is_some_and(|t| dist2(t, pairs[k].1) <= t2)
    };
    let members_of = |h: &Homography, free: &[bool], reach: &[usize]| -> Vec<usize> {
        reach
            .iter()
            .copied()
            .filter(|&k| free[k] && obeys(h, k))
            .collect()
    };
    let (r1, r2) = (
        params.radius * params.radius,
        4.0 * params.radius * params.radius,
    );
    let mut reach = Vec::new();
    let mut members = Vec::new();
    for seed in 0..pairs.len() {
        if !free[seed] {
            continue;
        }
        // The ungrouped points a group of this seed may take (within twice the radius), and
        // its basis' candidates (within the radius).
        let at = pairs[seed].0;
        reach.clear();
        reach.extend((0..pairs.len()).filter(|&k| free[k] && dist2(pairs[k].0, at) <= r2));
        let near: Vec<usize> = reach
            .iter()
            .copied()
            .filter(|&k| k != seed && dist2(pairs[k].0, at) <= r1)
            .collect();
        if near.len() + 1 < params.min_points {
            continue;
        }
        let mut best: Vec<usize> = Vec::new();
        // Bases to try: all `bases`, or fewer once the best group is large enough that a basis
        // of it would have been drawn with 99 % probability by now (the seed and three points
        // of its `near` neighbours, each on the plane with the best group's share of them).
        let mut enough = params.bases;
        for tried in 0..params.bases {
            if tried >= enough {
                break;
            }
            let mut basis = vec![seed];
            while basis.len() < 4 {
                let k = near[next(near.len())];
                if !basis.contains(&k) {
                    basis.push(k);
                }
            }
            let pts: Vec<Pair> = basis.iter().map(|&k| pairs[k]).collect();
            if !spread(&pts) {
                continue;
            }
            let Some(h) = homography(&pts) else {
                continue;
            };
            if !obeys(&h, seed) {
                continue;
            }
            // Its members, given up as soon as it can no longer beat the best (the choice is
            // the same as counting them all: a tie keeps the first).
            members.clear();
            let need = best.len().max(params.min_points - 1);
            for (i, &k) in reach.iter().enumerate() {
                if members.len() + (reach.len() - i) <= need {
                    break;
                }
                if obeys(&h, k) {
                    members.push(k);
                }
            }
            if members.len() > best.len() && members.len() > need {
                best.clone_from(&members);
                let on = near.iter().filter(|k| best.contains(k)).count() as f64;
                let w = (on / near.len() as f64).clamp(1e-6, 1.0 - 1e-9);
                let draws = (0.01f64.ln() / (1.0 - w * w * w).ln()).ceil();
                enough = enough.min(draws.max(1.0) as usize);
            }
        }
        if best.len() < params.min_points {
            continue;
        }
        // Refit on the members, and take the members of the refit.
        let pts: Vec<Pair> = best.iter().map(|&k| pairs[k]).collect();
        let Some(h) = homography(&pts) else {
            continue;
        };
        let members = members_of(&h, &free, &reach);
        if members.len() < params.min_points {
            continue;
        }
        for &k in &members {
            free[k] = false;
        }
        let rms = (members
            .iter()
            .filter_map(|&k| Some(dist2(transfer(&h, pairs[k].0)?, pairs[k].1)))
            .sum::<f64>()
            / members.len() as f64)
            .sqrt();
        groups.push(Group {
            invariant_change: invariant_change(pairs, &members),
            members,
            homography: h,
            rms_px: rms,
        });
    }
    groups
}

/// No three of four points nearly collinear (each triangle's area at least 1 % of the square
/// of the largest distance between them).
fn spread(pts: &[Pair]) -> bool {
    let p: Vec<[f64; 2]> = pts.iter().map(|p| p.0).collect();
    let mut big2 = 0.0f64;
    for a in &p {
        for b in &p {
            big2 = big2.max((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2));
        }
    }
    let tri = |a: [f64; 2], b: [f64; 2], c: [f64; 2]| {
        0.5 * ((b[0] - a[0]) * (c[1] - a[1]) - (c[0] - a[0]) * (b[1] - a[1])).abs()
    };
    big2 > 16.0
        && [(0, 1, 2), (0, 1, 3), (0, 2, 3), (1, 2, 3)]
            .iter()
            .all(|&(i, j, k)| tri(p[i], p[j], p[k]) >= 0.01 * big2)
}

/// Four well-spread members of a group: the first, the farthest from it, the one making the
/// largest triangle with those, and the one whose smallest triangle with the three is largest.
fn basis(pairs: &[Pair], members: &[usize]) -> [usize; 4] {
    let p = |k: usize| pairs[k].0;
    let tri = |a: [f64; 2], b: [f64; 2], c: [f64; 2]| {
        0.5 * ((b[0] - a[0]) * (c[1] - a[1]) - (c[0] - a[0]) * (b[1] - a[1])).abs()
    };
    let best = |score: &dyn Fn(usize) -> f64| {
        members
            .iter()
            .copied()
            .max_by(|&i, &j| score(i).total_cmp(&score(j)).then(j.cmp(&i)))
            .unwrap_or(members[0])
    };
    let a = members[0];
    let b = best(&|k| (p(k)[0] - p(a)[0]).hypot(p(k)[1] - p(a)[1]));
    let c = best(&|k| tri(p(a), p(b), p(k)));
    let d = best(&|k| {
        tri(p(a), p(b), p(k))
            .min(tri(p(a), p(c), p(k)))
            .min(tri(p(b), p(c), p(k)))
    });
    [a, b, c, d]
}

/// The median, over a group's members beyond a well-spread basis of four, of the largest relative change of
/// the two five-point invariants (the first four and the member) between the frames.
fn invariant_change(pairs: &[Pair], members: &[usize]) -> f64 {
    if members.len() < 5 {
        return f64::NAN;
    }
    let b = basis(pairs, members);
    let mut ch: Vec<f64> = members
        .iter()
        .filter(|k| !b.contains(k))
        .filter_map(|&k| {
            let pick = |f: usize| {
                let q = |i: usize| if f == 0 { pairs[i].0 } else { pairs[i].1 };
                [q(b[0]), q(b[1]), q(b[2]), q(b[3]), q(k)]
            };
            let (i0, i1) = (
                five_point_invariants(&pick(0))?,
                five_point_invariants(&pick(1))?,
            );
            Some(
                (0..2)
                    .map(|j| (i1[j] - i0[j]).abs() / i0[j].abs().max(1e-9))
                    .fold(0.0, f64::max),
            )
        })
        .collect();
    if ch.is_empty() {
        return f64::NAN;
    }
    let mid = ch.len() / 2;
    ch.select_nth_unstable_by(mid, f64::total_cmp);
    ch[mid]
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A pinhole camera (f 500, centre (320, 240)) moving by `t` and turning by `yaw`.
    fn project(p: [f64; 3], t: [f64; 3], yaw: f64) -> [f64; 2] {
        let (s, c) = yaw.sin_cos();
        let q = [p[0] - t[0], p[1] - t[1], p[2] - t[2]];
        let r = [c * q[0] - s * q[2], q[1], s * q[0] + c * q[2]];
        [320.0 + 500.0 * r[0] / r[2], 240.0 + 500.0 * r[1] / r[2]]
    }

    /// The invariants of five coplanar points do not change under any camera motion; a point
    /// off their plane changes them.
    #[test]
    fn five_coplanar_points_keep_their_invariants() {
        let plane = |u: f64, v: f64| [u, v, 4.0 + 0.4 * u - 0.2 * v];
        let pts =
            [(0.0, 0.0), (1.0, 0.1), (0.2, 0.9), (1.1, 1.2), (0.5, 0.4)].map(|(u, v)| plane(u, v));
        let view = |pts: &[[f64; 3]; 5], t, yaw| pts.map(|p| project(p, t, yaw));
        let i0 = five_point_invariants(&view(&pts, [0.0; 3], 0.0)).expect("general position");
        let i1 =
            five_point_invariants(&view(&pts, [0.3, -0.1, 0.8], 0.2)).expect("general position");
        assert!((i0[0] - i1[0]).abs() < 1e-9 && (i0[1] - i1[1]).abs() < 1e-9);
        let mut off = pts;
        off[4][2] += 0.8;
        let j0 = five_point_invariants(&view(&off, [0.0; 3], 0.0)).expect("general position");
        let j1 =
            five_point_invariants(&view(&off, [0.3, -0.1, 0.8], 0.2)).expect("general position");
        assert!((j0[0] - j1[0]).abs() > 1e-3 || (j0[1] - j1[1]).abs() > 1e-3);
    }

    /// Points on two planes (a wall and a box face nearer) seen by a camera driving forward and
    /// turning a little are split into their planes, with every member on its own plane.
    #[test]
    fn points_on_two_planes_are_split_into_their_planes() {
        let (t, yaw) = ([0.02, 0.0, 0.25], 0.01);
        let mut world = Vec::new();
        for k in 0..30 {
            let (u, v) = ((k % 6) as f64 * 0.45 - 1.2, (k / 6) as f64 * 0.35 - 0.8);
            world.push(([u, v, 6.0], 0));
            let (a, b) = ((k % 5) as f64 * 0.2 + 0.4, (k / 5) as f64 * 0.15 - 0.3);
            world.push(([a, b, 3.0 + 0.5 * a], 1));
        }
        let pairs: Vec<Pair> = world
            .iter()
            .map(|(p, _)| (project(*p, [0.0; 3], 0.0), project(*p, t, yaw)))
            .collect();
        let groups = coplanar_groups(&pairs, &GroupParams::default());
        assert!(groups.len() >= 2, "{} groups", groups.len());
        let grouped: usize = groups.iter().map(|g| g.members.len()).sum();
        assert!(grouped >= 48, "{grouped} of 60 grouped");
        for g in &groups {
            let plane = world[g.members[0]].1;
            assert!(
                g.members.iter().all(|&k| world[k].1 == plane),
                "a mixed group"
            );
            assert!(
                g.invariant_change < 1e-6,
                "invariants changed by {}",
                g.invariant_change
            );
        }
    }
}
