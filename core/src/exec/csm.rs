//! Camera-space manipulation on a robot (the book's "Camera-space manipulation"): a
//! finger of a hand approaches its contact on the ball the way "Vision-Based Stratified
//! Robotic Manipulation" does it. The view parameters of each (camera, arm) pair are
//! fitted to images of the arm's cues at poses sampled near the start, the ball is
//! located from its own cues through them, and the finger is servoed in camera space
//! along the straight line to the contact, stopping at given distances from it to image
//! itself again and refit the parameters with the samples near the ball weighted up.
//! Nothing is calibrated: the parameters relate the arm's nominal kinematics to the
//! images, so the kinematics' errors near the ball cancel.

use super::{Cameras, GroundTruth, Hand, Robot, Simulator};
use crate::cell::Cell;
use crate::control::task::{Measure, Task, TaskKind, Value};
use crate::model::{forward_kinematics, Anchor, Data};
use crate::vision::csm::{
    estimate_staged, label, triangulate_flattened, CueImage, Flattening, StagedEstimate,
    ViewParameters, Weighting,
};
use crate::vision::{CueDetection, Sensors};
use crate::{Error, Result};
use nalgebra::{DMatrix, DVector, Isometry3, Point3, Vector2, Vector3};
use rand::{RngExt, SeedableRng};

/// An inch (m): the seed paper's stops are in inches.
pub const INCH: f64 = 0.0254;

/// At most this many control ticks per move (a move that does not converge is an error).
const MAX_TICKS: usize = 200_000;

/// How to approach.
#[derive(Debug, Clone, PartialEq)]
pub struct ApproachOptions {
    /// Servo in camera space with estimated view parameters (`false`: the nominal
    /// kinematics and the ball where the cell believes it, open loop).
    pub csm: bool,
    /// The gaps (m, fingertip surface to ball surface along the approach) to stop at,
    /// decreasing, the last 0 (contact).
    pub stops: Vec<f64>,
    /// The gap the approach starts from (m), where the samples are taken.
    pub start_gap: f64,
    /// Poses sampled about the start before the approach.
    pub samples: usize,
    /// How far each joint is moved at random for a sample (rad).
    pub spread: f64,
    /// Images taken at each pose.
    pub frames: usize,
    /// Labelling gate for non-unique cues (px).
    pub gate: f64,
    /// The length of the weighting by distance to the contact (m): a sample `d` from it
    /// weighs `1/(1 + (d/near)²)`.
    pub near: f64,
    /// The half-life of a sample's weight (s): the images taken since count more than
    /// the old ones (`None`: all alike).
    pub half_life: Option<f64>,
    /// Speed along the approach line (m/s).
    pub speed: f64,
    /// Servo gain (1/s).
    pub gain: f64,
    /// Seed of the sample poses.
    pub seed: u64,
}

impl Default for ApproachOptions {
    fn default() -> Self {
        ApproachOptions {
            csm: true,
            stops: vec![4.0 * INCH, 2.0 * INCH, INCH, 0.3 * INCH, 0.0],
            start_gap: 0.15,
            samples: 12,
            spread: 0.08,
            frames: 3,
            gate: 8.0,
            near: 0.03,
            half_life: None,
            speed: 0.05,
            gain: 20.0,
            seed: 1,
        }
    }
}

