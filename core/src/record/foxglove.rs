//! Foxglove's well-known message schemas, written in JSON with a JSON schema of the same
//! name (`foxglove.FrameTransforms`, ...), which is how Foxglove recognises them: the TF
//! tree, the 3D scene, the log panel and poses in the 3D panel.
//!
//! Field names and types are Foxglove's (its published `schemas/jsonschema/*.json`): times
//! are `{sec, nsec}`, enumerations integers, and every field of a message is written, so
//! that each message validates against the schema recorded with it. Only the messages a
//! recording of a run uses are here. Messages borrow what they can, so that serialising a
//! tick's transforms copies no strings.

use nalgebra::{Isometry3, Point3 as NPoint3};
use serde::Serialize;
use serde_json::{json, Value};

/// A time, as Foxglove's `time`: Unix seconds and nanoseconds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct Time {
    /// Whole seconds.
    pub sec: u64,
    /// Nanoseconds, `0..1e9`.
    pub nsec: u32,
}

impl Time {
    /// The time `ns` nanoseconds after the Unix epoch.
    pub fn from_ns(ns: u64) -> Time {
        Time {
            sec: ns / 1_000_000_000,
            // Below 1e9, so it fits.
            nsec: (ns % 1_000_000_000) as u32,
        }
    }
}

/// A duration, as Foxglove's `duration`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
pub struct Duration {
    /// Whole seconds.
    pub sec: i64,
    /// Nanoseconds, `0..1e9`.
    pub nsec: u32,
}

/// `foxglove.Vector3` (also `foxglove.Point3`, which has the same fields).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct Vector3 {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}

impl From<NPoint3<f64>> for Vector3 {
    fn from(p: NPoint3<f64>) -> Self {
        Vector3 {
            x: p.x,
            y: p.y,
            z: p.z,
        }
    }
}

impl From<nalgebra::Vector3<f64>> for Vector3 {
    fn from(p: nalgebra::Vector3<f64>) -> Self {
        Vector3 {
            x: p.x,
            y: p.y,
            z: p.z,
        }
    }
}

/// `foxglove.Quaternion`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Quaternion {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
    /// w.
    pub w: f64,
}

/// `foxglove.Pose`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Pose {
    /// Position.
    pub position: Vector3,
    /// Orientation.
    pub orientation: Quaternion,
}

impl From<&Isometry3<f64>> for Pose {
    fn from(p: &Isometry3<f64>) -> Self {
        let q = p.rotation.coords;
        Pose {
            position: p.translation.vector.into(),
            orientation: Quaternion {
                x: q.x,
                y: q.y,
                z: q.z,
                w: q.w,
            },
        }
    }
}

/// `foxglove.Color`: components in `[0, 1]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Color {
    /// Red.
    pub r: f64,
    /// Green.
    pub g: f64,
    /// Blue.
    pub b: f64,
    /// Opacity.
    pub a: f64,
}

/// `foxglove.FrameTransform`: the pose of `child_frame_id` in `parent_frame_id`.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct FrameTransform<'a> {
    /// When the transform holds.
    pub timestamp: Time,
    /// The parent frame.
    pub parent_frame_id: &'a str,
    /// The child frame.
    pub child_frame_id: &'a str,
    /// Translation of the child's origin in the parent frame.
    pub translation: Vector3,
    /// Rotation of the child frame in the parent frame.
    pub rotation: Quaternion,
}

impl<'a> FrameTransform<'a> {
    /// `child` at `pose` in `parent`.
    pub fn new(timestamp: Time, parent: &'a str, child: &'a str, pose: &Isometry3<f64>) -> Self {
        let p = Pose::from(pose);
        FrameTransform {
            timestamp,
            parent_frame_id: parent,
            child_frame_id: child,
            translation: p.position,
            rotation: p.orientation,
        }
    }
}

/// `foxglove.FrameTransforms`.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct FrameTransforms<'a> {
    /// The transforms.
    pub transforms: &'a [FrameTransform<'a>],
}

