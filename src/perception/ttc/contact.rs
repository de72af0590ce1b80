//! Time to contact and surface orientation from a region's affine flow (Cipolla & Blake), and the
//! focus of expansion of the whole image.
//!
//! For a camera translating with velocity U relative to a plane, the flow of a small region about
//! p0 is, to first order, u(p) = u0 + A (p − p0) with
//!
//! A = s I + u0 hᵀ,   s = U_z / Z(p0),   h = ∇ ln(1/Z) at p0,
//!
//! (u0 the region's own flow, translational; a rotating camera adds to u0 and little to A). So:
//! - a frontal plane (h = 0) expands uniformly: divergence 2s, and the time to contact
//!   τ = Z/U_z = 1/s = 2 / divergence, in frame intervals, with no calibration at all;
//! - a slanted one adds u0·h to the divergence and the rank-one u0 hᵀ to the deformation; given u0
//!   (measured), s is the component of A across u0 (û⊥ᵀ A û⊥) and h = (A − sI)ᵀ u0 / |u0|²;
//!   the plane's normal follows from h with the focal length and principal point (slant), and
//!   without them its image direction (tilt). Near the focus of expansion u0 vanishes and h is
//!   not observable: there the slant is not reported and 2 / divergence is exact anyway.

use super::affine::Affine;

/// The camera's nominal intrinsics, pixels, where the caller knows them (the slant needs them;
/// the time to contact and the tilt do not).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Focal {
    /// Focal length, pixels.
    pub f: f64,
    /// Principal point x, pixels.
    pub cx: f64,
    /// Principal point y, pixels.
    pub cy: f64,
}

/// What a region's affine flow says of its surface.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Contact {
    /// Divergence, per frame interval.
    pub divergence: f64,
    /// Curl, per frame interval.
    pub curl: f64,
    /// Deformation magnitude (per frame) and axis of expansion (radians).
    pub deformation: (f64, f64),
    /// Time to contact, frame intervals: 2 / divergence (exact for a frontal plane); None where
    /// the region is not approaching (divergence ≤ 0).
    pub tau_frames: Option<f64>,
    /// The time to contact with the slant's share of the divergence taken out (1/s); None where
    /// the region's flow is too small to tell the slant (near the focus of expansion) or it is
    /// not approaching.
    pub tau_plane_frames: Option<f64>,
    /// Angle between the surface normal and the viewing ray, degrees (needs [`Focal`]).
    pub slant_deg: Option<f64>,
    /// Image direction of the surface normal's projection, degrees from x towards y (down):
    /// the direction in which the surface comes nearer.
    pub tilt_deg: Option<f64>,
}

/// The region's flow must be at least this (pixels a frame) for its slant to be told.
pub const MIN_TRANSLATION_PX: f64 = 0.5;

impl Contact {
    /// The time to contact and orientation of the surface moving with `a` between two
    /// consecutive frames.
    pub fn of(a: &Affine, focal: Option<Focal>) -> Contact {
        Contact::over(a, focal, 1)
    }

    /// As [`of`](Self::of) for `a` measured over `frames` frames (a track's first position to
    /// its last): the rates per frame interval, the times to contact in frame intervals at the
    /// window's last frame. For a steady approach the displacement over the window is the
    /// zoom Z₀ / Zₖ − 1 of its ends, so 1 / s counts windows of `frames` frames.
    pub fn over(a: &Affine, focal: Option<Focal>, frames: usize) -> Contact {
        let k = frames.max(1) as f64;
        let c = Contact::measure(a, focal);
        Contact {
            divergence: c.divergence / k,
            curl: c.curl / k,
            deformation: (c.deformation.0 / k, c.deformation.1),
            tau_frames: c.tau_frames.map(|t| t * k),
            tau_plane_frames: c.tau_plane_frames.map(|t| t * k),
            ..c
        }
    }

