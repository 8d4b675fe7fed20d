//! An eye-vergence run's recording: what the cameras saw with the tracked model over it,
//! the robot in 3D, and the signals of the frequency response as plots.
//!
//! | topic | schema | what |
//! |---|---|---|
//! | `/stereo/<camera>/image` | `foxglove.CompressedImage` | the camera's picture (JPEG), at [`VergenceRecordOptions::image_rate`] |
//! | `/stereo/<camera>/annotations` | `foxglove.ImageAnnotations` | over each picture: the marker's spheres where the estimate puts them (outlined in their colours), where they are (white), the fitness |
//! | `/stereo/<camera>/calibration` | `foxglove.CameraCalibration` | the lens, with each picture |
//! | `/vergence` | `strata.VergenceFrame` | every frame: the target's, the estimate's, the end effector's and the gazing point's positions, the tracker's errors, the camera joints |
//! | `/joint_state` | `strata.JointState` | every frame: the configuration |
//! | `/tf` | `foxglove.FrameTransforms` | every frame: each link in its parent |
//! | `/scene/shapes` | `foxglove.SceneUpdate` | the collision shapes, once |
//! | `/scene/marker` | `foxglove.SceneUpdate` | every frame: the marker as it is and as estimated, in `world` |
//!
//! Camera frames are the cameras' optical links (`<robot>/left_camera`), so Foxglove's
//! Image panel shows a picture with its annotations, and its 3D panel the picture at the
//! camera in the scene.

use std::path::Path;

use nalgebra::{DVector, Isometry3, Point3};
use serde::Serialize;
use serde_json::json;

use super::{VergenceOptions, VergenceSample};
use crate::cell::Cell;
use crate::exec::CameraImage;
use crate::model::{forward_kinematics, Data};
use crate::record::foxglove::{
    CameraCalibration, CircleAnnotation, Color, CompressedImage, Empty, FrameTransform,
    FrameTransforms, ImageAnnotations, Point2, PointsAnnotation, Pose, SceneEntity, SceneUpdate,
    SpherePrimitive, TextAnnotation, Time, Vector3,
};
use crate::record::{ChannelId, JointState, RecordSummary, Recorder};
use crate::vision::render::Image;
use crate::vision::tracking::silhouette;
use crate::vision::Pinhole;
use crate::{Error, Result};

/// How an eye-vergence run is recorded.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VergenceRecordOptions {
    /// Pictures per second of each camera (at most the frame rate; the plots and the
    /// scene have every frame). A JPEG of the 640×480 scene is some 50 KB (48 KB
    /// measured, at quality 80).
    pub image_rate: f64,
    /// JPEG quality, 1–100.
    pub quality: u8,
}

impl Default for VergenceRecordOptions {
    fn default() -> Self {
        VergenceRecordOptions {
            image_rate: 5.0,
            quality: 80,
        }
    }
}

impl VergenceRecordOptions {
    /// Fails on a rate that is not positive or a quality out of 1–100.
    pub fn check(&self) -> Result<()> {
        if !(self.image_rate.is_finite() && self.image_rate > 0.0) {
            return Err(Error::Invalid(format!(
                "eye-vergence recording: image_rate must be positive, got {}",
                self.image_rate
            )));
        }
        if !(1..=100).contains(&self.quality) {
            return Err(Error::Invalid(format!(
                "eye-vergence recording: quality must be in 1..100, got {}",
                self.quality
            )));
        }
        Ok(())
    }
}

/// `/vergence`: one frame of an eye-vergence run.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct VergenceFrame {
    /// Exposure (s).
    pub t: f64,
    /// The target's true position (m, world; `None` without ground truth).
    pub target: Option<[f64; 3]>,
    /// The estimate's position.
    pub estimate: [f64; 3],
    /// The estimate's fitness.
    pub fitness: f64,
    /// Where the hand puts the target (the end effector).
    pub hand: [f64; 3],
    /// The gazing point (`None` when the optical axes are parallel).
    pub gaze: Option<[f64; 3]>,
    /// The estimate's position error (m).
    pub position_error: Option<f64>,
    /// Its orientation error (rad).
    pub orientation_error: Option<f64>,
    /// The camera joints (rad).
    pub eyes: [f64; 3],
}

