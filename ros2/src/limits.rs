//! The limits a command is held to at the robot's door, whatever the controller asked:
//! position, velocity and acceleration per joint. A velocity over a speed limit is scaled
//! down as a whole (its direction, hence the task-space path, kept); a change of velocity
//! over the acceleration limits is scaled as a whole; a position limit ahead caps the
//! joint's speed to what can still stop before it, after the command's cruise, at its
//! deceleration. And the trajectory a command is sent as: its cruise, then every joint
//! braking to rest at its acceleration limit.

use nalgebra::DVector;

/// One joint's limits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointLimits {
    /// Lowest position (rad or m; −∞ for none).
    pub lower: f64,
    /// Highest position.
    pub upper: f64,
    /// Highest speed (rad/s or m/s).
    pub velocity: f64,
    /// Highest acceleration (rad/s² or m/s²).
    pub acceleration: f64,
}

/// What the limiter changed in a command.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Limited {
    /// The factor the velocity was scaled by to keep every speed limit (1: none).
    pub velocity_scale: f64,
    /// The factor the change of velocity was scaled by to keep the accelerations.
    pub acceleration_scale: f64,
    /// The joint whose position limit capped its speed, if any.
    pub position: Option<usize>,
}

/// Holds commands to the joints' limits; remembers the last command sent.
#[derive(Debug, Clone)]
pub struct Limiter {
    limits: Vec<JointLimits>,
    last: DVector<f64>,
    cruise: f64,
}

impl Limiter {
    /// A limiter for joints with `limits`, starting at rest, for commands that hold their
    /// velocity `cruise` seconds before braking.
    pub fn new(limits: Vec<JointLimits>, cruise: f64) -> Limiter {
        let n = limits.len();
        Limiter {
            limits,
            last: DVector::zeros(n),
            cruise: cruise.max(0.0),
        }
    }

    /// The joints' limits.
    pub fn limits(&self) -> &[JointLimits] {
        &self.limits
    }

    /// The last command let through.
    pub fn last(&self) -> &DVector<f64> {
        &self.last
    }

    /// Forget the last command: the robot is at rest (after a stop).
    pub fn reset(&mut self) {
        self.last.fill(0.0);
    }

    /// Hold velocity `v` (overwritten) at positions `q`, `dt` after the last command, to
    /// the limits, and remember it. A non-finite velocity becomes zero.
    pub fn limit(&mut self, q: &DVector<f64>, v: &mut DVector<f64>, dt: f64) -> Limited {
        let mut out = Limited {
            velocity_scale: 1.0,
            acceleration_scale: 1.0,
            position: None,
        };
        if v.iter().any(|x| !x.is_finite()) {
            v.fill(0.0);
        }
        // Speeds: the whole vector scaled.
        let mut s: f64 = 1.0;
        for (i, l) in self.limits.iter().enumerate() {
            if v[i].abs() > l.velocity {
                s = s.min(l.velocity / v[i].abs());
            }
        }
        if s < 1.0 {
            *v *= s;
            out.velocity_scale = s;
        }
        // Accelerations: the change from the last command scaled.
        let mut s: f64 = 1.0;
        for (i, l) in self.limits.iter().enumerate() {
            let dv = (v[i] - self.last[i]).abs();
            if dv > l.acceleration * dt {
                s = s.min(l.acceleration * dt / dv);
            }
        }
        if s < 1.0 {
            for i in 0..v.len() {
                v[i] = self.last[i] + (v[i] - self.last[i]) * s;
            }
            out.acceleration_scale = s;
        }
        // Positions, last and hard: a joint may not head to a limit faster than it can stop
        // before it, cruising and then braking at its deceleration (v c + v²/2a ≤ d), nor
        // move past it within the period.
        let c = self.cruise.max(dt);
        for (i, l) in self.limits.iter().enumerate() {
            let room = if v[i] > 0.0 {
                l.upper - q[i]
            } else {
                q[i] - l.lower
            };
            let room = room.max(0.0);
            let a = l.acceleration;
            let cap = a * (-c + (c * c + 2.0 * room / a).sqrt());
            if v[i].abs() > cap {
                v[i] = cap.copysign(v[i]);
                out.position = Some(i);
            }
        }
        self.last.copy_from(v);
        out
    }
}

/// A trajectory point: time from the start (s), positions, velocities.
pub type Point = (f64, Vec<f64>, Vec<f64>);

