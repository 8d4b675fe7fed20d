//! The ROS 2 messages the backend speaks, laid out field for field as their `.msg` files
//! are, so that CDR encodes them as rclcpp does (DDS types are final: no headers between
//! fields). Each type carries its ROS package and name; on the wire its DDS type name is
//! `<package>::msg::dds_::<Name>_`.

use serde::de::{Error as _, SeqAccess, Visitor};
use serde::ser::SerializeTuple;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// A message type's ROS package and name.
pub trait Message: Serialize + for<'de> Deserialize<'de> + 'static {
    /// Its package, e.g. `sensor_msgs`.
    const PACKAGE: &'static str;
    /// Its name, e.g. `JointState`.
    const NAME: &'static str;
}

/// The DDS type name of `M` as ROS 2's rmw layers name it.
pub fn dds_type_name<M: Message>() -> String {
    format!("{}::msg::dds_::{}_", M::PACKAGE, M::NAME)
}

macro_rules! message {
    ($t:ty, $pkg:literal, $name:literal) => {
        impl Message for $t {
            const PACKAGE: &'static str = $pkg;
            const NAME: &'static str = $name;
        }
    };
}

/// `builtin_interfaces/Time` (and `Duration`, the same layout).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Time {
    /// Seconds.
    pub sec: i32,
    /// Nanoseconds, below 10⁹.
    pub nanosec: u32,
}

impl Time {
    /// The time of `seconds` (rounded to the nanosecond; negative seconds are clamped to
    /// zero, past 2038 to its end: ROS 2's own range).
    pub fn from_secs(seconds: f64) -> Time {
        let s = seconds.clamp(0.0, i32::MAX as f64);
        let whole = s.floor();
        let nanos = ((s - whole) * 1e9).round();
        if nanos >= 1e9 {
            return Time {
                sec: whole as i32 + 1,
                nanosec: 0,
            };
        }
        Time {
            sec: whole as i32,
            nanosec: nanos as u32,
        }
    }

    /// In seconds.
    pub fn secs(&self) -> f64 {
        self.sec as f64 + self.nanosec as f64 * 1e-9
    }
}

/// `std_msgs/Header`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Header {
    /// Time stamp.
    pub stamp: Time,
    /// The frame the data is in.
    pub frame_id: String,
}

/// `sensor_msgs/JointState`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct JointState {
    /// Stamp and frame.
    pub header: Header,
    /// Joint names.
    pub name: Vec<String>,
    /// Positions (rad or m), in `name`'s order (or empty).
    pub position: Vec<f64>,
    /// Velocities (rad/s or m/s), or empty.
    pub velocity: Vec<f64>,
    /// Efforts, or empty.
    pub effort: Vec<f64>,
}
message!(JointState, "sensor_msgs", "JointState");

/// `trajectory_msgs/JointTrajectoryPoint`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct JointTrajectoryPoint {
    /// Positions.
    pub positions: Vec<f64>,
    /// Velocities.
    pub velocities: Vec<f64>,
    /// Accelerations.
    pub accelerations: Vec<f64>,
    /// Efforts.
    pub effort: Vec<f64>,
    /// When the point is reached, from the trajectory's start (`builtin_interfaces/Duration`).
    pub time_from_start: Time,
}

/// `trajectory_msgs/JointTrajectory`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct JointTrajectory {
    /// Its start (zero: at once).
    pub header: Header,
    /// The joints, in the points' order.
    pub joint_names: Vec<String>,
    /// The points.
    pub points: Vec<JointTrajectoryPoint>,
}
message!(JointTrajectory, "trajectory_msgs", "JointTrajectory");

/// `std_msgs/MultiArrayDimension`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct MultiArrayDimension {
    /// Label.
    pub label: String,
    /// Size.
    pub size: u32,
    /// Stride.
    pub stride: u32,
}

/// `std_msgs/MultiArrayLayout`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct MultiArrayLayout {
    /// Dimensions.
    pub dim: Vec<MultiArrayDimension>,
    /// Offset of the first element.
    pub data_offset: u32,
}

/// `std_msgs/Float64MultiArray`: what a `forward_command_controller` (a
/// `JointGroupVelocityController`) takes on `~/commands`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Float64MultiArray {
    /// Layout (empty: a flat array).
    pub layout: MultiArrayLayout,
    /// The values, in the controller's joint order.
    pub data: Vec<f64>,
}
message!(Float64MultiArray, "std_msgs", "Float64MultiArray");

/// `geometry_msgs/Vector3` (and `Point`, the same layout).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Vector3 {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}

/// `geometry_msgs/Quaternion`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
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

impl Default for Quaternion {
    fn default() -> Self {
        Quaternion {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.0,
        }
    }
}

