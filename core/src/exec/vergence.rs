//! Eye-vergence visual servoing (after *6-dof Eye-Vergence Visual Servoing by 1-step GA
//! Pose Tracking*): a hand carrying a stereo head follows a moving target at a fixed
//! relation, its pose tracked by the 1-step GA in the images the cameras take, while the
//! cameras' own joints keep the target centred in both images, faster than the arm can.
//!
//! Every frame (30 Hz by default) the simulator renders both cameras' images at their
//! poses at the exposure (the kinematics of the moving arm and camera joints at that
//! instant), and the tracker runs one generation on them: the executor sees images, not
//! poses. Between frames the controllers run at the control rate:
//!
//! - the hand: PD on the position and quaternion errors of the hand against where the
//!   estimate puts the desired hand (the paper's eqs. 2–3), `ṙ_d = K_Pp r + K_Vp ṙ`,
//!   `ω_d = K_Po ᵂε + K_Vo ω`, resolved by the priority stack (the hand above a posture
//!   task for the arm's seventh degree of freedom) over the arm joints only;
//! - the eyes: the gaze tasks of both cameras on the estimated target at a higher gain,
//!   over the camera joints only, with the arm's motion fed forward; with fixed cameras
//!   they stay where they converged on the target at the start.
//!
//! The arm is not a perfect velocity source: each joint follows its command through a
//! first-order lag (time constant [`VergenceOptions::lag`]), the cameras' joints through
//! a shorter one, which is what makes the eyes worth having. The gazing point is where
//! the two optical axes meet (in least squares).

use crate::cell::Cell;
use crate::control::task::{Measure, Task, TaskKind, Value};
use crate::control::{solve_nullspace, Damping, Level};
use crate::math::{fit_sinusoid, quaternion_error_world};
use crate::model::{forward_kinematics, frame_jacobian, Anchor, Data, ReferenceFrame};
use crate::vision::blobs::nearest_point;
use crate::vision::ga::{Estimate, PoseTracker, TrackerOptions};
use crate::vision::render::{Backdrop, Ball, ColourClass, ColourMap, Image, Renderer, Rgb};
use crate::vision::tracking::{views, MarkerModel, MarkerSphere, Sampling};
use crate::vision::Pinhole;
use crate::{Error, Result};
use nalgebra::{DMatrix, DVector, Isometry3, Point3, Vector3};

/// A marker of coloured spheres, as the cameras see it.
#[derive(Debug, Clone, PartialEq)]
pub struct Marker {
    /// The spheres (centre in the marker's frame, radius, colour index).
    pub spheres: Vec<MarkerSphere>,
    /// The albedo of each colour index.
    pub colours: Vec<Rgb>,
}

impl Marker {
    /// The marker of the experiments: a red sphere of 20 mm at the origin, a green one of
    /// 15 mm 60 mm along x, and a blue one of 15 mm 50 mm along y and raised 40 mm along
    /// z, towards the cameras. Three spheres in one plane facing the cameras show a tilt
    /// only by the depths it changes (a pixel of disparity is 5 mm at 545 mm): the
    /// tracker's tilt wandered by tens of degrees, and the hand that follows it with it.
    /// Raised, the blue sphere moves across the images when the marker tilts.
    pub fn three_spheres() -> Marker {
        let s = |x: f64, y: f64, z: f64, r: f64, colour| MarkerSphere {
            centre: Vector3::new(x, y, z),
            radius: r,
            colour,
        };
        Marker {
            spheres: vec![
                s(0.0, 0.0, 0.0, 0.020, 0),
                s(0.060, 0.0, 0.0, 0.015, 1),
                s(0.0, 0.050, 0.040, 0.015, 2),
            ],
            colours: vec![[220, 40, 40], [40, 200, 40], [40, 70, 230]],
        }
    }

    /// Fails on no sphere, a radius that is not positive, a centre that is not finite, or
    /// a colour index without a colour.
    pub fn check(&self) -> Result<()> {
        if self.spheres.is_empty() {
            return Err(Error::Invalid("marker: no sphere".into()));
        }
        for (k, s) in self.spheres.iter().enumerate() {
            if !(s.radius.is_finite() && s.radius > 0.0 && s.centre.iter().all(|x| x.is_finite())) {
                return Err(Error::Invalid(format!(
                    "marker: sphere {k} needs a finite centre and a positive radius"
                )));
            }
            if s.colour >= self.colours.len() {
                return Err(Error::Invalid(format!(
                    "marker: sphere {k} has colour {} of {}",
                    s.colour,
                    self.colours.len()
                )));
            }
        }
        Ok(())
    }

