//! Print-time estimate from move lengths, feed rates and accelerations (METHOD.md §8).
//!
//! Firmware plans consecutive XY moves together: it accelerates and decelerates along
//! trapezoidal velocity profiles and carries speed through gentle corners. The estimator does
//! the same over chains of XY moves: corner speeds from the angle between moves (the square
//! corner velocity model of Klipper, which Marlin's junction deviation approximates), then a
//! forward and a backward pass so no move needs more than its acceleration, then the time of
//! each move's trapezoid. Z-only and E-only moves (layer changes, retractions) stop the
//! machine and are timed from rest to rest.

/// Speed kept through a 90° corner (mm/s); Klipper's default, close to Marlin's defaults.
pub const SQUARE_CORNER_VELOCITY_MM_S: f64 = 5.0;

/// One XY move of a chain.
#[derive(Debug, Clone, Copy)]
struct ChainMove {
    length_mm: f64,
    /// Unit direction of the move.
    direction: [f64; 2],
    speed_mm_s: f64,
    accel_mm_s2: f64,
}

/// Accumulates the estimated duration of a sequence of moves.
#[derive(Debug, Default, Clone)]
pub struct MotionEstimator {
    chain: Vec<ChainMove>,
    done_s: f64,
}

impl MotionEstimator {
    /// An estimator at time zero.
    pub fn new() -> Self {
        Self::default()
    }

    /// A straight XY move of `from` → `to` at `speed_mm_s` with `accel_mm_s2`; joins the
    /// current chain so speed carries through the corner with the previous move.
    pub fn xy_move(&mut self, from: [f64; 2], to: [f64; 2], speed_mm_s: f64, accel_mm_s2: f64) {
        let delta = [to[0] - from[0], to[1] - from[1]];
        let length_mm = delta[0].hypot(delta[1]);
        if length_mm <= 0.0 || !length_mm.is_finite() {
            return;
        }
        self.chain.push(ChainMove {
            length_mm,
            direction: [delta[0] / length_mm, delta[1] / length_mm],
            speed_mm_s,
            accel_mm_s2,
        });
    }

    /// A move that starts and ends at rest (Z lift, retraction): ends the current chain.
    pub fn isolated_move(&mut self, length_mm: f64, speed_mm_s: f64, accel_mm_s2: f64) {
        self.flush();
        self.done_s += trapezoid_time_s(length_mm, 0.0, 0.0, speed_mm_s, accel_mm_s2);
    }

    /// Estimated time of everything so far (s); the current chain is taken to end at rest.
    pub fn elapsed_s(&mut self) -> f64 {
        self.flush();
        self.done_s
    }

    /// Times the pending chain, which starts and ends at rest.
    fn flush(&mut self) {
        if self.chain.is_empty() {
            return;
        }
        let n = self.chain.len();
        // Speed limits at the n + 1 junctions: rest at both ends, corner speed between.
        let mut junction = vec![0.0; n + 1];
        for (i, pair) in self.chain.windows(2).enumerate() {
            let (a, b) = (&pair[0], &pair[1]);
            junction[i + 1] = corner_speed_mm_s(a.direction, b.direction)
                .min(a.speed_mm_s)
                .min(b.speed_mm_s);
        }
        // Forward: a move can only speed up by what its acceleration allows over its length.
        for (i, m) in self.chain.iter().enumerate() {
            let reachable = (junction[i] * junction[i] + 2.0 * m.accel_mm_s2 * m.length_mm).sqrt();
            junction[i + 1] = junction[i + 1].min(reachable);
        }
        // Backward: and only slow down by as much.
        for (i, m) in self.chain.iter().enumerate().rev() {
            let reachable =
                (junction[i + 1] * junction[i + 1] + 2.0 * m.accel_mm_s2 * m.length_mm).sqrt();
            junction[i] = junction[i].min(reachable);
        }
        for (i, m) in self.chain.iter().enumerate() {
            self.done_s += trapezoid_time_s(
                m.length_mm,
                junction[i],
                junction[i + 1],
                m.speed_mm_s,
                m.accel_mm_s2,
            );
        }
        self.chain.clear();
    }
}

/// Highest speed through the corner between unit directions `incoming` and `outgoing`
/// (mm/s): infinite when going straight on, zero on a reversal,
/// [`SQUARE_CORNER_VELOCITY_MM_S`] at 90°.
///
/// The corner is rounded by an arc of radius r = δ·sin(θ/2)/(1 − sin(θ/2)), θ the angle
/// between the reversed incoming and the outgoing direction, and crossed with centripetal
/// acceleration a: v² = a·r. With δ chosen as v90²·(√2 − 1)/a, the acceleration cancels out.
fn corner_speed_mm_s(incoming: [f64; 2], outgoing: [f64; 2]) -> f64 {
    let cos_theta = -(incoming[0] * outgoing[0] + incoming[1] * outgoing[1]);
    if cos_theta > 0.999_999 {
        return 0.0;
    }
    if cos_theta < -0.999_999 {
        return f64::INFINITY;
    }
    let sin_half = (0.5 * (1.0 - cos_theta)).sqrt();
    let radius_factor = sin_half / (1.0 - sin_half);
    let v90 = SQUARE_CORNER_VELOCITY_MM_S;
    (radius_factor * v90 * v90 * (std::f64::consts::SQRT_2 - 1.0)).sqrt()
}