impl FrameTransforms<'_> {
    /// The schema's name.
    pub const SCHEMA_NAME: &'static str = "foxglove.FrameTransforms";
    /// The JSON schema.
    pub fn schema() -> Value {
        top(
            Self::SCHEMA_NAME,
            "An array of FrameTransform messages",
            json!({ "transforms": array(frame_transform(), "Array of transforms") }),
        )
    }
}

/// Severity of a [`Log`] (`foxglove.LogLevel`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LogLevel {
    /// Unknown.
    Unknown = 0,
    /// Debug.
    Debug = 1,
    /// Information.
    Info = 2,
    /// Warning.
    Warning = 3,
    /// Error.
    Error = 4,
    /// Fatal.
    Fatal = 5,
}

impl Serialize for LogLevel {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_u8(*self as u8)
    }
}

/// `foxglove.Log`: a line of the log panel.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Log<'a> {
    /// When.
    pub timestamp: Time,
    /// Severity.
    pub level: LogLevel,
    /// The message.
    pub message: &'a str,
    /// Who says it (the process or node name).
    pub name: &'a str,
    /// Source file (empty: none).
    pub file: &'a str,
    /// Line in `file` (0: none).
    pub line: u32,
}

impl Log<'_> {
    /// The schema's name.
    pub const SCHEMA_NAME: &'static str = "foxglove.Log";
    /// The JSON schema.
    pub fn schema() -> Value {
        let level = enumeration(
            "foxglove.LogLevel",
            "Log level",
            &["UNKNOWN", "DEBUG", "INFO", "WARNING", "ERROR", "FATAL"],
        );
        top(
            Self::SCHEMA_NAME,
            "A log message",
            json!({
                "timestamp": time("Timestamp of log message"),
                "level": level,
                "message": string("Log message"),
                "name": string("Process or node name"),
                "file": string("Filename"),
                "line": json!({ "type": "integer", "minimum": 0, "description": "Line number in the file" }),
            }),
        )
    }
}

/// `foxglove.PoseInFrame`.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct PoseInFrame<'a> {
    /// When.
    pub timestamp: Time,
    /// The frame the pose is in.
    pub frame_id: &'a str,
    /// The pose.
    pub pose: Pose,
}

impl PoseInFrame<'_> {
    /// The schema's name.
    pub const SCHEMA_NAME: &'static str = "foxglove.PoseInFrame";
    /// The JSON schema.
    pub fn schema() -> Value {
        top(
            Self::SCHEMA_NAME,
            "A timestamped pose for an object or reference frame in 3D space",
            json!({
                "timestamp": time("Timestamp of pose"),
                "frame_id": string("Frame of reference for pose position and orientation"),
                "pose": pose("Pose in 3D space"),
            }),
        )
    }
}

/// `foxglove.PosesInFrame`.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct PosesInFrame<'a> {
    /// When.
    pub timestamp: Time,
    /// The frame the poses are in.
    pub frame_id: &'a str,
    /// The poses.
    pub poses: &'a [Pose],
}

impl PosesInFrame<'_> {
    /// The schema's name.
    pub const SCHEMA_NAME: &'static str = "foxglove.PosesInFrame";
    /// The JSON schema.
    pub fn schema() -> Value {
        top(
            Self::SCHEMA_NAME,
            "An array of timestamped poses for an object or reference frame in 3D space",
            json!({
                "timestamp": time("Timestamp of pose"),
                "frame_id": string("Frame of reference for pose position and orientation"),
                "poses": array(pose("Pose in 3D space"), "Poses in 3D space"),
            }),
        )
    }
}

/// `foxglove.KeyValuePair`.
#[derive(Debug, Clone, Serialize)]
pub struct KeyValuePair {
    /// Key.
    pub key: String,
    /// Value.
    pub value: String,
}

/// `foxglove.CubePrimitive`: a box of side lengths `size`, centred on `pose`.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct CubePrimitive {
    /// Centre and orientation.
    pub pose: Pose,
    /// Side lengths.
    pub size: Vector3,
    /// Colour.
    pub color: Color,
}

