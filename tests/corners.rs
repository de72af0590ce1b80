//! Every corner detector on synthetic images with known corners (`perception::corners::synthetic`):
//! L-, T-, Y- and X-junctions at several angles, orientations and contrasts (both polarities), a
//! checkerboard and rotated squares must give every true corner within 0.5 px and nothing else;
//! straight edges (sharp and blurred) and smooth ramps must give nothing. The table of the worst
//! errors is printed (`cargo test --test corners -- --nocapture`).

use std::f32::consts::PI;

use agv::perception::corners::{self, Corner, CornerDetector, DETECTORS, synthetic, wang_brady};
use agv::perception::image::ImageF32;

struct Case {
    name: String,
    img: ImageF32,
    truth: Vec<(f32, f32)>,
}

fn cases() -> Vec<Case> {
    let mut out = Vec::new();
    let apex = (32.3, 31.6);
    let contrasts = [(200.0, 40.0), (100.0, 140.0)];
    for angle_deg in [45.0f32, 60.0, 90.0, 120.0, 135.0] {
        for orient in [0.3f32, 1.9, 3.7, 5.1] {
            for (i, &(a, b)) in contrasts.iter().enumerate() {
                out.push(Case {
                    name: format!("L {angle_deg}° at {orient} rad, contrast {}", b - a),
                    img: synthetic::l_junction(
                        64,
                        apex,
                        angle_deg.to_radians(),
                        orient + i as f32,
                        a,
                        b,
                    ),
                    truth: vec![apex],
                });
            }
        }
    }
    for orient in [0.2f32, 1.0, 2.5, 4.4] {
        for values in [
            [60.0, 180.0, 120.0],
            [200.0, 40.0, 120.0],
            [90.0, 130.0, 170.0],
        ] {
            out.push(Case {
                name: format!("T at {orient} rad, {values:?}"),
                img: synthetic::t_junction(64, apex, orient, values),
                truth: vec![apex],
            });
        }
    }
    for (orient, a1, a2) in [(0.1f32, 2.1f32, 2.1f32), (0.7, 1.6, 2.6), (2.0, 1.2, 2.4)] {
        for values in [[50.0, 130.0, 210.0], [200.0, 60.0, 130.0]] {
            out.push(Case {
                name: format!("Y at {orient} rad, {a1}/{a2}, {values:?}"),
                img: synthetic::y_junction(64, apex, orient, a1, a2, values),
                truth: vec![apex],
            });
        }
    }
    for (orient, angle) in [(0.25f32, PI / 2.0), (1.2, PI / 3.0), (2.9, 2.0 * PI / 5.0)] {
        for values in [[40.0, 120.0, 200.0, 160.0], [60.0, 200.0, 60.0, 200.0]] {
            out.push(Case {
                name: format!("X at {orient} rad, {:.0}°, {values:?}", angle.to_degrees()),
                img: synthetic::x_junction(64, apex, orient, angle, values),
                truth: vec![apex],
            });
        }
    }
    let origin = (8.3, 7.8);
    out.push(Case {
        name: "checkerboard 16 px".into(),
        img: synthetic::checkerboard(120, 100, 16.0, origin, 40.0, 210.0),
        truth: synthetic::checkerboard_corners(120, 100, 16.0, origin, 0.0),
    });
    for angle in [0.0f32, 0.35, 0.7] {
        let centres = [(40.2, 40.7), (88.6, 39.9), (40.0, 88.3), (88.4, 88.8)];
        let (img, truth) = synthetic::rotated_squares(128, 128, &centres, 24.0, angle, 200.0, 60.0);
        out.push(Case {
            name: format!("squares rotated {angle} rad"),
            img,
            truth,
        });
    }
    for angle in [0.0f32, 0.3, PI / 4.0, 1.2, 2.0] {
        for blur in [0.0f32, 1.5] {
            out.push(Case {
                name: format!("straight edge at {angle} rad, blur {blur}"),
                img: synthetic::straight_edge(64, (32.3, 31.6), angle, 50.0, 200.0, blur),
                truth: vec![],
            });
        }
    }
    for (gx, gy) in [(2.0f32, 1.0f32), (-1.5, 0.5), (0.0, 3.0)] {
        out.push(Case {
            name: format!("ramp ({gx}, {gy}) per px"),
            img: synthetic::ramp(64, 60.0 + if gx < 0.0 { 120.0 } else { 0.0 }, gx, gy),
            truth: vec![],
        });
    }
    out
}

