//! The flow and the time to contact on real photographs (scikit-image's CC0 samples in
//! `tests/data/photos/`), moved by known warps with exact truth: zoom about the centre (an
//! approach to a frontal plane), rotation, and a general affine map, each at 1, 5 and 20 pixels
//! of motion at the frame's corners. Both frames are rendered from the photograph through the
//! warp at t = −½ and t = +½ (Keys bicubic, 4 × 4 samples a pixel, as a camera integrates), so
//! they are equally sharp and the truth is the warp itself.

use agv::perception::corners;
use agv::perception::flow::{EdgeFlow, FlowMethod, FlowParams, FlowSource};
use agv::perception::image::ImageF32;
use agv::perception::rectification::{RectificationParams, SelfCalibration};
use agv::perception::stereo::{Rectified, SparseStereo, StereoParams};
use agv::perception::ttc::{TimeToContact, TtcParams};
use nalgebra::{Matrix3, Rotation3, Vector3};

const PHOTOS: [&str; 3] = ["camera", "brick", "coffee"];
const MARGIN: usize = 40;

fn photo(name: &str) -> ImageF32 {
    let p = format!(
        "{}/tests/data/photos/{name}.png",
        env!("CARGO_MANIFEST_DIR")
    );
    let g = image::open(&p).expect("a shipped photo").to_luma8();
    let (w, h) = g.dimensions();
    let mut im = ImageF32::new(w as usize, h as usize);
    for y in 0..h as usize {
        for x in 0..w as usize {
            im.data[y * im.stride + x] = f32::from(g.get_pixel(x as u32, y as u32)[0]);
        }
    }
    im
}

fn keys(t: f64) -> f64 {
    let (t, a) = (t.abs(), -0.5);
    if t < 1.0 {
        (a + 2.0) * t * t * t - (a + 3.0) * t * t + 1.0
    } else if t < 2.0 {
        a * t * t * t - 5.0 * a * t * t + 8.0 * a * t - 4.0 * a
    } else {
        0.0
    }
}

/// 2 × 2 matrices about the photo's centre.
type M2 = [[f64; 2]; 2];

fn mul(a: &M2, b: &M2) -> M2 {
    [
        [
            a[0][0] * b[0][0] + a[0][1] * b[1][0],
            a[0][0] * b[0][1] + a[0][1] * b[1][1],
        ],
        [
            a[1][0] * b[0][0] + a[1][1] * b[1][0],
            a[1][0] * b[0][1] + a[1][1] * b[1][1],
        ],
    ]
}

fn inv(a: &M2) -> M2 {
    let d = a[0][0] * a[1][1] - a[0][1] * a[1][0];
    [[a[1][1] / d, -a[0][1] / d], [-a[1][0] / d, a[0][0] / d]]
}

/// The photo seen through `m` (a frame point p shows the photo at c + m⁻¹ (p − c)), cropped by
/// the margin.
fn render(src: &ImageF32, m: &M2) -> ImageF32 {
    let (w, h) = (src.width, src.height);
    let (cx, cy) = ((w as f64 - 1.0) / 2.0, (h as f64 - 1.0) / 2.0);
    let mi = inv(m);
    render_map(src, |px, py| {
        (
            mi[0][0] * px + mi[0][1] * py + cx,
            mi[1][0] * px + mi[1][1] * py + cy,
        )
    })
}