impl VergenceFrame {
    /// The topic.
    pub const TOPIC: &'static str = "/vergence";
    /// The schema's name.
    pub const SCHEMA_NAME: &'static str = "strata.VergenceFrame";

    /// The frame of `sample`.
    pub fn of(sample: &VergenceSample) -> VergenceFrame {
        let v = |p: &nalgebra::Vector3<f64>| [p.x, p.y, p.z];
        let e = &sample.estimate.pose;
        VergenceFrame {
            t: sample.time,
            target: sample.target.map(|t| v(&t.translation.vector)),
            estimate: v(&e.translation.vector),
            fitness: sample.estimate.fitness,
            hand: v(&sample.hand),
            gaze: sample.gaze.as_ref().map(v),
            position_error: sample
                .target
                .map(|t| (t.translation.vector - e.translation.vector).norm()),
            orientation_error: sample.target.map(|t| t.rotation.angle_to(&e.rotation)),
            eyes: sample.eyes,
        }
    }

    /// The JSON schema.
    pub fn schema() -> serde_json::Value {
        let xyz = |d: &str| json!({ "type": ["array", "null"], "items": { "type": "number" }, "minItems": 3, "maxItems": 3, "description": d });
        let maybe = |d: &str| json!({ "type": ["number", "null"], "description": d });
        json!({
            "$schema": "https://json-schema.org/draft/2020-12/schema",
            "title": Self::SCHEMA_NAME,
            "type": "object",
            "properties": {
                "t": { "type": "number", "description": "exposure (s)" },
                "target": xyz("the target's true position (m, world); null without ground truth"),
                "estimate": xyz("the tracker's estimate of it"),
                "fitness": { "type": "number", "description": "the estimate's fitness" },
                "hand": xyz("where the hand puts the target: the end effector"),
                "gaze": xyz("the gazing point, where the optical axes meet; null when parallel"),
                "position_error": maybe("the estimate's position error (m)"),
                "orientation_error": maybe("the estimate's orientation error (rad)"),
                "eyes": { "type": "array", "items": { "type": "number" }, "minItems": 3, "maxItems": 3, "description": "the camera joints: tilt, left pan, right pan (rad)" },
            },
            "required": ["t", "target", "estimate", "fitness", "hand", "gaze", "position_error", "orientation_error", "eyes"],
        })
    }
}

/// The recording of an eye-vergence run (see the module's table).
pub struct VergenceRecording {
    rec: Recorder,
    options: VergenceRecordOptions,
    frame: ChannelId,
    joint_state: ChannelId,
    tf: ChannelId,
    marker: ChannelId,
    images: [ChannelId; 2],
    annotations: [ChannelId; 2],
    calibrations: [ChannelId; 2],
    q_names: Vec<String>,
    parents: Vec<Option<usize>>,
    data: Data,
    next_image: f64,
    jpeg: Vec<u8>,
    base64: String,
    pictures: usize,
}

