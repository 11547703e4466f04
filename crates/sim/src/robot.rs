//! A disk-shaped robot driving in a floor plan: executes [`Motion`] commands with seeded odometry
//! noise, stops at walls and counts collisions.
//!
//! A command is executed as the navigation traits define it (traits `nav.rs`): rotate in place by
//! `turn`, then translate `distance` metres in the direction `direction` measured from the new
//! forward axis. What really happens differs from the command by hidden, seeded noise (standard
//! deviations proportional to the motion, a common odometry model, e.g. Thrun, Burgard & Fox,
//! *Probabilistic Robotics*, §5.4):
//! - turn: `turn + σ_turn_per_rad · |turn| · n₁`;
//! - distance: `distance · (1 + σ_distance_per_m · n₂)`;
//! - heading drift while translating: `δ = σ_turn_per_m · distance · n₃`; the robot moves along the
//!   chord of the arc (direction `θ + direction + δ/2`) and ends with heading `θ + δ`,
//!
//! with `nᵢ` independent standard normal draws (three per step, always drawn, so the random stream
//! does not depend on collisions). The disk is swept along the translation and stops at the first
//! wall contact: a collision is counted and, as the navigation paper's operators did, the robot is
//! helped on: it slides the rest of the step along the wall, or round the wall's end at a door
//! jamb ([`RobotParams::slide`]); when it cannot slide (head on into a flat wall) it is pushed back
//! `push_back` metres along the wall normal. Every such move is swept too, stopping at any other
//! wall.
//! The odometry reading is what the wheels measured: the commanded motion, the translation cut
//! short in proportion at a collision, without the hidden slip and without the push.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use topomap_traits::{Error, Motion, Result};

use crate::floorplan::{FloorPlan, WallSegment};
use crate::paths::{clearance_to, closest_point_on_segment, disk_sweep_segment, distance};
use crate::pose::{Pose2, wrap_angle};

/// The sweep uses a radius this much larger than the robot's, so a robot stopped at a contact is
/// never closer than its radius to the wall after rounding.
const CONTACT_MARGIN: f64 = 1e-9;
/// How far (metres) a robot in contact steps away from the wall before it slides along it.
const SLIDE_CLEARANCE: f64 = 1e-6;

/// Parameters of the simulated robot.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobotParams {
    /// Radius of the robot's disk, metres. Default 0.2.
    pub radius: f64,
    /// Standard deviation of the travelled distance per metre travelled (relative). Default 0.
    pub sigma_distance_per_m: f64,
    /// Standard deviation of the turn per radian turned (relative). Default 0.
    pub sigma_turn_per_rad: f64,
    /// Standard deviation of the heading drift per metre travelled, radians per metre. Default 0.
    pub sigma_turn_per_m: f64,
    /// How far the "operator" pushes the robot away from a wall after a collision, metres.
    /// Default 0.15.
    pub push_back: f64,
    /// Longest translation executed in one step, metres; longer commands are cut to it (the
    /// odometry then reports the executed distance). Default 2.
    pub max_distance_per_step: f64,
    /// After a collision, slide the rest of the step along the wall (the part of the motion
    /// parallel to it), as a bumper-guided robot or a helping operator does; at a wall's end (a
    /// door jamb) the robot slides the rest of the step past the end, into the opening, even when
    /// it hit the end head on. The push back then applies only when the robot did not slide.
    /// Default true.
    pub slide: bool,
}

impl Default for RobotParams {
    fn default() -> Self {
        RobotParams {
            radius: 0.2,
            sigma_distance_per_m: 0.0,
            sigma_turn_per_rad: 0.0,
            sigma_turn_per_m: 0.0,
            push_back: 0.15,
            max_distance_per_step: 2.0,
            slide: true,
        }
    }
}

impl RobotParams {
    /// Errors ([`InvalidParameter`](topomap_traits::ErrorKind::InvalidParameter)): radius or
    /// `max_distance_per_step` not finite and positive; a noise σ or `push_back` negative or not
    /// finite.
    pub fn check(&self) -> Result<()> {
        let positive = [
            ("radius", self.radius),
            ("max_distance_per_step", self.max_distance_per_step),
        ];
        for (name, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(Error::invalid(format!(
                    "robot {name} must be finite and positive, got {v}"
                )));
            }
        }
        let non_negative = [
            ("sigma_distance_per_m", self.sigma_distance_per_m),
            ("sigma_turn_per_rad", self.sigma_turn_per_rad),
            ("sigma_turn_per_m", self.sigma_turn_per_m),
            ("push_back", self.push_back),
        ];
        for (name, v) in non_negative {
            if !(v.is_finite() && v >= 0.0) {
                return Err(Error::invalid(format!(
                    "robot {name} must be finite and non-negative, got {v}"
                )));
            }
        }
        Ok(())
    }
}