    fn measure(a: &Affine, focal: Option<Focal>) -> Contact {
        let div = a.divergence();
        let tau_frames = (div > 1e-6).then(|| 2.0 / div);
        let u = a.u0;
        let un = u[0].hypot(u[1]);
        let (mut tau_plane_frames, mut slant_deg, mut tilt_deg) = (None, None, None);
        if un >= MIN_TRANSLATION_PX {
            let q = [-u[1] / un, u[0] / un];
            let m = &a.a;
            let s =
                q[0] * (m[0][0] * q[0] + m[0][1] * q[1]) + q[1] * (m[1][0] * q[0] + m[1][1] * q[1]);
            // h = (A − sI)ᵀ u0 / |u0|².
            let h = [
                ((m[0][0] - s) * u[0] + m[1][0] * u[1]) / (un * un),
                (m[0][1] * u[0] + (m[1][1] - s) * u[1]) / (un * un),
            ];
            tau_plane_frames = (s > 1e-6).then(|| 1.0 / s);
            if h[0].hypot(h[1]) > 1e-9 {
                tilt_deg = Some(h[1].atan2(h[0]).to_degrees());
            }
            if let Some(k) = focal {
                // n ∝ (f h, 1 − f h · r̄0) with r̄0 the normalised ray of p0 (n · r0 = 1).
                let (gx, gy) = (k.f * h[0], k.f * h[1]);
                let (rx, ry) = ((a.p0[0] - k.cx) / k.f, (a.p0[1] - k.cy) / k.f);
                let n = [gx, gy, 1.0 - gx * rx - gy * ry];
                let nn = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
                let rn = (rx * rx + ry * ry + 1.0).sqrt();
                let c = (1.0 / (nn * rn)).clamp(-1.0, 1.0);
                slant_deg = Some(c.abs().acos().to_degrees());
            }
        }
        Contact {
            divergence: div,
            curl: a.curl(),
            deformation: a.deformation(),
            tau_frames,
            tau_plane_frames,
            slant_deg,
            tilt_deg,
        }
    }
}