/// Time (s) of a move of `length_mm` entered at `v_entry` and left at `v_exit` (mm/s),
/// cruising at most at `v_max` with acceleration `accel_mm_s2`: a trapezoid when there is
/// room to reach `v_max`, a triangle otherwise. Entry and exit speeds are expected to be
/// reachable from each other over the length (the estimator's passes ensure it).
pub fn trapezoid_time_s(
    length_mm: f64,
    v_entry: f64,
    v_exit: f64,
    v_max: f64,
    accel_mm_s2: f64,
) -> f64 {
    if length_mm <= 0.0 || v_max <= 0.0 {
        return 0.0;
    }
    let (v0, v1) = (v_entry.min(v_max), v_exit.min(v_max));
    let a = accel_mm_s2;
    let accel_mm = (v_max * v_max - v0 * v0) / (2.0 * a);
    let decel_mm = (v_max * v_max - v1 * v1) / (2.0 * a);
    if accel_mm + decel_mm <= length_mm {
        (v_max - v0) / a + (v_max - v1) / a + (length_mm - accel_mm - decel_mm) / v_max
    } else {
        // The peak speed where the acceleration and deceleration ramps meet.
        let peak = ((2.0 * a * length_mm + v0 * v0 + v1 * v1) / 2.0)
            .sqrt()
            .max(v0)
            .max(v1);
        (peak - v0) / a + (peak - v1) / a
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol * b.abs().max(1.0)
    }

    #[test]
    fn long_move_from_rest_to_rest_is_cruise_plus_ramps() {
        // 100 mm at 30 mm/s, 500 mm/s²: ramps cover 0.9 mm each and cost v/a extra overall.
        let t = trapezoid_time_s(100.0, 0.0, 0.0, 30.0, 500.0);
        assert!(close(t, 100.0 / 30.0 + 30.0 / 500.0, 1e-12), "{t}");
    }

    #[test]
    fn short_move_is_a_triangle() {
        // 1 mm with a = 500: peak sqrt(a·L) = 22.4 mm/s < 30, time 2·sqrt(L/a).
        let t = trapezoid_time_s(1.0, 0.0, 0.0, 30.0, 500.0);
        assert!(close(t, 2.0 * (1.0f64 / 500.0).sqrt(), 1e-12), "{t}");
    }

    #[test]
    fn collinear_pieces_take_as_long_as_one_move() {
        let mut split = MotionEstimator::new();
        for i in 0..10 {
            let x = f64::from(i);
            split.xy_move([x, 0.0], [x + 1.0, 0.0], 30.0, 500.0);
        }
        let single = trapezoid_time_s(10.0, 0.0, 0.0, 30.0, 500.0);
        assert!(close(split.elapsed_s(), single, 1e-9));
    }

    #[test]
    fn corners_cost_time_and_reversals_stop() {
        let straight = {
            let mut e = MotionEstimator::new();
            e.xy_move([0.0, 0.0], [10.0, 0.0], 100.0, 1000.0);
            e.xy_move([10.0, 0.0], [20.0, 0.0], 100.0, 1000.0);
            e.elapsed_s()
        };
        let corner = {
            let mut e = MotionEstimator::new();
            e.xy_move([0.0, 0.0], [10.0, 0.0], 100.0, 1000.0);
            e.xy_move([10.0, 0.0], [10.0, 10.0], 100.0, 1000.0);
            e.elapsed_s()
        };
        let reversal = {
            let mut e = MotionEstimator::new();
            e.xy_move([0.0, 0.0], [10.0, 0.0], 100.0, 1000.0);
            e.xy_move([10.0, 0.0], [0.0, 0.0], 100.0, 1000.0);
            e.elapsed_s()
        };
        let two_stops = 2.0 * trapezoid_time_s(10.0, 0.0, 0.0, 100.0, 1000.0);
        assert!(
            straight < corner && corner < reversal,
            "{straight} {corner} {reversal}"
        );
        assert!(close(reversal, two_stops, 1e-12));
        // Through a 90° corner at exactly the square corner velocity.
        assert!(close(
            corner_speed_mm_s([1.0, 0.0], [0.0, 1.0]),
            SQUARE_CORNER_VELOCITY_MM_S,
            1e-12
        ));
        let expected_corner = 2.0 * trapezoid_time_s(10.0, 0.0, 5.0, 100.0, 1000.0);
        assert!(close(corner, expected_corner, 1e-12));
    }

    #[test]
    fn isolated_moves_end_the_chain() {
        let mut e = MotionEstimator::new();
        e.xy_move([0.0, 0.0], [10.0, 0.0], 100.0, 1000.0);
        e.isolated_move(0.4, 10.0, 1000.0);
        e.xy_move([10.0, 0.0], [20.0, 0.0], 100.0, 1000.0);
        let expected = 2.0 * trapezoid_time_s(10.0, 0.0, 0.0, 100.0, 1000.0)
            + trapezoid_time_s(0.4, 0.0, 0.0, 10.0, 1000.0);
        assert!(close(e.elapsed_s(), expected, 1e-12));
    }

    #[test]
    fn acceleration_limits_the_speed_carried_into_short_moves() {
        // Many tiny moves in a straight line never reach full speed: the chain's total is
        // still the single move's triangle.
        let mut e = MotionEstimator::new();
        for i in 0..4 {
            let x = 0.1 * f64::from(i);
            e.xy_move([x, 0.0], [x + 0.1, 0.0], 200.0, 500.0);
        }
        let single = trapezoid_time_s(0.4, 0.0, 0.0, 200.0, 500.0);
        assert!(close(e.elapsed_s(), single, 1e-9));
    }
}