/// What happened in one [`Robot::execute`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepOutcome {
    /// The true pose after the step (after any push back).
    pub pose: Pose2,
    /// What the odometry measured: the commanded motion (distance cut to
    /// [`RobotParams::max_distance_per_step`] and, at a collision, to the fraction driven),
    /// without the hidden noise.
    pub odometry: Motion,
    /// Whether the robot hit a wall.
    pub collided: bool,
    /// Distance really driven before stopping, metres.
    pub travelled: f64,
    /// Distance the robot slid along the wall or was pushed back from it after a collision, metres.
    pub pushed: f64,
}

/// A standard normal draw (Box–Muller, one of the pair).
pub(crate) fn standard_normal(rng: &mut ChaCha8Rng) -> f64 {
    let u1: f64 = 1.0 - rng.random::<f64>(); // (0, 1]
    let u2: f64 = rng.random::<f64>();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// A simulated robot in a floor plan.
///
/// ```
/// use topomap_sim::{floorplan::FloorPlan, pose::Pose2, robot::{Robot, RobotParams}};
/// use topomap_traits::Motion;
/// let plan = FloorPlan::office();
/// let mut robot = Robot::new(&plan, Pose2::new(9.0, 1.0, 0.0), RobotParams::default(), 1)?;
/// // Turn left to face north and drive 3 m: through the door at x = 9 into office N2.
/// let out = robot.execute(&Motion { turn: std::f64::consts::FRAC_PI_2, direction: 0.0, distance: 2.0 })?;
/// assert!(!out.collided && (out.pose.y - 3.0).abs() < 1e-9);
/// # Ok::<(), topomap_traits::Error>(())
/// ```
#[derive(Debug, Clone)]
pub struct Robot {
    plan: FloorPlan,
    walls: Vec<WallSegment>,
    params: RobotParams,
    pose: Pose2,
    rng: ChaCha8Rng,
    trajectory: Vec<Pose2>,
    path_length: f64,
    collisions: usize,
}

impl Robot {
    /// A robot at `start` in `plan`, with its noise seeded by `seed`.
    ///
    /// Errors: bad parameters ([`RobotParams::check`]) or plan ([`FloorPlan::check`]); a
    /// non-finite start ([`NonFinite`](topomap_traits::ErrorKind::NonFinite)); a start outside the
    /// building or closer than `radius` to a wall
    /// ([`InvalidParameter`](topomap_traits::ErrorKind::InvalidParameter)).
    pub fn new(plan: &FloorPlan, start: Pose2, params: RobotParams, seed: u64) -> Result<Robot> {
        params.check()?;
        plan.check()?;
        if !start.is_finite() {
            return Err(Error::non_finite(format!(
                "start pose {start:?} is not finite"
            )));
        }
        if plan.room_at(start.position()).is_none() {
            return Err(Error::invalid(format!(
                "start {:?} is outside the building",
                start.position()
            )));
        }
        let walls = plan.walls();
        let c = clearance_to(&walls, start.position());
        if c < params.radius {
            return Err(Error::invalid(format!(
                "start {:?} is {c:.3} m from a wall, closer than the robot radius {}",
                start.position(),
                params.radius
            )));
        }
        let pose = Pose2::new(start.x, start.y, wrap_angle(start.theta));
        Ok(Robot {
            plan: plan.clone(),
            walls,
            params,
            pose,
            rng: ChaCha8Rng::seed_from_u64(seed),
            trajectory: vec![pose],
            path_length: 0.0,
            collisions: 0,
        })
    }

    /// The true pose.
    pub fn pose(&self) -> Pose2 {
        self.pose
    }

    /// The parameters.
    pub fn params(&self) -> &RobotParams {
        &self.params
    }

    /// The floor plan the robot drives in.
    pub fn plan(&self) -> &FloorPlan {
        &self.plan
    }

    /// The true poses: the start, then the pose after every step.
    pub fn trajectory(&self) -> &[Pose2] {
        &self.trajectory
    }

    /// Total distance really moved, metres: driven plus pushed back.
    pub fn path_length(&self) -> f64 {
        self.path_length
    }

    /// Number of collisions so far.
    pub fn collisions(&self) -> usize {
        self.collisions
    }

    /// Sweeps the disk from `p` along unit direction `u` for `length` metres; returns the
    /// distance moved before the first contact and the wall touched (if any).
    fn sweep(&self, p: [f64; 2], u: [f64; 2], length: f64) -> (f64, Option<usize>) {
        if !(length > 0.0) {
            return (0.0, None);
        }
        let to = [p[0] + length * u[0], p[1] + length * u[1]];
        let r = self.params.radius + CONTACT_MARGIN;
        let mut best = (1.0, None);
        for (k, w) in self.walls.iter().enumerate() {
            if let Some(t) = disk_sweep_segment(p, to, r, w.a, w.b)
                && t < best.0
            {
                best = (t, Some(k));
            }
        }
        (best.0 * length, best.1)
    }

    /// Executes one motion command (see the module docs for the model).
    ///
    /// Errors: an invalid command (`!cmd.is_valid()`:
    /// [`InvalidParameter`](topomap_traits::ErrorKind::InvalidParameter)).
    ///
    /// Complexity: O(W) for W wall segments.
    pub fn execute(&mut self, cmd: &Motion) -> Result<StepOutcome> {
        if !cmd.is_valid() {
            return Err(Error::invalid(format!(
                "motion command {cmd:?} is not finite or has a negative distance"
            )));
        }
        let p = &self.params;
        let commanded = cmd.distance.min(p.max_distance_per_step);
        let (n1, n2, n3) = (
            standard_normal(&mut self.rng),
            standard_normal(&mut self.rng),
            standard_normal(&mut self.rng),
        );
        let turn = cmd.turn + p.sigma_turn_per_rad * cmd.turn.abs() * n1;
        let planned = (commanded * (1.0 + p.sigma_distance_per_m * n2)).max(0.0);
        let drift = p.sigma_turn_per_m * commanded * n3;
        let theta = self.pose.theta + turn;
        let heading = theta + cmd.direction + 0.5 * drift;
        let u = [heading.cos(), heading.sin()];
        let start = self.pose.position();
        let (travelled, hit) = self.sweep(start, u, planned);
        let mut pos = [start[0] + travelled * u[0], start[1] + travelled * u[1]];
        let collided = hit.is_some();
        let mut pushed = 0.0;
        let mut final_theta = theta + drift;
        if let Some(k) = hit {
            self.collisions += 1;
            // Stop where the contact happened: only the fraction driven gets its drift.
            if planned > 0.0 {
                final_theta = theta + drift * (travelled / planned);
            }
            if let Some(w) = self.walls.get(k) {
                let c = closest_point_on_segment(pos, w.a, w.b);
                let n = [pos[0] - c[0], pos[1] - c[1]];
                let len = n[0].hypot(n[1]);
                let rest = planned - travelled;
                let mut slid = 0.0;
                if self.params.slide && len > 0.0 && rest > 0.0 {
                    let nu = [n[0] / len, n[1] / len];
                    let along = u[0] * nu[0] + u[1] * nu[1];
                    let mut t = [u[0] - along * nu[0], u[1] - along * nu[1]];
                    let tl = t[0].hypot(t[1]);
                    // At a wall's end (a jamb, a corner) the way round is past the end: away from
                    // the rest of the segment.
                    let past_end = if distance(c, w.a) < 1e-9 {
                        Some([w.a[0] - w.b[0], w.a[1] - w.b[1]])
                    } else if distance(c, w.b) < 1e-9 {
                        Some([w.b[0] - w.a[0], w.b[1] - w.a[1]])
                    } else {
                        None
                    };
                    let (dir, amount) = match past_end {
                        Some(e) => {
                            // The tangent of the contact circle on the side past the end.
                            let side = e[0] * -nu[1] + e[1] * nu[0];
                            let s = if side >= 0.0 { 1.0 } else { -1.0 };
                            ([-nu[1] * s, nu[0] * s], rest)
                        }
                        None if tl > 1e-6 => {
                            t = [t[0] / tl, t[1] / tl];
                            (t, rest * tl)
                        }
                        None => ([0.0, 0.0], 0.0),
                    };
                    if amount > 0.0 {
                        // Step off the contact so that the slide starts clear of the wall.
                        let off = [
                            pos[0] + SLIDE_CLEARANCE * nu[0],
                            pos[1] + SLIDE_CLEARANCE * nu[1],
                        ];
                        if clearance_to(&self.walls, off) > self.params.radius {
                            pos = off;
                        }
                        let (moved, _) = self.sweep(pos, dir, amount);
                        pos = [pos[0] + moved * dir[0], pos[1] + moved * dir[1]];
                        slid = moved;
                    }
                }
                pushed += slid;
                if slid <= 1e-9 && len > 0.0 && self.params.push_back > 0.0 {
                    let nu = [n[0] / len, n[1] / len];
                    let (moved, _) = self.sweep(pos, nu, self.params.push_back);
                    pos = [pos[0] + moved * nu[0], pos[1] + moved * nu[1]];
                    pushed += moved;
                }
            }
        }
        let fraction = if planned > 0.0 {
            (travelled / planned).min(1.0)
        } else {
            1.0
        };
        let odometry = Motion {
            turn: cmd.turn,
            direction: cmd.direction,
            distance: if collided {
                commanded * fraction
            } else {
                commanded
            },
        };
        self.pose = Pose2::new(pos[0], pos[1], wrap_angle(final_theta));
        self.trajectory.push(self.pose);
        self.path_length += travelled + pushed;
        Ok(StepOutcome {
            pose: self.pose,
            odometry,
            collided,
            travelled,
            pushed,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use topomap_traits::{ErrorKind, HasErrorKind};

    #[test]
    fn params_check_rejects_bad_values() {
        RobotParams::default().check().unwrap();
        for bad in [
            RobotParams {
                radius: 0.0,
                ..Default::default()
            },
            RobotParams {
                sigma_turn_per_m: -1.0,
                ..Default::default()
            },
            RobotParams {
                push_back: f64::NAN,
                ..Default::default()
            },
            RobotParams {
                max_distance_per_step: f64::INFINITY,
                ..Default::default()
            },
        ] {
            assert_eq!(bad.check().unwrap_err().kind(), ErrorKind::InvalidParameter);
        }
    }

    #[test]
    fn long_commands_are_cut_to_the_step_limit() {
        let plan = FloorPlan::office();
        let params = RobotParams {
            max_distance_per_step: 0.5,
            ..Default::default()
        };
        let mut robot = Robot::new(&plan, Pose2::new(2.0, 1.0, 0.0), params, 0).unwrap();
        let out = robot
            .execute(&Motion {
                turn: 0.0,
                direction: 0.0,
                distance: 3.0,
            })
            .unwrap();
        assert!((out.pose.x - 2.5).abs() < 1e-12);
        assert_eq!(out.odometry.distance, 0.5);
    }

    #[test]
    fn a_collision_slides_along_the_wall_and_round_a_jamb() {
        let plan = FloorPlan::office();
        // In the corridor, heading north-east into the north wall (y = 2) between doors.
        let mut robot =
            Robot::new(&plan, Pose2::new(5.0, 1.5, 0.0), RobotParams::default(), 0).unwrap();
        let out = robot
            .execute(&Motion {
                turn: std::f64::consts::FRAC_PI_4,
                direction: 0.0,
                distance: 1.0,
            })
            .unwrap();
        assert!(out.collided);
        // Stopped 0.2 m from the wall, then slid east by the parallel part of the rest.
        assert!((out.pose.y - 1.8).abs() < 1e-5, "{:?}", out.pose);
        let rest = 1.0 - out.travelled;
        let expect_x = 5.0 + out.travelled * 0.5f64.sqrt() + rest * 0.5f64.sqrt();
        assert!((out.pose.x - expect_x).abs() < 1e-6, "{:?}", out.pose);
        assert!((out.pushed - rest * 0.5f64.sqrt()).abs() < 1e-6);
        // Head on into the west jamb of the door at x = 9 (opening 8.5..9.5), from the north:
        // the robot slides past the jamb into the opening instead of stopping there.
        let mut robot = Robot::new(
            &plan,
            Pose2::new(8.5, 3.0, -std::f64::consts::FRAC_PI_2),
            RobotParams::default(),
            0,
        )
        .unwrap();
        let out = robot
            .execute(&Motion {
                turn: 0.0,
                direction: 0.0,
                distance: 1.0,
            })
            .unwrap();
        assert!(out.collided);
        assert!(out.pushed > 0.15 && out.pose.x > 8.6, "{out:?}");
        assert!(clearance_to(&plan.walls(), out.pose.position()) >= 0.2 - 1e-9);
        // Without sliding it is pushed back instead.
        let params = RobotParams {
            slide: false,
            ..RobotParams::default()
        };
        let mut robot = Robot::new(
            &plan,
            Pose2::new(8.5, 3.0, -std::f64::consts::FRAC_PI_2),
            params,
            0,
        )
        .unwrap();
        let out = robot
            .execute(&Motion {
                turn: 0.0,
                direction: 0.0,
                distance: 1.0,
            })
            .unwrap();
        assert!(out.collided && (out.pose.y - 2.35).abs() < 1e-6, "{out:?}");
    }

    #[test]
    fn sideways_motion_follows_the_direction() {
        let plan = FloorPlan::office();
        let mut robot =
            Robot::new(&plan, Pose2::new(9.0, 4.0, 0.0), RobotParams::default(), 0).unwrap();
        // Facing east, move to the left (north) without turning.
        let out = robot
            .execute(&Motion {
                turn: 0.0,
                direction: std::f64::consts::FRAC_PI_2,
                distance: 1.0,
            })
            .unwrap();
        assert!((out.pose.x - 9.0).abs() < 1e-12 && (out.pose.y - 5.0).abs() < 1e-12);
        assert!(out.pose.theta.abs() < 1e-12);
    }
}
