//! Scoring a corner detector against truth: localisation error, precision and recall at a
//! tolerance, and repeatability across two views (Schmid, Mohr & Bauckhage 2000). Plain points
//! in, numbers out: the truth (true corner projections, the mapping between views) comes from
//! whoever has it — the renderer's truth in this project's tests, a user's own ground truth
//! elsewhere.

use super::Corner;

/// Accumulated precision, recall and localisation error over any number of frames.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Accuracy {
    /// Detections.
    pub found: usize,
    /// Detections within the tolerance of some true corner.
    pub hits: usize,
    /// True corners.
    pub truths: usize,
    /// True corners with a detection within the tolerance.
    pub recalled: usize,
    /// Sum of the squared distances of the hits to their nearest true corner, px².
    pub sq_error: f64,
    /// Sum of the hits' offsets (detection − truth), px: a systematic bias shows here.
    pub sum_offset: [f64; 2],
}

impl Accuracy {
    /// Add one frame: `found` against the true corner positions `truth`, at `tol` pixels.
    pub fn add(&mut self, found: &[Corner], truth: &[[f64; 2]], tol: f64) {
        let dist = |c: &Corner, t: &[f64; 2]| (c.x as f64 - t[0]).hypot(c.y as f64 - t[1]);
        self.found += found.len();
        for c in found {
            let nearest = truth
                .iter()
                .map(|t| (dist(c, t), t))
                .min_by(|a, b| a.0.total_cmp(&b.0));
            if let Some((d, t)) = nearest.filter(|(d, _)| *d <= tol) {
                self.hits += 1;
                self.sq_error += d * d;
                self.sum_offset[0] += c.x as f64 - t[0];
                self.sum_offset[1] += c.y as f64 - t[1];
            }
        }
        self.truths += truth.len();
        self.recalled += truth
            .iter()
            .filter(|t| found.iter().any(|c| dist(c, t) <= tol))
            .count();
    }

    /// Share of detections that hit a true corner (0..1; 0 with no detections).
    pub fn precision(&self) -> f64 {
        self.hits as f64 / self.found.max(1) as f64
    }

    /// Share of true corners that were detected (0..1; 0 with no true corners).
    pub fn recall(&self) -> f64 {
        self.recalled as f64 / self.truths.max(1) as f64
    }

    /// Mean offset of the hits from their true corners (x, y), px.
    pub fn bias(&self) -> [f64; 2] {
        let n = self.hits.max(1) as f64;
        [self.sum_offset[0] / n, self.sum_offset[1] / n]
    }

    /// RMS distance of the hits from their true corners, px.
    pub fn rms(&self) -> f64 {
        (self.sq_error / self.hits.max(1) as f64).sqrt()
    }
}

/// Accumulated repeatability over any number of view pairs.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Repeatability {
    /// Points of the first view, seen in the second, with a detection there within ε.
    pub repeated: usize,
    /// The smaller of the two views' counts of points that the other view also sees, summed.
    pub possible: usize,
}

impl Repeatability {
    /// Add one pair of views: `a` and `b` the detections in each, `a_to_b` and `b_to_a` where a
    /// scene point seen at a pixel of one view appears in the other (None where the other view
    /// does not see it), `eps` the tolerance in pixels (Schmid et al. use 1.5).
    pub fn add(
        &mut self,
        a: &[Corner],
        b: &[Corner],
        a_to_b: impl Fn([f64; 2]) -> Option<[f64; 2]>,
        b_to_a: impl Fn([f64; 2]) -> Option<[f64; 2]>,
        eps: f64,
    ) {
        let mapped: Vec<[f64; 2]> = a
            .iter()
            .filter_map(|c| a_to_b([c.x as f64, c.y as f64]))
            .collect();
        let nb = b
            .iter()
            .filter(|c| b_to_a([c.x as f64, c.y as f64]).is_some())
            .count();
        self.repeated += mapped
            .iter()
            .filter(|p| {
                b.iter()
                    .any(|c| (c.x as f64 - p[0]).hypot(c.y as f64 - p[1]) <= eps)
            })
            .count()
            .min(nb);
        self.possible += mapped.len().min(nb);
    }

    /// Repeatability rate `repeated / possible` (0..1; 0 when nothing was possible).
    pub fn rate(&self) -> f64 {
        self.repeated as f64 / self.possible.max(1) as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn c(x: f32, y: f32) -> Corner {
        Corner { x, y, score: 1.0 }
    }

    #[test]
    fn precision_recall_and_error() {
        let mut a = Accuracy::default();
        a.add(
            &[c(10.0, 10.0), c(20.6, 20.0), c(50.0, 50.0)],
            &[[10.0, 10.0], [20.0, 20.0], [30.0, 30.0], [40.0, 40.0]],
            1.0,
        );
        assert_eq!((a.found, a.hits, a.truths, a.recalled), (3, 2, 4, 2));
        assert!((a.precision() - 2.0 / 3.0).abs() < 1e-12);
        assert!((a.recall() - 0.5).abs() < 1e-12);
        assert!((a.rms() - (0.36f64 / 2.0).sqrt()).abs() < 1e-6);
    }

    #[test]
    fn repeatability_of_a_shift() {
        // The second view sees everything moved 5 px right; one corner of `a` leaves its image.
        let a = [c(10.0, 10.0), c(20.0, 20.0), c(95.0, 30.0)];
        let b = [c(15.2, 10.0), c(27.0, 20.0)];
        let a_to_b = |p: [f64; 2]| (p[0] + 5.0 < 100.0).then_some([p[0] + 5.0, p[1]]);
        let b_to_a = |p: [f64; 2]| Some([p[0] - 5.0, p[1]]);
        let mut r = Repeatability::default();
        r.add(&a, &b, a_to_b, b_to_a, 1.5);
        // Two of `a` are seen by b, both of b by a: one repeated of min(2, 2).
        assert_eq!((r.repeated, r.possible), (1, 2));
        assert!((r.rate() - 0.5).abs() < 1e-12);
    }
}
