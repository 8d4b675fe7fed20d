//! The executor's channels: one message type per topic, each with the JSON schema a
//! reader (Foxglove, the Python `mcap` reader) shows it by.
//!
//! Messages borrow their slices and strings so that recording a tick copies nothing
//! before serialisation. Times in messages are seconds from the run's start (`t`); the
//! MCAP log time of the same message is in nanoseconds (see [`super::seconds_to_ns`]).

use serde::Serialize;
use serde_json::{json, Value};

use super::{ChannelId, Recorder};
use crate::Result;

fn number_array(description: &str) -> Value {
    json!({ "type": "array", "items": { "type": "number" }, "description": description })
}

fn fixed_number_array(len: usize, description: &str) -> Value {
    json!({
        "type": "array",
        "items": { "type": "number" },
        "minItems": len,
        "maxItems": len,
        "description": description,
    })
}

fn time() -> Value {
    json!({ "type": "number", "description": "time from the run's start (s)" })
}

fn index(description: &str) -> Value {
    json!({ "type": "integer", "minimum": 0, "description": description })
}

fn text(description: &str) -> Value {
    json!({ "type": "string", "description": description })
}

fn one_of(values: &[&str], description: &str) -> Value {
    json!({ "type": "string", "enum": values, "description": description })
}

fn object(properties: Value) -> Value {
    // Every field is always written, so every field is required.
    let required: Vec<String> = properties
        .as_object()
        .map(|p| p.keys().cloned().collect())
        .unwrap_or_default();
    json!({ "type": "object", "properties": properties, "required": required })
}

fn schema(title: &str, properties: Value) -> Value {
    let mut schema = object(properties);
    schema["$schema"] = json!("http://json-schema.org/draft-07/schema#");
    schema["title"] = json!(title);
    schema
}

/// `/joint_state`: the measured (or simulated) configuration and velocity.
///
/// Positions and velocities have their own name lists: they differ in length when the
/// cell has a free object, whose pose has 7 coordinates (`x y z qx qy qz qw`) and whose
/// velocity 6 (`vx vy vz wx wy wz`, a twist in the object's own frame).
#[derive(Debug, Clone, Copy, Serialize)]
pub struct JointState<'a> {
    /// Time (s).
    pub t: f64,
    /// Configuration coordinate names, one per entry of `position` (see
    /// [`crate::model::Model::q_names`]).
    pub names: &'a [String],
    /// Coordinates (rad, m, or quaternion components).
    pub position: &'a [f64],
    /// Velocity coordinate names, one per entry of `velocity` (see
    /// [`crate::model::Model::v_names`]).
    pub velocity_names: &'a [String],
    /// Coordinate velocities (rad/s or m/s).
    pub velocity: &'a [f64],
}

impl JointState<'_> {
    /// The topic.
    pub const TOPIC: &'static str = "/joint_state";
    /// The schema's name.
    pub const SCHEMA_NAME: &'static str = "strata.JointState";
    /// The JSON schema.
    pub fn schema() -> Value {
        let names =
            |d: &str| json!({ "type": "array", "items": { "type": "string" }, "description": d });
        schema(
            Self::SCHEMA_NAME,
            json!({
                "t": time(),
                "names": names("the name of each entry of `position`"),
                "position": number_array("configuration coordinates (rad, m, or quaternion components)"),
                "velocity_names": names("the name of each entry of `velocity`"),
                "velocity": number_array("velocity coordinates (rad/s, m/s; a free body's twist in its own frame)"),
            }),
        )
    }
}

/// `/command`: the velocity the controller sent.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Command<'a> {
    /// Time (s).
    pub t: f64,
    /// Commanded velocities, in the order of `/joint_state`'s `velocity_names`.
    pub velocity: &'a [f64],
}

impl Command<'_> {
    /// The topic.
    pub const TOPIC: &'static str = "/command";
    /// The schema's name.
    pub const SCHEMA_NAME: &'static str = "strata.Command";
    /// The JSON schema.
    pub fn schema() -> Value {
        schema(
            Self::SCHEMA_NAME,
            json!({
                "t": time(),
                "velocity": number_array("commanded coordinate velocities (rad/s or m/s)"),
            }),
        )
    }
}

/// One task of a [`TaskError`], with the priority level it is in.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct TaskEntry<'a> {
    /// Priority (0 is the highest).
    pub level: usize,
    /// The task's description.
    pub task: &'a str,
    /// The task's error vector.
    pub error: &'a [f64],
    /// Euclidean norm of `error`, so that a plot needs no computed series.
    pub norm: f64,
}

/// `/task_error`: how far each task of the current segment's stack is from its target.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct TaskError<'a> {
    /// Time (s).
    pub t: f64,
    /// Index of the plan segment being executed.
    pub segment: usize,
    /// The segment's edge.
    pub edge: &'a str,
    /// The stack's tasks, in priority order (`levels`, as the recordings have always
    /// named the list).
    pub levels: &'a [TaskEntry<'a>],
}

impl TaskError<'_> {
    /// The topic.
    pub const TOPIC: &'static str = "/task_error";
    /// The schema's name.
    pub const SCHEMA_NAME: &'static str = "strata.TaskError";
    /// The JSON schema.
    pub fn schema() -> Value {
        let level = object(json!({
                "level": index("priority (0 is the highest)"),
                "task": text("the task"),
                "error": number_array("the task's error vector"),
                "norm": { "type": "number", "description": "norm of the error" },
        }));
        schema(
            Self::SCHEMA_NAME,
            json!({
                "t": time(),
                "segment": index("plan segment index"),
                "edge": text("the segment's edge"),
                "levels": { "type": "array", "items": level },
            }),
        )
    }
}

