//! Finger gaiting: a ball held by the fingertips of several arms, turned by a gait of the
//! stratified planner ([`crate::lie::Ball`]) run as the arms' joint motions. Each tick the
//! gait's state gives every fingertip's target (its contact direction, its height over the
//! ball, its orientation held as at the grasp); each arm's Jacobian maps the fingertip's
//! velocity to joint velocities. The simulator moves the ball with the points that touch
//! it; lowering a finger touches, lifting it lets go. Open loop, the gait is planned from
//! what the last cycle was planned to reach; replanned, every cycle starts from the ball's
//! pose measured by the cell's cameras (the fingers held still meanwhile) and the contacts
//! read from the arms' joints.

use super::camera_space::CameraSpace;
use super::executor::History;
use super::sim::Simulator;
use super::{Cameras, GroundTruth, Robot, RunStatus, Sink, TickRecord};
use crate::cell::Cell;
use crate::lie::{Ball, BallFinger, BallGait, BallState, GaitOptions, GaitPiece, StratifiedSystem};
use crate::model::{forward_kinematics, frame_jacobian, space, Data, ReferenceFrame};
use crate::plan::{Flow, Plan, Segment};
use crate::record::EventLevel;
use crate::vision::{CueDetection, Estimator, Sighting, TagCorners};
use crate::{Error, Result};
use nalgebra::{
    DMatrix, DVector, Isometry3, Point3, Quaternion, Unit, UnitQuaternion, Vector3, Vector6,
};

/// Damping of the fingers' Jacobian inverses (near a singular arm the motion slows).
const DAMPING: f64 = 1e-6;

/// Iterations of the inverse kinematics that places the fingers at the grasp.
const IK_ITERATIONS: usize = 2000;

/// Ticks of a run at most (a day at 100 Hz is 8.6e6).
const MAX_TICKS: f64 = 1e7;

/// How far inside its limits every finger joint must be at the grasp (rad).
const GRASP_MARGIN: f64 = 0.05;

/// Newton steps per tick toward the fingertips' targets.
const NEWTON_STEPS: usize = 3;

/// A finger of a hand: an arm whose link carries a fingertip.
#[derive(Debug, Clone, PartialEq)]
pub struct HandFinger {
    /// The robot's name.
    pub robot: String,
    /// The link that carries the fingertip.
    pub link: usize,
    /// The fingertip's centre in that link's frame.
    pub point: Vector3<f64>,
    /// Where the fingertip link's z axis points at the grasp (world; `None`: at the ball's
    /// centre).
    pub approach: Option<Unit<Vector3<f64>>>,
    /// The arm's coordinates in the cell's configuration.
    pub(crate) q: Vec<usize>,
    /// Its velocity coordinates.
    pub(crate) v: Vec<usize>,
}

/// A ball in a cell and the fingers that hold it.
#[derive(Debug, Clone, PartialEq)]
pub struct Hand {
    /// The contact geometry, the fingers in this order.
    pub ball: Ball,
    /// The ball's index among the cell's objects.
    pub object: usize,
    /// The fingers.
    pub fingers: Vec<HandFinger>,
}

/// How to run a gait.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GaitRunOptions {
    /// How the gait is planned.
    pub gait: GaitOptions,
    /// Plan every cycle from the ball measured by the cameras (else open loop).
    pub replan: bool,
    /// Measure the ball in camera space (its cues through view parameters fitted to each
    /// arm's cues, the four arms' measurements averaged) instead of by its tags through
    /// calibrated cameras.
    pub camera_space: bool,
    /// Plan again only when the measured orientation is this far from the belief (rad;
    /// 0: every cycle).
    pub drift: f64,
    /// The ball's rate of turn while it rolls (rad/s).
    pub turn_rate: f64,
    /// A contact's rate over the ball while it swings, in chart units (≈ rad/s).
    pub swing_rate: f64,
    /// A fingertip's speed as it lifts or lowers (m/s).
    pub lift_rate: f64,
    /// How long the fingers hold still while the cameras measure the ball (s).
    pub hold: f64,
}

impl Default for GaitRunOptions {
    fn default() -> Self {
        GaitRunOptions {
            gait: GaitOptions::default(),
            replan: false,
            camera_space: false,
            drift: 0.0,
            turn_rate: 0.5,
            swing_rate: 1.0,
            lift_rate: 0.05,
            hold: 0.1,
        }
    }
}

/// One sample of a run: the ball's rotation so far at the end of a cycle.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct GaitSample {
    /// Time (s).
    pub time: f64,
    /// The rotation about the gait's axis accumulated tick by tick (rad): it goes past π.
    pub angle: f64,
    /// `acos((tr R − 1)/2)` of the rotation from the start: folds back at π.
    pub folded: f64,
    /// How far the ball's orientation is from where the gait should have turned it by
    /// then (rad).
    pub orientation_error: f64,
    /// How far the ball's centre is from where it started (m).
    pub position_error: f64,
}