/// `foxglove.SpherePrimitive`: an ellipsoid of diameters `size`.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct SpherePrimitive {
    /// Centre and orientation.
    pub pose: Pose,
    /// Diameters along x, y, z.
    pub size: Vector3,
    /// Colour.
    pub color: Color,
}

/// `foxglove.CylinderPrimitive`: flat faces normal to z, `size` its bounding box.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct CylinderPrimitive {
    /// Centre and orientation.
    pub pose: Pose,
    /// Bounding box: diameters along x and y, length along z.
    pub size: Vector3,
    /// Bottom face's scale (1: a cylinder).
    pub bottom_scale: f64,
    /// Top face's scale (1: a cylinder).
    pub top_scale: f64,
    /// Colour.
    pub color: Color,
}

/// `foxglove.LinePrimitive`, as a strip through `points`.
#[derive(Debug, Clone, Serialize)]
pub struct LinePrimitive {
    /// 0: line strip, 1: line loop, 2: line list.
    #[serde(rename = "type")]
    pub kind: u8,
    /// Frame of the points.
    pub pose: Pose,
    /// Width (m, or pixels when `scale_invariant`).
    pub thickness: f64,
    /// Whether `thickness` is in pixels.
    pub scale_invariant: bool,
    /// The points.
    pub points: Vec<Vector3>,
    /// Colour.
    pub color: Color,
    /// Per-point colours (empty: `color`).
    pub colors: Vec<Color>,
    /// Point indices (empty: in order).
    pub indices: Vec<u32>,
}

/// `foxglove.TriangleListPrimitive`: triangles over `points`, three indices each.
#[derive(Debug, Clone, Serialize)]
pub struct TriangleListPrimitive {
    /// Frame of the points.
    pub pose: Pose,
    /// Vertices.
    pub points: Vec<Vector3>,
    /// Colour.
    pub color: Color,
    /// Per-vertex colours (empty: `color`).
    pub colors: Vec<Color>,
    /// Vertex indices, three per triangle.
    pub indices: Vec<u32>,
}

/// An empty list of a primitive this crate never writes (arrows, texts, models).
#[derive(Debug, Clone, Copy, Default)]
pub struct Empty;

impl Serialize for Empty {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeSeq;
        s.serialize_seq(Some(0))?.end()
    }
}

/// `foxglove.SceneEntity`: primitives sharing a frame.
#[derive(Debug, Clone, Serialize)]
pub struct SceneEntity {
    /// When.
    pub timestamp: Time,
    /// The frame the primitives are in.
    pub frame_id: String,
    /// Identifier: an entity replaces any earlier one of the same id on its topic.
    pub id: String,
    /// How long it shows (zero: until replaced).
    pub lifetime: Duration,
    /// Whether it follows `frame_id` as that frame moves.
    pub frame_locked: bool,
    /// Key-value pairs shown with it.
    pub metadata: Vec<KeyValuePair>,
    /// Arrows (none).
    pub arrows: Empty,
    /// Boxes.
    pub cubes: Vec<CubePrimitive>,
    /// Spheres.
    pub spheres: Vec<SpherePrimitive>,
    /// Cylinders.
    pub cylinders: Vec<CylinderPrimitive>,
    /// Lines.
    pub lines: Vec<LinePrimitive>,
    /// Triangle meshes.
    pub triangles: Vec<TriangleListPrimitive>,
    /// Texts (none).
    pub texts: Empty,
    /// Model files (none).
    pub models: Empty,
}

impl SceneEntity {
    /// An entity with no primitives yet.
    pub fn new(timestamp: Time, frame_id: &str, id: &str, frame_locked: bool) -> Self {
        SceneEntity {
            timestamp,
            frame_id: frame_id.to_string(),
            id: id.to_string(),
            lifetime: Duration::default(),
            frame_locked,
            metadata: Vec::new(),
            arrows: Empty,
            cubes: Vec::new(),
            spheres: Vec::new(),
            cylinders: Vec::new(),
            lines: Vec::new(),
            triangles: Vec::new(),
            texts: Empty,
            models: Empty,
        }
    }
}

