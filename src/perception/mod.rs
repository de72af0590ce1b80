//! The vision code of Brady & Wang, on plain image buffers: no simulator, GPU or window. Usable on
//! a user's own images (`agv corners`, `agv stereo`).
//!
//! So far: the image core (`image`), corners by Harris, Wang–Brady and SUSAN behind one interface
//! (`corners`), sparse stereo with DGL verification (`stereo`), Canny edges linked into contours
//! broken at junctions (`edges`), and the edge-based optic flow (`flow`: corner flow by
//! Lucas–Kanade, normal flow along the contours, and its propagation by Hildreth's, Gong–Brady's
//! or the wave–diffusion scheme; `agv flow`), and DROID (`droid`: a Kalman filter per tracked
//! corner in anchored inverse depth, the Delaunay surface of the points and the drivable region;
//! `agv droid`). Time to contact follows (see the open issues).

pub mod corners;
pub mod droid;
pub mod edges;
pub mod flow;
pub mod image;
pub mod simd;
pub mod stereo;

/// Which perception feeds the navigator's obstacle layer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ObstacleSources {
    /// Sparse stereo's points (stereo matching runs only when this is on).
    pub stereo: bool,
    /// DROID's points off the floor outside the drivable region, and its drivable floor.
    pub droid: bool,
}

/// The names [`ObstacleSources::by_name`] takes.
pub const OBSTACLE_SOURCES: [&str; 3] = ["stereo", "droid", "both"];

impl std::str::FromStr for ObstacleSources {
    type Err = String;

    fn from_str(s: &str) -> Result<ObstacleSources, String> {
        ObstacleSources::by_name(s).ok_or_else(|| ObstacleSources::unknown(s))
    }
}

impl std::fmt::Display for ObstacleSources {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl ObstacleSources {
    /// The sources for a name of [`OBSTACLE_SOURCES`]; None for any other.
    pub fn by_name(name: &str) -> Option<ObstacleSources> {
        match name {
            "stereo" => Some(ObstacleSources {
                stereo: true,
                droid: false,
            }),
            "droid" => Some(ObstacleSources {
                stereo: false,
                droid: true,
            }),
            "both" => Some(ObstacleSources {
                stereo: true,
                droid: true,
            }),
            _ => None,
        }
    }

    /// The name of these sources, one of [`OBSTACLE_SOURCES`].
    pub fn name(&self) -> &'static str {
        match (self.stereo, self.droid) {
            (true, false) => "stereo",
            (false, true) => "droid",
            _ => "both",
        }
    }

    /// The error for a name that is not one.
    pub fn unknown(name: &str) -> String {
        format!(
            "unknown obstacle source `{name}`; use one of: {}",
            OBSTACLE_SOURCES.join(", ")
        )
    }
}