/// What a gait run did.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct GaitRun {
    /// The ball's final orientation error from the goal (rad).
    pub error: f64,
    /// The rotation about the axis, accumulated (rad).
    pub angle: f64,
    /// One sample per cycle.
    pub history: Vec<GaitSample>,
    /// Cycles run.
    pub cycles: usize,
    /// Finger switches (lifts).
    pub lifts: usize,
    /// Cycles planned from a measurement.
    pub replans: usize,
    /// The largest distance of a fingertip (as the arm's model sees it) from its target (m).
    pub tip_error: f64,
    /// How long it took (s).
    pub duration: f64,
}

impl HandFinger {
    /// The fingertip centre's 6 × (arm joints) Jacobian (linear rows first, world axes)
    /// with `data` at the configuration (after [`forward_kinematics`]): the link's,
    /// moved from its origin to the fingertip by the lever `ω × (R point)`.
    fn jacobian(&self, cell: &Cell, data: &mut Data) -> DMatrix<f64> {
        point_jacobian(cell, data, self.link, &self.point, &self.v)
    }
}

/// The 6 × (columns) Jacobian of the point `point` on `link` (linear rows first, world
/// axes) on the velocity coordinates `columns`, with `data` at the configuration (after
/// [`forward_kinematics`]): the link's, moved from its origin to the point by the lever
/// `ω × (R point)`.
pub(crate) fn point_jacobian(
    cell: &Cell,
    data: &mut Data,
    link: usize,
    point: &Vector3<f64>,
    columns: &[usize],
) -> DMatrix<f64> {
    frame_jacobian(&cell.model, data, link, ReferenceFrame::LocalWorldAligned);
    let lever = data.link_poses[link].rotation * point;
    let mut j = DMatrix::zeros(6, columns.len());
    for (c, &vi) in columns.iter().enumerate() {
        let ang = Vector3::new(
            data.jacobian[(3, vi)],
            data.jacobian[(4, vi)],
            data.jacobian[(5, vi)],
        );
        let lin = ang.cross(&lever);
        for r in 0..3 {
            j[(r, c)] = data.jacobian[(r, vi)] + lin[r];
            j[(r + 3, c)] = ang[r];
        }
    }
    j
}

impl Hand {
    /// The ball `object` of `cell` held by `fingers`: each `(robot, link, point, home)`,
    /// the fingertip's centre `point` in `link`'s frame, its contact at the direction
    /// `home` from the ball's centre. The ball's radius is `radius`, the fingertips'
    /// `tip_radius`. Each finger approaches along the link's z axis toward the centre;
    /// [`Hand::approach`] sets another direction.
    pub fn new(
        cell: &Cell,
        object: &str,
        radius: f64,
        tip_radius: f64,
        fingers: &[(String, String, Vector3<f64>, Vector3<f64>)],
    ) -> Result<Hand> {
        let object = cell
            .objects
            .iter()
            .position(|o| o.name == object)
            .ok_or_else(|| {
                Error::unknown(
                    "object",
                    object,
                    cell.objects.iter().map(|o| o.name.as_str()),
                )
            })?;
        let mut out = Vec::new();
        let mut on_ball = Vec::new();
        for (robot, link, point, home) in fingers {
            let r = cell.robot(robot)?;
            let link_name = format!("{robot}/{link}");
            let l = cell
                .model
                .link_id(&link_name)
                .or_else(|_| cell.model.link_id(link))?;
            if !point.iter().all(|v| v.is_finite()) {
                return Err(Error::Invalid(format!(
                    "finger `{robot}`: its fingertip point is not finite"
                )));
            }
            out.push(HandFinger {
                robot: robot.clone(),
                link: l,
                point: *point,
                approach: None,
                q: r.q_indices.clone(),
                v: r.v_indices.clone(),
            });
            on_ball.push(BallFinger::new(robot, *home)?);
        }
        Ok(Hand {
            ball: Ball::new(radius, tip_radius, on_ball)?,
            object,
            fingers: out,
        })
    }

    /// Finger `i`'s fingertip link points its z axis along `direction` at the grasp.
    pub fn approach(&mut self, i: usize, direction: Vector3<f64>) -> Result<()> {
        let n = self.fingers.len();
        let f = self
            .fingers
            .get_mut(i)
            .ok_or_else(|| Error::Invalid(format!("finger {i} of a hand of {n}")))?;
        f.approach = Some(Unit::try_new(direction, 1e-9).ok_or_else(|| {
            Error::Invalid(format!(
                "finger `{}`: its approach must be a nonzero vector, got {direction:?}",
                f.robot
            ))
        })?);
        Ok(())
    }