impl ApproachOptions {
    /// Fails unless every option is in its range.
    pub fn validate(&self) -> Result<()> {
        let bad = |name: &str, v: f64, lo: f64, hi: f64| -> Result<()> {
            if v.is_finite() && v >= lo && v <= hi {
                Ok(())
            } else {
                Err(Error::Invalid(format!(
                    "approach `{name}` must be in [{lo}, {hi}], got {v}"
                )))
            }
        };
        if self.stops.is_empty() || self.stops.len() > 100 {
            return Err(Error::Invalid(
                "approach `stops`: 1 to 100 gaps (m), decreasing".into(),
            ));
        }
        let mut last = f64::INFINITY;
        for &g in &self.stops {
            bad("stops", g, 0.0, 1.0)?;
            if g >= last {
                return Err(Error::Invalid(format!(
                    "approach `stops` must decrease, got {:?}",
                    self.stops
                )));
            }
            last = g;
        }
        bad("start_gap", self.start_gap, 0.0, 2.0)?;
        if self.start_gap < self.stops[0] {
            return Err(Error::Invalid(format!(
                "approach `start_gap` ({} m) is inside the first stop ({} m)",
                self.start_gap, self.stops[0]
            )));
        }
        bad("samples", self.samples as f64, 0.0, 1000.0)?;
        bad("spread", self.spread, 0.0, 1.0)?;
        bad("frames", self.frames as f64, 1.0, 100.0)?;
        bad("gate", self.gate, 1e-3, 1e4)?;
        bad("near", self.near, 1e-4, 10.0)?;
        bad("speed", self.speed, 1e-4, 10.0)?;
        if let Some(h) = self.half_life {
            bad("half_life", h, 1e-3, 1e6)?;
        }
        bad("gain", self.gain, 1e-2, 1e3)?;
        Ok(())
    }
}

/// What an approach found at one stop.
#[derive(Debug, Clone, PartialEq)]
pub struct ApproachStop {
    /// The planned gap (m).
    pub gap: f64,
    /// The real gap (m), fingertip surface to ball surface.
    pub true_gap: f64,
    /// How far the real fingertip centre is from where it should be for this gap (m).
    pub error: f64,
    /// Time (s).
    pub time: f64,
    /// Per camera: the RMS residual of its view parameters fitted after this stop (px;
    /// `None` open loop or for a camera that saw too little).
    pub rms: Vec<Option<f64>>,
}

/// An approach, run.
#[derive(Debug, Clone, PartialEq)]
pub struct ApproachRun {
    /// Every stop, in order.
    pub stops: Vec<ApproachStop>,
    /// The terminal error (m): the real fingertip centre against where it touches the
    /// real ball at the contact.
    pub error: f64,
    /// Per camera, its final estimate (`None` open loop, or a camera that saw too
    /// little of the arm).
    pub views: Vec<Option<StagedEstimate>>,
    /// The ball's centre as located (the arm's nominal frame) at the end.
    pub centre: Vector3<f64>,
    /// Images of the arm used.
    pub images: usize,
    /// Duration (s).
    pub duration: f64,
}

/// One exposure of one camera, sorted into the arm's cues and the ball's.
#[derive(Debug, Clone)]
struct Exposure {
    camera: usize,
    time: f64,
    /// The fingertip centre (nominal) when exposed: what the weighting measures.
    tip: Vector3<f64>,
    image: CueImage,
    /// Which cue each of the image's unique samples is (index in the sensors' cues).
    arm: Vec<usize>,
    /// The ball's unique cues seen: (cue index among the ball's, pixel).
    ball: Vec<(usize, Vector2<f64>)>,
}

/// One exposure of one camera, as [`sample_images`] returns it.
#[derive(Debug, Clone, PartialEq)]
pub struct CueLook {
    /// The camera, by index among the view-parameter cameras.
    pub camera: usize,
    /// Exposure time (s).
    pub time: f64,
    /// The robot's cues: its unique ones as samples, its dots and non-unique cues.
    pub image: CueImage,
    /// Which cue each unique sample of `image` is (index in the cell's cues).
    pub cues: Vec<usize>,
    /// The unique cues of other bodies seen: (index in the cell's cues, pixel).
    pub others: Vec<(usize, Vector2<f64>)>,
}

/// The arm being moved and imaged: its fingertip and its coordinates.
struct Arm {
    name: String,
    link: usize,
    point: Vector3<f64>,
    q: Vec<usize>,
    v: Vec<usize>,
}

struct Driver<'a> {
    cell: &'a Cell,
    arm: Arm,
    sensors: Sensors,
    /// The arm's cues (indices into `sensors.cues`).
    arm_cues: Vec<usize>,
    /// The ball's cues.
    ball_cues: Vec<usize>,
    data: Data,
    q: DVector<f64>,
    v: DVector<f64>,
}

