//! From what a tag detector reports (the corners of each tag in each image) to what the
//! tasks use (each body's pose in the camera frame): one estimator for every backend, so a
//! simulator and a real camera driver deliver the same raw measurement and the engine
//! makes the same belief of it.

use super::{estimate_body_pose, BundleTag, Sensors, Sighting};
use crate::model::Model;
use crate::{Error, Result};
use nalgebra::{Isometry3, Vector2};

/// The corners of one tag in one image, as a detector reports them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TagCorners {
    /// Exposure time (s).
    pub time: f64,
    /// When the detection became available (s).
    pub available: f64,
    /// Index of the camera in [`Sensors::cameras`].
    pub camera: usize,
    /// The tag's id.
    pub id: u32,
    /// Its corners (px), in the order of [`super::tag_corners`].
    pub pixels: [Vector2<f64>; 4],
}

/// A body unseen for longer than this is detected afresh (s).
const TRACK_TIMEOUT: f64 = 0.5;

/// Fits every body's pose to the tags on it seen in one image, and tracks it: a fit starts
/// from the camera's last estimate of the body, as a detector pipeline does; a fresh
/// detection starts from its largest tag.
#[derive(Debug, Clone)]
pub struct Estimator {
    sensors: Sensors,
    n_links: usize,
    /// Per tag: the link its body is estimated in (the link of the first tag declared on
    /// the same rigid body: links bolted together by fixed joints are one body) and the
    /// tag's frame in that link, from the model's nominal fixed joints.
    tag_body: Vec<(usize, Isometry3<f64>)>,
    /// Per camera × link: the last estimate of the body and its exposure time.
    tracks: Vec<Option<(f64, Isometry3<f64>)>>,
    /// One image's tags, grouped by body: (link, tags, smallest id).
    bodies: Vec<(usize, Vec<BundleTag>, u32)>,
}

impl Estimator {
    /// An estimator of the bodies `sensors`' tags are on, in `model`.
    pub fn new(model: &Model, sensors: &Sensors) -> Result<Estimator> {
        let n_links = model.links().len();
        let rigid: Vec<(usize, Isometry3<f64>)> =
            (0..n_links).map(|l| model.rigid_root(l)).collect();
        let mut tag_body = Vec::with_capacity(sensors.tags.len());
        for (k, t) in sensors.tags.iter().enumerate() {
            if sensors.tags[..k].iter().any(|u| u.id == t.id) {
                return Err(Error::Duplicate {
                    kind: "tag",
                    name: t.id.to_string(),
                });
            }
            let Some(&(root, in_root)) = rigid.get(t.link) else {
                return Err(Error::Invalid(format!(
                    "tag {}: no link {} in a {n_links}-link cell",
                    t.id, t.link
                )));
            };
            let first = sensors
                .tags
                .iter()
                .find(|u| rigid.get(u.link).is_some_and(|r| r.0 == root))
                .map_or(t.link, |u| u.link);
            tag_body.push(if first == t.link {
                (t.link, t.offset)
            } else {
                (first, rigid[first].1.inverse() * in_root * t.offset)
            });
        }
        Ok(Estimator {
            sensors: sensors.clone(),
            n_links,
            tag_body,
            tracks: vec![None; sensors.cameras.len() * n_links],
            bodies: Vec::new(),
        })
    }

    /// Append to `out` the sightings of the bodies in `corners`: one per body per image (a
    /// run of corners of one camera and one exposure). Corners of unknown tags or cameras
    /// are ignored; a body whose fit fails is not sighted.
    pub fn estimate(&mut self, corners: &[TagCorners], out: &mut Vec<Sighting>) {
        let mut start = 0;
        while start < corners.len() {
            let (camera, time) = (corners[start].camera, corners[start].time);
            let end = corners[start..]
                .iter()
                .position(|c| c.camera != camera || c.time != time)
                .map_or(corners.len(), |k| start + k);
            self.image(&corners[start..end], out);
            start = end;
        }
    }

