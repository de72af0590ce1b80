//! Corner tracks over several frames, for the coplanar groups' wider baseline.
//!
//! Between two frames a tenth of a second apart the image motion of points on different planes
//! differs only by their parallax, which is proportional to the distance driven: at 0.1 m a
//! frame, a floor point 10 m away and a wall point behind it transfer under one homography within
//! a quarter of a pixel, and the projective invariants cannot tell them apart. Over a few frames
//! the parallax grows with the baseline while the measurement error does not (each end of a track
//! is one corner position), so the groups are formed over a window of frames.
//!
//! The edge flow detects its corners afresh in every frame and tracks each into the next; a
//! corner detected where a track ended (within [`LINK_PX`]) continues that track.

use std::collections::VecDeque;

use crate::perception::flow::FlowField;

/// A corner detected within this distance of where a track's last flow put it continues the
/// track, pixels.
pub const LINK_PX: f32 = 1.0;

/// One corner followed over consecutive frames.
#[derive(Debug, Clone, PartialEq)]
pub struct Track {
    /// Its positions in consecutive frames, oldest first; the last is in the newest frame.
    pub positions: VecDeque<[f32; 2]>,
}

impl Track {
    /// Frames it spans back from the newest (0 for a single position).
    pub fn age(&self) -> usize {
        self.positions.len().saturating_sub(1)
    }

    /// Its position `back` frames before the newest, if it reaches so far.
    pub fn back(&self, back: usize) -> Option<[f32; 2]> {
        let n = self.positions.len();
        (back < n).then(|| self.positions[n - 1 - back])
    }
}

/// The tracks of a sequence of flow fields, each at most `window` frames long.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct CornerTracks {
    /// Frames a track keeps (its positions are one more).
    pub window: usize,
    /// The tracks alive after the last field, in the order of that field's corners.
    pub tracks: Vec<Track>,
}

impl CornerTracks {
    /// No tracks yet; each will keep up to `window` frames.
    pub fn new(window: usize) -> CornerTracks {
        CornerTracks {
            window: window.max(1),
            tracks: Vec::new(),
        }
    }

    /// Forget every track (the sequence broke).
    pub fn clear(&mut self) {
        self.tracks.clear();
    }

    /// Continue the tracks with the next field (its corners in the frame the last field ended
    /// in, with their flow into the new frame): a corner within [`LINK_PX`] of a track's end
    /// continues it (the nearest, each track once), its detected position replacing the
    /// predicted one; every other corner starts a track. Tracks no corner continues end.
    /// Afterwards `tracks[i]` is the track of `field.corners[i]`.
    pub fn push(&mut self, field: &FlowField) {
        let old = std::mem::take(&mut self.tracks);
        // Old tracks' ends, sorted by x, for a sweep.
        let mut ends: Vec<(f32, f32, usize)> = old
            .iter()
            .enumerate()
            .filter_map(|(i, t)| t.back(0).map(|p| (p[0], p[1], i)))
            .collect();
        ends.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.2.cmp(&b.2)));
        // Candidate links (distance², corner, track), taken nearest first.
        let mut links = Vec::new();
        for (ci, c) in field.corners.iter().enumerate() {
            let lo = ends.partition_point(|e| e.0 < c.x - LINK_PX);
            for e in ends[lo..].iter().take_while(|e| e.0 <= c.x + LINK_PX) {
                let d2 = (e.0 - c.x).powi(2) + (e.1 - c.y).powi(2);
                if d2 <= LINK_PX * LINK_PX {
                    links.push((d2, ci, e.2));
                }
            }
        }
        links.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2)));
        let mut of_corner: Vec<Option<usize>> = vec![None; field.corners.len()];
        let mut taken = vec![false; old.len()];
        for (_, ci, ti) in links {
            if of_corner[ci].is_none() && !taken[ti] {
                of_corner[ci] = Some(ti);
                taken[ti] = true;
            }
        }
        let mut old: Vec<Option<Track>> = old.into_iter().map(Some).collect();
        self.tracks = field
            .corners
            .iter()
            .zip(of_corner)
            .map(|(c, link)| {
                let mut positions = link
                    .and_then(|ti| old[ti].take())
                    .map(|t| t.positions)
                    .unwrap_or_default();
                positions.pop_back();
                positions.push_back([c.x, c.y]);
                positions.push_back([c.x + c.u, c.y + c.v]);
                while positions.len() > self.window + 1 {
                    positions.pop_front();
                }
                Track { positions }
            })
            .collect();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::perception::flow::CornerFlow;

    fn field(corners: &[[f32; 4]]) -> FlowField {
        FlowField {
            corners: corners
                .iter()
                .map(|c| CornerFlow {
                    x: c[0],
                    y: c[1],
                    u: c[2],
                    v: c[3],
                })
                .collect(),
            ..FlowField::default()
        }
    }

    #[test]
    fn corners_redetected_near_a_track_end_continue_it() {
        let mut t = CornerTracks::new(3);
        t.push(&field(&[[10.0, 10.0, 2.0, 0.0], [50.0, 50.0, 0.0, 1.0]]));
        // The first corner redetected 0.3 px off its predicted end, the second lost, a new one.
        t.push(&field(&[[200.0, 5.0, 1.0, 1.0], [12.3, 10.0, 2.0, 0.0]]));
        assert_eq!(t.tracks[0].age(), 1, "a new corner starts a track");
        assert_eq!(t.tracks[1].age(), 2);
        assert_eq!(t.tracks[1].back(2), Some([10.0, 10.0]));
        assert_eq!(
            t.tracks[1].back(1),
            Some([12.3, 10.0]),
            "detected, not predicted"
        );
        assert_eq!(t.tracks[1].back(0), Some([14.3, 10.0]));
        t.push(&field(&[[14.0, 10.2, 2.0, 0.0]]));
        t.push(&field(&[[16.0, 10.2, 2.0, 0.0]]));
        assert_eq!(t.tracks.len(), 1);
        assert_eq!(t.tracks[0].age(), 3, "kept to the window");
        assert_eq!(t.tracks[0].back(3), Some([12.3, 10.0]));
    }

    #[test]
    fn two_corners_cannot_continue_one_track() {
        let mut t = CornerTracks::new(4);
        t.push(&field(&[[10.0, 10.0, 1.0, 0.0]]));
        t.push(&field(&[[11.6, 10.0, 0.0, 0.0], [11.1, 10.0, 0.0, 0.0]]));
        assert_eq!(t.tracks[0].age(), 1, "the farther one starts afresh");
        assert_eq!(t.tracks[1].age(), 2, "the nearer one continues");
    }
}