impl VergenceRecording {
    /// A recording of a run of `cell`'s cameras `cameras` (link names) to `path`.
    pub fn create(
        path: &Path,
        cell: &Cell,
        cameras: [&str; 2],
        options: &VergenceRecordOptions,
    ) -> Result<VergenceRecording> {
        options.check()?;
        let mut rec = Recorder::create(path)?;
        let frame = rec.channel(
            VergenceFrame::TOPIC,
            VergenceFrame::SCHEMA_NAME,
            &VergenceFrame::schema(),
        )?;
        let joint_state = rec.channel(
            JointState::TOPIC,
            JointState::SCHEMA_NAME,
            &JointState::schema(),
        )?;
        let tf = rec.channel(
            crate::record::scene::topic::TF,
            FrameTransforms::SCHEMA_NAME,
            &FrameTransforms::schema(),
        )?;
        let scene = SceneUpdate::schema();
        let shapes = rec.channel(
            crate::record::scene::topic::SHAPES,
            SceneUpdate::SCHEMA_NAME,
            &scene,
        )?;
        let marker = rec.channel("/scene/marker", SceneUpdate::SCHEMA_NAME, &scene)?;
        let side = ["left", "right"];
        let mut images = Vec::new();
        let mut annotations = Vec::new();
        let mut calibrations = Vec::new();
        for (k, camera) in cameras.iter().enumerate() {
            // A camera named apart from left/right keeps its own name in the topics.
            let name = match *camera {
                c if c.contains(side[k]) => side[k].to_string(),
                c => c.replace('/', "_"),
            };
            let base = format!("/stereo/{name}");
            images.push(rec.channel(
                &format!("{base}/image"),
                CompressedImage::SCHEMA_NAME,
                &CompressedImage::schema(),
            )?);
            annotations.push(rec.channel(
                &format!("{base}/annotations"),
                ImageAnnotations::SCHEMA_NAME,
                &ImageAnnotations::schema(),
            )?);
            calibrations.push(rec.channel(
                &format!("{base}/calibration"),
                CameraCalibration::SCHEMA_NAME,
                &CameraCalibration::schema(),
            )?);
        }
        let model = &cell.model;
        let at = rec.log_time(0.0);
        let entities = crate::record::scene::shape_entities(cell, Time::from_ns(at));
        rec.write(
            shapes,
            at,
            &SceneUpdate {
                deletions: Empty,
                entities: &entities,
            },
        )?;
        let parents = crate::record::scene::link_parents(model);
        let pair = |v: Vec<ChannelId>| [v[0], v[1]];
        Ok(VergenceRecording {
            rec,
            options: *options,
            frame,
            joint_state,
            tf,
            marker,
            images: pair(images),
            annotations: pair(annotations),
            calibrations: pair(calibrations),
            q_names: model.q_names().to_vec(),
            parents,
            data: Data::new(model),
            next_image: 0.0,
            jpeg: Vec::new(),
            base64: String::new(),
            pictures: 0,
        })
    }

    /// Records a frame: the run's signals, the scene at `q`, and (at the image rate) the
    /// pictures with the model drawn where the estimate puts it.
    pub(crate) fn frame(
        &mut self,
        cell: &Cell,
        q: &DVector<f64>,
        sample: &VergenceSample,
        pictures: [&CameraImage; 2],
        poses: &[Isometry3<f64>; 2],
        options: &VergenceOptions,
    ) -> Result<()> {
        let t = sample.time;
        let at = self.rec.log_time(t);
        let stamp = Time::from_ns(at);
        self.rec.write(self.frame, at, &VergenceFrame::of(sample))?;
        self.rec.write(
            self.joint_state,
            at,
            &JointState {
                t,
                names: &self.q_names,
                position: q.as_slice(),
                velocity_names: &[],
                velocity: &[],
            },
        )?;
        let model = &cell.model;
        forward_kinematics(model, &mut self.data, q);
        let links = model.links();
        let transforms: Vec<FrameTransform<'_>> = self
            .parents
            .iter()
            .enumerate()
            .filter_map(|(l, p)| {
                p.map(|p| {
                    let rel = self.data.link_poses[p].inverse() * self.data.link_poses[l];
                    FrameTransform::new(stamp, &links[p].name, &links[l].name, &rel)
                })
            })
            .collect();
        self.rec.write(
            self.tf,
            at,
            &FrameTransforms {
                transforms: &transforms,
            },
        )?;
        let marker = &options.marker;
        let world = &links[0].name;
        let mut entities = Vec::new();
        for (id, pose, alpha) in [
            ("target", sample.target, 1.0),
            ("estimate", Some(sample.estimate.pose), 0.35),
        ] {
            let Some(pose) = pose else { continue };
            let mut e = SceneEntity::new(stamp, world, id, false);
            for s in &marker.spheres {
                let c = marker.colours[s.colour];
                let centre = pose * Point3::from(s.centre);
                let d = 2.0 * s.radius;
                e.spheres.push(SpherePrimitive {
                    pose: Pose::from(&Isometry3::translation(centre.x, centre.y, centre.z)),
                    size: Vector3 { x: d, y: d, z: d },
                    color: colour(c, alpha),
                });
            }
            entities.push(e);
        }
        self.rec.write(
            self.marker,
            at,
            &SceneUpdate {
                deletions: Empty,
                entities: &entities,
            },
        )?;
        if t + 1e-9 < self.next_image {
            return Ok(());
        }
        // On a grid of the period: an exposure falls up to a control period after its
        // frame's time, and a next due one period after this exposure would skip frames
        // at an image rate equal to the frame rate.
        let period = 1.0 / self.options.image_rate;
        self.next_image = ((t + 1e-9) / period).floor() * period + period;
        for k in 0..2 {
            let frame_id = &links[pictures[k].link].name;
            self.jpeg.clear();
            encode_jpeg(&pictures[k].image, self.options.quality, &mut self.jpeg)?;
            base64(&self.jpeg, &mut self.base64);
            self.rec.write(
                self.images[k],
                at,
                &CompressedImage {
                    timestamp: stamp,
                    frame_id,
                    data: &self.base64,
                    format: "jpeg",
                },
            )?;
            self.rec.write(
                self.calibrations[k],
                at,
                &CameraCalibration::of(stamp, frame_id, &options.lens),
            )?;
            let (circles, outlines, texts) =
                overlay(sample, &poses[k], &options.lens, options, stamp);
            self.rec.write(
                self.annotations[k],
                at,
                &ImageAnnotations {
                    circles: &circles,
                    points: &outlines,
                    texts: &texts,
                },
            )?;
        }
        self.pictures += 1;
        Ok(())
    }

