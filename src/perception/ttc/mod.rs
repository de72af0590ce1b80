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
//!   motion.
//!
//! [`TimeToContact::process`] runs them on one [`FlowField`]: the dominant surface (the affine
//! motion most of the image's measurements agree with), the focus of expansion, every coplanar
//! group and every closed contour, each with its [`Contact`].

pub mod affine;
pub mod area;
pub mod contact;
pub mod coplanar;

pub use affine::{Affine, AffineFit, FitParams, FlowConstraint, fit};
pub use area::{AreaRate, area_rate};
pub use contact::{Contact, Focal, focus_of_expansion};
pub use coplanar::{Group, GroupParams, coplanar_groups, five_point_invariants};

use super::flow::FlowField;

/// What a region is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RegionKind {
    /// The motion most of the image's measurements agree with.
    Dominant,
    /// A group of coplanar corners.
    Group,
    /// A closed contour.
    Contour,
}

impl RegionKind {
    /// The kind's name, for JSON and recordings.
    pub fn name(&self) -> &'static str {
        match self {
            RegionKind::Dominant => "dominant",
            RegionKind::Group => "group",
            RegionKind::Contour => "contour",
        }
    }
}

/// One region with its fitted motion and what that says of its surface.
#[derive(Debug, Clone, PartialEq)]
pub struct Region {
    /// What it is.
    pub kind: RegionKind,
    /// Its points in frame 0 (a group's corners, a contour's edgels, the dominant surface's
    /// inlying corners), pixels.
    pub points: Vec<[f32; 2]>,
    /// Its affine flow.
    pub fit: AffineFit,
    /// Time to contact and orientation from it.
    pub contact: Contact,
    /// For a closed contour, its area and the rate of change (the second estimator).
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

    /// The time to contact the region's estimators agree on, frame intervals: the contour's
    /// area rate where it has one, else 1/s where its motion tells the slant, else 2 /
    /// divergence. None where it is not approaching.
    pub fn tau_frames(&self) -> Option<f64> {
        self.area
            .and_then(|a| a.tau_frames())
            .or(self.contact.tau_plane_frames)
            .or(self.contact.tau_frames)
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
}

impl Default for TtcParams {
    fn default() -> Self {
        TtcParams {
            fit: FitParams::default(),
            groups: GroupParams::default(),
            edgel_step: 3,
            min_contour_area: 150.0,
            min_coverage: 0.6,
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
    /// Closed contours.
    pub contours: Vec<Region>,
}

impl TtcFrame {
    /// Every region: the groups, then the contours.
    pub fn regions(&self) -> impl Iterator<Item = &Region> {
        self.groups.iter().chain(&self.contours)
    }
}

/// The time-to-contact stage.
#[derive(Debug, Clone, Default)]
pub struct TimeToContact {
    /// Its settings.
    pub params: TtcParams,
}

impl TimeToContact {
    /// A stage with these settings.
    pub fn new(params: TtcParams) -> TimeToContact {
        TimeToContact { params }
    }

    /// The dominant surface, focus of expansion, coplanar groups and closed contours of one
    /// flow field, each with its time to contact. `focal`, where known, gives the slants.
    pub fn process(&self, field: &FlowField, focal: Option<Focal>) -> TtcFrame {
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
                contact: Contact::of(&f.affine, focal),
                fit: f,
                area: None,
                invariant_change: None,
            }
        });
        TtcFrame {
            dominant,
            foe: focus_of_expansion(&corner_flows),
            groups: self.groups(field, focal),
            contours: self.contours(field, focal),
        }
    }

    /// Coplanar groups of the tracked corners, each with its affine flow.
    fn groups(&self, field: &FlowField, focal: Option<Focal>) -> Vec<Region> {
        let pairs: Vec<coplanar::Pair> = field
            .corners
            .iter()
            .map(|c| {
                let (x, y) = (f64::from(c.x), f64::from(c.y));
                ([x, y], [x + f64::from(c.u), y + f64::from(c.v)])
            })
            .collect();
        let small = FitParams {
            min_inliers: 2 * self.params.groups.min_points.saturating_sub(1).max(3),
            ..self.params.fit.clone()
        };
        coplanar_groups(&pairs, &self.params.groups)
            .into_iter()
            .filter_map(|g| {
                let cs: Vec<FlowConstraint> = g
                    .members
                    .iter()
                    .flat_map(|&k| {
                        let c = &field.corners[k];
                        FlowConstraint::full(c.x, c.y, c.u, c.v, k as u32)
                    })
                    .collect();
                let f = fit(&cs, &small)?;
                Some(Region {
                    kind: RegionKind::Group,
                    points: g
                        .members
                        .iter()
                        .map(|&k| [field.corners[k].x, field.corners[k].y])
                        .collect(),
                    contact: Contact::of(&f.affine, focal),
                    fit: f,
                    area: None,
                    invariant_change: Some(g.invariant_change),
                })
            })
            .collect()
    }

    /// Closed contours with enough normal flow: the affine fit of their normal flow, and their
    /// area rate.
    fn contours(&self, field: &FlowField, focal: Option<Focal>) -> Vec<Region> {
        let p = &self.params;
        field
            .contours
            .iter()
            .zip(&field.edgels)
            .filter(|(c, _)| c.closed)
            .filter_map(|(c, fl)| {
                let normal: Vec<f32> = fl.iter().map(|f| f.normal).collect();
                let area = area_rate(c, &normal, p.min_contour_area, p.min_coverage)?;
                let cs: Vec<FlowConstraint> = c
                    .edgels
                    .iter()
                    .zip(&normal)
                    .enumerate()
                    .filter(|(_, (_, n))| n.is_finite())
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
                    kind: RegionKind::Contour,
                    points: c.edgels.iter().map(|e| [e.x, e.y]).collect(),
                    contact: Contact::of(&f.affine, focal),
                    fit: f,
                    area: Some(area),
                    invariant_change: None,
                })
            })
            .collect()
    }
}