    /// Fails, naming the finger and the joint, unless every finger's joints in `q` are
    /// within their limits (`margin` inside them).
    fn within_limits(&self, cell: &Cell, q: &DVector<f64>, margin: f64, when: &str) -> Result<()> {
        let (lo, hi) = (cell.model.lower_limits(), cell.model.upper_limits());
        let names = cell.model.q_names();
        for f in &self.fingers {
            for &qi in &f.q {
                if q[qi] < lo[qi] + margin || q[qi] > hi[qi] - margin {
                    return Err(Error::Invalid(format!(
                        "finger `{}` {when}: joint `{}` at {:.4} rad, its limits [{:.4}, {:.4}]{}",
                        f.robot,
                        names[qi],
                        q[qi],
                        lo[qi],
                        hi[qi],
                        if margin > 0.0 {
                            format!(" less {margin} rad")
                        } else {
                            String::new()
                        }
                    )));
                }
            }
        }
        Ok(())
    }

    fn object_q(&self, cell: &Cell) -> usize {
        cell.objects[self.object].q_index
    }

    /// The ball's pose in configuration `q`.
    pub fn ball_pose(&self, cell: &Cell, q: &DVector<f64>) -> Isometry3<f64> {
        space::pose_in(q, self.object_q(cell))
    }

    fn tips(&self, cell: &Cell, data: &mut Data, q: &DVector<f64>) -> Vec<Isometry3<f64>> {
        forward_kinematics(&cell.model, data, q);
        self.fingers
            .iter()
            .map(|f| {
                let p = data.link_poses[f.link];
                Isometry3::from_parts((p * Point3::from(f.point)).coords.into(), p.rotation)
            })
            .collect()
    }

    /// The joint velocities that take every fingertip to its target (world poses) in one
    /// tick `dt`, by Newton steps on `cell`'s model from `q` (a few: the arm's kinematics
    /// curves within a tick, and a single linear step would leave the fingertips off the
    /// points the ball turns about). Returns the largest distance left (m).
    fn velocities(
        &self,
        cell: &Cell,
        data: &mut Data,
        q: &DVector<f64>,
        targets: &[Isometry3<f64>],
        dt: f64,
        out: &mut DVector<f64>,
    ) -> Result<f64> {
        let mut next = q.clone();
        let mut worst: f64 = 0.0;
        for _ in 0..NEWTON_STEPS {
            let tips = self.tips(cell, data, &next);
            worst = 0.0;
            for ((f, tip), target) in self.fingers.iter().zip(&tips).zip(targets) {
                let dp = target.translation.vector - tip.translation.vector;
                worst = worst.max(dp.norm());
                let dr = (target.rotation * tip.rotation.inverse()).scaled_axis();
                let j = f.jacobian(cell, data);
                let e = Vector6::new(dp.x, dp.y, dp.z, dr.x, dr.y, dr.z);
                let jjt = &j * j.transpose() + DMatrix::identity(6, 6) * DAMPING;
                let y = jjt
                    .lu()
                    .solve(&DVector::from_column_slice(e.as_slice()))
                    .ok_or_else(|| {
                        Error::Invalid(format!("finger `{}`: its Jacobian is singular", f.robot))
                    })?;
                let dq = j.transpose() * y;
                for (c, &qi) in f.q.iter().enumerate() {
                    next[qi] += dq[c];
                }
            }
        }
        out.fill(0.0);
        for f in &self.fingers {
            for (&qi, &vi) in f.q.iter().zip(&f.v) {
                out[vi] = (next[qi] - q[qi]) / dt;
            }
        }
        Ok(worst)
    }

    /// The fingertip targets (world) of gait state `x` about the ball centred at `centre`,
    /// orientations `grip`.
    fn targets(
        &self,
        x: &DVector<f64>,
        centre: &Vector3<f64>,
        grip: &[UnitQuaternion<f64>],
    ) -> Result<Vec<Isometry3<f64>>> {
        (0..self.fingers.len())
            .map(|i| {
                let tip = self
                    .ball
                    .tip(i, x[3 + 2 * i], x[4 + 2 * i], x[self.ball.gap(i)])?;
                Ok(Isometry3::from_parts((centre + tip).into(), grip[i]))
            })
            .collect()
    }

