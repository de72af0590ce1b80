//! Time to contact, the seed's §7 (Cipolla & Blake): the divergence, curl and deformation of the
//! image motion of a surface, from the measurements the edge flow already has, and from them the
//! time to contact and the surface's orientation, without camera calibration for the first.
//!
//! - [`affine`]: the first-order flow u(p) = u0 + A (p − p0) of a region, fitted robustly to the
//!   corners' full flows and the edgels' normal flows (n · u = normal);
//! - [`contact`]: τ = 2 / divergence for a frontal approach, the slant's share of the divergence
//!   taken out where the region's own motion tells it, the slant and tilt, and the focus of
//!   expansion;
//! - [`area`]: the rate of change of the area of a closed contour (the normal flow integrated
//!   round it);
//! - [`coplanar`]: groups of coplanar corners by projective invariants, without the observer's
//!   motion;
//! - [`tracks`]: corners followed over a few frames, so that the groups are told apart over a
//!   wider baseline than one frame's.
//!
//! [`TimeToContact::process`] runs them on one [`FlowField`]: the dominant surface (the affine
//! motion most of the image's measurements agree with), the focus of expansion, every coplanar
//! group and every closed contour, each with its [`Contact`]. [`TimeToContact::push`] does the
//! same for the next field of a sequence, with the groups formed over the corners' tracks.

pub mod affine;
pub mod area;
pub mod contact;
pub mod coplanar;
pub mod outlines;
pub mod tracks;

pub use affine::{Affine, AffineFit, FitParams, FlowConstraint, fit};
pub use area::{AreaRate, area_rate};
pub use contact::{Contact, Focal, focus_of_expansion};
pub use coplanar::{Group, GroupParams, coplanar_groups, five_point_invariants};
pub use outlines::{Outline, OutlineParams};
pub use tracks::{CornerTracks, Track};

use super::edges::Contour;
use super::flow::FlowField;

/// A region's time to contact is 1/s rather than its divergence's where the slant term u0 · h
/// is more than this share of the divergence.
pub const SLANT_SHARE: f64 = 0.25;

/// Closed contours with an edgel within this of the image border are not regions, pixels.
pub const BORDER_PX: f32 = 4.0;

/// A closed contour's area rate and its affine divergence must agree within this share (both
/// measure the divergence; where they do not, the contour is not one plane's outline).
pub const AREA_AGREEMENT: f64 = 0.3;

/// What a region is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RegionKind {
    /// The motion most of the image's measurements agree with.
    Dominant,
    /// A group of coplanar corners.
    Group,
    /// A closed contour.
    Contour,
    /// A closed outline: a face of the contour graph, round several contours joined at their
    /// junctions ([`outlines`]).
    Outline,
}

impl RegionKind {
    /// The kind's name, for JSON and recordings.
    pub fn name(&self) -> &'static str {
        match self {
            RegionKind::Dominant => "dominant",
            RegionKind::Group => "group",
            RegionKind::Contour => "contour",
            RegionKind::Outline => "outline",
        }
    }
}

/// One region with its fitted motion and what that says of its surface.
#[derive(Debug, Clone, PartialEq)]
pub struct Region {
    /// What it is.
    pub kind: RegionKind,
    /// Its points in the first frame of its window (a group's corners, a contour's edgels, the
    /// dominant surface's inlying corners), pixels.
    pub points: Vec<[f32; 2]>,
    /// The frames its motion was measured over, ending at the newest (1: the last pair; a
    /// coplanar group formed over tracks: more).
    pub window: usize,
    /// Its affine flow over the window.
    pub fit: AffineFit,
    /// Time to contact and orientation from it.
    pub contact: Contact,
    /// For a closed contour or outline, its area and the rate of change (the second
    /// estimator).
    pub area: Option<AreaRate>,
    /// For a coplanar group, the median relative change of its five-point invariants.
    pub invariant_change: Option<f64>,
}

impl Region {
    /// The bounding box of its points: [x min, y min, x max, y max].
    pub fn bbox(&self) -> [f32; 4] {
        self.points.iter().fold(
            [
                f32::INFINITY,
                f32::INFINITY,
                f32::NEG_INFINITY,
                f32::NEG_INFINITY,
            ],
            |b, p| {
                [
                    b[0].min(p[0]),
                    b[1].min(p[1]),
                    b[2].max(p[0]),
                    b[3].max(p[1]),
                ]
            },
        )
    }

