//! The recency-weighted heading filter and the per-step steering limits.

use std::collections::VecDeque;

pub use topomap_traits::wrap_angle;

/// `x` limited to `[−limit, limit]` (`limit ≥ 0`; an infinite limit leaves `x` unchanged).
pub fn clamp_abs(x: f64, limit: f64) -> f64 {
    x.clamp(-limit.abs(), limit.abs())
}

/// The image-collections paper's two per-step limits, combined: the travel direction (robot frame)
/// moves from the previous one towards `desired` by at most `max_direction_change`; then the robot
/// turns towards the new travel direction by at most `max_turn`. Returns `(turn, direction)` of a
/// [`Motion`](topomap_traits::Motion): the robot travels along `turn + direction` (the limited new
/// travel direction, measured in the frame before the turn), facing `turn`.
///
/// `previous`: the previous travel direction in the current robot frame (already corrected for the
/// rotation since it was commanded), `None` at the first step (the desired direction is taken as
/// is). All angles radians, wrapped.
pub fn limit_direction_and_turn(
    previous: Option<f64>,
    desired: f64,
    max_direction_change: f64,
    max_turn: f64,
) -> (f64, f64) {
    let travel = match previous {
        Some(p) => wrap_angle(p + clamp_abs(wrap_angle(desired - p), max_direction_change)),
        None => wrap_angle(desired),
    };
    let turn = clamp_abs(travel, max_turn);
    (turn, wrap_angle(travel - turn))
}

/// A recency-weighted filter of heading measurements (the navigation paper's smoothing).
///
/// Keeps the last `length` measurements; the estimate is their circular weighted mean with weight
/// `decay^age` (age 0 = newest). Each stored heading is expressed in the current robot frame: when
/// the robot rotates by `r` (counter-clockwise), [`rotate`](Self::rotate) subtracts `r` from every
/// stored value, so measurements of a fixed direction stay consistent while the robot turns.
/// Translation since a measurement is not corrected (it changes the heading to a subgoal metres away
/// little over a few 0.25 m steps).
#[derive(Debug, Clone, PartialEq)]
pub struct HeadingFilter {
    length: usize,
    decay: f64,
    values: VecDeque<f64>,
}

impl HeadingFilter {
    /// A filter over the last `length ≥ 1` measurements with weights `decay^age`, `decay ∈ (0, 1]`
    /// (the caller checks the parameters; a `length` of 0 is treated as 1).
    pub fn new(length: usize, decay: f64) -> Self {
        HeadingFilter {
            length: length.max(1),
            decay,
            values: VecDeque::with_capacity(length.max(1)),
        }
    }

    /// Adds a measurement (radians, current robot frame); the oldest is dropped beyond `length`.
    /// Non-finite values are ignored.
    pub fn push(&mut self, heading: f64) {
        if !heading.is_finite() {
            return;
        }
        if self.values.len() == self.length {
            self.values.pop_back();
        }
        self.values.push_front(wrap_angle(heading));
    }

    /// Re-expresses the stored headings after the robot rotated by `turn` radians
    /// (counter-clockwise positive). Non-finite turns are ignored.
    pub fn rotate(&mut self, turn: f64) {
        if !turn.is_finite() {
            return;
        }
        for v in &mut self.values {
            *v = wrap_angle(*v - turn);
        }
    }

    /// The filtered heading, `None` when empty (or when the weighted directions cancel exactly).
    pub fn estimate(&self) -> Option<f64> {
        let (mut s, mut c, mut w) = (0.0, 0.0, 1.0);
        for v in &self.values {
            s += w * v.sin();
            c += w * v.cos();
            w *= self.decay;
        }
        if self.values.is_empty() || (s == 0.0 && c == 0.0) {
            None
        } else {
            Some(s.atan2(c))
        }
    }

    /// Number of stored measurements.
    pub fn len(&self) -> usize {
        self.values.len()
    }

    /// Whether no measurement is stored.
    pub fn is_empty(&self) -> bool {
        self.values.is_empty()
    }