impl Driver<'_> {
    fn read(&mut self, sim: &mut Simulator) -> Result<f64> {
        sim.read(&mut self.q)
            .map_err(|e| Error::Invalid(e.to_string()))
    }

    fn tip(&mut self) -> Vector3<f64> {
        forward_kinematics(&self.cell.model, &mut self.data, &self.q);
        (self.data.link_poses[self.arm.link] * Point3::from(self.arm.point)).coords
    }

    /// Servo the fingertip along the straight line from where it is to `goal` (the
    /// arm's nominal frame) at `speed`, then hold it until it is there: in camera space
    /// through `views` when given (the camera-space task, its reference the goal's
    /// images moving along the line), else on the nominal kinematics. The link's z axis
    /// is turned toward `inward` (world) on the side.
    fn servo(
        &mut self,
        sim: &mut Simulator,
        goal: Vector3<f64>,
        views: Option<&[ViewParameters]>,
        inward: &Vector3<f64>,
        speed: f64,
        gain: f64,
    ) -> Result<()> {
        let dt = sim.dt();
        self.read(sim)?;
        let start = self.tip();
        let length = (goal - start).norm();
        let duration = length / speed;
        let anchor = Anchor {
            link: self.arm.link,
            offset: Isometry3::translation(self.arm.point.x, self.arm.point.y, self.arm.point.z),
        };
        let task = views.map(|views| Task {
            name: "fingertip-in-camera-space".into(),
            kind: TaskKind::CameraSpace {
                point: anchor,
                views: views.to_vec(),
            },
            gain,
            measure: Measure::Model,
        });
        // Pixel rows weighed as metres, so the turn rows stay comparable.
        let scales: Vec<f64> = views
            .map(|v| v.iter().map(|c| 1.0 / c.scale()).collect())
            .unwrap_or_default();
        let (fq, fv) = (self.arm.q.clone(), self.arm.v.clone());
        let mut t = 0.0;
        for _ in 0..MAX_TICKS {
            self.read(sim)?;
            let s = if duration > 0.0 {
                (t / duration).min(1.0)
            } else {
                1.0
            };
            let reference = start + (goal - start) * s;
            forward_kinematics(&self.cell.model, &mut self.data, &self.q);
            let jf = crate::exec::gaiting::point_jacobian(
                self.cell,
                &mut self.data,
                self.arm.link,
                &self.arm.point,
                &fv,
            );
            let z = self.data.link_poses[self.arm.link].rotation * Vector3::z();
            let turn = z.cross(inward);
            let (e, j) = match (&task, views) {
                (Some(task), Some(views)) => {
                    let Value::Vector(y) = task.value(&self.data, &self.q) else {
                        return Err(Error::Invalid(
                            "a camera-space task's value is not a vector".into(),
                        ));
                    };
                    let full = task.jacobian(&self.cell.model, &mut self.data);
                    let rows = y.len();
                    let mut e = DVector::zeros(rows + 3);
                    let mut j = DMatrix::zeros(rows + 3, fq.len());
                    for (k, c) in views.iter().enumerate() {
                        let want = c.project(&reference);
                        for r in 0..2 {
                            let row = 2 * k + r;
                            e[row] = (want[r] - y[row]) * scales[k];
                            for (col, &vi) in fv.iter().enumerate() {
                                j[(row, col)] = full[(row, vi)] * scales[k];
                            }
                        }
                    }
                    for r in 0..3 {
                        e[rows + r] = turn[r];
                        for col in 0..fq.len() {
                            j[(rows + r, col)] = jf[(r + 3, col)];
                        }
                    }
                    (e, j)
                }
                _ => {
                    let p =
                        (self.data.link_poses[self.arm.link] * Point3::from(self.arm.point)).coords;
                    let d = reference - p;
                    let e = DVector::from_vec(vec![d.x, d.y, d.z, turn.x, turn.y, turn.z]);
                    (e, jf)
                }
            };
            let position_error = e.rows(0, e.len() - 3).norm();
            if s >= 1.0 && position_error < 1e-7 {
                sim.stop();
                return Ok(());
            }
            let jjt = &j * j.transpose() + DMatrix::identity(j.nrows(), j.nrows()) * 1e-8;
            let y = jjt
                .lu()
                .solve(&e)
                .ok_or_else(|| Error::Invalid("the finger's Jacobian is singular".into()))?;
            let dq = j.transpose() * y;
            self.v.fill(0.0);
            for (c, &vi) in fv.iter().enumerate() {
                self.v[vi] = dq[c] * gain;
            }
            sim.command(&self.v)
                .map_err(|e| Error::Invalid(e.to_string()))?;
            sim.step().map_err(|e| Error::Invalid(e.to_string()))?;
            t += dt;
        }
        Err(Error::Invalid(format!(
            "the arm `{}` did not reach its goal in {MAX_TICKS} ticks",
            self.arm.name
        )))
    }

    /// Move the arm's joints to `goal` in joint space.
    fn move_joints(&mut self, sim: &mut Simulator, goal: &DVector<f64>, gain: f64) -> Result<()> {
        let (fq, fv) = (self.arm.q.clone(), self.arm.v.clone());
        for _ in 0..MAX_TICKS {
            self.read(sim)?;
            let worst = fq
                .iter()
                .map(|&qi| (goal[qi] - self.q[qi]).abs())
                .fold(0.0, f64::max);
            if worst < 1e-9 {
                sim.stop();
                return Ok(());
            }
            self.v.fill(0.0);
            for (&qi, &vi) in fq.iter().zip(&fv) {
                self.v[vi] = (goal[qi] - self.q[qi]) * gain;
            }
            sim.command(&self.v)
                .map_err(|e| Error::Invalid(e.to_string()))?;
            sim.step().map_err(|e| Error::Invalid(e.to_string()))?;
        }
        Err(Error::Invalid("a sample pose was not reached".into()))
    }

    /// Hold still for `frames` camera frames and return what the cameras saw, sorted by
    /// exposure and camera.
    fn look(&mut self, sim: &mut Simulator, frames: usize) -> Result<Vec<Exposure>> {
        sim.stop();
        let mut seen: Vec<CueDetection> = Vec::new();
        // Frames exposed before now are of the arm moving: dropped.
        sim.observe_cues(&mut seen);
        seen.clear();
        let t0 = self.read(sim)?;
        let tip = self.tip();
        let mut exposures = std::collections::BTreeSet::new();
        for _ in 0..MAX_TICKS {
            sim.step().map_err(|e| Error::Invalid(e.to_string()))?;
            sim.observe_cues(&mut seen);
            exposures.clear();
            exposures.extend(
                seen.iter()
                    .filter(|d| d.time >= t0)
                    .map(|d| d.time.to_bits()),
            );
            if exposures.len() >= frames {
                break;
            }
        }
        self.read(sim)?;
        let mut out: Vec<Exposure> = Vec::new();
        for d in seen.iter().filter(|d| d.time >= t0) {
            let at = match out
                .iter()
                .position(|e| e.camera == d.camera && e.time == d.time)
            {
                Some(i) => i,
                None => {
                    out.push(Exposure {
                        camera: d.camera,
                        time: d.time,
                        tip,
                        image: CueImage {
                            weight: 1.0,
                            candidates: self.arm_points(false),
                            ..CueImage::default()
                        },
                        arm: Vec::new(),
                        ball: Vec::new(),
                    });
                    out.len() - 1
                }
            };
            let e = &mut out[at];
            match d.cue {
                Some(k) if self.arm_cues.contains(&k) => {
                    let p = self.cue_point(k);
                    e.image.unique.push((p, d.pixel));
                    e.arm.push(k);
                }
                Some(k) => {
                    if let Some(b) = self.ball_cues.iter().position(|&c| c == k) {
                        e.ball.push((b, d.pixel));
                    }
                }
                None => e.image.dots.push(d.pixel),
            }
        }
        Ok(out)
    }

    /// Where the nominal kinematics put cue `k` now.
    fn cue_point(&self, k: usize) -> Vector3<f64> {
        let c = &self.sensors.cues[k];
        (self.data.link_poses[c.link] * c.point).coords
    }

    /// The arm's unique (`true`) or non-unique cues where the nominal kinematics put them.
    fn arm_points(&self, unique: bool) -> Vec<Vector3<f64>> {
        self.arm_cues
            .iter()
            .filter(|&&k| self.sensors.cues[k].unique == unique)
            .map(|&k| self.cue_point(k))
            .collect()
    }
}