    /// The time to contact the region's estimators agree on, frame intervals: 1/s where its
    /// motion tells the slant and the slant makes more than [`SLANT_SHARE`] of the divergence
    /// (a surface seen obliquely, as a rack face beside the robot: there the divergence and the
    /// area rate measure the slant as much as the approach); else the contour's area rate
    /// where it has one (None where it disagrees with the divergence by more than
    /// [`AREA_AGREEMENT`]); else 1/s; else 2 / divergence. None where it is not approaching.
    pub fn tau_frames(&self) -> Option<f64> {
        let c = &self.contact;
        // The slant's share of the divergence: u0 · h against 2s.
        let slanted = c
            .tau_plane_frames
            .filter(|t| (c.divergence - 2.0 / t).abs() > SLANT_SHARE * c.divergence.abs());
        let area = match (self.area.and_then(|a| a.tau_frames()), c.tau_frames) {
            (Some(a), Some(d)) if (a - d).abs() > AREA_AGREEMENT * d => return slanted,
            (a, _) => a,
        };
        slanted.or(area).or(c.tau_plane_frames).or(c.tau_frames)
    }
}

/// Settings of the time-to-contact stage.
#[derive(Debug, Clone, PartialEq)]
pub struct TtcParams {
    /// The robust affine fit.
    pub fit: FitParams,
    /// Coplanar grouping.
    pub groups: GroupParams,
    /// Every this-many edgels' normal flow enters the dominant fit (neighbours along a contour
    /// carry nearly the same measurement).
    pub edgel_step: usize,
    /// Closed contours enclosing less than this are not regions, pixels².
    pub min_contour_area: f64,
    /// Share of a closed contour's length that must have a measured normal flow.
    pub min_coverage: f64,
    /// Frames the coplanar groups of a sequence are formed over, at most: each corner tracked
    /// that long is grouped over this window, then those tracked a frame less, down to three
    /// frames (two frames' parallax does not tell a floor from a wall behind it).
    pub group_window: usize,
    /// The closed outlines (faces of the contour graph); `None`, the default: closed contours
    /// only. Off by default: in `oncoming_jack`'s loop the outlines found the jack from 10 m
    /// but did not make the reflex fire earlier, and they added sightings near the reflex's
    /// threshold on nothing in the corridor (outlines low over the floor, at τ 2.8 s against
    /// the 2 s threshold), for 2.5–3 ms a frame more (BENCHMARKS, "Closed outlines").
    pub outlines: Option<OutlineParams>,
    /// Share of an outline's measured edgels that its affine fit must hold as inliers: an
    /// outline round two surfaces (an object and the background behind it) moves as no one
    /// plane does.
    pub min_outline_inliers: f64,
}

impl Default for TtcParams {
    fn default() -> Self {
        TtcParams {
            fit: FitParams::default(),
            groups: GroupParams::default(),
            edgel_step: 3,
            min_contour_area: 150.0,
            min_coverage: 0.6,
            group_window: 4,
            outlines: None,
            min_outline_inliers: 0.7,
        }
    }
}

/// The time-to-contact stage's result for one frame pair.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TtcFrame {
    /// The dominant surface.
    pub dominant: Option<Region>,
    /// The focus of expansion of the corners' flow.
    pub foe: Option<[f64; 2]>,
    /// Coplanar groups of corners.
    pub groups: Vec<Region>,
    /// Closed contours, then closed outlines.
    pub contours: Vec<Region>,
}

impl TtcFrame {
    /// Every region: the groups, then the contours and outlines.
    pub fn regions(&self) -> impl Iterator<Item = &Region> {
        self.groups.iter().chain(&self.contours)
    }
}

/// The colour to draw a time to contact with: red at `near` or less, yellow at 10 × `near`,
/// green at 100 × `near` or more (logarithmic in between); grey where not approaching (None).
pub fn tau_colour(tau: Option<f64>, near: f64) -> [u8; 3] {
    let Some(t) = tau else {
        return [150, 150, 150];
    };
    let k = ((t.max(1e-9) / near).log10() / 2.0).clamp(0.0, 1.0);
    if k < 0.5 {
        [255, (510.0 * k) as u8, 0]
    } else {
        [(255.0 * (2.0 - 2.0 * k)) as u8, 255, 0]
    }
}

/// The shortest window a sequence's coplanar groups are formed over, frames (the pair alone
/// only until some corner has been tracked so long).
pub const MIN_GROUP_WINDOW: usize = 3;

/// The time-to-contact stage.
#[derive(Debug, Clone, Default)]
pub struct TimeToContact {
    /// Its settings.
    pub params: TtcParams,
    /// The corners' tracks over the sequence pushed so far.
    pub tracks: CornerTracks,
}

impl TimeToContact {
    /// A stage with these settings.
    pub fn new(params: TtcParams) -> TimeToContact {
        let tracks = CornerTracks::new(params.group_window);
        TimeToContact { params, tracks }
    }

