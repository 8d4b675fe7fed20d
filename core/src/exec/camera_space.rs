//! Camera-space manipulation during a run: the view parameters of every (view-parameter
//! camera, robot) pair, refitted as images of the robot's unique cues arrive (each paired
//! with the robot's nominal kinematics at the exposure), and bodies located from their
//! own cues through them, in that robot's nominal frame. A camera-space relative task is
//! measured so: nothing about the cameras is calibrated, and the arm's kinematic errors
//! are in the parameters.

use crate::cell::Cell;
use crate::math::fit_rigid;
use crate::model::{forward_kinematics, Data, Model};
use crate::vision::csm::{
    estimate_staged, triangulate_flattened, CueImage, Flattening, ViewParameters, Weighting,
};
use crate::vision::{CueDetection, Sensors};
use nalgebra::{DVector, Isometry3, Point3, UnitQuaternion, Vector2, Vector3};
use std::collections::VecDeque;

/// Samples kept per (camera, robot): the oldest go first.
const MAX_SAMPLES: usize = 600;

/// New samples that make a pair refit.
const REFIT_AFTER: usize = 12;

/// The half-life of a sample's weight (s): a robot's kinematic errors change with its
/// posture, so what it showed lately counts most.
const HALF_LIFE: f64 = 4.0;

/// The length of the weighting by nearness to where the robot is (m).
const NEAR: f64 = 0.1;

/// The labelling gate for the staged estimate (px; the executor's images are of unique
/// cues, so nothing is labelled).
const GATE: f64 = 8.0;

#[derive(Debug, Clone, Default)]
struct Pair {
    /// (exposure time, the cue's nominal point then, where it was seen).
    samples: VecDeque<(f64, Vector3<f64>, Vector2<f64>)>,
    fresh: usize,
    /// The fit, and the point its flattening was about.
    fit: Option<(ViewParameters, Vector3<f64>)>,
}

/// The run-time state of camera-space manipulation.
#[derive(Debug, Clone)]
pub(crate) struct CameraSpace {
    cameras: usize,
    robots: usize,
    /// `pairs[camera * robots + robot]`.
    pairs: Vec<Pair>,
    /// Per cue: the robot whose link it is on.
    cue_robot: Vec<Option<usize>>,
    /// `latest[camera * cues + cue]`: the last image of a unique cue not on a robot.
    latest: Vec<Option<(f64, Vector2<f64>)>>,
    /// Per cue: its link's rigid root.
    cue_root: Vec<usize>,
    data: Data,
    sensors: Sensors,
    /// Refit a pair as its samples arrive (else only on [`CameraSpace::refit_all`]).
    auto: bool,
    /// The exposure `data` holds the configuration of, while absorbing.
    fk_at: Option<f64>,
}

impl CameraSpace {
    /// The state for `sensors` on `cell` (empty when it has no view-parameter camera).
    pub(crate) fn new(cell: &Cell, sensors: &Sensors) -> CameraSpace {
        let (cameras, robots, cues) = (
            sensors.view_cameras.len(),
            cell.robots.len(),
            sensors.cues.len(),
        );
        CameraSpace {
            cameras,
            robots,
            pairs: vec![Pair::default(); cameras * robots],
            cue_robot: sensors
                .cues
                .iter()
                .map(|c| cell.robot_of_link(c.link))
                .collect(),
            latest: vec![None; cameras * cues],
            cue_root: sensors
                .cues
                .iter()
                .map(|c| cell.model.rigid_root(c.link).0)
                .collect(),
            data: Data::new(&cell.model),
            sensors: sensors.clone(),
            auto: true,
            fk_at: None,
        }
    }

    /// The same, refitting only when told ([`CameraSpace::refit_all`]): a driver that
    /// measures at chosen moments saves the fits in between.
    pub(crate) fn on_demand(cell: &Cell, sensors: &Sensors) -> CameraSpace {
        CameraSpace {
            auto: false,
            ..CameraSpace::new(cell, sensors)
        }
    }

    /// Refit every pair that has new samples.
    pub(crate) fn refit_all(&mut self) {
        for i in 0..self.pairs.len() {
            if self.pairs[i].fresh > 0 {
                self.refit(i);
            }
        }
    }

    /// Whether there is anything to do.
    pub(crate) fn active(&self) -> bool {
        self.cameras > 0 && !self.sensors.cues.is_empty()
    }