    /// Forgets all measurements.
    pub fn clear(&mut self) {
        self.values.clear();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn wrap_angle_maps_into_half_open_interval() {
        assert!((wrap_angle(3.0 * PI) - PI).abs() < 1e-12);
        assert!((wrap_angle(-PI) - PI).abs() < 1e-12);
        assert!((wrap_angle(0.5 + 4.0 * PI) - 0.5).abs() < 1e-9);
        assert!(wrap_angle(f64::NAN).is_nan());
    }

    #[test]
    fn filter_weights_recent_measurements_more() {
        let mut f = HeadingFilter::new(5, 0.5);
        assert_eq!(f.estimate(), None);
        f.push(0.0);
        f.push(1.0);
        let e = f.estimate().unwrap();
        // weights 1 (newest, 1.0) and 0.5 (0.0): closer to the newest.
        assert!(e > 0.5 && e < 1.0, "{e}");
        for _ in 0..5 {
            f.push(1.0);
        }
        assert_eq!(f.len(), 5);
        assert!((f.estimate().unwrap() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn filter_follows_a_turn_of_the_target_direction() {
        let mut f = HeadingFilter::new(5, 0.5);
        for _ in 0..5 {
            f.push(0.0);
        }
        // The target direction jumps to 1 rad: after a few measurements the estimate is there.
        let mut trace = Vec::new();
        for _ in 0..8 {
            f.push(1.0);
            trace.push(f.estimate().unwrap());
        }
        assert!(trace.windows(2).all(|w| w[1] >= w[0] - 1e-12), "{trace:?}");
        assert!(trace[0] > 0.4, "{trace:?}");
        assert!((trace[7] - 1.0).abs() < 1e-12, "{trace:?}");
    }

    #[test]
    fn filter_corrects_for_the_robot_rotation() {
        // A fixed world direction at 0.8 rad; the robot turns by 0.1 rad per step and measures it
        // exactly each time: with the correction the estimate is always the true value.
        let mut f = HeadingFilter::new(5, 0.7);
        let mut yaw: f64 = 0.0;
        for _ in 0..12 {
            f.push(wrap_angle(0.8 - yaw));
            let e = f.estimate().unwrap();
            assert!((e - wrap_angle(0.8 - yaw)).abs() < 1e-9);
            yaw += 0.1;
            f.rotate(0.1);
        }
        // Without the correction the estimate would lag: check that the lag is what rotate removes.
        let mut g = HeadingFilter::new(5, 0.7);
        g.push(0.8);
        g.push(0.7);
        assert!((g.estimate().unwrap() - 0.7).abs() > 0.01);
    }

    #[test]
    fn filter_averages_across_the_wrap() {
        let mut f = HeadingFilter::new(2, 1.0);
        f.push(PI - 0.1);
        f.push(-PI + 0.1);
        assert!((f.estimate().unwrap().abs() - PI).abs() < 1e-9);
    }

    #[test]
    fn limits_cap_direction_change_and_turn() {
        let (d10, d5) = (10f64.to_radians(), 5f64.to_radians());
        // Desired 90° left of a straight-ahead travel direction: travel moves 10°, robot turns 5°
        // and travels 5° to its left.
        let (turn, dir) = limit_direction_and_turn(Some(0.0), PI / 2.0, d10, d5);
        assert!((turn - d5).abs() < 1e-12);
        assert!((turn + dir - d10).abs() < 1e-12);
        // Small corrections pass unchanged.
        let (turn, dir) = limit_direction_and_turn(Some(0.0), 0.03, d10, d5);
        assert!((turn - 0.03).abs() < 1e-12 && dir.abs() < 1e-12);
        // The first step takes the desired direction, the turn is still limited.
        let (turn, dir) = limit_direction_and_turn(None, -1.0, d10, d5);
        assert!((turn + d5).abs() < 1e-12 && (turn + dir + 1.0).abs() < 1e-12);
        // Across the wrap: previous 175°, desired −165° is a 20° change to the left, capped at
        // 10°: the travel direction becomes 185° = −175°.
        let (turn, dir) =
            limit_direction_and_turn(Some(175f64.to_radians()), -165f64.to_radians(), d10, PI);
        assert!((wrap_angle(turn + dir) + 175f64.to_radians()).abs() < 1e-9);
        assert!(clamp_abs(3.0, f64::INFINITY) == 3.0);
    }
}
