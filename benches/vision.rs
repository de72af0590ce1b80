//! The vision stage on a rendered 640 x 480 stereo pair of the default world (with the robot's
//! camera noise), stored in `benches/data/` so no GPU is needed: each corner detector (Harris,
//! Wang–Brady, SUSAN) on one image, Canny edges linked into contours on it, stereo matching
//! (NCC mutual best + DGL verification) of 500 corners per image, and one DROID frame with 300
//! points held (prediction, correspondence, update, spawning) and its Delaunay surface, and the
//! time to contact on a zoom sequence of the image (pairwise, and over tracks as the loop runs).
//!
//!     cargo bench --profile dev --bench vision
//!
//! `python3 benches/opencv_compare.py` times OpenCV's cornerHarris, goodFeaturesToTrack and FAST
//! on the same image beside agv's detectors.

// `criterion_group!` defines a `pub fn benches` that cannot carry a doc comment (the macro takes
// no attributes for it, and one on the invocation is unused).
#![allow(missing_docs)]

use std::path::{Path, PathBuf};

use criterion::{Criterion, criterion_group, criterion_main};

use agv::perception::corners::{self, CornerDetector, DETECTORS, harris::Harris};
use agv::perception::image::ImageF32;
use agv::perception::stereo::{StereoMatcher, StereoParams};

fn load(p: &Path) -> ImageF32 {
    let g = image::open(p)
        .unwrap_or_else(|e| panic!("{}: {e}", p.display()))
        .to_luma8();
    ImageF32::from_u8(g.width() as usize, g.height() as usize, g.as_raw()).expect("image")
}

fn bench(c: &mut Criterion) {
    let data = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("benches/data");
    let left = load(&data.join("left.png"));
    let right = load(&data.join("right.png"));
    for name in DETECTORS {
        let mut det = corners::by_name(name, 500).expect("a listed detector");
        c.bench_function(&format!("{}_640x480", name.replace('-', "_")), |b| {
            b.iter(|| det.detect(&left))
        });
    }
    let mut canny = agv::perception::edges::Canny::new(Default::default());
    let n = canny.contours(&left).len();
    eprintln!("{n} contours");
    c.bench_function("canny_contours_640x480", |b| {
        b.iter(|| canny.contours(&left))
    });
    // Lucas–Kanade for 500 corners of the left image into a copy of it moved by (2.3, -1.4) px
    // (bilinear resampling), 21 x 21 window, 3 levels.
    let moved = {
        let mut m = ImageF32::new(left.width, left.height);
        let (dx, dy) = (2.3f32, -1.4f32);
        for y in 0..left.height {
            for x in 0..left.width {
                let (u, v) = (
                    (x as f32 - dx).clamp(0.0, left.width as f32 - 1.001),
                    (y as f32 - dy).clamp(0.0, left.height as f32 - 1.001),
                );
                let (u0, v0) = (u as usize, v as usize);
                let (fu, fv) = (u - u0 as f32, v - v0 as f32);
                let a = left.get(u0, v0) + fu * (left.get(u0 + 1, v0) - left.get(u0, v0));
                let b =
                    left.get(u0, v0 + 1) + fu * (left.get(u0 + 1, v0 + 1) - left.get(u0, v0 + 1));
                m.data[y * left.width + x] = a + fv * (b - a);
            }
        }
        m
    };
    let mut dense0 = Harris::new(agv::perception::corners::harris::HarrisParams {
        relative_threshold: 0.001,
        ..Default::default()
    });
    let pts: Vec<(f32, f32)> = dense0.detect(&left).iter().map(|c| (c.x, c.y)).collect();
    let mut lk = agv::perception::flow::PyramidLk::new(Default::default());
    let out = lk.track(&left, &moved, &pts).expect("same size");
    let mut errs: Vec<f32> = pts
        .iter()
        .zip(&out)
        .filter_map(|(p, q)| q.map(|q| (q.0 - p.0 - 2.3).hypot(q.1 - p.1 + 1.4)))
        .collect();
    errs.sort_by(f32::total_cmp);
    eprintln!(
        "{} corners, {} tracked, end-point error median {:.4} px (benches/opencv_flow.py: OpenCV's)",
        pts.len(),
        errs.len(),
        errs[errs.len() / 2]
    );
    c.bench_function("lk_track_corners_640x480", |b| {
        b.iter(|| lk.track(&left, &moved, &pts))
    });
    // The whole edge flow (wave–diffusion) of the bench frame into its moved copy, and one
    // frame of a sequence (the last frame's smoothing and pyramid kept, corners given), as the
    // loop runs it.
    let mut ef = agv::perception::flow::EdgeFlow::new(
        agv::perception::flow::FlowParams::default(),
        agv::perception::corners::by_name("harris", 500).expect("harris"),
        agv::perception::flow::method_by_name("wave").expect("wave"),
    );
    let field = ef.compute(&left, &moved).expect("same size");
    eprintln!(
        "edge flow: {} contours, {} edgels, {} corners tracked",
        field.contours.len(),
        field.edgels.iter().map(Vec::len).sum::<usize>(),
        field.corners.len()
    );
    c.bench_function("edge_flow_640x480", |b| {
        b.iter(|| ef.compute(&left, &moved))
    });
    let mut det = agv::perception::corners::by_name("harris", 500).expect("harris");
    let (corners_left, corners_moved) = (det.detect(&left), det.detect(&moved));
    let mut seq = agv::perception::flow::EdgeFlow::new(
        agv::perception::flow::FlowParams::default(),
        agv::perception::corners::by_name("harris", 500).expect("harris"),
        agv::perception::flow::method_by_name("wave").expect("wave"),
    );
    let mut flip = false;
    c.bench_function("edge_flow_sequence_frame_640x480", |b| {
        b.iter(|| {
            // Alternate the two frames: each push is one frame of a sequence.
            flip = !flip;
            let (f, c) = if flip {
                (&moved, &corners_moved)
            } else {
                (&left, &corners_left)
            };
            seq.push(f, Some(c.clone()))
        })
    });
    // The stereo figure is for 500 corners per image: a lower threshold fills the cap.
    let mut dense = Harris::new(agv::perception::corners::harris::HarrisParams {
        relative_threshold: 0.001,
        ..Default::default()
    });
    let (lc, rc) = (dense.detect(&left), dense.detect(&right));
    let mut matcher = StereoMatcher::new(StereoParams::default());
    let n = matcher.match_pair(&left, &right, &lc, &rc).len();
    eprintln!("{} + {} corners, {n} matches accepted", lc.len(), rc.len());
    c.bench_function("stereo_match_500_corners", |b| {
        b.iter(|| matcher.match_pair(&left, &right, &lc, &rc))
    });
    // The same through the self-calibration's correction as estimated from this pair, with its
    // wider band after a frame, and the estimator's update on the accepted matches.
    let (k, w, h) = ((554.0, 554.0, 319.5, 239.5), left.width, left.height);
    let new_cal = || {
        agv::perception::rectification::SelfCalibration::new(
            Default::default(),
            k.0,
            k.1,
            k.2,
            k.3,
            w,
            h,
        )
        .expect("valid")
    };
    let mut cal = new_cal();
    let found = matcher.match_pair(&left, &right, &lc, &rc);
    cal.update(&found);
    let band = matcher.params.epipolar_tolerance + cal.band_px();
    c.bench_function("stereo_match_500_corners_self_calibrated", |b| {
        b.iter(|| {
            let m = matcher.match_pair_warped(&left, &right, &lc, &rc, |p| cal.correct(p), band);
            m.len()
        })
    });
    c.bench_function("self_calibration_update_500_corners", |b| {
        b.iter(|| {
            let mut c2 = new_cal();
            c2.update(&found)
        })
    });
    droid(c, &left, &right);
    ttc(c, &left);
}