/// The photo seen through any map: `at(px, py)` is the photo's point a frame sample shows, the
/// sample given about the photo's centre c (frame pixels plus the margin, minus c). Cropped by
/// the margin.
fn render_map(src: &ImageF32, at_photo: impl Fn(f64, f64) -> (f64, f64)) -> ImageF32 {
    let (w, h) = (src.width, src.height);
    let (cx, cy) = ((w as f64 - 1.0) / 2.0, (h as f64 - 1.0) / 2.0);
    let mut out = ImageF32::new(w - 2 * MARGIN, h - 2 * MARGIN);
    let at = |x: isize, y: isize| {
        src.get(
            x.clamp(0, w as isize - 1) as usize,
            y.clamp(0, h as isize - 1) as usize,
        ) as f64
    };
    for oy in 0..out.height {
        for ox in 0..out.width {
            let mut acc = 0.0;
            for sy in 0..4 {
                for sx in 0..4 {
                    let px = (ox + MARGIN) as f64 + (sx as f64 + 0.5) / 4.0 - 0.5 - cx;
                    let py = (oy + MARGIN) as f64 + (sy as f64 + 0.5) / 4.0 - 0.5 - cy;
                    let (x, y) = at_photo(px, py);
                    let (x0, y0) = (x.floor(), y.floor());
                    let mut v = 0.0;
                    for j in -1..=2 {
                        let wy = keys(y - y0 - j as f64);
                        for i in -1..=2 {
                            v +=
                                wy * keys(x - x0 - i as f64) * at(x0 as isize + i, y0 as isize + j);
                        }
                    }
                    acc += v;
                }
            }
            // As an 8-bit camera delivers it.
            out.data[oy * out.stride + ox] = (acc / 16.0).round().clamp(0.0, 255.0) as f32;
        }
    }
    out
}

/// A warp family by name, `k` its strength: the map from frame 0 to frame 1 is
/// half(k) · half(k)⁻¹ with half the square root of the full step.
fn warp(kind: &str, k: f64) -> (M2, M2) {
    match kind {
        "zoom" => {
            let s = (1.0 + k).sqrt();
            ([[1.0 / s, 0.0], [0.0, 1.0 / s]], [[s, 0.0], [0.0, s]])
        }
        "rotation" => {
            let (s, c) = (0.5 * k).sin_cos();
            ([[c, s], [-s, c]], [[c, -s], [s, c]])
        }
        _ => {
            // A shear and an anisotropic scale, split evenly in two.
            let a = [[1.0 + 0.5 * k, 0.25 * k], [-0.15 * k, 1.0 - 0.2 * k]];
            ([[1.0, 0.0], [0.0, 1.0]], a)
        }
    }
}

struct Errors {
    corners: f64,
    normal: f64,
    measured: f64,
    full: f64,
    estimated: f64,
    tau_rel: Option<f64>,
}

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn measure(src: &ImageF32, kind: &str, motion_px: f64) -> Errors {
    let (w, h) = (src.width - 2 * MARGIN, src.height - 2 * MARGIN);
    let corner = ((w as f64 / 2.0).powi(2) + (h as f64 / 2.0).powi(2)).sqrt();
    let k = motion_px / corner;
    let (m0, m1) = warp(kind, k);
    let (f0, f1) = (render(src, &m0), render(src, &m1));
    let full = mul(&m1, &inv(&m0));
    let (cx, cy) = ((w as f64 - 1.0) / 2.0, (h as f64 - 1.0) / 2.0);
    let truth = |x: f32, y: f32| {
        let (dx, dy) = (f64::from(x) - cx, f64::from(y) - cy);
        (
            full[0][0] * dx + full[0][1] * dy - dx,
            full[1][0] * dx + full[1][1] * dy - dy,
        )
    };
    let mut ef = EdgeFlow::new(
        FlowParams::default(),
        corners::by_name("harris", 500).expect("harris"),
        FlowMethod::Wave.build(),
    );
    let field = ef.compute(&f0, &f1).expect("same size");
    let cerr: Vec<f64> = field
        .corners
        .iter()
        .map(|c| {
            let t = truth(c.x, c.y);
            (f64::from(c.u) - t.0).hypot(f64::from(c.v) - t.1)
        })
        .collect();
    let (mut nerr, mut ferr, mut n, mut measured, mut estimated) =
        (Vec::new(), Vec::new(), 0, 0, 0);
    for (c, fl) in field.contours.iter().zip(&field.edgels) {
        for (e, f) in c.edgels.iter().zip(fl) {
            n += 1;
            let t = truth(e.x, e.y);
            // Never a silent zero: no estimate is NaN and says so.
            match f.flow() {
                None => assert!(f.u.is_nan() && f.v.is_nan() && f.source == FlowSource::None),
                Some((u, v)) => {
                    assert!(u.is_finite() && v.is_finite());
                    estimated += 1;
                    if matches!(f.source, FlowSource::Contour | FlowSource::Neighbours) {
                        ferr.push((f64::from(u) - t.0).hypot(f64::from(v) - t.1));
                    }
                }
            }
            if f.normal.is_finite() {
                measured += 1;
                nerr.push(
                    (f64::from(f.normal) - (t.0 * f64::from(e.nx) + t.1 * f64::from(e.ny))).abs(),
                );
            }
        }
    }
    let tau_rel = (kind == "zoom").then(|| {
        let frame = TimeToContact::new(TtcParams::default()).process(&field, None);
        let tau = frame
            .dominant
            .and_then(|d| d.contact.tau_frames)
            .unwrap_or(f64::INFINITY);
        // τ = 2 / divergence, the divergence of the displacement field trace(F − I).
        let want = 2.0 / (full[0][0] + full[1][1] - 2.0);
        (tau - want).abs() / want
    });
    Errors {
        corners: median(cerr),
        normal: median(nerr),
        measured: measured as f64 / n as f64,
        full: median(ferr),
        estimated: estimated as f64 / n as f64,
        tau_rel,
    }
}