    /// `q` with every finger's tip on the ball at its home (the ball where `q` has it) and
    /// the fingertip link's z axis pointing at the ball's centre (a finger pressing in,
    /// its wrist clear of the singularity a straight wrist has), by damped Newton steps on
    /// each arm from where `q` has it. Fails, naming the finger, if a tip cannot get
    /// within 0.1 mm.
    pub fn grasp(&self, cell: &Cell, q: &DVector<f64>) -> Result<DVector<f64>> {
        let mut q = q.clone();
        let mut data = Data::new(&cell.model);
        let centre = self.ball_pose(cell, &q).translation.vector;
        let (lo, hi) = (cell.model.lower_limits(), cell.model.upper_limits());
        for (i, f) in self.fingers.iter().enumerate() {
            let want = centre + self.ball.tip(i, 0.0, 0.0, 0.0)?;
            let inward = f.approach.map_or_else(
                || -self.ball.fingers[i].home.into_inner(),
                |a| a.into_inner(),
            );
            let mut err = f64::INFINITY;
            for it in 0..IK_ITERATIONS {
                forward_kinematics(&cell.model, &mut data, &q);
                let pose = data.link_poses[f.link];
                let e = want - (pose * Point3::from(f.point)).coords;
                let z = pose.rotation * Vector3::z();
                let turn = z.cross(&inward);
                err = e.norm();
                if err < 1e-13 && (turn.norm() < 1e-9 || it >= IK_ITERATIONS / 2) {
                    break;
                }
                let j = f.jacobian(cell, &mut data);
                // A turning error past 90° is taken as its sine: still toward the goal.
                // Once the turn is done as far as the limits let it, the position alone.
                let (rows, damping) = if it < IK_ITERATIONS / 2 {
                    (6, 1e-4)
                } else {
                    (3, 1e-10)
                };
                let rhs = DVector::from_vec(vec![e.x, e.y, e.z, turn.x, turn.y, turn.z])
                    .rows(0, rows)
                    .into_owned();
                let j = j.rows(0, rows).into_owned();
                let jjt = &j * j.transpose() + DMatrix::identity(rows, rows) * damping;
                let Some(y) = jjt.lu().solve(&rhs) else {
                    break;
                };
                let dq = j.transpose() * y;
                for (c, &qi) in f.q.iter().enumerate() {
                    q[qi] = (q[qi] + dq[c].clamp(-0.2, 0.2)).clamp(lo[qi], hi[qi]);
                }
            }
            if err > 1e-4 {
                return Err(Error::Invalid(format!(
                    "finger `{}` cannot reach its contact on the ball: {:.1} mm short",
                    f.robot,
                    err * 1e3
                )));
            }
        }
        // A joint at its limit at the grasp has no room for the gait: another approach.
        self.within_limits(
            cell,
            &q,
            GRASP_MARGIN,
            "at the grasp (give it another `approach`)",
        )?;
        Ok(q)
    }

    /// `gait` (planned from the ball's pose at home, `hand.gait`) as a plan of `cell` from
    /// `q` (the fingers on the ball): one segment per piece, its flow named, its waypoints
    /// the flow mapped to the arms' joints every `dt` s (the same Newton steps on each
    /// arm's Jacobian a run takes) and the ball turned as the flow turns it, timed by the
    /// rates of `options`. [`Plan::at`] interpolates between the ticks.
    pub fn plan(
        &self,
        cell: &Cell,
        q: &DVector<f64>,
        gait: &BallGait,
        options: &GaitRunOptions,
        dt: f64,
    ) -> Result<Plan> {
        if !(dt.is_finite() && (1e-4..=1.0).contains(&dt)) {
            return Err(Error::Invalid(format!(
                "a gait plan's tick must be in [1e-4, 1] s, got {dt}"
            )));
        }
        cell.model.check_configuration(q)?;
        let started = std::time::Instant::now();
        let sys = self.ball.system(&Ball::axes_about(gait.axis))?;
        let mut data = Data::new(&cell.model);
        let mut q = q.clone();
        let start = self.ball_pose(cell, &q);
        let centre = start.translation.vector;
        let grip: Vec<UnitQuaternion<f64>> = self
            .tips(cell, &mut data, &q)
            .iter()
            .map(|t| t.rotation)
            .collect();
        let oq = self.object_q(cell);
        let mut velocity = DVector::zeros(cell.model.nv());
        let mut segments = Vec::new();
        let mut contacts: Vec<(f64, f64)> = vec![(0.0, 0.0); self.fingers.len()];
        let (mut t, mut ticks_total) = (0.0, 0.0);
        for cycle in &gait.cycles {
            let mut x = self.ball.state(&contacts)?;
            for p in &cycle.pieces {
                let f = field_of(&sys, p)?;
                let ticks = (p.time.abs() / (rate_of(options, p) * dt)).ceil().max(1.0);
                ticks_total += ticks;
                if ticks_total > MAX_TICKS {
                    return Err(Error::Invalid(format!(
                        "the gait's plan runs past {MAX_TICKS:.0e} ticks: faster rates or a longer tick"
                    )));
                }
                let h = p.time / ticks;
                let mut waypoints = vec![q.as_slice().to_vec()];
                let mut times = vec![t];
                for _ in 0..ticks as usize {
                    x = rk4(f, &x, h)?;
                    let targets = self.targets(&x, &centre, &grip)?;
                    self.velocities(cell, &mut data, &q, &targets, dt, &mut velocity)?;
                    for finger in &self.fingers {
                        for (&qi, &vi) in finger.q.iter().zip(&finger.v) {
                            q[qi] += velocity[vi] * dt;
                        }
                    }
                    let turned = UnitQuaternion::from_scaled_axis(Vector3::new(x[0], x[1], x[2]))
                        * cycle.from
                        * start.rotation;
                    space::set_pose_in(&mut q, oq, &Isometry3::from_parts(centre.into(), turned));
                    self.within_limits(cell, &q, 0.0, &format!("in segment {}", segments.len()))?;
                    t += dt;
                    waypoints.push(q.as_slice().to_vec());
                    times.push(t);
                }
                let (field, stratum, from, to) = label(&sys, p);
                let n = waypoints.len();
                segments.push(Segment {
                    edge: field.clone(),
                    from,
                    to,
                    waypoints,
                    times,
                    fractions: vec![0.0; n - 1],
                    blends: Vec::new(),
                    knots: Vec::new(),
                    carried: Vec::new(),
                    flow: Some(Flow {
                        field,
                        stratum,
                        time: p.time,
                    }),
                });
            }
            contacts = cycle.end.contacts.clone();
        }
        Ok(Plan {
            segments,
            q_names: cell.model.q_names().to_vec(),
            planning_time: started.elapsed().as_secs_f64(),
            optimization_time: 0.0,
            seed: 0,
        })
    }

