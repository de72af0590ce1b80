//! The first-order (affine) image motion of a region, u(p) = u0 + A (p − p0), fitted robustly
//! to the measurements the edge flow has: each corner's full flow (two constraints) and each
//! edgel's normal flow (one, n · u(p) = normal). From A: divergence, curl and deformation
//! (Koenderink & van Doorn's differential invariants, as Cipolla & Blake use them).

use nalgebra::{Cholesky, SMatrix, SVector};

/// One linear constraint on the flow at a point: n · u(x, y) = value (pixels a frame). A full
/// flow measurement is two, with n = (1, 0) and (0, 1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FlowConstraint {
    /// Image x, pixels.
    pub x: f32,
    /// Image y, pixels.
    pub y: f32,
    /// The unit direction the value is measured along, x.
    pub nx: f32,
    /// The unit direction, y.
    pub ny: f32,
    /// The flow's component along (nx, ny), pixels a frame.
    pub value: f32,
    /// Which measurement it belongs to (a corner's two constraints share one), for sampling.
    pub measurement: u32,
}

impl FlowConstraint {
    /// The two constraints of a full flow (u, v) at (x, y).
    pub fn full(x: f32, y: f32, u: f32, v: f32, measurement: u32) -> [FlowConstraint; 2] {
        [
            FlowConstraint {
                x,
                y,
                nx: 1.0,
                ny: 0.0,
                value: u,
                measurement,
            },
            FlowConstraint {
                x,
                y,
                nx: 0.0,
                ny: 1.0,
                value: v,
                measurement,
            },
        ]
    }
}

/// A first-order flow field about a point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Affine {
    /// The point the field is expanded about, pixels.
    pub p0: [f64; 2],
    /// The flow at `p0`, pixels a frame.
    pub u0: [f64; 2],
    /// The flow's gradient: a[i][j] = ∂u_i/∂x_j, per frame.
    pub a: [[f64; 2]; 2],
}

impl Affine {
    /// The flow at (x, y).
    pub fn flow_at(&self, x: f64, y: f64) -> [f64; 2] {
        let (dx, dy) = (x - self.p0[0], y - self.p0[1]);
        [
            self.u0[0] + self.a[0][0] * dx + self.a[0][1] * dy,
            self.u0[1] + self.a[1][0] * dx + self.a[1][1] * dy,
        ]
    }

    /// The divergence ∂u/∂x + ∂v/∂y, per frame: positive for an approach.
    pub fn divergence(&self) -> f64 {
        self.a[0][0] + self.a[1][1]
    }

    /// The curl ∂v/∂x − ∂u/∂y, per frame (positive turns x towards y: clockwise on the image,
    /// whose y points down).
    pub fn curl(&self) -> f64 {
        self.a[1][0] - self.a[0][1]
    }

    /// The deformation: its magnitude (per frame) and the axis of expansion (radians from the
    /// image x axis towards y, in (−π/2, π/2]).
    pub fn deformation(&self) -> (f64, f64) {
        let d1 = self.a[0][0] - self.a[1][1];
        let d2 = self.a[0][1] + self.a[1][0];
        (d1.hypot(d2), 0.5 * d2.atan2(d1))
    }
}

/// Settings of the robust fit.
#[derive(Debug, Clone, PartialEq)]
pub struct FitParams {
    /// A constraint whose residual is below this (pixels) supports a hypothesis.
    pub inlier_px: f32,
    /// Random minimal samples tried (a fixed seed: the same constraints give the same fit).
    pub rounds: usize,
    /// Reweighting passes (Tukey's biweight) after the best sample.
    pub reweighting: usize,
    /// Fewest inlying constraints for a fit.
    pub min_inliers: usize,
}

impl Default for FitParams {
    fn default() -> Self {
        FitParams {
            inlier_px: 0.3,
            rounds: 48,
            reweighting: 4,
            min_inliers: 12,
        }
    }
}

/// A robust affine fit with its support.
#[derive(Debug, Clone, PartialEq)]
pub struct AffineFit {
    /// The field.
    pub affine: Affine,
    /// Constraints within the inlier threshold of it.
    pub inliers: usize,
    /// Constraints offered.
    pub offered: usize,
    /// The robust spread of the inliers' residuals, pixels (1.4826 × their median).
    pub sigma: f64,
    /// 1-sigma uncertainty of the divergence, per frame (from the fit's covariance).
    pub divergence_sigma: f64,
}

type M6 = SMatrix<f64, 6, 6>;
type V6 = SVector<f64, 6>;

/// The row of a constraint for the unknowns [u0x, u0y, a00, a01, a10, a11] about `p0`, the
/// position scaled by `scale`.
fn row(c: &FlowConstraint, p0: [f64; 2], scale: f64) -> V6 {
    let (dx, dy) = (
        (f64::from(c.x) - p0[0]) / scale,
        (f64::from(c.y) - p0[1]) / scale,
    );
    let (nx, ny) = (f64::from(c.nx), f64::from(c.ny));
    V6::new(nx, ny, nx * dx, nx * dy, ny * dx, ny * dy)
}