/// `foxglove.SceneUpdate`: entities to add or replace (this crate deletes none).
#[derive(Debug, Clone, Copy, Serialize)]
pub struct SceneUpdate<'a> {
    /// Deletions (none).
    pub deletions: Empty,
    /// Entities.
    pub entities: &'a [SceneEntity],
}

impl SceneUpdate<'_> {
    /// The schema's name.
    pub const SCHEMA_NAME: &'static str = "foxglove.SceneUpdate";
    /// The JSON schema.
    pub fn schema() -> Value {
        let deletion = object(
            "foxglove.SceneEntityDeletion",
            "Command to remove previously published entities",
            json!({
                "timestamp": time("Timestamp of the deletion. Only matching entities earlier than this timestamp will be deleted."),
                "type": enumeration("foxglove.SceneEntityDeletionType", "Type of deletion action to perform", &["MATCHING_ID", "ALL"]),
                "id": string("Identifier which must match if `type` is `MATCHING_ID`."),
            }),
        );
        let colour = |d: &str| color(d);
        let arrow = object(
            "foxglove.ArrowPrimitive",
            "A primitive representing an arrow",
            json!({
                "pose": pose("Position of the arrow's tail and orientation of the arrow. Identity orientation means the arrow points in the +x direction."),
                "shaft_length": number("Length of the arrow shaft"),
                "shaft_diameter": number("Diameter of the arrow shaft"),
                "head_length": number("Length of the arrow head"),
                "head_diameter": number("Diameter of the arrow head"),
                "color": colour("Color of the arrow"),
            }),
        );
        let cube = object(
            "foxglove.CubePrimitive",
            "A primitive representing a cube or rectangular prism",
            json!({
                "pose": pose("Position of the center of the cube and orientation of the cube"),
                "size": vector3("Size of the cube along each axis"),
                "color": colour("Color of the cube"),
            }),
        );
        let sphere = object(
            "foxglove.SpherePrimitive",
            "A primitive representing a sphere or ellipsoid",
            json!({
                "pose": pose("Position of the center of the sphere and orientation of the sphere"),
                "size": vector3("Size (diameter) of the sphere along each axis"),
                "color": colour("Color of the sphere"),
            }),
        );
        let cylinder = object(
            "foxglove.CylinderPrimitive",
            "A primitive representing a cylinder, elliptic cylinder, or truncated cone",
            json!({
                "pose": pose("Position of the center of the cylinder and orientation of the cylinder. The flat face(s) are perpendicular to the z-axis."),
                "size": vector3("Size of the cylinder's bounding box"),
                "bottom_scale": number("0-1, ratio of the diameter of the cylinder's bottom face (min z) to the bottom of the bounding box"),
                "top_scale": number("0-1, ratio of the diameter of the cylinder's top face (max z) to the top of the bounding box"),
                "color": colour("Color of the cylinder"),
            }),
        );
        let line = object(
            "foxglove.LinePrimitive",
            "A primitive representing a series of points connected by lines",
            json!({
                "type": enumeration("foxglove.LineType", "Drawing primitive to use for lines", &["LINE_STRIP", "LINE_LOOP", "LINE_LIST"]),
                "pose": pose("Origin of lines relative to reference frame"),
                "thickness": number("Line thickness"),
                "scale_invariant": boolean("Indicates whether `thickness` is a fixed size in screen pixels (true), or specified in world coordinates and scales with distance from the camera (false)"),
                "points": array(point3(), "Points along the line"),
                "color": colour("Solid color to use for the whole line. One of `color` or `colors` must be provided."),
                "colors": array(color("Color"), "Per-point colors (if specified, must have the same length as `points`). One of `color` or `colors` must be provided."),
                "indices": array(json!({ "type": "integer", "minimum": 0 }), "Indices into the `points` and `colors` attribute arrays, which can be used to avoid duplicating attribute data."),
            }),
        );
        let triangles = object(
            "foxglove.TriangleListPrimitive",
            "A primitive representing a set of triangles or a surface tiled by triangles",
            json!({
                "pose": pose("Origin of triangles relative to reference frame"),
                "points": array(point3(), "Vertices to use for triangles, interpreted as a list of triples (0-1-2, 3-4-5, ...)"),
                "color": colour("Solid color to use for the whole shape. One of `color` or `colors` must be provided."),
                "colors": array(color("Color"), "Per-vertex colors (if specified, must have the same length as `points`). One of `color` or `colors` must be provided."),
                "indices": array(json!({ "type": "integer", "minimum": 0 }), "Indices into the `points` and `colors` attribute arrays, which can be used to avoid duplicating attribute data."),
            }),
        );
        let text = object(
            "foxglove.TextPrimitive",
            "A primitive representing a text label",
            json!({
                "pose": pose("Position of the center of the text box and orientation of the text. Identity orientation means the text is oriented in the xy-plane and flows from -x to +x."),
                "billboard": boolean("Whether the text should respect `pose.orientation` (false) or always face the camera (true)"),
                "font_size": number("Font size (height of one line of text)"),
                "scale_invariant": boolean("Indicates whether `font_size` is a fixed size in screen pixels (true), or specified in world coordinates and scales with distance from the camera (false)"),
                "color": colour("Color of the text"),
                "text": string("Text"),
            }),
        );
        let model = object(
            "foxglove.ModelPrimitive",
            "A primitive representing a 3D model file loaded from an external URL or embedded data",
            json!({
                "pose": pose("Origin of model relative to reference frame"),
                "scale": vector3("Scale factor to apply to the model along each axis"),
                "color": colour("Solid color to use for the whole model if `override_color` is true."),
                "override_color": boolean("Whether to use the color specified in `color` instead of any materials embedded in the original model."),
                "url": string("URL pointing to model file. One of `url` or `data` should be provided."),
                "media_type": string("[Media type](https://developer.mozilla.org/en-US/docs/Web/HTTP/Basics_of_HTTP/MIME_types) of embedded model (e.g. `model/gltf-binary`). Required if `data` is provided instead of `url`. Overrides the inferred media type if `url` is provided."),
                "data": json!({ "type": "string", "contentEncoding": "base64", "description": "Embedded model. One of `url` or `data` should be provided. If `data` is provided, `media_type` must be set to indicate the type of the data." }),
            }),
        );
        let key_value = object(
            "foxglove.KeyValuePair",
            "A key with its associated value",
            json!({ "key": string("Key"), "value": string("Value") }),
        );
        let entity = object(
            "foxglove.SceneEntity",
            "A visual element in a 3D scene. An entity may be composed of multiple primitives which all share the same frame of reference.",
            json!({
                "timestamp": time("Timestamp of the entity"),
                "frame_id": string("Frame of reference"),
                "id": string("Identifier for the entity. A entity will replace any prior entity on the same topic with the same `id`."),
                "lifetime": json!({
                    "type": "object",
                    "title": "duration",
                    "properties": {
                        "sec": { "type": "integer" },
                        "nsec": { "type": "integer", "minimum": 0, "maximum": 999_999_999 },
                    },
                    "description": "Length of time (relative to `timestamp`) after which the entity should be automatically removed. Zero value indicates the entity should remain visible until it is replaced or deleted.",
                }),
                "frame_locked": boolean("Whether the entity should keep its location in the fixed frame (false) or follow the frame specified in `frame_id` as it moves relative to the fixed frame (true)"),
                "metadata": array(key_value, "Additional user-provided metadata associated with the entity. Keys must be unique."),
                "arrows": array(arrow, "Arrow primitives"),
                "cubes": array(cube, "Cube primitives"),
                "spheres": array(sphere, "Sphere primitives"),
                "cylinders": array(cylinder, "Cylinder primitives"),
                "lines": array(line, "Line primitives"),
                "triangles": array(triangles, "Triangle list primitives"),
                "texts": array(text, "Text primitives"),
                "models": array(model, "Model primitives"),
            }),
        );
        top(
            Self::SCHEMA_NAME,
            "An update to the entities displayed in a 3D scene",
            json!({
                "deletions": array(deletion, "Scene entities to delete"),
                "entities": array(entity, "Scene entities to add or replace"),
            }),
        )
    }
}