/// The focus of expansion of full-flow measurements (x, y, u, v): the point every flow vector
/// points away from, by least squares on the lines through the vectors, reweighted (Tukey) so
/// that independently moving points weigh nothing. None where the flow is too small (median
/// below half a pixel), the lines do not meet in one point, or the flow converges (no
/// expansion).
pub fn focus_of_expansion(flows: &[[f32; 4]]) -> Option<[f64; 2]> {
    let mut speeds: Vec<f32> = flows.iter().map(|f| f[2].hypot(f[3])).collect();
    if flows.len() < 8 {
        return None;
    }
    let mid = speeds.len() / 2;
    speeds.select_nth_unstable_by(mid, f32::total_cmp);
    if speeds[mid] < 0.5 {
        return None;
    }
    // Each vector's line: (p − e) × û = 0, a distance in pixels.
    let lines: Vec<([f64; 2], f64)> = flows
        .iter()
        .filter_map(|f| {
            let (u, v) = (f64::from(f[2]), f64::from(f[3]));
            let n = u.hypot(v);
            (n > 0.2).then(|| {
                let (a, b) = (v / n, -u / n);
                ([a, b], a * f64::from(f[0]) + b * f64::from(f[1]))
            })
        })
        .collect();
    let mut w = vec![1.0; lines.len()];
    let mut e = [0.0; 2];
    for pass in 0..6 {
        let (mut m, mut r) = ([[0.0f64; 2]; 2], [0.0f64; 2]);
        for ((n, c), &wk) in lines.iter().zip(&w) {
            for i in 0..2 {
                for j in 0..2 {
                    m[i][j] += wk * n[i] * n[j];
                }
                r[i] += wk * n[i] * c;
            }
        }
        let det = m[0][0] * m[1][1] - m[0][1] * m[1][0];
        let tr = m[0][0] + m[1][1];
        if det.is_nan() || det <= 1e-3 * tr * tr {
            return None;
        }
        e = [
            (m[1][1] * r[0] - m[0][1] * r[1]) / det,
            (m[0][0] * r[1] - m[1][0] * r[0]) / det,
        ];
        let d: Vec<f64> = lines
            .iter()
            .map(|(n, c)| (n[0] * e[0] + n[1] * e[1] - c).abs())
            .collect();
        let mid = d.len() / 2;
        let mut sorted = d.clone();
        sorted.select_nth_unstable_by(mid, f64::total_cmp);
        let k = 4.685 * (1.4826 * sorted[mid]).max(if pass == 0 { 20.0 } else { 1.0 });
        for (wk, dk) in w.iter_mut().zip(&d) {
            let u = *dk / k;
            *wk = if u < 1.0 { (1.0 - u * u).powi(2) } else { 0.0 };
        }
    }
    // An expansion: most weighted vectors point away from e.
    let out: f64 = flows
        .iter()
        .filter(|f| f[2].hypot(f[3]) > 0.2)
        .zip(&w)
        .map(|(f, wk)| {
            let (dx, dy) = (f64::from(f[0]) - e[0], f64::from(f[1]) - e[1]);
            wk * (dx * f64::from(f[2]) + dy * f64::from(f[3])).signum()
        })
        .sum();
    (out > 0.0).then_some(e)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A camera approaching a plane Z = Z0 + p X + q Y at U_z per frame (and a little sideways):
    /// the exact flow, linearised about a point, gives τ = Z/U_z and the plane's slant and tilt.
    #[test]
    fn a_slanted_plane_gives_its_time_to_contact_and_orientation() {
        let k = Focal {
            f: 500.0,
            cx: 320.0,
            cy: 240.0,
        };
        // The plane n · X = d, n the unit normal (towards the camera's far side).
        for (slant, tilt) in [(0.0f64, 0.0f64), (30.0, 0.0), (45.0, 90.0), (60.0, -30.0)] {
            let (sl, tl) = (slant.to_radians(), tilt.to_radians());
            let n = [sl.sin() * tl.cos(), sl.sin() * tl.sin(), sl.cos()];
            let d = 4.0;
            let u = [0.01, -0.005, 0.1]; // camera motion per frame, metres
            let depth = |x: f64, y: f64| {
                let r = [(x - k.cx) / k.f, (y - k.cy) / k.f, 1.0];
                d / (n[0] * r[0] + n[1] * r[1] + n[2] * r[2])
            };
            // Flow of a static point seen by a camera moving by U (instantaneous).
            let flow = |x: f64, y: f64| {
                let z = depth(x, y);
                [
                    ((x - k.cx) * u[2] - k.f * u[0]) / z,
                    ((y - k.cy) * u[2] - k.f * u[1]) / z,
                ]
            };
            let p0 = [420.0, 200.0];
            let e = 0.5;
            let (fx0, fx1) = (flow(p0[0] - e, p0[1]), flow(p0[0] + e, p0[1]));
            let (fy0, fy1) = (flow(p0[0], p0[1] - e), flow(p0[0], p0[1] + e));
            let a = Affine {
                p0,
                u0: flow(p0[0], p0[1]),
                a: [
                    [(fx1[0] - fx0[0]) / (2.0 * e), (fy1[0] - fy0[0]) / (2.0 * e)],
                    [(fx1[1] - fx0[1]) / (2.0 * e), (fy1[1] - fy0[1]) / (2.0 * e)],
                ],
            };
            let c = Contact::of(&a, Some(k));
            let tau = depth(p0[0], p0[1]) / u[2];
            let got = c.tau_plane_frames.expect("approaching, away from the FOE");
            assert!(
                (got - tau).abs() < 1e-3 * tau,
                "slant {slant}: τ {got} vs {tau}"
            );
            // The viewing ray's slant, not the optical axis'.
            let r = [(p0[0] - k.cx) / k.f, (p0[1] - k.cy) / k.f, 1.0];
            let rn = (r[0] * r[0] + r[1] * r[1] + 1.0).sqrt();
            let true_slant = ((n[0] * r[0] + n[1] * r[1] + n[2]) / rn)
                .acos()
                .to_degrees();
            let s = c.slant_deg.expect("with the focal length");
            assert!((s - true_slant).abs() < 0.05, "slant {s} vs {true_slant}");
            if slant > 0.0 {
                let t = c.tilt_deg.expect("a tilt");
                let dt = (t - tilt + 540.0).rem_euclid(360.0) - 180.0;
                assert!(dt.abs() < 0.5, "tilt {t} vs {tilt}");
            } else {
                let tf = c.tau_frames.expect("approaching");
                assert!(
                    (tf - tau).abs() < 1e-3 * tau,
                    "frontal: 2/div {tf} vs {tau}"
                );
            }
        }
    }

    /// Flow radiating from a point (with a few vectors of another motion) has that point as its
    /// focus of expansion; a contraction has none.
    #[test]
    fn the_focus_of_expansion_of_a_radial_field() {
        let foe = [300.0f32, 260.0];
        let mut flows = Vec::new();
        for k in 0..60 {
            let (x, y) = (40.0 + (k % 10) as f32 * 57.0, 30.0 + (k / 10) as f32 * 71.0);
            let (u, v) = if k % 9 == 4 {
                (3.0, 0.0)
            } else {
                (0.03 * (x - foe[0]), 0.03 * (y - foe[1]))
            };
            flows.push([x, y, u, v]);
        }
        let e = focus_of_expansion(&flows).expect("an expansion");
        assert!(
            (e[0] - 300.0).abs() < 0.5 && (e[1] - 260.0).abs() < 0.5,
            "{e:?}"
        );
        let back: Vec<[f32; 4]> = flows.iter().map(|f| [f[0], f[1], -f[2], -f[3]]).collect();
        assert_eq!(focus_of_expansion(&back), None);
    }
}