    /// The next field of a sequence (None where the sequence broke: the tracks are
    /// forgotten): as [`process`](Self::process), with the coplanar groups formed over the
    /// corners' tracks (see [`TtcParams::group_window`]).
    pub fn push(&mut self, field: Option<&FlowField>, focal: Option<Focal>) -> Option<TtcFrame> {
        let Some(field) = field else {
            self.tracks.clear();
            return None;
        };
        self.tracks.push(field);
        let mut frame = self.pair(field, focal);
        // The longest windows first: the tracks that reach back `k` frames and are in no group
        // yet. Where no track reaches back that far (a sequence's start), the pair alone.
        let tracks = &self.tracks.tracks;
        let mut grouped = vec![false; tracks.len()];
        for k in (MIN_GROUP_WINDOW..=self.tracks.window).rev() {
            let pairs: Vec<(coplanar::Pair, usize)> = tracks
                .iter()
                .enumerate()
                .filter(|(i, _)| !grouped[*i])
                .filter_map(|(i, t)| {
                    let (a, b) = (t.back(k)?, t.back(0)?);
                    let f = |p: [f32; 2]| [f64::from(p[0]), f64::from(p[1])];
                    Some(((f(a), f(b)), i))
                })
                .collect();
            if pairs.len() < self.params.groups.min_points {
                continue;
            }
            for (g, members) in self.groups(&pairs, k, focal) {
                for m in members {
                    grouped[m] = true;
                }
                frame.groups.push(g);
            }
        }
        if tracks.iter().all(|t| t.age() < MIN_GROUP_WINDOW) {
            frame.groups = self.pair_groups(field, focal);
        }
        Some(frame)
    }

    /// The dominant surface, focus of expansion, coplanar groups and closed contours of one
    /// flow field, each with its time to contact. `focal`, where known, gives the slants.
    pub fn process(&self, field: &FlowField, focal: Option<Focal>) -> TtcFrame {
        let mut frame = self.pair(field, focal);
        frame.groups = self.pair_groups(field, focal);
        frame
    }

    /// The coplanar groups of one field's corners, over its pair of frames alone.
    fn pair_groups(&self, field: &FlowField, focal: Option<Focal>) -> Vec<Region> {
        let pairs: Vec<(coplanar::Pair, usize)> = field
            .corners
            .iter()
            .enumerate()
            .map(|(i, c)| {
                let (x, y) = (f64::from(c.x), f64::from(c.y));
                (([x, y], [x + f64::from(c.u), y + f64::from(c.v)]), i)
            })
            .collect();
        self.groups(&pairs, 1, focal)
            .into_iter()
            .map(|g| g.0)
            .collect()
    }

    /// All but the groups, from the one field.
    fn pair(&self, field: &FlowField, focal: Option<Focal>) -> TtcFrame {
        let p = &self.params;
        let corner_flows: Vec<[f32; 4]> =
            field.corners.iter().map(|c| [c.x, c.y, c.u, c.v]).collect();
        // The dominant surface: all corners and every few edgels.
        let mut cs = Vec::new();
        for (k, c) in field.corners.iter().enumerate() {
            cs.extend(FlowConstraint::full(c.x, c.y, c.u, c.v, k as u32));
        }
        let mut m = field.corners.len() as u32;
        for (c, fl) in field.contours.iter().zip(&field.edgels) {
            for (e, f) in c.edgels.iter().zip(fl).step_by(p.edgel_step.max(1)) {
                if f.normal.is_finite() {
                    cs.push(FlowConstraint {
                        x: e.x,
                        y: e.y,
                        nx: e.nx,
                        ny: e.ny,
                        value: f.normal,
                        measurement: m,
                    });
                    m += 1;
                }
            }
        }
        let dominant = fit(&cs, &p.fit).map(|f| {
            let points = corner_flows
                .iter()
                .filter(|c| {
                    let u = f.affine.flow_at(f64::from(c[0]), f64::from(c[1]));
                    (u[0] - f64::from(c[2])).hypot(u[1] - f64::from(c[3]))
                        < f64::from(p.fit.inlier_px).max(2.5 * f.sigma)
                })
                .map(|c| [c[0], c[1]])
                .collect();
            Region {
                kind: RegionKind::Dominant,
                points,
                window: 1,
                contact: Contact::of(&f.affine, focal),
                fit: f,
                area: None,
                invariant_change: None,
            }
        });
        TtcFrame {
            dominant,
            foe: focus_of_expansion(&corner_flows),
            groups: Vec::new(),
            contours: self.contours(field, focal),
        }
    }