/// `foxglove.CompressedImage`: a picture in a compressed format (here JPEG), `data`
/// base64 in JSON as the schema's `contentEncoding` says.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct CompressedImage<'a> {
    /// Exposure.
    pub timestamp: Time,
    /// The camera's optical frame (z out of the lens, x right, y down).
    pub frame_id: &'a str,
    /// The compressed picture, base64.
    pub data: &'a str,
    /// `jpeg`, `png`, ...
    pub format: &'a str,
}

impl CompressedImage<'_> {
    /// The schema's name.
    pub const SCHEMA_NAME: &'static str = "foxglove.CompressedImage";
    /// The JSON schema.
    pub fn schema() -> Value {
        top(
            Self::SCHEMA_NAME,
            "A compressed image",
            json!({
                "timestamp": time("Timestamp of image"),
                "frame_id": string("Frame of reference for the image. The origin of the frame is the optical center of the camera. +x points to the right in the image, +y points down, and +z points into the plane of the image."),
                "data": json!({ "type": "string", "contentEncoding": "base64", "description": "Compressed image data" }),
                "format": string("Image format"),
            }),
        )
    }
}

/// `foxglove.Point2`: a point in an image (px, from the top left pixel's corner).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Point2 {
    /// x (right).
    pub x: f64,
    /// y (down).
    pub y: f64,
}

