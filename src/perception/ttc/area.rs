//! The seed's second estimator of the time to contact: the rate of change of the area enclosed
//! by a closed image contour (Cipolla & Blake). By Green's theorem the rate is the normal flow
//! integrated round the contour, dA/dt = ∮ u·n̂ ds, so it needs the normal flow alone (no
//! aperture problem) and no calibration; for a frontal approach (dA/dt)/A is the divergence and
//! τ = 2A / (dA/dt).

use crate::perception::edges::Contour;

/// A closed contour's area and its rate of change.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AreaRate {
    /// Enclosed area, pixels².
    pub area: f64,
    /// Its rate of change, pixels² a frame.
    pub rate: f64,
    /// The share of the contour's length whose normal flow was measured (the rest is
    /// interpolated along it).
    pub coverage: f64,
}

impl AreaRate {
    /// The divergence (dA/dt)/A, per frame.
    pub fn divergence(&self) -> f64 {
        self.rate / self.area
    }

    /// τ = 2A / (dA/dt), frame intervals; None where the area is not growing.
    pub fn tau_frames(&self) -> Option<f64> {
        (self.rate > 0.0).then(|| 2.0 * self.area / self.rate)
    }
}

/// The area and its rate for a closed `contour` with its edgels' `normal` flow (along each
/// edgel's gradient direction, NaN where unmeasured). None for an open contour, one enclosing
/// less than `min_area` pixels², or one with less than `min_coverage` of its length measured.
pub fn area_rate(
    contour: &Contour,
    normal: &[f32],
    min_area: f64,
    min_coverage: f64,
) -> Option<AreaRate> {
    let e = &contour.edgels;
    let n = e.len();
    if !contour.closed || n < 8 || normal.len() != n {
        return None;
    }
    let signed: f64 = (0..n)
        .map(|i| {
            let (a, b) = (&e[i], &e[(i + 1) % n]);
            f64::from(a.x) * f64::from(b.y) - f64::from(b.x) * f64::from(a.y)
        })
        .sum::<f64>()
        * 0.5;
    let area = signed.abs();
    if area < min_area {
        return None;
    }
    // Each edgel's outward normal (from the tangent by central differences, turned by the
    // orientation's sign) and its share of the length.
    let orient = signed.signum();
    let mut value = vec![f64::NAN; n];
    let mut ds = vec![0.0; n];
    let (mut measured, mut total) = (0.0, 0.0);
    for i in 0..n {
        let (p, q) = (&e[(i + n - 1) % n], &e[(i + 1) % n]);
        let (tx, ty) = (f64::from(q.x - p.x), f64::from(q.y - p.y));
        let len = tx.hypot(ty);
        if len < 1e-9 {
            continue;
        }
        ds[i] = 0.5 * len;
        total += ds[i];
        let (ox, oy) = (orient * ty / len, -orient * tx / len);
        if normal[i].is_finite() {
            // The measured component is along the edgel's gradient n; along the outward normal
            // it is scaled by n · n̂_out (±1 for a clean edge).
            let along = f64::from(e[i].nx) * ox + f64::from(e[i].ny) * oy;
            if along.abs() > 0.5 {
                value[i] = f64::from(normal[i]) * along;
                measured += ds[i];
            }
        }
    }
    let coverage = measured / total.max(1e-9);
    if coverage < min_coverage {
        return None;
    }
    // Gaps: the value interpolated along the contour between the measured edgels either side.
    let known: Vec<usize> = (0..n).filter(|&i| value[i].is_finite()).collect();
    let mut rate = 0.0;
    for i in 0..n {
        let v = if value[i].is_finite() {
            value[i]
        } else {
            let k = known.partition_point(|&j| j < i);
            let (a, b) = (
                known[(k + known.len() - 1) % known.len()],
                known[k % known.len()],
            );
            let span = (b + n - a) % n;
            let t = if span == 0 {
                0.0
            } else {
                ((i + n - a) % n) as f64 / span as f64
            };
            value[a] + t * (value[b] - value[a])
        };
        rate += v * ds[i];
    }
    Some(AreaRate {
        area,
        rate,
        coverage,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::perception::edges::{Edgel, End};

    /// A circle of radius r expanding by a factor k a frame: its normal flow is (k − 1) r
    /// outward everywhere, and the area estimator gives τ = 2 / divergence with divergence
    /// 2 (k − 1), whichever way round the contour runs and with a fifth of it unmeasured.
    #[test]
    fn an_expanding_circle_gives_its_time_to_contact() {
        let (r, k) = (40.0f32, 1.02f32);
        for reverse in [false, true] {
            let mut edgels: Vec<Edgel> = (0..252)
                .map(|i| {
                    let a = i as f32 / 252.0 * std::f32::consts::TAU;
                    // Gradient pointing inward (a bright disc).
                    Edgel {
                        x: 100.0 + r * a.cos(),
                        y: 80.0 + r * a.sin(),
                        nx: -a.cos(),
                        ny: -a.sin(),
                        strength: 20.0,
                    }
                })
                .collect();
            if reverse {
                edgels.reverse();
            }
            let n = edgels.len();
            let contour = Contour {
                arclength: (0..n).map(|i| i as f32).collect(),
                edgels,
                closed: true,
                ends: [End::Free, End::Free],
            };
            // Normal flow along the (inward) gradient: −(k − 1) r; a fifth unmeasured.
            let normal: Vec<f32> = (0..n)
                .map(|i| if i % 5 == 2 { f32::NAN } else { -(k - 1.0) * r })
                .collect();
            let a = area_rate(&contour, &normal, 100.0, 0.5).expect("closed");
            let want = 2.0 / (2.0 * f64::from(k - 1.0));
            let got = a.tau_frames().expect("growing");
            assert!((got - want).abs() < 0.01 * want, "τ {got} vs {want}");
            assert!((a.coverage - 0.8).abs() < 0.01);
        }
    }
}