/// `geometry_msgs/Pose`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Pose {
    /// Position.
    pub position: Vector3,
    /// Orientation.
    pub orientation: Quaternion,
}

/// `geometry_msgs/Transform`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Transform {
    /// Translation.
    pub translation: Vector3,
    /// Rotation.
    pub rotation: Quaternion,
}

/// `geometry_msgs/Twist`: a base's velocity in its own frame, on `cmd_vel`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Twist {
    /// Linear (m/s).
    pub linear: Vector3,
    /// Angular (rad/s).
    pub angular: Vector3,
}
message!(Twist, "geometry_msgs", "Twist");

/// `geometry_msgs/TwistStamped`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct TwistStamped {
    /// Stamp and frame.
    pub header: Header,
    /// The twist.
    pub twist: Twist,
}
message!(TwistStamped, "geometry_msgs", "TwistStamped");

/// A 6×6 covariance, row-major: a fixed `float64[36]`, encoded without a length.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Covariance(pub [f64; 36]);

impl Default for Covariance {
    fn default() -> Self {
        Covariance([0.0; 36])
    }
}

impl Serialize for Covariance {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut t = s.serialize_tuple(36)?;
        for x in &self.0 {
            t.serialize_element(x)?;
        }
        t.end()
    }
}

impl<'de> Deserialize<'de> for Covariance {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = Covariance;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("36 numbers")
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut a: A) -> Result<Covariance, A::Error> {
                let mut c = [0.0; 36];
                for (i, x) in c.iter_mut().enumerate() {
                    *x = a
                        .next_element()?
                        .ok_or_else(|| A::Error::invalid_length(i, &self))?;
                }
                Ok(Covariance(c))
            }
        }
        d.deserialize_tuple(36, V)
    }
}

/// `geometry_msgs/PoseWithCovariance`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct PoseWithCovariance {
    /// Pose.
    pub pose: Pose,
    /// Its covariance.
    pub covariance: Covariance,
}

/// `geometry_msgs/TwistWithCovariance`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct TwistWithCovariance {
    /// Twist.
    pub twist: Twist,
    /// Its covariance.
    pub covariance: Covariance,
}

/// `nav_msgs/Odometry`: a mobile base's pose in its odometry frame.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Odometry {
    /// Stamp; `frame_id` the odometry frame.
    pub header: Header,
    /// The base frame.
    pub child_frame_id: String,
    /// The base's pose in the odometry frame.
    pub pose: PoseWithCovariance,
    /// Its velocity, in the base frame.
    pub twist: TwistWithCovariance,
}
message!(Odometry, "nav_msgs", "Odometry");

/// `geometry_msgs/TransformStamped`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct TransformStamped {
    /// Stamp; `frame_id` the parent frame.
    pub header: Header,
    /// The child frame.
    pub child_frame_id: String,
    /// The child's pose in the parent.
    pub transform: Transform,
}

/// `tf2_msgs/TFMessage`: what `/tf` carries.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct TfMessage {
    /// The transforms.
    pub transforms: Vec<TransformStamped>,
}
message!(TfMessage, "tf2_msgs", "TFMessage");

impl From<&nalgebra::Isometry3<f64>> for Transform {
    fn from(p: &nalgebra::Isometry3<f64>) -> Transform {
        let t = p.translation.vector;
        let q = p.rotation.quaternion();
        Transform {
            translation: Vector3 {
                x: t.x,
                y: t.y,
                z: t.z,
            },
            rotation: Quaternion {
                x: q.i,
                y: q.j,
                z: q.k,
                w: q.w,
            },
        }
    }
}

impl Transform {
    /// As an isometry; `None` when the rotation is not a unit quaternion (to 1e-3) or a
    /// number is not finite.
    pub fn isometry(&self) -> Option<nalgebra::Isometry3<f64>> {
        isometry(self.translation, self.rotation)
    }
}

impl Pose {
    /// As an isometry; `None` as for [`Transform::isometry`].
    pub fn isometry(&self) -> Option<nalgebra::Isometry3<f64>> {
        isometry(self.position, self.orientation)
    }
}

fn isometry(t: Vector3, r: Quaternion) -> Option<nalgebra::Isometry3<f64>> {
    let q = nalgebra::Quaternion::new(r.w, r.x, r.y, r.z);
    let finite = [t.x, t.y, t.z, r.x, r.y, r.z, r.w]
        .iter()
        .all(|x| x.is_finite());
    if !finite || (q.norm() - 1.0).abs() > 1e-3 {
        return None;
    }
    Some(nalgebra::Isometry3::from_parts(
        nalgebra::Translation3::new(t.x, t.y, t.z),
        nalgebra::UnitQuaternion::from_quaternion(q),
    ))
}