/// Corner, normal and full edge flow on three photographs under three warps at 1, 5 and 20 px;
/// the time to contact of the zooms.
#[test]
fn flow_and_time_to_contact_hold_on_warped_photographs() {
    let mut failures = Vec::new();
    for name in PHOTOS {
        let src = photo(name);
        for kind in ["zoom", "rotation", "affine"] {
            for px in [1.0, 5.0, 20.0] {
                let e = measure(&src, kind, px);
                println!(
                    "{name:7} {kind:8} {px:4.0} px: corners {:.3} px, normal {:.3} px on {:.0} % of edgels, full edge {:.3} px, {:.0} % with an estimate{}",
                    e.corners,
                    e.normal,
                    100.0 * e.measured,
                    e.full,
                    100.0 * e.estimated,
                    e.tau_rel
                        .map_or(String::new(), |r| format!(", τ error {:.2} %", 100.0 * r))
                );
                // The full edge flow on the brick wall's repetitive courses at 20 px is the
                // weak figure (1.1 px median under zoom): the bound there is looser.
                let full_bound = if px > 10.0 { 1.5 } else { 0.5 };
                let ok = e.corners <= 0.3
                    && e.normal <= 0.15
                    && e.measured >= 0.5
                    && e.full <= full_bound
                    && e.tau_rel.is_none_or(|r| r <= 0.05);
                if !ok {
                    failures.push(format!("{name} {kind} {px} px"));
                }
            }
        }
    }
    assert!(failures.is_empty(), "out of bounds: {failures:?}");
}