    /// Stereo pairs of pictures recorded so far.
    pub fn pictures(&self) -> usize {
        self.pictures
    }

    /// Closes the file.
    pub fn finish(self) -> Result<RecordSummary> {
        self.rec.finish()
    }
}

fn colour(c: [u8; 3], a: f64) -> Color {
    Color {
        r: c[0] as f64 / 255.0,
        g: c[1] as f64 / 255.0,
        b: c[2] as f64 / 255.0,
        a,
    }
}

/// The image circle of a sphere of `radius` at `centre` (camera frame): its centre's
/// projection and the radius of the cone tangent to it, `f r / √(d² − r²)`, in the
/// annotation's coordinates (the top-left pixel's corner at 0: a pixel's centre is at
/// half-integers, ours at integers).
pub fn image_circle(lens: &Pinhole, centre: &Point3<f64>, radius: f64) -> Option<(Point2, f64)> {
    let d2 = centre.coords.norm_squared() - radius * radius;
    if centre.z <= radius || d2 <= 0.0 {
        return None;
    }
    let u = lens.fx * centre.x / centre.z + lens.cx + 0.5;
    let v = lens.fy * centre.y / centre.z + lens.cy + 0.5;
    Some((Point2 { x: u, y: v }, lens.fx * radius / d2.sqrt()))
}

/// The annotations of one picture: each sphere where the estimate puts it (outlined in its
/// colour) and where it is (white), each solid's silhouette likewise, and the fitness.
fn overlay(
    sample: &VergenceSample,
    camera: &Isometry3<f64>,
    lens: &Pinhole,
    options: &VergenceOptions,
    stamp: Time,
) -> (
    Vec<CircleAnnotation>,
    Vec<PointsAnnotation>,
    Vec<TextAnnotation>,
) {
    let marker = &options.marker;
    let clear = Color {
        r: 0.0,
        g: 0.0,
        b: 0.0,
        a: 0.0,
    };
    let white = colour([255, 255, 255], 1.0);
    let mut circles = Vec::new();
    for (pose, estimate) in [(sample.target, false), (Some(sample.estimate.pose), true)] {
        let Some(pose) = pose else { continue };
        for s in &marker.spheres {
            let centre = camera.inverse() * (pose * Point3::from(s.centre));
            if let Some((position, r)) = image_circle(lens, &centre, s.radius) {
                let outline = if estimate {
                    colour(marker.colours[s.colour], 1.0)
                } else {
                    white
                };
                circles.push(CircleAnnotation {
                    timestamp: stamp,
                    position,
                    diameter: 2.0 * r,
                    thickness: if estimate { 2.0 } else { 1.0 },
                    fill_color: clear,
                    outline_color: outline,
                });
            }
        }
    }
    let mut outlines = Vec::new();
    for (pose, estimate) in [(sample.target, false), (Some(sample.estimate.pose), true)] {
        let Some(pose) = pose else { continue };
        let to_camera = camera.inverse() * pose;
        for s in &marker.solids {
            if let Some(hull) = silhouette(s, &to_camera, lens) {
                outlines.push(PointsAnnotation {
                    timestamp: stamp,
                    kind: 2,
                    points: hull
                        .iter()
                        .map(|&(x, y)| Point2 {
                            x: x + 0.5,
                            y: y + 0.5,
                        })
                        .collect(),
                    outline_color: if estimate {
                        colour(marker.colours[s.colour], 1.0)
                    } else {
                        white
                    },
                    outline_colors: Empty,
                    fill_color: clear,
                    thickness: if estimate { 2.0 } else { 1.0 },
                });
            }
        }
    }
    let texts = vec![TextAnnotation {
        timestamp: stamp,
        position: Point2 { x: 8.0, y: 24.0 },
        text: format!(
            "t {:.2} s  fitness {:.2}{}",
            sample.time,
            sample.estimate.fitness,
            match sample.target {
                Some(t) => format!(
                    "  error {:.1} mm",
                    1000.0
                        * (t.translation.vector - sample.estimate.pose.translation.vector).norm()
                ),
                None => String::new(),
            }
        ),
        font_size: 16.0,
        text_color: white,
        background_color: Color {
            r: 0.0,
            g: 0.0,
            b: 0.0,
            a: 0.6,
        },
    }];
    (circles, outlines, texts)
}