    /// The balls at marker pose `pose`.
    pub fn balls(&self, pose: &Isometry3<f64>) -> Vec<Ball> {
        self.spheres
            .iter()
            .map(|s| Ball {
                centre: pose * Point3::from(s.centre),
                radius: s.radius,
                colour: self.colours[s.colour],
            })
            .collect()
    }
}

/// The experiment's settings.
#[derive(Debug, Clone, PartialEq)]
pub struct VergenceOptions {
    /// The robot, by name in the cell.
    pub robot: String,
    /// Its hand frame E (a link of the robot, before the camera joints).
    pub hand: String,
    /// The left and right camera frames (optical frames: z out of the lens).
    pub cameras: [String; 2],
    /// The camera joints (the pans and the common tilt); the rest of the robot's joints
    /// are the arm.
    pub eye_joints: Vec<String>,
    /// The cameras' lens.
    pub lens: Pinhole,
    /// The marker's pose in the desired hand frame, `ᴱᵈT_M`.
    pub relation: Isometry3<f64>,
    /// Eye-vergence (`false`: the cameras stay where they converged at the start).
    pub vergence: bool,
    /// How long it runs (s).
    pub duration: f64,
    /// Control rate (Hz).
    pub rate: f64,
    /// Frame rate of the cameras (Hz): one tracker generation a frame.
    pub fps: f64,
    /// Time constant of the arm joints' velocity lag (s).
    pub lag: f64,
    /// Time constant of the camera joints' velocity lag (s).
    pub eye_lag: f64,
    /// Hand gains `(K_Pp, K_Vp, K_Po, K_Vo)` of eqs. 2–3.
    pub hand_gains: [f64; 4],
    /// Time constants of the first-order filters of the estimate's position and
    /// orientation the hand follows (s; 0: the raw estimate). The eyes look at the raw
    /// estimate. Orientation is filtered harder: it is the tracker's weakest component
    /// and the relation's lever arm multiplies it.
    pub smoothing: [f64; 2],
    /// Gain of the eyes' gaze tasks (1/s).
    pub eye_gain: f64,
    /// Gain of the arm's posture task, under the hand (1/s).
    pub posture_gain: f64,
    /// The tracker.
    pub tracker: TrackerOptions,
    /// The scene behind the marker and the pixel noise.
    pub backdrop: Backdrop,
    /// The marker.
    pub marker: Marker,
}

impl Default for VergenceOptions {
    fn default() -> Self {
        VergenceOptions {
            robot: "panda".into(),
            hand: "stereo_head".into(),
            cameras: ["left_camera".into(), "right_camera".into()],
            eye_joints: vec!["stereo_tilt".into(), "left_pan".into(), "right_pan".into()],
            lens: Pinhole {
                fx: 600.0,
                fy: 600.0,
                cx: 320.0,
                cy: 240.0,
                width: 640,
                height: 480,
            },
            relation: Isometry3::translation(0.0, 0.0, 0.595),
            vergence: true,
            duration: 60.0,
            rate: 250.0,
            fps: 30.0,
            lag: 0.15,
            eye_lag: 0.01,
            hand_gains: [2.0, 0.3, 4.0, 0.3],
            smoothing: [0.1, 1.0],
            eye_gain: 20.0,
            posture_gain: 1.0,
            tracker: TrackerOptions::default(),
            backdrop: Backdrop::default(),
            marker: Marker::three_spheres(),
        }
    }
}