    /// The sightings of one image.
    fn image(&mut self, corners: &[TagCorners], out: &mut Vec<Sighting>) {
        let Some(first) = corners.first() else {
            return;
        };
        let (c, time, available) = (first.camera, first.time, first.available);
        let Some(cam) = self.sensors.cameras.get(c) else {
            return;
        };
        self.bodies.clear();
        for seen in corners {
            let Some(t) = self.sensors.tags.iter().position(|t| t.id == seen.id) else {
                continue;
            };
            let (body, offset) = self.tag_body[t];
            let tag = BundleTag {
                offset,
                size: self.sensors.tags[t].size,
                pixels: seen.pixels,
            };
            match self.bodies.iter_mut().find(|(l, _, _)| *l == body) {
                Some((_, v, id)) => {
                    v.push(tag);
                    *id = (*id).min(seen.id);
                }
                None => self.bodies.push((body, vec![tag], seen.id)),
            }
        }
        for (link, tags, id) in &self.bodies {
            let key = c * self.n_links + link;
            let initial = self.tracks[key]
                .filter(|(when, _)| time - when < TRACK_TIMEOUT)
                .map(|(_, p)| p);
            let est = estimate_body_pose(&cam.intrinsics, tags, initial)
                .or_else(|_| estimate_body_pose(&cam.intrinsics, tags, None));
            if let Ok(est) = est {
                self.tracks[key] = Some((time, est.pose));
                out.push(Sighting {
                    time,
                    available,
                    camera: c,
                    link: *link,
                    tag: *id,
                    tags: tags.len(),
                    pose: est.pose,
                    rms: est.rms,
                });
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vision::{project_tag, Camera, Pinhole, Tag};
    use nalgebra::{Translation3, UnitQuaternion, Vector3};

    /// A tag projected from a known pose is estimated back at that pose (to 1e-6); corners
    /// of an unknown camera or tag, or not finite, give no sighting and no panic.
    #[test]
    fn projected_corners_are_estimated_back_and_bad_ones_skipped() {
        let model =
            Model::from_urdf_str(r#"<robot name="tagged"><link name="body"/></robot>"#).unwrap();
        let intrinsics = Pinhole::new(1000.0, 1000.0, 640.0, 480.0, 1280, 960).unwrap();
        let camera = Camera {
            name: "c".into(),
            intrinsics,
            link: 0,
            offset: Isometry3::identity(),
        };
        let tag = Tag {
            id: 7,
            size: 0.05,
            link: 0,
            offset: Isometry3::identity(),
        };
        let sensors = Sensors {
            cameras: vec![camera],
            tags: vec![tag],
            ..Sensors::default()
        };
        let mut e = Estimator::new(&model, &sensors).unwrap();
        let truth = Isometry3::from_parts(
            Translation3::new(0.03, -0.02, 0.6),
            UnitQuaternion::from_scaled_axis(Vector3::new(0.2, -0.1, 0.05)),
        );
        let px = project_tag(&Isometry3::identity(), &intrinsics, &truth, 0.05).unwrap();
        let seen = |camera, id, pixels| TagCorners {
            time: 0.1,
            available: 0.13,
            camera,
            id,
            pixels,
        };
        let mut out = Vec::new();
        e.estimate(&[seen(0, 7, px)], &mut out);
        assert_eq!(out.len(), 1);
        let s = out[0];
        assert!((s.pose.translation.vector - truth.translation.vector).norm() < 1e-6);
        assert!(s.pose.rotation.angle_to(&truth.rotation) < 1e-6);
        assert_eq!((s.tag, s.tags, s.camera, s.available), (7, 1, 0, 0.13));
        let mut nan = px;
        nan[2].x = f64::NAN;
        out.clear();
        e.estimate(
            &[seen(3, 7, px), seen(0, 99, px), seen(0, 7, nan)],
            &mut out,
        );
        assert!(out.is_empty(), "{out:?}");
    }
}