/// `image` as a baseline JPEG of `quality` appended to `out`.
pub fn encode_jpeg(image: &Image, quality: u8, out: &mut Vec<u8>) -> Result<()> {
    let (w, h) = (image.width, image.height);
    let too_big = || Error::Invalid(format!("a {w}×{h} picture is too large for JPEG"));
    let (w16, h16) = (
        u16::try_from(w).map_err(|_| too_big())?,
        u16::try_from(h).map_err(|_| too_big())?,
    );
    let encoder = jpeg_encoder::Encoder::new(&mut *out, quality);
    encoder
        .encode(
            image.pixels.as_flattened(),
            w16,
            h16,
            jpeg_encoder::ColorType::Rgb,
        )
        .map_err(|e| Error::Invalid(format!("JPEG encoding of a {w}×{h} picture: {e}")))
}

/// `bytes` in base64 (RFC 4648, with padding) into `out` (cleared first).
pub fn base64(bytes: &[u8], out: &mut String) {
    const ALPHABET: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    out.clear();
    out.reserve(bytes.len().div_ceil(3) * 4);
    for chunk in bytes.chunks(3) {
        let b = [
            chunk[0],
            chunk.get(1).copied().unwrap_or(0),
            chunk.get(2).copied().unwrap_or(0),
        ];
        let n = (b[0] as u32) << 16 | (b[1] as u32) << 8 | b[2] as u32;
        for k in 0..4 {
            if k <= chunk.len() {
                out.push(ALPHABET[(n >> (18 - 6 * k) & 63) as usize] as char);
            } else {
                out.push('=');
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// RFC 4648's test vectors.
    #[test]
    fn base64_is_rfc_4648() {
        let mut out = String::new();
        for (input, expected) in [
            ("", ""),
            ("f", "Zg=="),
            ("fo", "Zm8="),
            ("foo", "Zm9v"),
            ("foob", "Zm9vYg=="),
            ("fooba", "Zm9vYmE="),
            ("foobar", "Zm9vYmFy"),
        ] {
            base64(input.as_bytes(), &mut out);
            assert_eq!(out, expected);
        }
        base64(&[0xff, 0xfe, 0x00], &mut out);
        assert_eq!(out, "//4A");
    }

    /// A sphere on the axis: the circle's radius is the tangent cone's, its centre the
    /// principal point's pixel centre.
    #[test]
    fn a_sphere_on_the_axis_is_a_centred_circle() {
        let lens = Pinhole {
            fx: 600.0,
            fy: 600.0,
            cx: 320.0,
            cy: 240.0,
            width: 640,
            height: 480,
        };
        let (p, r) = image_circle(&lens, &Point3::new(0.0, 0.0, 0.5), 0.02).unwrap();
        assert_eq!((p.x, p.y), (320.5, 240.5));
        assert!((r - 600.0 * 0.02 / (0.25f64 - 0.0004).sqrt()).abs() < 1e-12);
        assert!(image_circle(&lens, &Point3::new(0.0, 0.0, 0.01), 0.02).is_none());
    }
}