/// `foxglove.CircleAnnotation`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CircleAnnotation {
    /// Time of the image it belongs to.
    pub timestamp: Time,
    /// Centre (px).
    pub position: Point2,
    /// Diameter (px).
    pub diameter: f64,
    /// Line thickness (px).
    pub thickness: f64,
    /// Fill.
    pub fill_color: Color,
    /// Outline.
    pub outline_color: Color,
}

/// `foxglove.TextAnnotation`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TextAnnotation {
    /// Time of the image it belongs to.
    pub timestamp: Time,
    /// Bottom-left origin of the text (px).
    pub position: Point2,
    /// The text.
    pub text: String,
    /// Font size (px).
    pub font_size: f64,
    /// Text colour.
    pub text_color: Color,
    /// Background colour.
    pub background_color: Color,
}

/// `foxglove.PointsAnnotation`: a closed outline (`type` 2, `LINE_LOOP`) or points.
#[derive(Debug, Clone, Serialize)]
pub struct PointsAnnotation {
    /// Time of the image it belongs to.
    pub timestamp: Time,
    /// 1 `POINTS`, 2 `LINE_LOOP`, 3 `LINE_STRIP`, 4 `LINE_LIST`.
    #[serde(rename = "type")]
    pub kind: u8,
    /// The points (px).
    pub points: Vec<Point2>,
    /// Outline colour.
    pub outline_color: Color,
    /// Per-point colours (none).
    pub outline_colors: Empty,
    /// Fill colour.
    pub fill_color: Color,
    /// Line thickness (px).
    pub thickness: f64,
}

/// `foxglove.ImageAnnotations`: circles, outlines and texts over an image.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct ImageAnnotations<'a> {
    /// Circles.
    pub circles: &'a [CircleAnnotation],
    /// Outlines.
    pub points: &'a [PointsAnnotation],
    /// Texts.
    pub texts: &'a [TextAnnotation],
}