/// Approach finger `finger` of `hand` to its contact at home on the ball, on the
/// simulator (started with the cell's sensors, its arm clear of the ball), stopping at
/// each of `options.stops`: with camera-space manipulation, or open loop on the nominal
/// kinematics (`options.csm` false) for comparison.
pub fn approach(
    cell: &Cell,
    hand: &Hand,
    finger: usize,
    sim: &mut Simulator,
    options: &ApproachOptions,
) -> Result<ApproachRun> {
    options.validate()?;
    let f = hand.fingers.get(finger).ok_or_else(|| {
        Error::Invalid(format!(
            "finger {finger} of a hand of {}",
            hand.fingers.len()
        ))
    })?;
    let sensors = cell.sensors();
    let robot = cell.robot_of_link(f.link);
    let ball_link = cell.objects[hand.object].link;
    let arm_cues: Vec<usize> = (0..sensors.cues.len())
        .filter(|&k| robot.is_some() && cell.robot_of_link(sensors.cues[k].link) == robot)
        .collect();
    let ball_cues: Vec<usize> = (0..sensors.cues.len())
        .filter(|&k| cell.model.rigid_root(sensors.cues[k].link).0 == ball_link)
        .collect();
    let cameras = sensors.view_cameras.len();
    if options.csm {
        if cameras < 2 {
            return Err(Error::Invalid(format!(
                "camera-space manipulation needs two view-parameter cameras or more, the cell has {cameras}"
            )));
        }
        if arm_cues.iter().filter(|&&k| sensors.cues[k].unique).count() < 4 {
            return Err(Error::Invalid(format!(
                "camera-space manipulation needs 4 unique cues or more on the arm `{}` (not in one plane), it has {}",
                f.robot,
                arm_cues.iter().filter(|&&k| sensors.cues[k].unique).count()
            )));
        }
        if ball_cues.is_empty() {
            return Err(Error::Invalid(
                "camera-space manipulation needs cues on the ball to find it".into(),
            ));
        }
    }
    let mut q = DVector::zeros(cell.model.nq());
    let t0 = sim
        .read(&mut q)
        .map_err(|e| Error::Invalid(e.to_string()))?;
    let believed = hand.ball_pose(cell, &q);
    let home = hand.ball.fingers[finger].home.into_inner();
    let inward = f.approach.map_or(-home, |a| a.into_inner());
    let mut d = Driver {
        cell,
        arm: Arm {
            name: f.robot.clone(),
            link: f.link,
            point: f.point,
            q: f.q.clone(),
            v: f.v.clone(),
        },
        arm_cues,
        ball_cues,
        sensors,
        data: Data::new(&cell.model),
        v: DVector::zeros(cell.model.nv()),
        q,
    };
    let mut centre = believed.translation.vector;
    let reach = hand.ball.radius + hand.ball.tip_radius;
    let target = |centre: &Vector3<f64>, gap: f64| centre + home * (reach + gap);
    let gain = options.gain;
    // The start of the line, on the nominal kinematics: where the samples are taken.
    d.servo(
        sim,
        target(&centre, options.start_gap),
        None,
        &inward,
        options.speed,
        gain,
    )?;
    let mut exposures: Vec<Exposure> = Vec::new();
    let mut views: Vec<Option<StagedEstimate>> = vec![None; cameras];
    if options.csm {
        let q_start = d.q.clone();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(options.seed);
        let (lo, hi) = (cell.model.lower_limits(), cell.model.upper_limits());
        exposures.extend(d.look(sim, options.frames)?);
        for _ in 0..options.samples {
            let mut goal = q_start.clone();
            for &qi in &hand.fingers[finger].q {
                goal[qi] = (goal[qi] + rng.random_range(-options.spread..=options.spread))
                    .clamp(lo[qi], hi[qi]);
            }
            d.move_joints(sim, &goal, gain)?;
            exposures.extend(d.look(sim, options.frames)?);
        }
        d.move_joints(sim, &q_start, gain)?;
        let contact = target(&centre, 0.0);
        refit(
            &d,
            hand,
            &exposures,
            &mut views,
            options,
            &contact,
            &mut centre,
        )?;
    }
    let mut stops = Vec::new();
    for &gap in &options.stops {
        let goal = target(&centre, gap);
        let fitted: Option<Vec<ViewParameters>> = options
            .csm
            .then(|| views.iter().flatten().map(|v| v.estimate.c).collect());
        // Cameras that saw too little of the arm are left out of the task.
        d.servo(sim, goal, fitted.as_deref(), &inward, options.speed, gain)?;
        let mut rms = vec![None; cameras];
        if options.csm {
            exposures.extend(d.look(sim, options.frames)?);
            let contact = target(&centre, 0.0);
            refit(
                &d,
                hand,
                &exposures,
                &mut views,
                options,
                &contact,
                &mut centre,
            )?;
            for (k, v) in views.iter().enumerate() {
                rms[k] = v.as_ref().map(|v| v.estimate.rms);
            }
        }
        let (true_gap, error) = truth(&d, hand, &home, sim, gap)?;
        stops.push(ApproachStop {
            gap,
            true_gap,
            error,
            time: sim_time(&mut d, sim)?,
            rms,
        });
    }
    let error = stops.last().map_or(f64::NAN, |s| s.error);
    let duration = sim_time(&mut d, sim)? - t0;
    let images = exposures.len();
    Ok(ApproachRun {
        stops,
        error,
        views,
        centre,
        images,
        duration,
    })
}

