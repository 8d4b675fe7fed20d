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

pub mod record;

pub use record::{VergenceFrame, VergenceRecordOptions, VergenceRecording};

use super::{Backend, BackendError, CameraImage, Cameras, GripCommand, GroundTruth, Robot};
use crate::cell::Cell;
use crate::control::task::{Measure, Task, TaskKind, Value};
use crate::control::{solve_nullspace, Damping, Level};
use crate::math::{fit_sinusoid, quaternion_error_world};
use crate::model::{forward_kinematics, frame_jacobian, Anchor, Data, ReferenceFrame};
use crate::vision::blobs::nearest_point;
use crate::vision::ga::{Estimate, PoseTracker, TrackerOptions};
use crate::vision::render::{Backdrop, Ball, ColourClass, ColourMap, Image, Renderer, Rgb, Solid};
use crate::vision::tracking::{views, MarkerModel, MarkerSolid, MarkerSphere, Sampling};
use crate::vision::Pinhole;
use crate::{Error, Result};
use nalgebra::{DMatrix, DVector, Isometry3, Point3, Vector3};

/// A marker of coloured spheres, as the cameras see it.
#[derive(Debug, Clone, PartialEq)]
pub struct Marker {
    /// The spheres (centre in the marker's frame, radius, colour index).
    pub spheres: Vec<MarkerSphere>,
    /// The convex solids (boxes, cylinders as prisms, hulls), in the marker's frame.
    pub solids: Vec<MarkerSolid>,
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
            solids: Vec::new(),
            colours: vec![[220, 40, 40], [40, 200, 40], [40, 70, 230]],
        }
    }

    /// Fails on no sphere, a radius that is not positive, a centre that is not finite, or
    /// a colour index without a colour.
    pub fn check(&self) -> Result<()> {
        if self.spheres.is_empty() && self.solids.is_empty() {
            return Err(Error::Invalid("marker: no sphere and no solid".into()));
        }
        for (k, s) in self.solids.iter().enumerate() {
            if s.colour >= self.colours.len() {
                return Err(Error::Invalid(format!(
                    "marker: solid {k} has colour {} of {}",
                    s.colour,
                    self.colours.len()
                )));
            }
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

    /// The marker of the collision shapes of `link` of `cell` and of the links fixed to
    /// it (its rigid body), all of `colour`, in the link's frame: boxes, cylinders (as prisms of 24
    /// faces) and meshes (their convex hulls) as solids, spheres as spheres.
    pub fn of_link(cell: &Cell, link: usize, colour: Rgb) -> Result<Marker> {
        let model = &cell.model;
        let name = model
            .links()
            .get(link)
            .map(|l| l.name.clone())
            .ok_or_else(|| Error::Invalid(format!("marker: no link {link} in the cell")))?;
        let mut m = Marker {
            spheres: Vec::new(),
            solids: Vec::new(),
            colours: vec![colour],
        };
        // The rigid body `link` is part of, in `link`'s frame.
        let (body, at) = model.rigid_root(link);
        for g in &model.geometries {
            let (root, offset) = model.rigid_root(g.link);
            if root != body {
                continue;
            }
            let pose = at.inverse() * offset * g.origin;
            let named =
                |e: Error| Error::Invalid(format!("marker of `{name}`, shape `{}`: {e}", g.name));
            match &g.spec {
                crate::model::ShapeSpec::Box { size } => m
                    .solids
                    .push(MarkerSolid::cuboid(*size, &pose, 0).map_err(named)?),
                crate::model::ShapeSpec::Cylinder { radius, length } => m
                    .solids
                    .push(MarkerSolid::cylinder(*radius, *length, 24, &pose, 0).map_err(named)?),
                crate::model::ShapeSpec::Sphere { radius } => m.spheres.push(MarkerSphere {
                    centre: pose.translation.vector,
                    radius: *radius,
                    colour: 0,
                }),
                crate::model::ShapeSpec::Mesh { .. } => {
                    let mesh = g.hull_triangles().ok_or_else(|| {
                        named(Error::Invalid("the mesh has no convex hull".into()))
                    })?;
                    let points: Vec<Vector3<f64>> = mesh
                        .vertices
                        .iter()
                        .map(|v| (pose * Point3::new(v[0], v[1], v[2])).coords)
                        .collect();
                    m.solids.push(MarkerSolid::hull(&points, 0).map_err(named)?);
                }
            }
        }
        if m.spheres.is_empty() && m.solids.is_empty() {
            return Err(Error::Invalid(format!(
                "marker: `{name}` has no collision shape to make a marker of"
            )));
        }
        m.check()?;
        Ok(m)
    }

    /// The solids at marker pose `pose`, to render.
    pub fn solids(&self, pose: &Isometry3<f64>) -> Vec<Solid> {
        self.solids
            .iter()
            .map(|s| s.placed(pose, self.colours[s.colour]))
            .collect()
    }

    /// The model the tracker scores: the spheres and the solids, sampled by `sampling`.
    pub fn model(&self, sampling: &Sampling) -> MarkerModel {
        MarkerModel::spheres_sampled(self.spheres.clone(), sampling)
            .with_solids(self.solids.clone())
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
    /// The target's true pose (from a backend with ground truth).
    pub target: Option<Isometry3<f64>>,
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
        let targets = self.targets()?;
        let mean = targets
            .iter()
            .map(|t| t.translation.vector)
            .sum::<Vector3<f64>>()
            / n;
        let mut c = nalgebra::Matrix3::zeros();
        for t in &targets {
            let d = t.translation.vector - mean;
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

    /// The target's true pose at every frame, or an error when the backend had no ground
    /// truth (a real robot: its responses are measured against the estimate instead,
    /// which this report does not do).
    pub fn targets(&self) -> Result<Vec<Isometry3<f64>>> {
        self.samples
            .iter()
            .map(|s| {
                s.target.ok_or_else(|| {
                    Error::Invalid(format!(
                        "eye-vergence report: no ground truth of the target at t = {:.3} s (the run was not on a simulator)",
                        s.time
                    ))
                })
            })
            .collect()
    }

    /// The frequency responses along `axis` at `omega` (rad/s) and the tracker's errors,
    /// from the frames after `settle` seconds.
    pub fn report(&self, axis: &Vector3<f64>, omega: f64, settle: f64) -> Result<VergenceReport> {
        let axis = axis
            .try_normalize(1e-12)
            .ok_or_else(|| Error::Invalid("eye-vergence report: the axis is zero".into()))?;
        let truth = self.targets()?;
        let kept: Vec<(&VergenceSample, Isometry3<f64>)> = self
            .samples
            .iter()
            .zip(truth)
            .filter(|(s, _)| s.time >= settle)
            .collect();
        let fit = |f: &dyn Fn(&VergenceSample, &Isometry3<f64>) -> Option<f64>, what: &str| {
            let xs: Vec<(f64, f64)> = kept
                .iter()
                .filter_map(|(s, t)| f(s, t).map(|x| (s.time, x)))
                .collect();
            fit_sinusoid(&xs, omega).ok_or_else(|| {
                Error::Invalid(format!(
                    "eye-vergence report: no sinusoid at ω = {omega} in the {what} ({} frames)",
                    xs.len()
                ))
            })
        };
        let target = fit(&|_, t| Some(axis.dot(&t.translation.vector)), "target")?;
        let hand = fit(&|s, _| Some(axis.dot(&s.hand)), "end effector")?;
        let gaze = fit(&|s, _| s.gaze.map(|g| axis.dot(&g)), "gazing point")?;
        // A delay is a phase over ω: the difference of two is taken back into a period
        // centred on zero.
        let period = std::f64::consts::TAU / omega;
        let response = |s: crate::math::Sinusoid| Response {
            gain_db: 20.0 * (s.amplitude / target.amplitude).log10(),
            delay: (s.delay - target.delay + 0.5 * period).rem_euclid(period) - 0.5 * period,
        };
        let n = kept.len().max(1) as f64;
        let (mut p2, mut r2, mut worst) = (0.0, 0.0, 0.0f64);
        for (s, t) in &kept {
            let d = (s.estimate.pose.translation.vector - t.translation.vector).norm();
            let a = s.estimate.pose.rotation.angle_to(&t.rotation);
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

/// Where the experiment starts: `q0` with the hand moved to the desired relation with the
/// target at `start` and the camera joints converged on it.
pub fn start_configuration(
    cell: &Cell,
    q0: &DVector<f64>,
    options: &VergenceOptions,
    start: &Isometry3<f64>,
) -> Result<DVector<f64>> {
    options.check()?;
    let rig = rig(cell, options)?;
    let model = &cell.model;
    let mut data = Data::new(model);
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
    Ok(q)
}

/// The experiment's simulator, a [`Backend`]: the robot's joints follow their velocity
/// commands through first-order lags (the arm's [`VergenceOptions::lag`], the cameras'
/// [`VergenceOptions::eye_lag`]) within their limits, and at every frame both cameras
/// take a picture of the marker at `target(t)` over the cluttered table, rendered at
/// their poses at the exposure. What the controller gets is the joint readings and the
/// pictures; the target's pose is its ground truth.
pub struct StereoSim<'a> {
    model: crate::model::Model,
    data: Data,
    q: DVector<f64>,
    /// Per joint (q index, v index, lag factor per period).
    joints: Vec<(usize, usize, f64)>,
    command: DVector<f64>,
    velocity: DVector<f64>,
    lower: DVector<f64>,
    upper: DVector<f64>,
    vmax: DVector<f64>,
    dt: f64,
    tick: u64,
    frame: u64,
    frame_every: f64,
    cameras: [usize; 2],
    renderer: Renderer,
    marker: Marker,
    target: &'a mut dyn FnMut(f64) -> Result<Isometry3<f64>>,
    truth: Isometry3<f64>,
    pending: Vec<CameraImage>,
    failure: Option<Error>,
}

impl<'a> StereoSim<'a> {
    /// The simulator at `q` (the cell's layout), the target on `target`; the first
    /// frame is exposed at once.
    pub fn new(
        cell: &Cell,
        q: &DVector<f64>,
        options: &VergenceOptions,
        target: &'a mut dyn FnMut(f64) -> Result<Isometry3<f64>>,
    ) -> Result<StereoSim<'a>> {
        options.check()?;
        cell.model.check_configuration(q)?;
        let rig = rig(cell, options)?;
        let dt = 1.0 / options.rate;
        let factor = |lag: f64| dt / (lag + dt);
        let joints = rig
            .arm
            .iter()
            .map(|&(qi, vi)| (qi, vi, factor(options.lag)))
            .chain(
                rig.eyes
                    .iter()
                    .map(|&(qi, vi)| (qi, vi, factor(options.eye_lag))),
            )
            .collect();
        let truth = checked(target(0.0)?, 0.0)?;
        let model = cell.model.clone();
        let mut sim = StereoSim {
            data: Data::new(&model),
            q: q.clone(),
            joints,
            command: DVector::zeros(model.nv()),
            velocity: DVector::zeros(model.nv()),
            lower: model.lower_limits(),
            upper: model.upper_limits(),
            vmax: model.velocity_limits(),
            dt,
            tick: 0,
            frame: 0,
            frame_every: options.rate / options.fps,
            cameras: rig.cameras,
            renderer: Renderer::new(options.lens, options.backdrop.clone())?,
            marker: options.marker.clone(),
            target,
            truth,
            pending: Vec::new(),
            failure: None,
            model,
        };
        sim.expose();
        Ok(sim)
    }

    /// Why the target's path failed, if it did (the step that called it said only that
    /// it failed).
    pub fn failure(&mut self) -> Option<Error> {
        self.failure.take()
    }

    fn time(&self) -> f64 {
        self.tick as f64 * self.dt
    }

    /// Frame k is exposed at the first tick at or after k/fps (to a rounding).
    fn expose(&mut self) {
        if (self.tick as f64) < self.frame as f64 * self.frame_every - 1e-9 {
            return;
        }
        let t = self.time();
        forward_kinematics(&self.model, &mut self.data, &self.q);
        let balls = self.marker.balls(&self.truth);
        let solids = self.marker.solids(&self.truth);
        for &link in &self.cameras {
            let mut image = Image::new(1, 1);
            self.renderer.render_scene(
                &self.data.link_poses[link],
                &balls,
                &solids,
                self.frame,
                &mut image,
            );
            self.pending.push(CameraImage {
                link,
                exposure: t,
                image,
            });
        }
        self.frame += 1;
    }
}

impl Robot for StereoSim<'_> {
    fn read(&mut self, q: &mut DVector<f64>) -> std::result::Result<f64, BackendError> {
        if q.len() != self.q.len() {
            return Err(BackendError::Rejected(format!(
                "a state of {} coordinates read into {}",
                self.q.len(),
                q.len()
            )));
        }
        q.copy_from(&self.q);
        Ok(self.time())
    }

    fn command(&mut self, velocity: &DVector<f64>) -> std::result::Result<(), BackendError> {
        if velocity.len() != self.command.len() || velocity.iter().any(|v| !v.is_finite()) {
            return Err(BackendError::Rejected(
                "velocity command of the wrong size or not finite".into(),
            ));
        }
        self.command.copy_from(velocity);
        Ok(())
    }

    fn grip(&mut self, command: &GripCommand) -> std::result::Result<(), BackendError> {
        Err(BackendError::Gripper {
            gripper: command.gripper.clone(),
            action: if command.close { "close" } else { "open" },
            reason: "the eye-vergence simulator has no grippers".into(),
        })
    }

    fn stop(&mut self) {
        self.command.fill(0.0);
    }

    fn step(&mut self) -> std::result::Result<(), BackendError> {
        let dt = self.dt;
        for &(qi, vi, a) in &self.joints {
            let cmd = self.command[vi].clamp(-self.vmax[vi], self.vmax[vi]);
            self.velocity[vi] += a * (cmd - self.velocity[vi]);
            self.q[qi] =
                (self.q[qi] + self.velocity[vi] * dt).clamp(self.lower[qi], self.upper[qi]);
        }
        self.tick += 1;
        let t = self.time();
        match (self.target)(t).and_then(|p| checked(p, t)) {
            Ok(p) => self.truth = p,
            Err(e) => {
                let message = e.to_string();
                self.failure = Some(e);
                return Err(BackendError::Fault(format!(
                    "the target's path failed: {message}"
                )));
            }
        }
        self.expose();
        Ok(())
    }

    fn dt(&self) -> f64 {
        self.dt
    }
}

impl Cameras for StereoSim<'_> {
    fn observe(&mut self, _out: &mut Vec<crate::vision::TagCorners>) {}

    fn images(&mut self, out: &mut Vec<CameraImage>) {
        out.append(&mut self.pending);
    }
}

impl GroundTruth for StereoSim<'_> {
    fn truth(&self) -> (&crate::model::Model, DVector<f64>) {
        (&self.model, self.q.clone())
    }

    fn unseen(&mut self, _camera: usize, _link: usize) -> Vec<super::TagUnseen> {
        Vec::new()
    }

    fn target(&self) -> Option<Isometry3<f64>> {
        Some(self.truth)
    }
}

impl Backend for StereoSim<'_> {
    fn cameras(&mut self) -> Option<&mut dyn Cameras> {
        Some(self)
    }

    fn ground_truth(&mut self) -> Option<&mut dyn GroundTruth> {
        Some(self)
    }
}