/// The left image warped by `f` (each output pixel samples the image at `f(x, y)`, bilinear).
fn warp(img: &ImageF32, f: impl Fn(f32, f32) -> (f32, f32)) -> ImageF32 {
    let mut m = ImageF32::new(img.width, img.height);
    for y in 0..img.height {
        for x in 0..img.width {
            let (u, v) = f(x as f32, y as f32);
            let (u, v) = (
                u.clamp(0.0, img.width as f32 - 1.001),
                v.clamp(0.0, img.height as f32 - 1.001),
            );
            let (u0, v0) = (u as usize, v as usize);
            let (fu, fv) = (u - u0 as f32, v - v0 as f32);
            let a = img.get(u0, v0) + fu * (img.get(u0 + 1, v0) - img.get(u0, v0));
            let b = img.get(u0, v0 + 1) + fu * (img.get(u0 + 1, v0 + 1) - img.get(u0, v0 + 1));
            m.data[y * img.width + x] = a + fv * (b - a);
        }
    }
    m
}

/// Time to contact (seed §7) on an approach: the bench image zoomed about its centre by 2 % a
/// frame (τ 50 frames), five frames. `ttc_pair_640x480`: `TimeToContact::process` on the flow
/// of the first two (the dominant surface, pairwise coplanar groups, closed contours), as
/// `agv ttc` runs it. `ttc_sequence_4_frames_640x480`: a fresh stage pushed the four fields of
/// the sequence, the groups formed over the corners' tracks as the loop runs them (divide by 4
/// for a frame). `ttc_pair_outlines_640x480`: the pair with the closed outlines on (`agv ttc
/// --outlines`). The flow itself is not in any.
fn ttc(c: &mut Criterion, left: &ImageF32) {
    use agv::perception::ttc::{Focal, TimeToContact, TtcParams};
    let (cx, cy) = (
        (left.width as f32 - 1.0) / 2.0,
        (left.height as f32 - 1.0) / 2.0,
    );
    let frames: Vec<ImageF32> = (0..5)
        .map(|i| {
            let z = 1.02f32.powi(i);
            warp(left, |x, y| (cx + (x - cx) / z, cy + (y - cy) / z))
        })
        .collect();
    let mut ef = agv::perception::flow::EdgeFlow::new(
        agv::perception::flow::FlowParams::default(),
        agv::perception::corners::by_name("harris", 500).expect("harris"),
        agv::perception::flow::method_by_name("wave").expect("wave"),
    );
    let fields: Vec<_> = frames
        .iter()
        .filter_map(|f| ef.push(f, None).expect("same size"))
        .collect();
    let focal = Some(Focal {
        f: 500.0,
        cx: f64::from(cx),
        cy: f64::from(cy),
    });
    let stage = TimeToContact::new(TtcParams::default());
    let pair = stage.process(&fields[0], focal);
    eprintln!(
        "ttc: {} corners, dominant tau {:?} frames (true 50), {} groups, {} contours",
        fields[0].corners.len(),
        pair.dominant.as_ref().and_then(|d| d.tau_frames()),
        pair.groups.len(),
        pair.contours.len()
    );
    c.bench_function("ttc_pair_640x480", |b| {
        b.iter(|| stage.process(&fields[0], focal))
    });
    let outlined = TimeToContact::new(TtcParams {
        outlines: Some(Default::default()),
        ..TtcParams::default()
    });
    eprintln!(
        "ttc with outlines: {} contours and outlines",
        outlined.process(&fields[0], focal).contours.len()
    );
    c.bench_function("ttc_pair_outlines_640x480", |b| {
        b.iter(|| outlined.process(&fields[0], focal))
    });
    c.bench_function("ttc_sequence_4_frames_640x480", |b| {
        b.iter(|| {
            let mut s = TimeToContact::new(TtcParams::default());
            fields
                .iter()
                .map(|f| s.push(Some(f), focal).map_or(0, |t| t.groups.len()))
                .sum::<usize>()
        })
    });
}