/// Camera `k`'s flattening about `reference`, if its distance is known.
fn flattening(sensors: &Sensors, k: usize, reference: &Vector3<f64>) -> Option<Flattening> {
    let cam = &sensors.view_cameras[k];
    cam.distance.map(|distance| Flattening {
        distance,
        principal: Vector2::new(f64::from(cam.width) / 2.0, f64::from(cam.height) / 2.0),
        reference: *reference,
    })
}

fn sim_time(d: &mut Driver<'_>, sim: &mut Simulator) -> Result<f64> {
    d.read(sim)
}

/// The real gap and the real fingertip's distance from where it should be for `gap` (its
/// contact `home` from the ball's centre).
fn truth(
    d: &Driver<'_>,
    hand: &Hand,
    home: &Vector3<f64>,
    sim: &Simulator,
    gap: f64,
) -> Result<(f64, f64)> {
    let (model, qt) = sim.truth();
    let mut data = Data::new(model);
    forward_kinematics(model, &mut data, &qt);
    let tip = (data.link_poses[d.arm.link] * Point3::from(d.arm.point)).coords;
    let centre = hand.ball_pose(d.cell, &qt).translation.vector;
    let b = &hand.ball;
    let true_gap = (tip - centre).norm() - b.radius - b.tip_radius;
    let want = centre + home * (b.radius + b.tip_radius + gap);
    Ok((true_gap, (tip - want).norm()))
}