    /// The contacts' chart coordinates of the fingertips at readings `q` about `centre`.
    fn contacts(
        &self,
        cell: &Cell,
        data: &mut Data,
        q: &DVector<f64>,
        centre: &Vector3<f64>,
    ) -> Result<Vec<(f64, f64)>> {
        self.tips(cell, data, q)
            .iter()
            .enumerate()
            .map(|(i, t)| {
                let (a, b, _) = self.ball.coordinates(i, &(t.translation.vector - centre))?;
                Ok((a, b))
            })
            .collect()
    }
}

/// The field a piece flows: a member of the stratified system or a contact's switch.
fn field_of<'s>(
    sys: &'s StratifiedSystem<'_>,
    p: &GaitPiece,
) -> Result<&'s dyn crate::lie::VectorField> {
    match (p.field, p.contact) {
        (Some(f), _) => sys.members.get(f).map(|m| &*m.field),
        (None, Some(c)) => sys.switches.get(c).map(|s| &**s),
        _ => None,
    }
    .ok_or_else(|| Error::Invalid("a gait piece flows no field of its system".into()))
}

/// A piece's name (its field's, or `lift C` / `lower C`), the contacts down while it
/// flows, and those down at its start and at its end (joined by `+`: a segment's `from`
/// and `to`, which chain from one piece to the next).
fn label(sys: &StratifiedSystem<'_>, p: &GaitPiece) -> (String, Vec<String>, String, String) {
    let names = |set: &[usize]| -> String {
        let mut set = set.to_vec();
        set.sort_unstable();
        set.dedup();
        let n: Vec<&str> = set.iter().map(|&c| sys.contacts[c].name.as_str()).collect();
        n.join("+")
    };
    let stratum: Vec<String> = p
        .stratum
        .iter()
        .map(|&c| sys.contacts[c].name.clone())
        .collect();
    match (p.field, p.contact) {
        (Some(f), _) => (
            sys.members[f].field.name().to_string(),
            stratum,
            names(&p.stratum),
            names(&p.stratum),
        ),
        (None, Some(c)) => {
            let with: Vec<usize> = p.stratum.iter().copied().chain([c]).collect();
            let lift = p.time > 0.0;
            let name = format!(
                "{} {}",
                if lift { "lift" } else { "lower" },
                sys.contacts[c].name
            );
            let (from, to) = if lift {
                (names(&with), names(&p.stratum))
            } else {
                (names(&p.stratum), names(&with))
            };
            (name, stratum, from, to)
        }
        _ => (String::new(), stratum, String::new(), String::new()),
    }
}

/// How fast a piece flows: the rolls (the system's first three members) at the turn
/// rate, the swings at the swing rate, the switches at the lift rate.
fn rate_of(options: &GaitRunOptions, p: &GaitPiece) -> f64 {
    match (p.field, p.contact) {
        (Some(m), _) if m < 3 => options.turn_rate,
        (Some(_), _) => options.swing_rate,
        _ => options.lift_rate,
    }
}