/// Weighted least squares over the constraints `(k, weight)` (indices into `rows` and `cs`, in
/// ascending order), with the Cholesky factor of the normal matrix (its inverse, wanted only
/// for the final fit's covariance, is left to the caller); None where they do not fix all six
/// parameters.
fn solve(
    rows: &[V6],
    cs: &[FlowConstraint],
    weighted: impl Iterator<Item = (usize, f64)>,
) -> Option<(V6, Cholesky<f64, nalgebra::Const<6>>)> {
    let mut m = M6::zeros();
    let mut b = V6::zeros();
    for (k, wi) in weighted {
        if wi <= 0.0 {
            continue;
        }
        let r = &rows[k];
        m += wi * r * r.transpose();
        b += wi * f64::from(cs[k].value) * r;
    }
    let chol = m.cholesky()?;
    let x = chol.solve(&b);
    // Reject a near-singular system: the smallest pivot relative to the largest.
    let d = chol.l().diagonal();
    let (lo, hi) = d.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), &v| {
        (lo.min(v.abs()), hi.max(v.abs()))
    });
    (lo > 1e-6 * hi).then_some((x, chol))
}

/// The random samples of [`fit`] are scored on at most this many of the constraints.
const SCORED: usize = 800;

/// Deterministic pseudo-random numbers (xorshift64*), so that a fit is a function of its input.
struct Rng(u64);

impl Rng {
    fn below(&mut self, n: usize) -> usize {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        ((self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 33) % n as u64) as usize
    }
}