/// (worst distance from a true corner to its nearest detection, detections farther than 1.5 px
/// from every true corner).
fn score(found: &[Corner], truth: &[(f32, f32)]) -> (f32, Vec<Corner>) {
    let worst = truth
        .iter()
        .map(|t| {
            found
                .iter()
                .map(|c| (c.x - t.0).hypot(c.y - t.1))
                .fold(f32::INFINITY, f32::min)
        })
        .fold(0.0f32, f32::max);
    let spurious = found
        .iter()
        .filter(|c| truth.iter().all(|t| (c.x - t.0).hypot(c.y - t.1) > 1.5))
        .copied()
        .collect();
    (worst, spurious)
}

#[test]
fn every_detector_finds_the_synthetic_corners_within_half_a_pixel_and_nothing_else() {
    let cases = cases();
    let mut failures = Vec::new();
    // Every detector by name, and Wang–Brady with the later published measure Γ.
    let mut detectors: Vec<(String, Box<dyn CornerDetector>)> = DETECTORS
        .iter()
        .map(|n| (n.to_string(), corners::by_name(n, 500).expect("detector")))
        .collect();
    detectors.push((
        "wang-brady Γ".into(),
        Box::new(wang_brady::WangBrady::new(
            wang_brady::WangBradyParams::gamma(),
        )),
    ));
    for (name, det) in &mut detectors {
        let (mut worst_all, mut sq, mut n) = (0.0f32, 0.0f64, 0usize);
        for case in &cases {
            let found = det.detect(&case.img);
            let (worst, spurious) = score(&found, &case.truth);
            for t in &case.truth {
                let d = found
                    .iter()
                    .map(|c| (c.x - t.0).hypot(c.y - t.1))
                    .fold(f32::INFINITY, f32::min);
                if d.is_finite() {
                    sq += (d * d) as f64;
                    n += 1;
                }
            }
            worst_all = worst_all.max(worst);
            if worst > 0.5 || !spurious.is_empty() {
                failures.push(format!(
                    "{name}: {}: worst {worst:.2} px, {} spurious {:?}",
                    case.name,
                    spurious.len(),
                    spurious
                        .iter()
                        .take(4)
                        .map(|c| (c.x, c.y))
                        .collect::<Vec<_>>()
                ));
            }
        }
        println!(
            "{name:<13} {} cases: worst error {worst_all:.3} px, RMS {:.3} px over {n} corners",
            cases.len(),
            (sq / n.max(1) as f64).sqrt()
        );
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// A detector keeps its buffers between frames, never its results: after frames of other sizes
/// and content (the same pixel count in another shape among them), the same image gives the
/// same corners, bit for bit, as a fresh detector gives.
#[test]
fn detectors_reuse_buffers_without_carrying_state() {
    let a = synthetic::checkerboard(96, 64, 12.0, (5.3, 4.8), 30.0, 220.0);
    let (b, _) = synthetic::rotated_squares(64, 96, &[(32.0, 48.0)], 30.0, 0.4, 180.0, 50.0);
    let c = synthetic::l_junction(80, (40.2, 39.7), 1.2, 0.5, 60.0, 190.0);
    let bits = |cs: &[Corner]| {
        cs.iter()
            .map(|c| (c.x.to_bits(), c.y.to_bits(), c.score.to_bits()))
            .collect::<Vec<_>>()
    };
    for name in DETECTORS {
        let fresh = bits(&corners::by_name(name, 500).expect("detector").detect(&a));
        assert!(
            fresh.len() >= 20,
            "{name}: {} corners on the checkerboard",
            fresh.len()
        );
        let mut det = corners::by_name(name, 500).expect("detector");
        for img in [&a, &b, &c, &b, &a] {
            det.detect(img);
        }
        assert_eq!(bits(&det.detect(&a)), fresh, "{name}");
    }
}