/// The trajectory of a command: from `q`, velocity `v` for `cruise` periods of `dt`, then
/// each joint braking to rest at its acceleration limit, a point per period and one at the
/// last joint's rest, which ends at rest. A robot that hears nothing more stops there.
pub fn braking_trajectory(
    q: &[f64],
    v: &[f64],
    limits: &[JointLimits],
    dt: f64,
    cruise: usize,
) -> Vec<Point> {
    let n = q.len().min(v.len()).min(limits.len());
    let tc = cruise as f64 * dt;
    let brake: Vec<f64> = (0..n)
        .map(|i| v[i].abs() / limits[i].acceleration)
        .collect();
    let t_end = tc + brake.iter().copied().fold(0.0, f64::max);
    let at = |t: f64| -> (Vec<f64>, Vec<f64>) {
        (0..n)
            .map(|i| {
                let (l, tb) = (&limits[i], brake[i]);
                let cruising = t.min(tc);
                let tau = (t - tc).clamp(0.0, tb);
                // Speed falls linearly over the joint's own braking time.
                let travel = v[i]
                    * (cruising + tau
                        - if tb > 0.0 {
                            tau * tau / (2.0 * tb)
                        } else {
                            0.0
                        });
                let speed = if t < tc {
                    v[i]
                } else if tb > 0.0 {
                    v[i] * (1.0 - tau / tb)
                } else {
                    0.0
                };
                ((q[i] + travel).clamp(l.lower, l.upper), speed)
            })
            .unzip()
    };
    let mut points = Vec::new();
    let mut k = 1;
    loop {
        let t = k as f64 * dt;
        if t >= t_end - 1e-12 {
            break;
        }
        let (p, s) = at(t);
        points.push((t, p, s));
        k += 1;
    }
    // The last point at rest, at least a period out.
    let t = t_end.max(dt);
    let (p, _) = at(t);
    points.push((t, p, vec![0.0; n]));
    points
}

/// Tells once when a command is held short of a joint's position limit, until no joint
/// is: the run's log says it without a line per period.
#[derive(Debug, Clone, Copy, Default)]
pub struct LimitWatch {
    at: Option<usize>,
}

impl LimitWatch {
    /// The joint to tell of after a command limited as `limited`, if it is news.
    pub fn watch(&mut self, limited: &Limited) -> Option<usize> {
        match (limited.position, self.at) {
            (Some(k), at) if at != Some(k) => {
                self.at = Some(k);
                Some(k)
            }
            (None, Some(_)) => {
                self.at = None;
                None
            }
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};

    fn limits(n: usize, rng: &mut rand_chacha::ChaCha8Rng) -> Vec<JointLimits> {
        (0..n)
            .map(|_| {
                let lower = rng.random_range(-3.0..0.0);
                JointLimits {
                    lower,
                    upper: lower + rng.random_range(0.1..4.0),
                    velocity: rng.random_range(0.1..3.0),
                    acceleration: rng.random_range(0.5..20.0),
                }
            })
            .collect()
    }

    /// Property: from any state, any command (huge, tiny, not finite) comes out within
    /// every speed limit and every acceleration limit from the last, and never carries a
    /// joint past its position limits within the period.
    #[test]
    fn every_command_keeps_every_limit() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let dt = 0.002;
        for _ in 0..200 {
            let n = rng.random_range(1..9);
            let l = limits(n, &mut rng);
            let cruise = 5.0 * dt;
            let mut lim = Limiter::new(l.clone(), cruise);
            let mut q =
                DVector::from_iterator(n, l.iter().map(|j| rng.random_range(j.lower..j.upper)));
            for step in 0..300 {
                let mut v = DVector::from_iterator(
                    n,
                    (0..n)
                        .map(|_| rng.random_range(-1.0..1.0) * 10f64.powi(rng.random_range(-3..3))),
                );
                if step % 97 == 5 {
                    v[0] = f64::NAN;
                }
                let before = lim.last().clone();
                let r = lim.limit(&q, &mut v, dt);
                for i in 0..n {
                    assert!(v[i].is_finite());
                    assert!(v[i].abs() <= l[i].velocity * (1.0 + 1e-12), "speed {i}");
                    // A position limit ahead is hard: its cap may brake harder.
                    assert!(
                        r.position.is_some()
                            || (v[i] - before[i]).abs()
                                <= l[i].acceleration * dt * (1.0 + 1e-9) + 1e-15,
                        "acceleration {i}: {} -> {}",
                        before[i],
                        v[i]
                    );
                    let next = q[i] + v[i] * dt;
                    assert!(
                        next <= l[i].upper + 1e-12 && next >= l[i].lower - 1e-12,
                        "position {i}"
                    );
                    // And where the command's trajectory would stop it, were it the last.
                    let stop = q[i] + v[i] * cruise + v[i] * v[i].abs() / (2.0 * l[i].acceleration);
                    assert!(
                        stop <= l[i].upper + 1e-9 && stop >= l[i].lower - 1e-9,
                        "stop {i}: {stop} {:?}",
                        l[i]
                    );
                    q[i] = next;
                }
            }
        }
    }

