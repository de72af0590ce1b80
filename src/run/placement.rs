//! Where perception placed what it took for obstacles, scored on truth: for every point a frame
//! sent to the obstacle layer between the layer's heights and within its range, how far the
//! first true surface along the ray from where the camera truly was through the point lies from
//! the point (a depth error; the nearest surface where the ray meets nothing), and the distance
//! to the nearest true surface of any thing in the world (the floor excluded; an obstacle put
//! where nothing is). Evaluation only.

/// The placement errors of a run.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PlacementScore {
    errors: Vec<f32>,
    far: u64,
    /// Points scored.
    pub points: u64,
    /// Median distance along the ray from the point to the first true surface, metres (None:
    /// no point).
    pub p50: Option<f64>,
    /// 90th percentile, metres.
    pub p90: Option<f64>,
    /// Share of the points farther than 0.3 m from any true surface (obstacles that are not
    /// there, where the planner would detour for nothing).
    pub far_share: Option<f64>,
}

/// A point farther than this from every true surface was placed where nothing is, metres.
pub const FAR: f64 = 0.3;

impl PlacementScore {
    /// Add one point: its distance along the ray to the first true surface, and to the nearest
    /// one.
    pub(super) fn add(&mut self, along: f64, nearest: f64) {
        self.errors.push(along as f32);
        self.far += u64::from(nearest > FAR);
        self.points += 1;
    }

    /// The figures over every point added.
    pub(super) fn finish(mut self) -> PlacementScore {
        if self.errors.is_empty() {
            return self;
        }
        self.errors.sort_by(f32::total_cmp);
        let n = self.errors.len();
        let at = |q: f64| self.errors[((q * (n - 1) as f64).round() as usize).min(n - 1)] as f64;
        self.p50 = Some(at(0.5));
        self.p90 = Some(at(0.9));
        self.far_share = Some(self.far as f64 / n as f64);
        self.errors = Vec::new();
        self
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_and_far_share() {
        let mut s = PlacementScore::default();
        for i in 0..=100 {
            let e = i as f64 * 0.01 + 0.005;
            s.add(e, e);
        }
        let s = s.finish();
        assert_eq!(s.points, 101);
        assert!((s.p50.unwrap() - 0.505).abs() < 1e-6);
        assert!((s.p90.unwrap() - 0.905).abs() < 1e-6);
        assert!((s.far_share.unwrap() - 71.0 / 101.0).abs() < 1e-9);
        assert_eq!(PlacementScore::default().finish().p50, None);
    }
}