/// The affine flow that most of `cs` agree with: random minimal samples (six constraints) scored
/// by how many constraints lie within `inlier_px`, then the best refined by iteratively
/// reweighted least squares with Tukey's biweight (outliers and other surfaces' measurements
/// weigh nothing). None with too few constraints or too little spread to fix the gradient.
pub fn fit(cs: &[FlowConstraint], params: &FitParams) -> Option<AffineFit> {
    if cs.len() < params.min_inliers.max(6) {
        return None;
    }
    let n = cs.len() as f64;
    let p0 = [
        cs.iter().map(|c| f64::from(c.x)).sum::<f64>() / n,
        cs.iter().map(|c| f64::from(c.y)).sum::<f64>() / n,
    ];
    let scale = (cs
        .iter()
        .map(|c| (f64::from(c.x) - p0[0]).powi(2) + (f64::from(c.y) - p0[1]).powi(2))
        .sum::<f64>()
        / n)
        .sqrt();
    if scale < 2.0 {
        return None;
    }
    let rows: Vec<V6> = cs.iter().map(|c| row(c, p0, scale)).collect();
    let residual = |x: &V6, k: usize| f64::from(cs[k].value) - rows[k].dot(x);
    let thr = f64::from(params.inlier_px);
    let mut rng = Rng(0x9E37_79B9_7F4A_7C15 ^ cs.len() as u64);
    let mut best: Option<(usize, V6)> = None;
    let stride = cs.len().div_ceil(SCORED).max(1);
    let mut w = vec![0.0; cs.len()];
    let mut picked = Vec::with_capacity(8);
    for _ in 0..params.rounds {
        picked.clear();
        let mut tries = 0;
        while picked.len() < 6 && tries < 40 {
            tries += 1;
            let k = rng.below(cs.len());
            if picked.contains(&k) {
                continue;
            }
            // A corner's other constraint comes with it.
            picked.push(k);
            for j in [k.wrapping_sub(1), k + 1] {
                if j < cs.len()
                    && cs[j].measurement == cs[k].measurement
                    && !picked.contains(&j)
                    && picked.len() < 6
                {
                    picked.push(j);
                }
            }
        }
        // The sample alone, in index order (the sums' order, so the bits do not depend on it).
        picked.sort_unstable();
        let Some((x, _)) = solve(&rows, cs, picked.iter().map(|&k| (k, 1.0))) else {
            continue;
        };
        // Scored on an even subset of at most SCORED constraints (the best of the rounds is
        // refined on all of them below).
        let support = (0..cs.len())
            .step_by(stride)
            .filter(|&k| residual(&x, k).abs() < thr)
            .count()
            * stride;
        if best.as_ref().is_none_or(|b| support > b.0) {
            best = Some((support, x));
        }
    }
    let (support, mut x) = best?;
    if support < params.min_inliers {
        return None;
    }
    let mut sigma = thr;
    let mut chol = None;
    for _ in 0..params.reweighting.max(1) {
        let mut r: Vec<f64> = (0..cs.len())
            .map(|k| residual(&x, k).abs())
            .filter(|r| *r < 3.0 * thr.max(sigma))
            .collect();
        if r.len() < 6 {
            return None;
        }
        let mid = r.len() / 2;
        r.select_nth_unstable_by(mid, f64::total_cmp);
        sigma = (1.4826 * r[mid]).max(0.02);
        let c = 4.685 * sigma;
        for (k, wk) in w.iter_mut().enumerate() {
            let u = residual(&x, k) / c;
            *wk = if u.abs() < 1.0 {
                (1.0 - u * u).powi(2)
            } else {
                0.0
            };
        }
        let Some((nx, nc)) = solve(&rows, cs, w.iter().copied().enumerate()) else {
            break;
        };
        x = nx;
        chol = Some(nc);
    }
    let inliers = (0..cs.len())
        .filter(|&k| residual(&x, k).abs() < thr.max(2.5 * sigma))
        .count();
    if inliers < params.min_inliers {
        return None;
    }
    // Divergence a00 + a11, of the scaled unknowns 2 and 5: its variance from the covariance
    // (sigma² times the inverse of the weighted normal matrix).
    let cov = chol.map_or_else(M6::identity, |c| c.inverse());
    let var = sigma * sigma * (cov[(2, 2)] + cov[(5, 5)] + 2.0 * cov[(2, 5)]);
    Some(AffineFit {
        affine: Affine {
            p0,
            u0: [x[0], x[1]],
            a: [[x[2] / scale, x[3] / scale], [x[4] / scale, x[5] / scale]],
        },
        inliers,
        offered: cs.len(),
        sigma,
        divergence_sigma: var.max(0.0).sqrt() / scale,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn field() -> Affine {
        Affine {
            p0: [320.0, 240.0],
            u0: [1.5, -0.7],
            a: [[0.040, 0.012], [-0.006, 0.030]],
        }
    }

    /// Exact corner flows and edgel normal flows of an affine field give the field back; its
    /// invariants are the textbook ones.
    #[test]
    fn an_exact_affine_field_is_recovered_with_its_invariants() {
        let f = field();
        let mut cs = Vec::new();
        for (m, k) in (0..40u32).enumerate() {
            let m = m as u32;
            let (x, y) = (
                200.0 + 7.3 * (k % 8) as f32 * 4.0,
                150.0 + 11.1 * (k / 8) as f32 * 3.0,
            );
            let u = f.flow_at(f64::from(x), f64::from(y));
            if k % 3 == 0 {
                cs.extend(FlowConstraint::full(x, y, u[0] as f32, u[1] as f32, m));
            } else {
                let a = k as f32 * 0.7;
                let (nx, ny) = (a.cos(), a.sin());
                cs.push(FlowConstraint {
                    x,
                    y,
                    nx,
                    ny,
                    value: (f64::from(nx) * u[0] + f64::from(ny) * u[1]) as f32,
                    measurement: m,
                });
            }
        }
        let got = fit(&cs, &FitParams::default()).expect("a fit");
        for (x, y) in [(230.0, 170.0), (330.0, 260.0)] {
            let (a, b) = (got.affine.flow_at(x, y), f.flow_at(x, y));
            assert!((a[0] - b[0]).abs() < 1e-3 && (a[1] - b[1]).abs() < 1e-3);
        }
        assert!((got.affine.divergence() - 0.070).abs() < 1e-5);
        assert!((got.affine.curl() - (-0.018)).abs() < 1e-5);
        let (mag, axis) = got.affine.deformation();
        assert!((mag - 0.010f64.hypot(0.006)).abs() < 1e-5);
        assert!((axis - 0.5 * 0.006f64.atan2(0.010)).abs() < 1e-4);
        assert_eq!(got.inliers, cs.len());
    }

    /// A third of the constraints from another motion (an occluder) do not move the fit.
    #[test]
    fn outliers_from_another_motion_weigh_nothing() {
        let f = field();
        let other = Affine {
            p0: [0.0, 0.0],
            u0: [-3.0, 2.0],
            a: [[0.0; 2]; 2],
        };
        let mut cs = Vec::new();
        for k in 0..90u32 {
            let (x, y) = (
                150.0 + 13.7 * (k % 10) as f32 * 3.0,
                100.0 + 17.3 * (k / 10) as f32 * 2.0,
            );
            let u = if k % 3 == 0 {
                other.flow_at(f64::from(x), f64::from(y))
            } else {
                f.flow_at(f64::from(x), f64::from(y))
            };
            // A little measurement noise, deterministic.
            let e = 0.03 * ((k * 7919) % 13) as f32 / 13.0 - 0.015;
            cs.extend(FlowConstraint::full(
                x,
                y,
                u[0] as f32 + e,
                u[1] as f32 - e,
                k,
            ));
        }
        let got = fit(&cs, &FitParams::default()).expect("a fit");
        assert!(
            (got.affine.divergence() - 0.070).abs() < 1e-3,
            "divergence {}",
            got.affine.divergence()
        );
        assert!((got.inliers as f64 - 120.0).abs() <= 4.0, "{}", got.inliers);
    }
}