impl VergenceOptions {
    /// Fails on a figure out of its range, naming it.
    pub fn check(&self) -> Result<()> {
        let positive = [
            ("duration", self.duration),
            ("rate", self.rate),
            ("fps", self.fps),
            ("lag", self.lag),
            ("eye_lag", self.eye_lag),
            ("eye_gain", self.eye_gain),
        ];
        for (name, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(Error::Invalid(format!(
                    "eye-vergence: {name} must be positive, got {v}"
                )));
            }
        }
        if self.duration > 3600.0 {
            return Err(Error::Invalid(format!(
                "eye-vergence: duration must be at most 3600 s, got {}",
                self.duration
            )));
        }
        if self.fps > self.rate {
            return Err(Error::Invalid(format!(
                "eye-vergence: fps ({}) above the control rate ({})",
                self.fps, self.rate
            )));
        }
        if self.rate > 10_000.0 {
            return Err(Error::Invalid(format!(
                "eye-vergence: rate must be at most 10000 Hz, got {}",
                self.rate
            )));
        }
        for (k, g) in self
            .hand_gains
            .iter()
            .chain([&self.posture_gain])
            .chain(&self.smoothing)
            .enumerate()
        {
            if !(g.is_finite() && *g >= 0.0) {
                return Err(Error::Invalid(format!(
                    "eye-vergence: gain {k} must be finite and non-negative, got {g}"
                )));
            }
        }
        self.lens.check()?;
        self.backdrop.check()?;
        self.tracker.check()?;
        self.marker.check()
    }
}

/// One frame of a run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VergenceSample {
    /// Time of the exposure (s).
    pub time: f64,
    /// The target's true pose.
    pub target: Isometry3<f64>,
    /// The tracker's estimate and its fitness.
    pub estimate: Estimate,
    /// Where the hand puts the target: the hand's pose times the desired relation (the
    /// end effector's position, as compared with the target's).
    pub hand: Vector3<f64>,
    /// The gazing point (`None` when the axes are parallel).
    pub gaze: Option<Vector3<f64>>,
    /// The camera joints (as in [`VergenceOptions::eye_joints`]).
    pub eyes: [f64; 3],
}

/// A run: its frames.
#[derive(Debug, Clone, PartialEq)]
pub struct VergenceRun {
    /// Every frame.
    pub samples: Vec<VergenceSample>,
    /// Whether the cameras verged.
    pub vergence: bool,
}

/// A signal's frequency response against the target's.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Response {
    /// `20 log10(B/A)` (dB).
    pub gain_db: f64,
    /// Its lag behind the target (s).
    pub delay: f64,
}

/// What a run measured after the transient.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VergenceReport {
    /// The target's amplitude along the axis (m).
    pub amplitude: f64,
    /// The end effector's response.
    pub hand: Response,
    /// The gazing point's response.
    pub gaze: Response,
    /// The tracker's RMS position error (m).
    pub position_rms: f64,
    /// Its RMS orientation error (rad).
    pub orientation_rms: f64,
    /// Its largest position error (m).
    pub worst: f64,
}

impl VergenceRun {
    /// The direction the target moved along most: the principal axis of its positions
    /// (the eigenvector of their covariance with the largest eigenvalue).
    pub fn motion_axis(&self) -> Result<Vector3<f64>> {
        let n = self.samples.len() as f64;
        if n < 2.0 {
            return Err(Error::Invalid("eye-vergence: fewer than two frames".into()));
        }
        let mean = self
            .samples
            .iter()
            .map(|s| s.target.translation.vector)
            .sum::<Vector3<f64>>()
            / n;
        let mut c = nalgebra::Matrix3::zeros();
        for s in &self.samples {
            let d = s.target.translation.vector - mean;
            c += d * d.transpose();
        }
        let eig = c.symmetric_eigen();
        let k = eig.eigenvalues.imax();
        if eig.eigenvalues[k].is_nan() || eig.eigenvalues[k] <= 0.0 {
            return Err(Error::Invalid(
                "eye-vergence: the target did not move".into(),
            ));
        }
        Ok(eig.eigenvectors.column(k).into_owned())
    }