/// Runs the experiment on its simulator ([`StereoSim`]): the hand first brought from
/// `q0` to the desired relation with the target's start pose and the camera joints
/// converged on it ([`start_configuration`]), the target at `target(t)`, the tracker
/// starting at the target's start pose. `q0`'s arm joints are the posture the
/// redundancy is resolved towards.
pub fn servo(
    cell: &Cell,
    q0: &DVector<f64>,
    options: &VergenceOptions,
    target: &mut dyn FnMut(f64) -> Result<Isometry3<f64>>,
) -> Result<VergenceRun> {
    servo_recorded(cell, q0, options, target, None)
}

/// As [`servo`], recording the run (images, the tracked model over them, the plots) when
/// `recording` is given.
pub fn servo_recorded(
    cell: &Cell,
    q0: &DVector<f64>,
    options: &VergenceOptions,
    target: &mut dyn FnMut(f64) -> Result<Isometry3<f64>>,
    recording: Option<&mut VergenceRecording>,
) -> Result<VergenceRun> {
    options.check()?;
    if q0.len() != cell.model.nq() {
        return Err(Error::Dimension {
            what: "eye-vergence start configuration".into(),
            expected: cell.model.nq(),
            got: q0.len(),
        });
    }
    let start = checked(target(0.0)?, 0.0)?;
    let q_start = start_configuration(cell, q0, options, &start)?;
    let mut sim = StereoSim::new(cell, &q_start, options, target)?;
    let run = run(cell, q0, options, &start, &mut sim, recording);
    match sim.failure() {
        Some(e) => Err(e),
        None => run,
    }
}