/// Fit every camera's view parameters to the arm's images so far (weighted by nearness
/// to `contact` and staged: unique cues, then the labelled dots), then locate the ball
/// from its cues in the latest images through them; `centre` becomes its centre.
fn refit(
    d: &Driver<'_>,
    hand: &Hand,
    exposures: &[Exposure],
    views: &mut [Option<StagedEstimate>],
    options: &ApproachOptions,
    contact: &Vector3<f64>,
    centre: &mut Vector3<f64>,
) -> Result<()> {
    let weighting = Weighting {
        near: Some((*contact, options.near)),
        half_life: options.half_life,
    };
    let now = exposures.iter().map(|e| e.time).fold(f64::MIN, f64::max);
    weighting.check()?;
    for (k, view) in views.iter_mut().enumerate() {
        let images: Vec<CueImage> = exposures
            .iter()
            .filter(|e| e.camera == k)
            .map(|e| CueImage {
                weight: weighting.weight(&e.tip, now - e.time),
                ..e.image.clone()
            })
            .collect();
        let unique: usize = images.iter().map(|i| i.unique.len()).sum();
        if unique < 4 {
            *view = None;
            continue;
        }
        let start = view.as_ref().map(|v| v.estimate.c);
        let flat = flattening(&d.sensors, k, contact);
        *view = Some(estimate_staged(
            &images,
            options.gate,
            start,
            flat.as_ref(),
        )?);
    }
    // The ball from the latest look (its frames averaged): each of its cues seen by two
    // cameras or more.
    let Some(latest) = exposures.last() else {
        return Err(Error::Invalid("no image was taken".into()));
    };
    let last: Vec<&Exposure> = exposures.iter().filter(|e| e.tip == latest.tip).collect();
    let believed = hand.ball_pose(d.cell, &d.q);
    let shift = *centre - believed.translation.vector;
    let ball_link_pose: Vec<Isometry3<f64>> = {
        let mut data = Data::new(&d.cell.model);
        forward_kinematics(&d.cell.model, &mut data, &d.q);
        d.ball_cues
            .iter()
            .map(|&k| data.link_poses[d.sensors.cues[k].link])
            .collect()
    };
    let mut pairs = Vec::new();
    for (b, &k) in d.ball_cues.iter().enumerate() {
        let cue = &d.sensors.cues[k];
        let model = (ball_link_pose[b] * cue.point).coords;
        // Per camera: (camera, its parameters, the cue's mean pixel over the frames).
        let mut seen: Vec<(usize, ViewParameters, Vector2<f64>)> = Vec::new();
        for (camera, view) in views.iter().enumerate() {
            let Some(v) = view else { continue };
            let c = v.estimate.c;
            let pixels: Vec<Vector2<f64>> = last
                .iter()
                .filter(|e| e.camera == camera)
                .filter_map(|e| {
                    if cue.unique {
                        e.ball.iter().find(|(i, _)| *i == b).map(|p| p.1)
                    } else {
                        // A ball dot, by where the ball as now located would show it.
                        let predicted = [c.project(&(model + shift))];
                        let labels = label(&predicted, &e.image.dots, options.gate);
                        labels
                            .iter()
                            .position(|l| l.is_some())
                            .map(|i| e.image.dots[i])
                    }
                })
                .collect();
            if !pixels.is_empty() {
                let mean = pixels.iter().sum::<Vector2<f64>>() / pixels.len() as f64;
                seen.push((camera, c, mean));
            }
        }
        if seen.len() < 2 {
            continue;
        }
        let views: Vec<(ViewParameters, Option<Flattening>, Vector2<f64>)> = seen
            .iter()
            .map(|(camera, c, px)| (*c, flattening(&d.sensors, *camera, contact), *px))
            .collect();
        let p = triangulate_flattened(&views)?.0;
        pairs.push((model, p));
    }
    if pairs.is_empty() {
        return Err(Error::Invalid(
            "no cue of the ball is seen by two cameras: the ball cannot be located".into(),
        ));
    }
    // The ball is a sphere: only its centre matters, and it moves as its cues do, the
    // ones near the contact counting most (the parameters are fitted there).
    let (mut moved, mut total) = (Vector3::zeros(), 0.0);
    for (model, located) in &pairs {
        let w = weighting.weight(model, 0.0);
        moved += (located - model) * w;
        total += w;
    }
    *centre = believed.translation.vector + moved / total;
    Ok(())
}