/// What happened to a segment, in a [`SegmentEvent`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum SegmentPhase {
    /// The segment started.
    Start,
    /// The segment reached its end.
    End,
    /// The segment was given up.
    Abort,
}

/// `/segment`: a segment of the plan starting, ending or being aborted.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct SegmentEvent<'a> {
    /// Time (s).
    pub t: f64,
    /// Index of the segment in the plan.
    pub index: usize,
    /// The segment's edge.
    pub edge: &'a str,
    /// What happened.
    pub event: SegmentPhase,
    /// Why (empty when there is nothing to say, as at a start).
    pub reason: &'a str,
}

impl SegmentEvent<'_> {
    /// The topic.
    pub const TOPIC: &'static str = "/segment";
    /// The schema's name.
    pub const SCHEMA_NAME: &'static str = "strata.SegmentEvent";
    /// The JSON schema.
    pub fn schema() -> Value {
        schema(
            Self::SCHEMA_NAME,
            json!({
                "t": time(),
                "index": index("segment index in the plan"),
                "edge": text("the segment's edge"),
                "event": one_of(&["start", "end", "abort"], "what happened"),
                "reason": text("why; empty when there is nothing to say"),
            }),
        )
    }
}

/// `/camera`: the pose of tag `tag_b` in the frame of tag `tag_a`, as one camera saw them.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct CameraMeasurement<'a> {
    /// Time (s).
    pub t: f64,
    /// The camera's name.
    pub camera: &'a str,
    /// The reference tag's id.
    pub tag_a: u32,
    /// The measured tag's id.
    pub tag_b: u32,
    /// Translation (m).
    pub position: [f64; 3],
    /// Rotation as a unit quaternion `x, y, z, w`.
    pub quaternion: [f64; 4],
    /// Reprojection residual (pixels), the measurement's quality.
    pub residual_px: f64,
}

impl CameraMeasurement<'_> {
    /// The topic.
    pub const TOPIC: &'static str = "/camera";
    /// The schema's name.
    pub const SCHEMA_NAME: &'static str = "strata.CameraMeasurement";
    /// The JSON schema.
    pub fn schema() -> Value {
        schema(
            Self::SCHEMA_NAME,
            json!({
                "t": time(),
                "camera": text("the camera"),
                "tag_a": index("reference tag id"),
                "tag_b": index("measured tag id"),
                "position": fixed_number_array(3, "tag_b in tag_a: translation (m)"),
                "quaternion": fixed_number_array(4, "tag_b in tag_a: rotation (x, y, z, w)"),
                "residual_px": { "type": "number", "description": "reprojection residual (px)" },
            }),
        )
    }
}

/// Severity of an [`Event`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum EventLevel {
    /// For information.
    Info,
    /// Something that may need attention.
    Warn,
    /// Something that went wrong.
    Error,
}

/// `/event`: a line of the run's log.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Event<'a> {
    /// Time (s).
    pub t: f64,
    /// Severity.
    pub level: EventLevel,
    /// The message.
    pub text: &'a str,
}

impl Event<'_> {
    /// The topic.
    pub const TOPIC: &'static str = "/event";
    /// The schema's name.
    pub const SCHEMA_NAME: &'static str = "strata.Event";
    /// The JSON schema.
    pub fn schema() -> Value {
        schema(
            Self::SCHEMA_NAME,
            json!({
                "t": time(),
                "level": one_of(&["info", "warn", "error"], "severity"),
                "text": text("the message"),
            }),
        )
    }
}

/// The executor's six channels, registered on one recorder.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ExecutorChannels {
    /// [`JointState`] on `/joint_state`.
    pub joint_state: ChannelId,
    /// [`Command`] on `/command`.
    pub command: ChannelId,
    /// [`TaskError`] on `/task_error`.
    pub task_error: ChannelId,
    /// [`SegmentEvent`] on `/segment`.
    pub segment: ChannelId,
    /// [`CameraMeasurement`] on `/camera`.
    pub camera: ChannelId,
    /// [`Event`] on `/event`.
    pub event: ChannelId,
}

impl ExecutorChannels {
    /// Registers all six channels on `recorder`.
    pub fn register(recorder: &mut Recorder) -> Result<Self> {
        Ok(ExecutorChannels {
            joint_state: recorder.channel(
                JointState::TOPIC,
                JointState::SCHEMA_NAME,
                &JointState::schema(),
            )?,
            command: recorder.channel(Command::TOPIC, Command::SCHEMA_NAME, &Command::schema())?,
            task_error: recorder.channel(
                TaskError::TOPIC,
                TaskError::SCHEMA_NAME,
                &TaskError::schema(),
            )?,
            segment: recorder.channel(
                SegmentEvent::TOPIC,
                SegmentEvent::SCHEMA_NAME,
                &SegmentEvent::schema(),
            )?,
            camera: recorder.channel(
                CameraMeasurement::TOPIC,
                CameraMeasurement::SCHEMA_NAME,
                &CameraMeasurement::schema(),
            )?,
            event: recorder.channel(Event::TOPIC, Event::SCHEMA_NAME, &Event::schema())?,
        })
    }
}