    /// The frequency responses along `axis` at `omega` (rad/s) and the tracker's errors,
    /// from the frames after `settle` seconds.
    pub fn report(&self, axis: &Vector3<f64>, omega: f64, settle: f64) -> Result<VergenceReport> {
        let axis = axis
            .try_normalize(1e-12)
            .ok_or_else(|| Error::Invalid("eye-vergence report: the axis is zero".into()))?;
        let kept: Vec<&VergenceSample> = self.samples.iter().filter(|s| s.time >= settle).collect();
        let fit = |f: &dyn Fn(&VergenceSample) -> Option<f64>, what: &str| {
            let xs: Vec<(f64, f64)> = kept
                .iter()
                .filter_map(|s| f(s).map(|x| (s.time, x)))
                .collect();
            fit_sinusoid(&xs, omega).ok_or_else(|| {
                Error::Invalid(format!(
                    "eye-vergence report: no sinusoid at ω = {omega} in the {what} ({} frames)",
                    xs.len()
                ))
            })
        };
        let target = fit(&|s| Some(axis.dot(&s.target.translation.vector)), "target")?;
        let hand = fit(&|s| Some(axis.dot(&s.hand)), "end effector")?;
        let gaze = fit(&|s| s.gaze.map(|g| axis.dot(&g)), "gazing point")?;
        // A delay is a phase over ω: the difference of two is taken back into a period
        // centred on zero.
        let period = std::f64::consts::TAU / omega;
        let response = |s: crate::math::Sinusoid| Response {
            gain_db: 20.0 * (s.amplitude / target.amplitude).log10(),
            delay: (s.delay - target.delay + 0.5 * period).rem_euclid(period) - 0.5 * period,
        };
        let n = kept.len().max(1) as f64;
        let (mut p2, mut r2, mut worst) = (0.0, 0.0, 0.0f64);
        for s in &kept {
            let d = (s.estimate.pose.translation.vector - s.target.translation.vector).norm();
            let a = s.estimate.pose.rotation.angle_to(&s.target.rotation);
            p2 += d * d;
            r2 += a * a;
            worst = worst.max(d);
        }
        Ok(VergenceReport {
            amplitude: target.amplitude,
            hand: response(hand),
            gaze: response(gaze),
            position_rms: (p2 / n).sqrt(),
            orientation_rms: (r2 / n).sqrt(),
            worst,
        })
    }
}

/// Where things are in the model.
struct Rig {
    hand: usize,
    cameras: [usize; 2],
    /// (q index, v index) of the arm's and the eyes' joints.
    arm: Vec<(usize, usize)>,
    eyes: Vec<(usize, usize)>,
}

fn rig(cell: &Cell, o: &VergenceOptions) -> Result<Rig> {
    let robot = cell.robot(&o.robot)?;
    let link = |name: &str| cell.model.link_id(&format!("{}/{name}", o.robot));
    let hand = link(&o.hand)?;
    let cameras = [link(&o.cameras[0])?, link(&o.cameras[1])?];
    if o.eye_joints.len() != 3 {
        return Err(Error::Invalid(format!(
            "eye-vergence: three camera joints (the tilt and two pans), got {}",
            o.eye_joints.len()
        )));
    }
    let mut eyes = Vec::new();
    for name in &o.eye_joints {
        let k = robot
            .q_names
            .iter()
            .position(|n| n == name)
            .ok_or_else(|| {
                Error::unknown(
                    "camera joint",
                    name,
                    robot.q_names.iter().map(|s| s.as_str()),
                )
            })?;
        eyes.push((robot.q_indices[k], robot.v_indices[k]));
    }
    let gripper = &robot.gripper_coordinates;
    let arm: Vec<(usize, usize)> = robot
        .q_indices
        .iter()
        .zip(&robot.v_indices)
        .filter(|(q, _)| !eyes.iter().any(|e| e.0 == **q) && !gripper.contains(q))
        .map(|(&q, &v)| (q, v))
        .collect();
    Ok(Rig {
        hand,
        cameras,
        arm,
        eyes,
    })
}

/// The gaze task of camera `camera` on a world point.
fn gaze(camera: usize, point: &Vector3<f64>) -> Task {
    Task {
        name: "gaze".into(),
        kind: TaskKind::Gaze {
            camera: Anchor {
                link: camera,
                offset: Isometry3::identity(),
            },
            point: Anchor {
                link: 0,
                offset: Isometry3::translation(point.x, point.y, point.z),
            },
        },
        gain: 1.0,
        measure: Measure::Model,
    }
}

/// The columns `cols` of `m`.
fn columns(m: &DMatrix<f64>, cols: &[(usize, usize)]) -> DMatrix<f64> {
    DMatrix::from_fn(m.nrows(), cols.len(), |r, c| m[(r, cols[c].1)])
}