/// Images of robot `robot`'s cues, for fitting view parameters by hand: the robot is
/// moved (in joint space, on the simulator) to each of `configurations` in turn and held
/// still for `frames` camera frames at each. One [`CueLook`] per exposure and camera
/// (its image's weight 1): the robot's unique cues with the nominal kinematics' points,
/// its dots and non-unique cues' points, and the other bodies' unique cues seen.
pub fn sample_images(
    cell: &Cell,
    robot: &str,
    configurations: &[DVector<f64>],
    sim: &mut Simulator,
    frames: usize,
) -> Result<Vec<CueLook>> {
    crate::bounds::Range::closed(1.0, 100.0, "").check("samples `frames`", frames as f64)?;
    let r = cell.robot(robot)?;
    let index = cell.robots.iter().position(|x| x.name == robot);
    let sensors = cell.sensors();
    let arm_cues: Vec<usize> = (0..sensors.cues.len())
        .filter(|&k| cell.robot_of_link(sensors.cues[k].link) == index)
        .collect();
    let last = arm_cues.first().map_or(0, |&k| sensors.cues[k].link);
    let mut d = Driver {
        cell,
        arm: Arm {
            name: robot.into(),
            link: last,
            point: Vector3::zeros(),
            q: r.q_indices.clone(),
            v: r.v_indices.clone(),
        },
        ball_cues: (0..sensors.cues.len())
            .filter(|k| !arm_cues.contains(k))
            .collect(),
        arm_cues,
        sensors,
        data: Data::new(&cell.model),
        v: DVector::zeros(cell.model.nv()),
        q: DVector::zeros(cell.model.nq()),
    };
    let mut out = Vec::new();
    for (i, q) in configurations.iter().enumerate() {
        if q.len() != cell.model.nq() {
            return Err(Error::Invalid(format!(
                "samples: configuration {i} has {} coordinates, the cell {}",
                q.len(),
                cell.model.nq()
            )));
        }
        d.move_joints(sim, q, 20.0)?;
        for e in d.look(sim, frames)? {
            out.push(CueLook {
                camera: e.camera,
                time: e.time,
                image: e.image,
                cues: e.arm,
                others: e.ball.iter().map(|&(b, px)| (d.ball_cues[b], px)).collect(),
            });
        }
    }
    Ok(out)
}