impl ImageAnnotations<'_> {
    /// The schema's name.
    pub const SCHEMA_NAME: &'static str = "foxglove.ImageAnnotations";
    /// The JSON schema.
    pub fn schema() -> Value {
        let point2 = || {
            object(
                "foxglove.Point2",
                "A point representing a position in 2D space",
                json!({ "x": number("x coordinate position"), "y": number("y coordinate position") }),
            )
        };
        let circle = object(
            "foxglove.CircleAnnotation",
            "A circle annotation on a 2D image",
            json!({
                "timestamp": time("Timestamp of circle"),
                "position": point2(),
                "diameter": number("Circle diameter in pixels"),
                "thickness": number("Line thickness in pixels"),
                "fill_color": color("Fill color"),
                "outline_color": color("Outline color"),
            }),
        );
        let points = object(
            "foxglove.PointsAnnotation",
            "An array of points on a 2D image",
            json!({
                "timestamp": time("Timestamp of annotation"),
                "type": enumeration("foxglove.PointsAnnotationType", "Type of points annotation to draw", &["UNKNOWN", "POINTS", "LINE_LOOP", "LINE_STRIP", "LINE_LIST"]),
                "points": array(point2(), "Points in 2D image coordinates (pixels)."),
                "outline_color": color("Outline color"),
                "outline_colors": array(color("Color"), "Per-point colors, if `type` is `POINTS`, or per-segment stroke colors, if `type` is `LINE_LIST`, `LINE_STRIP` or `LINE_LOOP`."),
                "fill_color": color("Fill color"),
                "thickness": number("Stroke thickness in pixels"),
            }),
        );
        let text = object(
            "foxglove.TextAnnotation",
            "A text label on a 2D image",
            json!({
                "timestamp": time("Timestamp of annotation"),
                "position": point2(),
                "text": string("Text to display"),
                "font_size": number("Font size in pixels"),
                "text_color": color("Text color"),
                "background_color": color("Background fill color"),
            }),
        );
        top(
            Self::SCHEMA_NAME,
            "Array of annotations for a 2D image",
            json!({
                "circles": array(circle, "Circle annotations"),
                "points": array(points, "Points annotations"),
                "texts": array(text, "Text annotations"),
            }),
        )
    }
}

/// `foxglove.CameraCalibration`: a pinhole without distortion.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct CameraCalibration<'a> {
    /// When.
    pub timestamp: Time,
    /// The camera's optical frame.
    pub frame_id: &'a str,
    /// Image width (px).
    pub width: u32,
    /// Image height (px).
    pub height: u32,
    /// Distortion model (`plumb_bob`, its coefficients all zero).
    pub distortion_model: &'a str,
    /// Distortion coefficients.
    #[serde(rename = "D")]
    pub d: [f64; 5],
    /// Intrinsic matrix, row-major.
    #[serde(rename = "K")]
    pub k: [f64; 9],
    /// Rectification matrix (identity).
    #[serde(rename = "R")]
    pub r: [f64; 9],
    /// Projection matrix, row-major.
    #[serde(rename = "P")]
    pub p: [f64; 12],
}

impl<'a> CameraCalibration<'a> {
    /// The schema's name.
    pub const SCHEMA_NAME: &'static str = "foxglove.CameraCalibration";

    /// The calibration of `lens` at `frame_id`.
    pub fn of(timestamp: Time, frame_id: &'a str, lens: &crate::vision::Pinhole) -> Self {
        let (fx, fy, cx, cy) = (lens.fx, lens.fy, lens.cx, lens.cy);
        CameraCalibration {
            timestamp,
            frame_id,
            width: lens.width,
            height: lens.height,
            distortion_model: "plumb_bob",
            d: [0.0; 5],
            k: [fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0],
            r: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
            p: [fx, 0.0, cx, 0.0, 0.0, fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0],
        }
    }

    /// The JSON schema.
    pub fn schema() -> Value {
        let numbers = |n: usize, d: &str| json!({ "type": "array", "items": { "type": "number" }, "minItems": n, "maxItems": n, "description": d });
        let integer = |d: &str| json!({ "type": "integer", "minimum": 0, "description": d });
        top(
            Self::SCHEMA_NAME,
            "Camera calibration parameters",
            json!({
                "timestamp": time("Timestamp of calibration data"),
                "frame_id": string("Frame of reference for the camera. The origin of the frame is the optical center of the camera. +x points to the right in the image, +y points down, and +z points into the plane of the image."),
                "width": integer("Image width"),
                "height": integer("Image height"),
                "distortion_model": string("Name of distortion model"),
                "D": json!({ "type": "array", "items": { "type": "number" }, "description": "Distortion parameters" }),
                "K": numbers(9, "Intrinsic camera matrix (3x3 row-major matrix)"),
                "R": numbers(9, "Rectification matrix (stereo cameras only, 3x3 row-major matrix)"),
                "P": numbers(12, "Projection/camera matrix (3x4 row-major matrix)"),
            }),
        )
    }
}