/// The eyes' joint velocities that drive both gaze errors to zero at `gain`, the arm's
/// velocity `arm_v` (over the arm's columns) fed forward.
fn eye_velocity(
    cell: &Cell,
    data: &mut Data,
    q: &DVector<f64>,
    rig: &Rig,
    point: &Vector3<f64>,
    gain: f64,
    arm_v: &DVector<f64>,
) -> DVector<f64> {
    let n = rig.eyes.len();
    let mut j = DMatrix::zeros(4, n);
    let mut target = DVector::zeros(4);
    for (k, &cam) in rig.cameras.iter().enumerate() {
        let task = gaze(cam, point);
        let e = match task.value(data, q) {
            Value::Vector(v) => v,
            Value::Pose(_) => DVector::zeros(2),
        };
        let jac = task.jacobian(&cell.model, data);
        let je = columns(&jac, &rig.eyes);
        let ja = columns(&jac, &rig.arm);
        let drift = ja * arm_v;
        for r in 0..2 {
            for c in 0..n {
                j[(2 * k + r, c)] = je[(r, c)];
            }
            target[2 * k + r] = -gain * e[r] - drift[r];
        }
    }
    solve_nullspace(
        &[Level {
            jacobian: j,
            target,
        }],
        n,
        Damping {
            mu0: 0.05,
            sigma0: 0.1,
        },
    )
}

/// The gazing point: the least-squares meeting point of both optical axes.
fn gazing_point(data: &Data, rig: &Rig) -> Option<Vector3<f64>> {
    let lines: Vec<(Vector3<f64>, Vector3<f64>)> = rig
        .cameras
        .iter()
        .map(|&c| {
            let p = data.link_poses[c];
            (p.translation.vector, p.rotation * Vector3::z())
        })
        .collect();
    nearest_point(&lines).map(|p| p.coords)
}

/// Moves the arm joints of `q` (damped Newton steps through the stack, the rest still)
/// until the hand is at `goal`: within 0.1 mm and 1 mrad, or an error saying how far it
/// stayed.
fn reach(
    cell: &Cell,
    data: &mut Data,
    q: &mut DVector<f64>,
    rig: &Rig,
    goal: &Isometry3<f64>,
) -> Result<()> {
    let model = &cell.model;
    let (lower, upper) = (model.lower_limits(), model.upper_limits());
    let mut err = (f64::INFINITY, f64::INFINITY);
    for _ in 0..500 {
        forward_kinematics(model, data, q);
        let pose = data.link_poses[rig.hand];
        let dp = goal.translation.vector - pose.translation.vector;
        let dr = crate::math::log_so3(&(goal.rotation * pose.rotation.inverse()));
        err = (dp.norm(), dr.norm());
        if err.0 < 1e-4 && err.1 < 1e-3 {
            return Ok(());
        }
        frame_jacobian(model, data, rig.hand, ReferenceFrame::LocalWorldAligned);
        let jac = DMatrix::from_fn(6, model.nv(), |r, c| data.jacobian[(r, c)]);
        let step = solve_nullspace(
            &[Level {
                jacobian: columns(&jac, &rig.arm),
                target: DVector::from_iterator(6, dp.iter().chain(dr.iter()).map(|x| 0.5 * x)),
            }],
            rig.arm.len(),
            Damping {
                mu0: 0.05,
                sigma0: 0.05,
            },
        );
        for (k, &(qi, _)) in rig.arm.iter().enumerate() {
            q[qi] = (q[qi] + step[k]).clamp(lower[qi], upper[qi]);
        }
    }
    Err(Error::Invalid(format!(
        "eye-vergence: the hand cannot reach its start at the desired relation to the target \
         (still {:.1} mm and {:.2}° away)",
        err.0 * 1000.0,
        err.1.to_degrees()
    )))
}