/// Runs the servo on `backend`, which reads the joints and streams both cameras'
/// pictures (a [`StereoSim`], or a robot with its camera driver): every stereo pair, one
/// tracker generation (the tracker starting at `guess`); every period, the hand's and the
/// eyes' commands. `q_posture`'s arm joints are the posture the redundancy is resolved
/// towards. A backend with ground truth gives the target's true pose to each frame.
pub fn run(
    cell: &Cell,
    q_posture: &DVector<f64>,
    options: &VergenceOptions,
    guess: &Isometry3<f64>,
    backend: &mut dyn Backend,
    mut recording: Option<&mut VergenceRecording>,
) -> Result<VergenceRun> {
    options.check()?;
    if cell.model.link_moves(0) {
        return Err(Error::Invalid(
            "eye-vergence: the cell's root link moves".into(),
        ));
    }
    if q_posture.len() != cell.model.nq() {
        return Err(Error::Dimension {
            what: "eye-vergence posture".into(),
            expected: cell.model.nq(),
            got: q_posture.len(),
        });
    }
    let link = |e: BackendError| Error::Invalid(format!("eye-vergence: {e}"));
    let rig = rig(cell, options)?;
    let model = &cell.model;
    let mut data = Data::new(model);
    let marker = options.marker.model(&Sampling::tracking());
    let classes: Vec<ColourClass> = options
        .marker
        .colours
        .iter()
        .map(|&c| ColourClass::of(c))
        .collect();
    let mut tracker = PoseTracker::new(marker.clone(), options.tracker.clone(), guess)?;

    let dt = backend.dt();
    let mut q = q_posture.clone();
    backend.read(&mut q).map_err(link)?;
    let mut q_last = q.clone();
    let q_posture: Vec<f64> = rig.arm.iter().map(|&(qi, _)| q_posture[qi]).collect();

    let mut arm_v: DVector<f64> = DVector::zeros(rig.arm.len());
    let mut command = DVector::zeros(model.nv());
    let mut arrived: Vec<CameraImage> = Vec::new();
    let mut pair: [Option<CameraImage>; 2] = [None, None];
    let mut samples = Vec::new();
    let [kpp, kvp, kpo, kvo] = options.hand_gains;
    let mut desired_v = (Vector3::zeros(), Vector3::zeros());
    let mut smoothed: Option<Isometry3<f64>> = None;
    let mut estimate_point = guess.translation.vector;
    let steps = (options.duration / dt).round() as usize;
    for step in 0..=steps {
        backend.read(&mut q).map_err(link)?;
        // The joints' velocities, from the readings.
        if step > 0 {
            for (k, &(qi, _)) in rig.arm.iter().enumerate() {
                arm_v[k] = (q[qi] - q_last[qi]) / dt;
            }
        }
        q_last.copy_from(&q);
        forward_kinematics(model, &mut data, &q);
        if let Some(cameras) = backend.cameras() {
            cameras.images(&mut arrived);
        }
        for image in arrived.drain(..) {
            if let Some(k) = rig.cameras.iter().position(|&c| c == image.link) {
                pair[k] = Some(image);
            }
        }
        // A pair is two pictures exposed within half a frame of each other.
        let ready = match &pair {
            [Some(a), Some(b)] => (a.exposure - b.exposure).abs() < 0.5 / options.fps,
            _ => false,
        };
        if ready {
            let [Some(left), Some(right)] = std::mem::take(&mut pair) else {
                unreachable!("both pictures are there")
            };
            let exposure = left.exposure.max(right.exposure);
            let poses = rig.cameras.map(|c| data.link_poses[c]);
            let maps = [
                ColourMap::new(&left.image, &classes),
                ColourMap::new(&right.image, &classes),
            ];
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
            let sample = VergenceSample {
                time: exposure,
                target: backend.ground_truth().and_then(|g| g.target()),
                estimate,
                hand: hand.translation.vector,
                gaze: gazing_point(&data, &rig),
                eyes: [0, 1, 2].map(|k| q[rig.eyes[k].0]),
            };
            if let Some(r) = recording.as_deref_mut() {
                r.frame(cell, &q, &sample, [&left, &right], &poses, options)?;
            }
            samples.push(sample);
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
        let marker = smoothed.unwrap_or(*guess);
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
        command.fill(0.0);
        for (k, &(_, vi)) in rig.arm.iter().enumerate() {
            command[vi] = arm_cmd[k];
        }
        for (k, &(_, vi)) in rig.eyes.iter().enumerate() {
            command[vi] = eye_cmd[k];
        }
        if !command.iter().all(|x| x.is_finite()) {
            backend.stop();
            return Err(Error::Invalid(format!(
                "eye-vergence: the commands diverged at t = {:.3} s",
                step as f64 * dt
            )));
        }
        backend.command(&command).map_err(link)?;
        backend.step().map_err(link)?;
    }
    backend.stop();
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
