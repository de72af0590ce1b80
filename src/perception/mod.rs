//! The vision code of Brady & Wang, on plain image buffers: no simulator, GPU or window. Usable on
//! a user's own images (`agv corners`, `agv stereo`).
//!
//! So far: the image core (`image`), corners by Harris, Wang–Brady and SUSAN behind one interface
//! (`corners`), sparse stereo with DGL verification (`stereo`), Canny edges linked into contours
//! broken at junctions (`edges`), and the edge-based optic flow (`flow`: corner flow by
//! Lucas–Kanade, normal flow along the contours, and its propagation by Hildreth's, Gong–Brady's
//! or the wave–diffusion scheme; `agv flow`), and DROID (`droid`: a Kalman filter per tracked
//! corner in anchored inverse depth, the Delaunay surface of the points and the drivable region;
//! `agv droid`), time to contact (`ttc`, seed §7), what moves (`motion`), and obstacles from
//! observables without calibration in any depth (`observables`, seed §7), and the pair's
//! rectification calibrated on-line from vertical disparity (`rectification`).

pub mod corners;
pub mod droid;
pub mod edges;
pub mod flow;
pub mod image;
pub mod motion;
pub mod observables;
pub mod rectification;
pub mod simd;
pub mod stereo;
pub mod ttc;

/// Why a perception call could not run: its inputs or its parameters, never the scene (a scene
/// with nothing to see gives empty results, not an error).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PerceptionError {
    /// Two images that must share a size do not.
    #[error("the frames differ in size: {}x{} and {}x{}", .first.0, .first.1, .second.0, .second.1)]
    SizeMismatch {
        /// Width and height of the first, pixels.
        first: (usize, usize),
        /// Width and height of the second, pixels.
        second: (usize, usize),
    },
    /// A frame of a sequence is not the size of the ones before it.
    #[error("a frame of {}x{} in a sequence of {}x{}", .frame.0, .frame.1, .sequence.0, .sequence.1)]
    SequenceSize {
        /// Width and height of the frame, pixels.
        frame: (usize, usize),
        /// Width and height of the sequence, pixels.
        sequence: (usize, usize),
    },
    /// A parameter outside its range: the field, then what it must be and what it was.
    #[error("{field} {reason}")]
    Parameter {
        /// The parameter's name as in the params struct (`sigma`, `max_disparity`, ...).
        field: String,
        /// What it must be and what it was ("must be a positive number, got -1").
        reason: String,
    },
}

impl PerceptionError {
    /// A parameter error: `field` and the rest of the sentence.
    pub fn parameter(field: impl Into<String>, reason: impl Into<String>) -> PerceptionError {
        PerceptionError::Parameter {
            field: field.into(),
            reason: reason.into(),
        }
    }

    /// Two sizes that differ, as (width, height).
    pub fn size_mismatch(first: (usize, usize), second: (usize, usize)) -> PerceptionError {
        PerceptionError::SizeMismatch { first, second }
    }
}

/// For callers whose errors are messages (the command line): the error's text.
impl From<PerceptionError> for String {
    fn from(e: PerceptionError) -> String {
        e.to_string()
    }
}

/// Which perception feeds the navigator's obstacle layer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ObstacleSources {
    /// Sparse stereo's points (stereo matching runs only when this or `observables` is on).
    pub stereo: bool,
    /// DROID's points off the floor outside the drivable region, and its drivable floor.
    pub droid: bool,
    /// The observables pipeline's points (`observables`): classified against the floor in
    /// disparity space and placed by τ · v, no calibration in any depth.
    pub observables: bool,
}

/// The names [`ObstacleSources::by_name`] takes; sources also join with `+`
/// (`stereo+observables`).
pub const OBSTACLE_SOURCES: [&str; 6] = ["stereo", "droid", "observables", "both", "all", "none"];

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
    /// The sources for a name of [`OBSTACLE_SOURCES`] or a `+`-joined list of `stereo`, `droid`
    /// and `observables`; None for any other.
    pub fn by_name(name: &str) -> Option<ObstacleSources> {
        let mut s = ObstacleSources {
            stereo: false,
            droid: false,
            observables: false,
        };
        match name {
            "both" => return ObstacleSources::by_name("stereo+droid"),
            "all" => return ObstacleSources::by_name("stereo+droid+observables"),
            // No vision into the obstacle layer: the time-to-contact reflex alone keeps the
            // robot off what the map does not show.
            "none" => return Some(s),
            _ => {}
        }
        for part in name.split('+') {
            let flag = match part.trim() {
                "stereo" => &mut s.stereo,
                "droid" => &mut s.droid,
                "observables" => &mut s.observables,
                _ => return None,
            };
            if *flag {
                return None;
            }
            *flag = true;
        }
        Some(s)
    }

    /// The name of these sources: one of [`OBSTACLE_SOURCES`], else the `+`-joined list.
    pub fn name(&self) -> &'static str {
        match (self.stereo, self.droid, self.observables) {
            (true, false, false) => "stereo",
            (false, true, false) => "droid",
            (false, false, true) => "observables",
            (true, true, false) => "both",
            (true, true, true) => "all",
            (true, false, true) => "stereo+observables",
            (false, true, true) => "droid+observables",
            (false, false, false) => "none",
        }
    }

    /// The error for a name that is not one.
    pub fn unknown(name: &str) -> String {
        format!(
            "unknown obstacle source `{name}`; use one of: {}, or join stereo, droid and observables with +",
            OBSTACLE_SOURCES.join(", ")
        )
    }
}

#[cfg(test)]
mod tests {
    use super::ObstacleSources;

    #[test]
    fn sources_parse_by_name_and_by_list_and_name_themselves_back() {
        for n in [
            "stereo",
            "droid",
            "observables",
            "both",
            "all",
            "none",
            "stereo+observables",
            "droid+observables",
        ] {
            let s = ObstacleSources::by_name(n).expect(n);
            assert_eq!(s.name(), n);
        }
        assert_eq!(
            ObstacleSources::by_name("droid+stereo").map(|s| s.name()),
            Some("both")
        );
        assert!(ObstacleSources::by_name("stereo+stereo").is_none());
        assert!(ObstacleSources::by_name("lidar").is_none());
        assert!(ObstacleSources::unknown("lidar").contains("observables"));
    }
}