/// One step `h` of `f`'s flow from `x`: in closed form if the field knows it, else RK4.
fn rk4(f: &dyn crate::lie::VectorField, x: &DVector<f64>, h: f64) -> Result<DVector<f64>> {
    if let Some(y) = f.flow(x.as_slice(), h) {
        return Ok(DVector::from_vec(y?));
    }
    let eval = |x: &DVector<f64>| -> Result<DVector<f64>> {
        Ok(DVector::from_vec(f.value(x.as_slice())?))
    };
    let k1 = eval(x)?;
    let k2 = eval(&(x + &k1 * (h / 2.0)))?;
    let k3 = eval(&(x + &k2 * (h / 2.0)))?;
    let k4 = eval(&(x + &k3 * h))?;
    Ok(x + (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0))
}

/// The mean of poses (translations averaged, rotations by the normalised sum of
/// quaternions on one hemisphere: the chordal mean, fine for measurements close together).
fn mean_pose(poses: &[Isometry3<f64>]) -> Option<Isometry3<f64>> {
    let first = poses.first()?;
    let mut t = Vector3::zeros();
    let mut q = nalgebra::Vector4::zeros();
    let q0 = first.rotation.coords;
    for p in poses {
        t += p.translation.vector;
        let c = p.rotation.coords;
        q += if c.dot(&q0) < 0.0 { -c } else { c };
    }
    let n = poses.len() as f64;
    let r = UnitQuaternion::try_new(Quaternion::from(q / n), 1e-9)?;
    Some(Isometry3::from_parts((t / n).into(), r))
}

/// A gait run's cue images, for measuring the ball in camera space: the view parameters
/// of every (camera, arm) pair, and the configurations read lately (what each arm's
/// nominal kinematics said at an exposure).
struct CueEyes {
    /// Whether the run measures in camera space (else nothing is taken in).
    on: bool,
    space: CameraSpace,
    exposures: History,
    cues: Vec<CueDetection>,
}

impl CueEyes {
    /// Take in the cue images that arrived by time `t` (the configuration read: `q`).
    fn take(&mut self, model: &crate::model::Model, sim: &mut Simulator, t: f64, q: &DVector<f64>) {
        if !self.on {
            return;
        }
        self.exposures.push(t, q);
        self.cues.clear();
        sim.observe_cues(&mut self.cues);
        let exposures = &self.exposures;
        self.space.absorb(model, &self.cues, |te| exposures.at(te));
    }

    /// The ball's pose measured in camera space: each arm's pairs refitted, the ball
    /// located through them from one exposure of its cues since `from`, the arms' poses
    /// averaged. `None` if no arm's cameras saw it.
    fn ball(
        &mut self,
        cell: &Cell,
        hand: &Hand,
        root: usize,
        now: f64,
        from: f64,
    ) -> Option<Isometry3<f64>> {
        self.space.refit_all();
        let mut poses = Vec::new();
        for r in 0..cell.robots.len() {
            let exposures = &self.exposures;
            let Some((te, fit)) =
                self.space
                    .locate(&cell.model, root, r, now, now - from + 1e-9, |t| {
                        exposures.at(t)
                    })
            else {
                continue;
            };
            if let Some(q) = self.exposures.at(te) {
                poses.push(fit * hand.ball_pose(cell, q));
            }
        }
        mean_pose(&poses)
    }
}