/// One DROID frame with 300 points held: the left image again and again from a still camera,
/// its Harris corners, new points from the pair's stereo matches; after a warm-up every
/// point is predicted, searched for, matched and updated each frame (the full cost), and the
/// surface is built from them.
fn droid(c: &mut Criterion, left: &ImageF32, right: &ImageF32) {
    use agv::perception::droid::{Droid, DroidParams, Pinhole, StereoSeed, Surface, SurfaceParams};
    use agv::perception::stereo::{Rectified, SparseStereo};
    let g = Rectified {
        fx: 500.0,
        fy: 500.0,
        cx: 319.5,
        cy: 239.5,
        baseline: 0.3,
    };
    let to_u8 =
        |im: &ImageF32| -> Vec<u8> { im.data.iter().map(|v| v.clamp(0.0, 255.0) as u8).collect() };
    let mut stereo = SparseStereo::new(
        corners::by_name("harris", 500).expect("harris"),
        StereoParams::default(),
        g,
    );
    let f = stereo
        .process_u8(left.width, left.height, &to_u8(left), &to_u8(right))
        .expect("pair");
    let seeds: Vec<StereoSeed> = StereoSeed::from_frame(&f);
    let k = Pinhole {
        fx: g.fx,
        fy: g.fy,
        cx: g.cx,
        cy: g.cy,
    };
    // Points closer than the default 8 px allowed, so that this image's corners fill the 300.
    let params = DroidParams {
        spawn_spacing: 3.0,
        ..DroidParams::default()
    };
    let mut d = Droid::new(params, k).expect("params");
    let cam = nalgebra::Isometry3::identity();
    for _ in 0..5 {
        d.step(left, &f.left_corners, &cam, &seeds);
    }
    eprintln!(
        "droid: {} corners, {} stereo seeds; {} points held, {} matched a frame",
        f.left_corners.len(),
        seeds.len(),
        d.tracks().len(),
        d.stats.matched
    );
    let s = Surface::build(
        d.tracks(),
        [0.0; 3],
        [0.0, 0.0, 1.0],
        &SurfaceParams::default(),
    );
    eprintln!(
        "droid surface: {} vertices, {} facets",
        s.vertices.len(),
        s.facets.len()
    );
    c.bench_function("droid_surface_300_points", |b| {
        b.iter(|| {
            Surface::build(
                d.tracks(),
                [0.0; 3],
                [0.0, 0.0, 1.0],
                &SurfaceParams::default(),
            )
        })
    });
    // Last: a still camera gives no parallax, so over many frames the points' depths grow
    // uncertain again under the feature-drift noise (the surface above is built before that).
    c.bench_function("droid_frame_300_points", |b| {
        b.iter(|| *d.step(left, &f.left_corners, &cam, &seeds))
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