/// Each view-parameter camera's parameters for the robot of `looks` (from
/// [`sample_images`]) by the staged estimate: unique cues, then the labelled dots
/// (`gate` px), each image weighted by `weighting` (distance of its unique cues' centroid,
/// age from the newest image), flattened about the weighted centroid of the samples when
/// the camera's distance is known. `None` for a camera that saw fewer than 4 unique cues.
pub fn estimate_views(
    cell: &Cell,
    looks: &[CueLook],
    gate: f64,
    weighting: &Weighting,
) -> Result<Vec<Option<StagedEstimate>>> {
    weighting.check()?;
    let sensors = cell.sensors();
    let newest = looks.iter().map(|l| l.time).fold(f64::MIN, f64::max);
    let mut out = Vec::new();
    for (k, cam) in sensors.view_cameras.iter().enumerate() {
        let mut images = Vec::new();
        let (mut centroid, mut total) = (Vector3::zeros(), 0.0);
        for l in looks
            .iter()
            .filter(|l| l.camera == k && !l.image.unique.is_empty())
        {
            let n = l.image.unique.len() as f64;
            let at = l.image.unique.iter().map(|s| s.0).sum::<Vector3<f64>>() / n;
            let weight = weighting.weight(&at, newest - l.time);
            centroid += at * weight;
            total += weight;
            images.push(CueImage {
                weight,
                ..l.image.clone()
            });
        }
        if images.iter().map(|i| i.unique.len()).sum::<usize>() < 4 || total <= 0.0 {
            out.push(None);
            continue;
        }
        let flat = cam.distance.map(|distance| Flattening {
            distance,
            principal: Vector2::new(f64::from(cam.width) / 2.0, f64::from(cam.height) / 2.0),
            reference: centroid / total,
        });
        let e = estimate_staged(&images, gate, None, flat.as_ref())
            .map_err(|e| Error::Invalid(format!("csm camera `{}`: {e}", cam.name)))?;
        out.push(Some(e));
    }
    Ok(out)
}