/// Runs the experiment: the hand first brought from `q0` to the desired relation with
/// the target's start pose and the camera joints converged on it, the target at
/// `target(t)`, the tracker starting at the target's start pose. `q0`'s arm joints are the
/// posture the redundancy is resolved towards.
pub fn servo(
    cell: &Cell,
    q0: &DVector<f64>,
    options: &VergenceOptions,
    target: &mut dyn FnMut(f64) -> Result<Isometry3<f64>>,
) -> Result<VergenceRun> {
    options.check()?;
    if q0.len() != cell.model.nq() {
        return Err(Error::Dimension {
            what: "eye-vergence start configuration".into(),
            expected: cell.model.nq(),
            got: q0.len(),
        });
    }
    if cell.model.link_moves(0) {
        return Err(Error::Invalid(
            "eye-vergence: the cell's root link moves".into(),
        ));
    }
    let rig = rig(cell, options)?;
    let model = &cell.model;
    let mut data = Data::new(model);
    let renderer = Renderer::new(options.lens, options.backdrop.clone())?;
    let marker =
        MarkerModel::spheres_sampled(options.marker.spheres.clone(), &Sampling::tracking());
    let classes: Vec<ColourClass> = options
        .marker
        .colours
        .iter()
        .map(|&c| ColourClass::of(c))
        .collect();
    let start = checked(target(0.0)?, 0.0)?;
    let mut tracker = PoseTracker::new(marker.clone(), options.tracker.clone(), &start)?;

    let dt = 1.0 / options.rate;
    let mut q = q0.clone();
    reach(
        cell,
        &mut data,
        &mut q,
        &rig,
        &(start * options.relation.inverse()),
    )?;
    // The eyes converge on the target's start, the arm still.
    let still = DVector::zeros(rig.arm.len());
    for _ in 0..2000 {
        forward_kinematics(model, &mut data, &q);
        let v = eye_velocity(
            cell,
            &mut data,
            &q,
            &rig,
            &start.translation.vector,
            20.0,
            &still,
        );
        for (k, &(qi, _)) in rig.eyes.iter().enumerate() {
            q[qi] += v[k] * 0.005;
        }
        if v.norm() < 1e-9 {
            break;
        }
    }
    let q_posture: Vec<f64> = rig.arm.iter().map(|&(qi, _)| q0[qi]).collect();
    let lower = model.lower_limits();
    let upper = model.upper_limits();
    let vmax = model.velocity_limits();

    let mut arm_v: DVector<f64> = DVector::zeros(rig.arm.len());
    let mut eye_v: DVector<f64> = DVector::zeros(rig.eyes.len());
    let mut images = [Image::new(1, 1), Image::new(1, 1)];
    let mut samples = Vec::new();
    let [kpp, kvp, kpo, kvo] = options.hand_gains;
    let mut desired_v = (Vector3::zeros(), Vector3::zeros());
    let mut smoothed: Option<Isometry3<f64>> = None;
    let mut estimate_point = start.translation.vector;
    let steps = (options.duration * options.rate).round() as usize;
    let frame_every = options.rate / options.fps;
    let mut frame = 0u64;
    for step in 0..=steps {
        let t = step as f64 * dt;
        forward_kinematics(model, &mut data, &q);
        // Frame k is exposed at the first tick at or after k/fps (to a rounding).
        if step as f64 >= frame as f64 * frame_every - 1e-9 {
            let truth = checked(target(t)?, t)?;
            let balls = options.marker.balls(&truth);
            let poses = rig.cameras.map(|c| data.link_poses[c]);
            for (pose, image) in poses.iter().zip(images.iter_mut()) {
                renderer.render(pose, &balls, frame, image);
            }
            frame += 1;
            let maps = [0, 1].map(|i| ColourMap::new(&images[i], &classes));
            let seen = views(&poses, options.lens, &maps);
            let estimate = tracker.step(&seen);
            // The hand follows the estimate smoothed: the relation's lever arm (the hand
            // ~0.6 m from the marker) turns every degree of orientation noise into 10 mm
            // of hand motion.
            let [tp, to] = options.smoothing;
            let (ap, ao) = (
                1.0 / (1.0 + options.fps * tp),
                1.0 / (1.0 + options.fps * to),
            );
            let smooth = match smoothed {
                Some(s) => Isometry3::from_parts(
                    nalgebra::Translation3::from(
                        s.translation
                            .vector
                            .lerp(&estimate.pose.translation.vector, ap),
                    ),
                    s.rotation.slerp(&estimate.pose.rotation, ao),
                ),
                None => estimate.pose,
            };
            if let Some(last) = smoothed {
                let fps = options.fps;
                let dv = (smooth.translation.vector - last.translation.vector) * fps;
                let dw = crate::math::log_so3(&(smooth.rotation * last.rotation.inverse())) * fps;
                desired_v = (0.5 * desired_v.0 + 0.5 * dv, 0.5 * desired_v.1 + 0.5 * dw);
            }
            smoothed = Some(smooth);
            estimate_point = estimate.pose.translation.vector;
            let hand = data.link_poses[rig.hand] * options.relation;
            samples.push(VergenceSample {
                time: t,
                target: truth,
                estimate,
                hand: hand.translation.vector,
                gaze: gazing_point(&data, &rig),
                eyes: [0, 1, 2].map(|k| q[rig.eyes[k].0]),
            });
        }
        if step == steps {
            break;
        }
        // The hand (eqs. 2–3), world axes at the hand's origin. Its desired orientation is
        // the estimate's times the relation's; its desired position keeps the marker where
        // the relation has it in the hand's own frame, so that an error of the estimated
        // orientation turns the hand about the marker rather than throwing it sideways by
        // the relation's lever arm (the two agree once the hand has turned).
        let pose_e = data.link_poses[rig.hand];
        let marker = smoothed.unwrap_or(start);
        let hand_d = Isometry3::from_parts(
            nalgebra::Translation3::from(
                marker.translation.vector - pose_e.rotation * options.relation.translation.vector,
            ),
            marker.rotation * options.relation.rotation.inverse(),
        );
        frame_jacobian(
            model,
            &mut data,
            rig.hand,
            ReferenceFrame::LocalWorldAligned,
        );
        let jac = DMatrix::from_fn(6, model.nv(), |r, c| data.jacobian[(r, c)]);
        let j_arm = columns(&jac, &rig.arm);
        let twist = &j_arm * &arm_v;
        let v_e = Vector3::new(twist[0], twist[1], twist[2]);
        let w_e = Vector3::new(twist[3], twist[4], twist[5]);
        let r = hand_d.translation.vector - pose_e.translation.vector;
        let eps = quaternion_error_world(&pose_e.rotation, &hand_d.rotation);
        let v_d = r * kpp + (desired_v.0 - v_e) * kvp;
        let w_d = eps * kpo + (desired_v.1 - w_e) * kvo;
        let hand_level = Level {
            jacobian: j_arm,
            target: DVector::from_iterator(6, v_d.iter().chain(w_d.iter()).copied()),
        };
        let posture = Level {
            jacobian: DMatrix::identity(rig.arm.len(), rig.arm.len()),
            target: DVector::from_iterator(
                rig.arm.len(),
                rig.arm
                    .iter()
                    .zip(&q_posture)
                    .map(|(&(qi, _), &q0)| options.posture_gain * (q0 - q[qi])),
            ),
        };
        let arm_cmd = solve_nullspace(
            &[hand_level, posture],
            rig.arm.len(),
            Damping {
                mu0: 0.05,
                sigma0: 0.05,
            },
        );
        let eye_cmd = if options.vergence {
            eye_velocity(
                cell,
                &mut data,
                &q,
                &rig,
                &estimate_point,
                options.eye_gain,
                &arm_v,
            )
        } else {
            DVector::zeros(rig.eyes.len())
        };
        // The joints follow their commands through their lags, within their limits.
        let a_arm = dt / (options.lag + dt);
        let a_eye = dt / (options.eye_lag + dt);
        for (k, &(qi, vi)) in rig.arm.iter().enumerate() {
            let cmd = arm_cmd[k].clamp(-vmax[vi], vmax[vi]);
            arm_v[k] += a_arm * (cmd - arm_v[k]);
            q[qi] = (q[qi] + arm_v[k] * dt).clamp(lower[qi], upper[qi]);
        }
        for (k, &(qi, vi)) in rig.eyes.iter().enumerate() {
            let cmd = eye_cmd[k].clamp(-vmax[vi], vmax[vi]);
            eye_v[k] += a_eye * (cmd - eye_v[k]);
            q[qi] = (q[qi] + eye_v[k] * dt).clamp(lower[qi], upper[qi]);
        }
        if !q.iter().all(|x| x.is_finite()) {
            return Err(Error::Invalid(format!(
                "eye-vergence: the configuration diverged at t = {t:.3} s"
            )));
        }
    }
    Ok(VergenceRun {
        samples,
        vergence: options.vergence,
    })
}

fn checked(pose: Isometry3<f64>, t: f64) -> Result<Isometry3<f64>> {
    let ok = pose.translation.vector.iter().all(|x| x.is_finite())
        && pose.rotation.coords.iter().all(|x| x.is_finite());
    if ok {
        Ok(pose)
    } else {
        Err(Error::Invalid(format!(
            "eye-vergence: the target's pose at t = {t} s is not finite"
        )))
    }
}