/// The rectification's self-calibration on photographs: the left frame is the photograph, the
/// right one the photograph as a right camera rotated by a known (roll, pitch, yaw) against its
/// calibration sees a frontal plane 12 px of disparity away. A pure rotation of a camera maps its
/// image by the homography K E⁻¹ K⁻¹ whatever the scene, so the truth is exact: a right-frame
/// pixel q shows the left frame's point π(K E K⁻¹ q) + (12, 0). The estimate, from the
/// matches' vertical disparity alone (one pair, so one frame's noise), must come within 0.03° of
/// the roll and the pitch and within 0.1° of the yaw, the weak angle: its term x y is small on
/// these 432-pixel crops, and an error of the rows that depends on the row (the first-order
/// model leaves 0.08 px at 1° of pitch) leaks into it where the corners lie more on one side.
/// The corrected matches must lie on their rows and, the yaw's share aside, at the plane's
/// disparity.
#[test]
fn self_calibration_recovers_the_right_cameras_rotation_on_photographs() {
    const DISPARITY: f64 = 12.0;
    const F: f64 = 554.0;
    // Roll, pitch, yaw about the camera's forward, left and up axes, degrees.
    let rotations: [[f64; 3]; 3] = [[0.0, 1.0, 0.0], [0.5, -0.3, 0.0], [0.2, 0.4, 0.8]];
    let mut failures = Vec::new();
    for name in PHOTOS {
        let src = photo(name);
        let (w, h) = (src.width - 2 * MARGIN, src.height - 2 * MARGIN);
        let (cx, cy) = ((w as f64 - 1.0) / 2.0, (h as f64 - 1.0) / 2.0);
        let left = render_map(&src, |px, py| {
            (px + cx + MARGIN as f64, py + cy + MARGIN as f64)
        });
        for rpy in rotations {
            // The optical frame's rotation vector (x right, y down, z forward).
            let [r, p, y] = rpy.map(f64::to_radians);
            let e = Rotation3::new(Vector3::new(-p, -y, r));
            let k = Matrix3::new(F, 0.0, cx, 0.0, F, cy, 0.0, 0.0, 1.0);
            let t = k * e.matrix() * k.try_inverse().expect("K");
            let right = render_map(&src, |px, py| {
                // The frame pixel of this sample, then the left-frame point it shows.
                let q = t * Vector3::new(px + cx, py + cy, 1.0);
                (
                    q.x / q.z + DISPARITY + MARGIN as f64,
                    q.y / q.z + MARGIN as f64,
                )
            });
            let (mut lb, mut rb) = (Vec::new(), Vec::new());
            agv::perception::image::to_u8(&left, &mut lb);
            agv::perception::image::to_u8(&right, &mut rb);
            let mut stereo = SparseStereo::new(
                corners::by_name("harris", 500).expect("harris"),
                StereoParams::default(),
                Rectified {
                    fx: F,
                    fy: F,
                    cx,
                    cy,
                    baseline: 0.3,
                },
            );
            // Without the correction, the calibrated band finds (next to) nothing true.
            let plain = stereo.process_u8(w, h, &lb, &rb).expect("a pair");
            stereo.self_calibration = Some(
                SelfCalibration::new(RectificationParams::default(), F, F, cx, cy, w, h)
                    .expect("valid"),
            );
            let mut frame = plain.clone();
            for _ in 0..12 {
                frame = stereo.process_u8(w, h, &lb, &rb).expect("a pair");
            }
            let est = frame.rectification.expect("on");
            let got = est.roll_pitch_yaw_deg();
            let err: Vec<f64> = (0..3).map(|i| got[i] - rpy[i]).collect();
            let rows = median(
                frame
                    .matches
                    .iter()
                    .map(|m| f64::from(m.right[1] - m.left[1]).abs())
                    .collect(),
            );
            let disp = median(
                frame
                    .matches
                    .iter()
                    .map(|m| (f64::from(m.disparity) - DISPARITY).abs())
                    .collect(),
            );
            let plain_ok = median(
                plain
                    .matches
                    .iter()
                    .map(|m| (f64::from(m.disparity) - DISPARITY).abs())
                    .collect(),
            );
            println!(
                "{name:7} roll/pitch/yaw {rpy:?} deg: estimate {:+.3}/{:+.3}/{:+.3} (error {:+.3}/{:+.3}/{:+.3}) from {} inliers; {} matches, |row| median {rows:.3} px, |disparity error| median {disp:.3} px; uncorrected {} matches (|disparity error| median {plain_ok:.3} px)",
                got[0],
                got[1],
                got[2],
                err[0],
                err[1],
                err[2],
                est.inliers,
                frame.matches.len(),
                plain.matches.len()
            );
            // The disparity a yaw error leaves: about f ψ (1 + x²).
            let yaw_px = err[2].to_radians().abs() * F * 1.1;
            if err[0].abs() > 0.03
                || err[1].abs() > 0.03
                || err[2].abs() > 0.1
                || rows > 0.3
                || disp > 0.25 + yaw_px
                || frame.matches.len() < 100
            {
                failures.push(format!("{name} {rpy:?}"));
            }
        }
    }
    assert!(failures.is_empty(), "out of bounds: {failures:?}");
}
