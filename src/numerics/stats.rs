//! Summary statistics of per-vertex distances.

/// Average and largest of a set of per-vertex distances (the distances' unit).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DistanceStats {
    /// Unweighted mean; 0 for no vertex.
    pub average: f64,
    /// Largest distance; 0 for no vertex.
    pub max: f64,
}

impl DistanceStats {
    /// The statistics of `distances` (non-negative; a NaN is skipped by the maximum but
    /// makes the average NaN).
    pub fn of(distances: &[f64]) -> Self {
        DistanceStats {
            average: distances.iter().sum::<f64>() / distances.len().max(1) as f64,
            max: distances.iter().copied().fold(0.0, f64::max),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn average_and_max_of_distances() {
        assert_eq!(
            DistanceStats::of(&[1.0, 3.0, 2.0]),
            DistanceStats {
                average: 2.0,
                max: 3.0
            }
        );
        assert_eq!(DistanceStats::of(&[]).average, 0.0);
    }
}