    /// Property: a command within every limit passes unchanged, and a speed over its
    /// limit is scaled with the others, keeping the direction.
    #[test]
    fn a_command_within_the_limits_passes_and_an_excess_keeps_its_direction() {
        let l = vec![
            JointLimits {
                lower: -2.0,
                upper: 2.0,
                velocity: 1.0,
                acceleration: 1e6,
            };
            3
        ];
        let mut lim = Limiter::new(l, 0.0);
        let q = DVector::zeros(3);
        let mut v = DVector::from_vec(vec![0.5, -0.25, 0.1]);
        let r = lim.limit(&q, &mut v, 0.002);
        assert_eq!(v, DVector::from_vec(vec![0.5, -0.25, 0.1]));
        assert_eq!((r.velocity_scale, r.position), (1.0, None));
        let mut v = DVector::from_vec(vec![4.0, -2.0, 1.0]);
        let r = lim.limit(&q, &mut v, 0.002);
        assert!((r.velocity_scale - 0.25).abs() < 1e-15);
        assert!((v - DVector::from_vec(vec![1.0, -0.5, 0.25])).norm() < 1e-15);
    }

    /// By hand: 0.02 rad from its upper limit with 2 rad/s² to stop after a period's
    /// cruise of 2 ms, a joint may head there at the v of v·0.002 + v²/(2·2) = 0.02,
    /// 2(−0.002 + √(0.002² + 0.02)) = 0.278871 rad/s, and away from it at full speed.
    #[test]
    fn a_limit_ahead_caps_the_speed_to_the_braking_distance() {
        let l = vec![JointLimits {
            lower: -1.0,
            upper: 1.0,
            velocity: 5.0,
            acceleration: 2.0,
        }];
        let mut lim = Limiter::new(l, 0.0);
        lim.last[0] = 1.0;
        let q = DVector::from_vec(vec![0.98]);
        let mut v = DVector::from_vec(vec![1.0]);
        let r = lim.limit(&q, &mut v, 0.002);
        let want = 2.0 * (-0.002 + (0.002f64.powi(2) + 0.02).sqrt());
        assert!(
            (v[0] - want).abs() < 1e-12 && (want - 0.278871).abs() < 1e-6,
            "{}",
            v[0]
        );
        assert_eq!(r.position, Some(0));
        lim.last[0] = -1.0;
        let mut v = DVector::from_vec(vec![-1.0]);
        lim.limit(&q, &mut v, 0.002);
        assert_eq!(v[0], -1.0);
    }

    /// Told once per episode: joint 2 held three commands running, then free, then held
    /// again; joint 0 held in between.
    #[test]
    fn a_joint_held_at_its_limit_is_told_once_until_it_moves_off() {
        let held = |j: Option<usize>| Limited {
            velocity_scale: 1.0,
            acceleration_scale: 1.0,
            position: j,
        };
        let mut w = LimitWatch::default();
        let told: Vec<Option<usize>> = [
            None,
            Some(2),
            Some(2),
            Some(2),
            None,
            Some(2),
            Some(0),
            Some(0),
        ]
        .into_iter()
        .map(|j| w.watch(&held(j)))
        .collect();
        assert_eq!(
            told,
            [None, Some(2), None, None, None, Some(2), Some(0), None]
        );
    }

    /// By hand: from 0 at 0.4 rad/s with 10 rad/s², 5 periods of 2 ms at speed (0.004
    /// rad), then 40 ms braking (0.4·0.04/2 = 0.008 rad): at rest at 0.012 rad, 50 ms
    /// out; the other joint, at −0.1 rad/s with 20 rad/s², rests after 5 ms of braking.
    /// Speeds never rise, and fall by at most a·dt between points.
    #[test]
    fn a_command_cruises_then_brakes_each_joint_to_rest() {
        let l = |a| JointLimits {
            lower: -3.0,
            upper: 3.0,
            velocity: 2.0,
            acceleration: a,
        };
        let p = braking_trajectory(&[0.0, 1.0], &[0.4, -0.1], &[l(10.0), l(20.0)], 0.002, 5);
        let last = p.last().unwrap();
        assert!((last.0 - 0.05).abs() < 1e-12, "{}", last.0);
        assert!((last.1[0] - 0.012).abs() < 1e-12, "{:?}", last.1);
        assert!(
            (last.1[1] - (1.0 - 0.1 * 0.01 - 0.1 * 0.005 / 2.0)).abs() < 1e-12,
            "{:?}",
            last.1
        );
        assert_eq!(last.2, vec![0.0, 0.0]);
        assert_eq!(p.len(), 25);
        assert!((p[4].1[0] - 0.004).abs() < 1e-12 && p[4].2[0] == 0.4);
        for w in p.windows(2) {
            for (i, acc) in [10.0, 20.0].into_iter().enumerate() {
                let (a, b) = (w[0].2[i].abs(), w[1].2[i].abs());
                assert!(
                    b <= a + 1e-12 && a - b <= acc * (w[1].0 - w[0].0) + 1e-9,
                    "{w:?}"
                );
            }
        }
        // At rest: one point, a period out.
        let p = braking_trajectory(&[0.5], &[0.0], &[l(10.0)], 0.002, 0);
        assert_eq!(p, vec![(0.002, vec![0.5], vec![0.0])]);
    }
}