/// Run the rotation of `hand`'s ball by `angle` about `axis` (world) on `sim`, from the
/// readings it gives (the fingers on the ball, see [`Hand::grasp`]), telling `sink` what
/// happens as the executor does: a segment per piece, each tick, the fingers' touches and
/// lifts, the cameras' sightings.
pub fn run_gait(
    cell: &Cell,
    hand: &Hand,
    sim: &mut Simulator,
    axis: Vector3<f64>,
    angle: f64,
    options: &GaitRunOptions,
    sink: &mut dyn Sink,
) -> Result<GaitRun> {
    for (name, v, lo, hi) in [
        ("turn_rate", options.turn_rate, 1e-3, 100.0),
        ("swing_rate", options.swing_rate, 1e-3, 100.0),
        ("lift_rate", options.lift_rate, 1e-4, 10.0),
        ("hold", options.hold, 0.0, 10.0),
        ("drift", options.drift, 0.0, 3.2),
    ] {
        if !(v.is_finite() && v >= lo && v <= hi && (v > 0.0 || name == "hold" || name == "drift"))
        {
            return Err(Error::Invalid(format!(
                "gait `{name}` must be in [{lo}, {hi}], got {v}"
            )));
        }
    }
    options.gait.validate()?;
    let axis = Unit::try_new(axis, 1e-9).ok_or_else(|| {
        Error::Invalid(format!("a rotation's axis must be nonzero, got {axis:?}"))
    })?;
    let ball = &hand.ball;
    let o = &options.gait;
    // The plan of the whole gait fixes the cycles; open loop runs its cycles as planned.
    let mut q = DVector::zeros(cell.model.nq());
    let t0 = sim
        .read(&mut q)
        .map_err(|e| Error::Invalid(e.to_string()))?;
    let dt = sim.dt();
    let mut data = Data::new(&cell.model);
    let start_pose = hand.ball_pose(cell, &q);
    let mut centre = start_pose.translation.vector;
    let grip: Vec<UnitQuaternion<f64>> = hand
        .tips(cell, &mut data, &q)
        .iter()
        .map(|t| t.rotation)
        .collect();
    let home = hand.contacts(cell, &mut data, &q, &centre)?;
    let r0 = start_pose.rotation;
    let sys = ball.system(&Ball::axes_about(axis))?;
    let cycles = (angle.abs() / o.step).ceil().max(1.0);
    if !(cycles.is_finite() && cycles <= crate::lie::MAX_CYCLES as f64) {
        return Err(Error::Invalid(format!(
            "{angle} rad in steps of {} rad: too many cycles",
            o.step
        )));
    }
    let cycles = cycles as usize;
    let nominal = |t: f64| UnitQuaternion::from_scaled_axis(axis.into_inner() * (angle * t)) * r0;
    let truth_of = |sim: &Simulator| -> UnitQuaternion<f64> {
        let (_, qt) = sim.truth();
        hand.ball_pose(cell, &qt).rotation
    };
    let mut last_true = truth_of(sim);
    let true_start = last_true;
    let mut unwrapped = 0.0;
    let start_centre = hand.ball_pose(cell, &sim.truth().1).translation.vector;
    let sample = |sim: &Simulator, time: f64, angle: f64, k: usize| -> GaitSample {
        let now = hand.ball_pose(cell, &sim.truth().1);
        // Where the gait should have turned the ball by the end of cycle k, from where
        // it really started.
        let want = nominal(k as f64 / cycles as f64) * r0.inverse() * true_start;
        GaitSample {
            time,
            angle,
            folded: now.rotation.angle_to(&true_start),
            orientation_error: now.rotation.angle_to(&want),
            position_error: (now.translation.vector - start_centre).norm(),
        }
    };
    let mut history = vec![sample(sim, t0, 0.0, 0)];
    let object = hand.object;
    for f in &hand.fingers {
        sim.touch(object, f.link, f.point, false)?;
    }
    let mut belief = BallState {
        orientation: r0,
        contacts: home.clone(),
    };
    let mut estimator = Estimator::new(&cell.model, &cell.sensors())?;
    let mut eyes = CueEyes {
        on: options.replan && options.camera_space,
        space: CameraSpace::on_demand(cell, &cell.sensors()),
        exposures: History::new(256, &q),
        cues: Vec::new(),
    };
    if options.replan && options.camera_space && !eyes.space.active() {
        return Err(Error::Invalid(
            "a gait measured in camera space needs csm cameras and cues on the arms and the ball"
                .into(),
        ));
    }
    let ball_link = cell.objects[object].link;
    let mut corners: Vec<TagCorners> = Vec::new();
    let mut sightings: Vec<Sighting> = Vec::new();
    let mut command = DVector::zeros(cell.model.nv());
    let (mut lifts, mut replans, mut tip_error) = (0, 0, 0.0f64);
    let step = |sim: &mut Simulator,
                q: &mut DVector<f64>,
                command: &DVector<f64>,
                unwrapped: &mut f64,
                last_true: &mut UnitQuaternion<f64>,
                eyes: &mut CueEyes|
     -> Result<f64> {
        sim.command(command)
            .map_err(|e| Error::Invalid(e.to_string()))?;
        sim.step().map_err(|e| Error::Invalid(e.to_string()))?;
        let t = sim.read(q).map_err(|e| Error::Invalid(e.to_string()))?;
        eyes.take(&cell.model, sim, t, q);
        let now = truth_of(sim);
        *unwrapped += (now * last_true.inverse()).scaled_axis().dot(&axis);
        *last_true = now;
        Ok(t)
    };
    let mut readings =
        ["ball-orientation-error", "ball-position-error"].map(|name| crate::control::TaskReading {
            name: name.into(),
            priority: 0,
            error: vec![0.0; 3],
            norm: 0.0,
            camera: false,
        });
    let mut time = t0;
    let mut total_ticks = 0.0;
    let mut segment = 0;
    for k in 1..=cycles {
        if options.replan && k > 1 {
            // Held still, the cameras measure the ball; only images exposed once still.
            let from = time;
            let mut seen = Vec::new();
            command.fill(0.0);
            let ticks = (options.hold / dt).ceil().max(1.0);
            total_ticks += ticks;
            if total_ticks > MAX_TICKS {
                return Err(Error::Invalid(format!(
                    "the gait runs past {MAX_TICKS:.0e} ticks at cycle {k} of {cycles}: a shorter `hold`"
                )));
            }
            let ticks = ticks as usize;
            for _ in 0..ticks {
                time = step(
                    sim,
                    &mut q,
                    &command,
                    &mut unwrapped,
                    &mut last_true,
                    &mut eyes,
                )?;
                corners.clear();
                sim.observe(&mut corners);
                corners.retain(|c| c.time >= from - 1e-12);
                sightings.clear();
                estimator.estimate(&corners, &mut sightings);
                sink.sightings(&sightings)?;
                forward_kinematics(&cell.model, &mut data, &q);
                for s in sightings.iter().filter(|s| s.link == ball_link) {
                    let cam = &cell.cameras[s.camera];
                    seen.push(cam.pose(&data.link_poses[cam.link]) * s.pose);
                }
            }
            let measured = if options.camera_space {
                eyes.ball(cell, hand, ball_link, time, from)
            } else {
                mean_pose(&seen)
            };
            let measured = measured.ok_or_else(|| {
                Error::Invalid(format!(
                    "cycle {k}: no camera saw the ball in {:.2} s held still",
                    options.hold
                ))
            })?;
            // Planned again only once the ball has drifted from what the plan believes.
            if measured.rotation.angle_to(&belief.orientation) >= options.drift {
                centre = measured.translation.vector;
                belief.orientation = measured.rotation;
                replans += 1;
            }
        }
        belief.contacts = hand.contacts(cell, &mut data, &q, &centre)?;
        let target = nominal(k as f64 / cycles as f64);
        let passes = if k == cycles { o.steer.passes } else { 1 };
        let cycle = ball.cycle(&sys, &belief, &target, &home, o, passes)?;
        let mut x = ball.state(&belief.contacts)?;
        for p in &cycle.pieces {
            let f = field_of(&sys, p)?;
            let rate = rate_of(options, p);
            let (name, ..) = label(&sys, p);
            sink.segment_start(time, segment, &name)?;
            let finger = p.contact.map(|c| &hand.fingers[c]);
            if let (Some(f), true) = (finger, p.time > 0.0) {
                sim.release(object, f.link)?;
                sink.event(
                    time,
                    EventLevel::Info,
                    &format!("{} lifts off the ball", f.robot),
                )?;
                lifts += 1;
            }
            let ticks = (p.time.abs() / (rate * dt)).ceil().max(1.0);
            total_ticks += ticks;
            if total_ticks > MAX_TICKS {
                return Err(Error::Invalid(format!(
                    "the gait runs past {MAX_TICKS:.0e} ticks at cycle {k} of {cycles}: faster rates, a coarser control rate or a smaller rotation"
                )));
            }
            let ticks = ticks as usize;
            let h = p.time / ticks as f64;
            for _ in 0..ticks {
                x = rk4(f, &x, h)?;
                let targets = hand.targets(&x, &centre, &grip)?;
                let e = hand.velocities(cell, &mut data, &q, &targets, dt, &mut command)?;
                tip_error = tip_error.max(e);
                time = step(
                    sim,
                    &mut q,
                    &command,
                    &mut unwrapped,
                    &mut last_true,
                    &mut eyes,
                )?;
                hand.within_limits(cell, &q, 0.0, &format!("in cycle {k} of {cycles}"))?;
                // How far the ball really is from where the gait believes it (the error
                // a measurement corrects), plotted in a recording.
                let believed = UnitQuaternion::from_scaled_axis(Vector3::new(x[0], x[1], x[2]))
                    * belief.orientation;
                let truth = hand.ball_pose(cell, &sim.truth().1);
                let off = (believed.inverse() * truth.rotation).scaled_axis();
                let moved = truth.translation.vector - centre;
                readings[0].error.copy_from_slice(off.as_slice());
                readings[0].norm = off.norm();
                readings[1].error.copy_from_slice(moved.as_slice());
                readings[1].norm = moved.norm();
                sink.tick(&TickRecord {
                    t: time,
                    segment,
                    edge: &name,
                    q: &q,
                    velocity: &command,
                    tasks: &readings,
                })?;
            }
            if let (Some(f), true) = (finger, p.time < 0.0) {
                sim.touch(object, f.link, f.point, true)?;
                sink.event(
                    time,
                    EventLevel::Info,
                    &format!("{} touches the ball", f.robot),
                )?;
            }
            sink.segment_end(time, segment, &name, &RunStatus::Completed, "done")?;
            segment += 1;
        }
        belief.orientation = cycle.end.orientation;
        history.push(sample(sim, time, unwrapped, k));
    }
    let goal = nominal(1.0);
    let (_, qt) = sim.truth();
    let end = hand.ball_pose(cell, &qt).rotation;
    // The goal is relative to where the ball was believed at the start; it really started
    // at `true_start`.
    let goal = goal * r0.inverse() * true_start;
    Ok(GaitRun {
        error: end.angle_to(&goal),
        angle: unwrapped,
        history,
        cycles,
        lifts,
        replans,
        tip_error,
        duration: time - t0,
    })
}