    /// Take in the cue detections that arrived: a robot's cue becomes a sample of its
    /// pairs with the configuration read at its exposure (`at`), another body's is kept
    /// as its latest image. Pairs with enough new samples are refitted.
    pub(crate) fn absorb<'h>(
        &mut self,
        model: &Model,
        cues: &[CueDetection],
        at: impl Fn(f64) -> Option<&'h DVector<f64>>,
    ) {
        if !self.active() {
            return;
        }
        let n_cues = self.sensors.cues.len();
        for d in cues {
            let (Some(k), true) = (d.cue, d.camera < self.cameras) else {
                continue;
            };
            let Some(cue) = self.sensors.cues.get(k) else {
                continue;
            };
            match self.cue_robot[k] {
                Some(r) => {
                    // One exposure's cues share its configuration: FK once for them.
                    if self.fk_at != Some(d.time) {
                        let Some(q) = at(d.time) else { continue };
                        forward_kinematics(model, &mut self.data, q);
                        self.fk_at = Some(d.time);
                    }
                    let p = (self.data.link_poses[cue.link] * cue.point).coords;
                    let pair = &mut self.pairs[d.camera * self.robots + r];
                    pair.samples.push_back((d.time, p, d.pixel));
                    if pair.samples.len() > MAX_SAMPLES {
                        pair.samples.pop_front();
                    }
                    pair.fresh += 1;
                }
                None => self.latest[d.camera * n_cues + k] = Some((d.time, d.pixel)),
            }
        }
        for i in 0..self.pairs.len() {
            if self.auto && self.pairs[i].fresh >= REFIT_AFTER {
                self.refit(i);
            }
        }
    }

    /// Fit pair `i` again from its samples, grouped by exposure and weighted by age;
    /// flattened about their centroid when the camera's distance is known. A set the fit
    /// refuses (too few, in one plane) keeps the last fit.
    fn refit(&mut self, i: usize) {
        let camera = i / self.robots.max(1);
        let pair = &mut self.pairs[i];
        pair.fresh = 0;
        let Some(&(now, _, _)) = pair.samples.back() else {
            return;
        };
        // Near where the robot is now: the parameters are local, and the work is there.
        let (mut here, mut n) = (Vector3::zeros(), 0.0);
        for &(_, p, _) in pair.samples.iter().rev().take_while(|s| s.0 == now) {
            here += p;
            n += 1.0;
        }
        let weighting = Weighting {
            near: Some((here / n, NEAR)),
            half_life: Some(HALF_LIFE),
        };
        let mut images: Vec<CueImage> = Vec::new();
        let mut last = f64::NAN;
        let mut centroid = Vector3::zeros();
        for &(t, p, px) in &pair.samples {
            if t != last {
                images.push(CueImage {
                    weight: weighting.weight(&p, now - t),
                    ..CueImage::default()
                });
                last = t;
            }
            if let Some(im) = images.last_mut() {
                im.unique.push((p, px));
            }
            centroid += p;
        }
        centroid /= pair.samples.len() as f64;
        let cam = &self.sensors.view_cameras[camera];
        let flat = cam.distance.map(|distance| Flattening {
            distance,
            principal: Vector2::new(f64::from(cam.width) / 2.0, f64::from(cam.height) / 2.0),
            reference: centroid,
        });
        if let Ok(e) = estimate_staged(&images, GATE, pair.fit.map(|f| f.0), flat.as_ref()) {
            pair.fit = Some((e.estimate.c, centroid));
        }
    }

    /// The view parameters of `camera` for `robot`, once fitted.
    fn fit(&self, camera: usize, robot: usize) -> Option<(ViewParameters, Vector3<f64>)> {
        self.pairs.get(camera * self.robots + robot)?.fit
    }

    /// Where the body whose rigid root is `root` is, in `robot`'s nominal frame, from its
    /// unique cues imaged no longer than `max_age` before `now`, each by two cameras or
    /// more whose parameters for the robot are fitted: `(exposure, T)`, `T` the motion
    /// that takes the body from where `believed` (the configuration at an exposure) has
    /// it to where its cues are. A rigid fit with three cues or more, else a translation.
    pub(crate) fn locate<'h>(
        &mut self,
        model: &Model,
        root: usize,
        robot: usize,
        now: f64,
        max_age: f64,
        believed: impl Fn(f64) -> Option<&'h DVector<f64>>,
    ) -> Option<(f64, Isometry3<f64>)> {
        let n_cues = self.sensors.cues.len();
        type View = (usize, (ViewParameters, Vector3<f64>), Vector2<f64>);
        let body: Vec<usize> = (0..n_cues)
            .filter(|&k| self.cue_root[k] == root && self.sensors.cues[k].unique)
            .collect();
        // One exposure: the latest that shows the body, all its cameras at once (the
        // body may be moving; images of different instants do not triangulate).
        let te = body
            .iter()
            .flat_map(|&k| (0..self.cameras).map(move |c| (c, k)))
            .filter_map(|(c, k)| self.latest[c * n_cues + k].map(|l| l.0))
            .filter(|t| now - t <= max_age)
            .fold(f64::NEG_INFINITY, f64::max);
        if !te.is_finite() {
            return None;
        }
        let mut seen: Vec<(usize, Vec<View>)> = Vec::new();
        for &k in &body {
            let views: Vec<View> = (0..self.cameras)
                .filter_map(|c| {
                    let (t, px) = self.latest[c * n_cues + k]?;
                    (t == te).then_some(())?;
                    Some((c, self.fit(c, robot)?, px))
                })
                .collect();
            if views.len() >= 2 {
                seen.push((k, views));
            }
        }
        if seen.is_empty() {
            return None;
        }
        forward_kinematics(model, &mut self.data, believed(te)?);
        self.fk_at = None;
        let mut pairs = Vec::new();
        for (k, views) in &seen {
            let flat: Vec<(ViewParameters, Option<Flattening>, Vector2<f64>)> = views
                .iter()
                .map(|(c, (v, reference), px)| {
                    let cam = &self.sensors.view_cameras[*c];
                    let f = cam.distance.map(|distance| Flattening {
                        distance,
                        principal: Vector2::new(
                            f64::from(cam.width) / 2.0,
                            f64::from(cam.height) / 2.0,
                        ),
                        reference: *reference,
                    });
                    (*v, f, *px)
                })
                .collect();
            let Ok((p, _)) = triangulate_flattened(&flat) else {
                continue;
            };
            let cue = &self.sensors.cues[*k];
            let model_point =
                (self.data.link_poses[cue.link] * Point3::from(cue.point.coords)).coords;
            pairs.push((model_point, p));
        }
        if pairs.is_empty() {
            return None;
        }
        Some((te, fit_rigid(&pairs, UnitQuaternion::identity())))
    }

    /// Why a camera-space relative task has had no measurement, for the run's report.
    pub(crate) fn why_unmeasured(&self, cell: &Cell, task: &crate::control::task::Task) -> String {
        use crate::control::task::TaskKind;
        let TaskKind::Relative { a, b, measured } = &task.kind else {
            return "it is not a relative-pose task".into();
        };
        if !self.active() {
            return "the cell has no csm camera or no cue".into();
        }
        let seen = measured.as_ref().unwrap_or(b);
        let Some(robot) = cell
            .robot_of_link(b.link)
            .or_else(|| cell.robot_of_link(seen.link))
            .or_else(|| cell.robot_of_link(a.link))
        else {
            return "neither of its bodies is on a robot".into();
        };
        let name = &cell.robots[robot].name;
        let fitted: Vec<&str> = (0..self.cameras)
            .filter(|&c| self.fit(c, robot).is_some())
            .map(|c| self.sensors.view_cameras[c].name.as_str())
            .collect();
        if fitted.len() < 2 {
            return format!(
                "{} csm camera(s) have view parameters for `{name}` ({}): the others saw fewer than 4 of its unique cues, or only in one plane",
                fitted.len(),
                fitted.join(", ")
            );
        }
        let n_cues = self.sensors.cues.len();
        let links = cell.model.links();
        let mut out = Vec::new();
        for link in [a.link, seen.link] {
            if cell.robot_of_link(link) == Some(robot) {
                continue;
            }
            let root = cell.model.rigid_root(link).0;
            let body = &links[root].name;
            let cues: Vec<usize> = (0..n_cues)
                .filter(|&k| self.cue_root[k] == root && self.sensors.cues[k].unique)
                .collect();
            if cues.is_empty() {
                out.push(format!("`{body}` has no unique cue"));
                continue;
            }
            let twice = cues
                .iter()
                .filter(|&&k| {
                    (0..self.cameras)
                        .filter(|&c| self.latest[c * n_cues + k].is_some())
                        .count()
                        >= 2
                })
                .count();
            if twice == 0 {
                out.push(format!(
                    "no cue of `{body}` was seen by two csm cameras ({} cues)",
                    cues.len()
                ));
            }
        }
        if out.is_empty() {
            "its bodies' cues were seen, but not recently enough (`max_age`)".into()
        } else {
            out.join("; ")
        }
    }
}