    /// Coplanar groups among point pairs (each a corner's position at the start and the end of
    /// a window of `frames` frames, and the corner's index), each with its affine flow over
    /// the window and the contact that gives per frame, and the indices of its corners.
    fn groups(
        &self,
        pairs: &[(coplanar::Pair, usize)],
        frames: usize,
        focal: Option<Focal>,
    ) -> Vec<(Region, Vec<usize>)> {
        let just: Vec<coplanar::Pair> = pairs.iter().map(|p| p.0).collect();
        let small = FitParams {
            min_inliers: 2 * self.params.groups.min_points.saturating_sub(1).max(3),
            ..self.params.fit.clone()
        };
        coplanar_groups(&just, &self.params.groups)
            .into_iter()
            .filter_map(|g| {
                let cs: Vec<FlowConstraint> = g
                    .members
                    .iter()
                    .flat_map(|&k| {
                        let ([x, y], [x1, y1]) = pairs[k].0;
                        FlowConstraint::full(
                            x as f32,
                            y as f32,
                            (x1 - x) as f32,
                            (y1 - y) as f32,
                            pairs[k].1 as u32,
                        )
                    })
                    .collect();
                let f = fit(&cs, &small)?;
                let corners = g.members.iter().map(|&k| pairs[k].1).collect();
                let region = Region {
                    kind: RegionKind::Group,
                    points: g
                        .members
                        .iter()
                        .map(|&k| [pairs[k].0.0[0] as f32, pairs[k].0.0[1] as f32])
                        .collect(),
                    window: frames,
                    contact: Contact::over(&f.affine, focal, frames),
                    fit: f,
                    area: None,
                    invariant_change: Some(g.invariant_change),
                };
                Some((region, corners))
            })
            .collect()
    }

    /// Closed contours and outlines with enough normal flow: the affine fit of their normal
    /// flow, and their area rate.
    fn contours(&self, field: &FlowField, focal: Option<Focal>) -> Vec<Region> {
        let p = &self.params;
        let mut out: Vec<Region> = field
            .contours
            .iter()
            .zip(&field.edgels)
            .filter(|(c, _)| c.closed)
            .filter_map(|(c, fl)| {
                let normal: Vec<f32> = fl.iter().map(|f| f.normal).collect();
                self.closed_region(field, c, &normal, RegionKind::Contour, focal)
            })
            .collect();
        if let Some(op) = &p.outlines {
            for o in outlines::outlines(&field.contours, field.size, op) {
                let normal: Vec<f32> = o
                    .source
                    .iter()
                    .map(|s| {
                        s.map_or(f32::NAN, |(c, e)| {
                            field.edgels[c as usize][e as usize].normal
                        })
                    })
                    .collect();
                let Some(r) =
                    self.closed_region(field, &o.contour, &normal, RegionKind::Outline, focal)
                else {
                    continue;
                };
                if (r.fit.inliers as f64) < p.min_outline_inliers * r.fit.offered as f64 {
                    continue;
                }
                out.push(r);
            }
        }
        out
    }

    /// One closed curve with its edgels' normal flow as a region, where the image border does
    /// not cut it and it has enough normal flow.
    fn closed_region(
        &self,
        field: &FlowField,
        c: &Contour,
        normal: &[f32],
        kind: RegionKind,
        focal: Option<Focal>,
    ) -> Option<Region> {
        let p = &self.params;
        // A contour the image border cuts is not one in the world: it changes its shape as it
        // leaves the view.
        let (w, h) = (field.size.0 as f32, field.size.1 as f32);
        let inside = c.edgels.iter().all(|e| {
            e.x >= BORDER_PX
                && e.y >= BORDER_PX
                && e.x <= w - 1.0 - BORDER_PX
                && e.y <= h - 1.0 - BORDER_PX
        });
        if !inside {
            return None;
        }
        let area = area_rate(c, normal, p.min_contour_area, p.min_coverage)?;
        let cs: Vec<FlowConstraint> = c
            .edgels
            .iter()
            .zip(normal)
            .enumerate()
            .filter(|(_, (_, n))| n.is_finite())
            // An outline's neighbouring edgels carry nearly the same measurement: every few.
            .step_by(if kind == RegionKind::Outline {
                p.edgel_step.max(1)
            } else {
                1
            })
            .map(|(k, (e, &n))| FlowConstraint {
                x: e.x,
                y: e.y,
                nx: e.nx,
                ny: e.ny,
                value: n,
                measurement: k as u32,
            })
            .collect();
        let f = fit(&cs, &p.fit)?;
        Some(Region {
            kind,
            points: c.edgels.iter().map(|e| [e.x, e.y]).collect(),
            window: 1,
            contact: Contact::of(&f.affine, focal),
            fit: f,
            area: Some(area),
            invariant_change: None,
        })
    }
}