/// A string message as ROS's `std_msgs/String`, the schema Foxglove's URDF layer takes a
/// robot description from (`{ "data": "<robot ...>" }`).
#[derive(Debug, Clone, Copy, Serialize)]
pub struct RobotDescription<'a> {
    /// The URDF's text.
    pub data: &'a str,
}

impl RobotDescription<'_> {
    /// The schema's name.
    pub const SCHEMA_NAME: &'static str = "std_msgs/String";
    /// The JSON schema.
    pub fn schema() -> Value {
        top(
            Self::SCHEMA_NAME,
            "A robot description (URDF)",
            json!({ "data": string("The URDF's XML text") }),
        )
    }
}

// Schema building blocks, as Foxglove's generated JSON schemas write them.

fn required_of(properties: &Value) -> Vec<String> {
    properties
        .as_object()
        .map(|p| p.keys().cloned().collect())
        .unwrap_or_default()
}

fn object(title: &str, description: &str, properties: Value) -> Value {
    let required = required_of(&properties);
    json!({
        "title": title,
        "description": description,
        "type": "object",
        "properties": properties,
        "required": required,
    })
}

fn top(title: &str, description: &str, properties: Value) -> Value {
    let mut s = object(title, description, properties);
    s["$comment"] = json!("Written by Strata after Foxglove's published schema of this name");
    s
}

fn string(description: &str) -> Value {
    json!({ "type": "string", "description": description })
}

fn number(description: &str) -> Value {
    json!({ "type": "number", "description": description })
}

fn boolean(description: &str) -> Value {
    json!({ "type": "boolean", "description": description })
}

fn array(items: Value, description: &str) -> Value {
    json!({ "type": "array", "items": items, "description": description })
}

fn enumeration(title: &str, description: &str, names: &[&str]) -> Value {
    let cases: Vec<Value> = names
        .iter()
        .enumerate()
        .map(|(i, n)| json!({ "title": n, "const": i }))
        .collect();
    json!({ "title": title, "description": description, "oneOf": cases })
}

fn time(description: &str) -> Value {
    json!({
        "type": "object",
        "title": "time",
        "properties": {
            "sec": { "type": "integer", "minimum": 0 },
            "nsec": { "type": "integer", "minimum": 0, "maximum": 999_999_999 },
        },
        "description": description,
    })
}

fn xyz(title: &str, description: &str) -> Value {
    object(
        title,
        description,
        json!({ "x": number("x coordinate"), "y": number("y coordinate"), "z": number("z coordinate") }),
    )
}

fn vector3(description: &str) -> Value {
    xyz("foxglove.Vector3", description)
}

fn point3() -> Value {
    xyz(
        "foxglove.Point3",
        "A point representing a position in 3D space",
    )
}

fn quaternion(description: &str) -> Value {
    object(
        "foxglove.Quaternion",
        description,
        json!({ "x": number("x value"), "y": number("y value"), "z": number("z value"), "w": number("w value") }),
    )
}

fn pose(description: &str) -> Value {
    object(
        "foxglove.Pose",
        description,
        json!({
            "position": vector3("Point denoting position in 3D space"),
            "orientation": quaternion("Quaternion denoting orientation in 3D space"),
        }),
    )
}

fn color(description: &str) -> Value {
    object(
        "foxglove.Color",
        description,
        json!({
            "r": number("Red value between 0 and 1"),
            "g": number("Green value between 0 and 1"),
            "b": number("Blue value between 0 and 1"),
            "a": number("Alpha value between 0 and 1"),
        }),
    )
}

fn frame_transform() -> Value {
    object(
        "foxglove.FrameTransform",
        "A transform between two reference frames in 3D space",
        json!({
            "timestamp": time("Timestamp of transform"),
            "parent_frame_id": string("Name of the parent frame"),
            "child_frame_id": string("Name of the child frame"),
            "translation": vector3("Translation component of the transform"),
            "rotation": quaternion("Rotation component of the transform"),
        }),
    )
}
