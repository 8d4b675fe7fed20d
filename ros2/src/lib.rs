//! Strata on a real robot over ROS 2, with no ROS installation: the robot's
//! `ros2_control` controllers spoken to over DDS/RTPS (the pure-Rust `ros2-client` and
//! RustDDS), as stock ROS 2 nodes (rmw_fastrtps, rmw_cyclonedds) speak.
//!
//! - [`Ros2Robot`] is a [`Backend`](strata_core::exec::Backend): it reads
//!   `sensor_msgs/JointState` (and `nav_msgs/Odometry` for a mobile base, `tf2_msgs/TFMessage`
//!   for bodies a perception node locates), and commands a `joint_trajectory_controller`
//!   with a short trajectory (the next few periods only, so that a robot whose Strata
//!   process dies stops at the end of it), or a `JointGroupVelocityController`, and a base
//!   with `geometry_msgs/Twist`; every command held to the joints' limits first.
//! - [`SimNode`] is the other side: the built-in simulator, with its faults, as a ROS 2
//!   robot that publishes what a `ros2_control` robot publishes and takes its commands.
//!
//! The wire: topics `rt/<namespace>/<name>`, DDS type names
//! `<package>::msg::dds_::<Name>_`, CDR final types. QoS as `ros2_control` uses them
//! (`rclcpp::SystemDefaultsQoS`: reliable, volatile, keep last): the state is read best
//! effort (matching a reliable or a best-effort publisher), commands are sent reliable.

pub mod limits;
pub mod msg;
mod node;
mod robot;

pub use limits::{JointLimits, LimitWatch, Limited, Limiter};
pub use node::{Coast, NodeReport, SimNode, SimNodeOptions};
pub use robot::{RobotStats, Ros2Robot};

use ros2_client::{MessageTypeName, Name, Node, NodeName, NodeOptions, QosProfile};
use std::time::Duration;

/// What can go wrong setting up or talking to a ROS 2 robot.
#[derive(Debug, thiserror::Error)]
pub enum Ros2Error {
    /// An option is out of its range or inconsistent.
    #[error("ros2 option `{option}`: {why}")]
    Option {
        /// The option.
        option: &'static str,
        /// What is wrong.
        why: String,
    },
    /// The cell does not have what the options name.
    #[error("ros2: {0}")]
    Cell(String),
    /// DDS could not create a participant, topic, reader or writer.
    #[error("ros2: {what}: {why}")]
    Dds {
        /// What was being created.
        what: String,
        /// What DDS said.
        why: String,
    },
    /// No joint state arrived in time, or one lacked joints the cell needs.
    #[error("ros2: {0}")]
    Connect(String),
    /// Bad input from the engine (a simulator that refused).
    #[error(transparent)]
    Core(#[from] strata_core::Error),
}

/// How commands are sent.
#[derive(Debug, Clone, PartialEq)]
pub enum CommandMode {
    /// `trajectory_msgs/JointTrajectory` on `/<namespace>/<controller>/joint_trajectory`,
    /// to a `joint_trajectory_controller`: the next `horizon` periods at the commanded
    /// velocity, the last point at rest. A robot that hears no more stops at its end.
    Trajectory {
        /// The controller's name.
        controller: String,
        /// Periods ahead each command reaches.
        horizon: usize,
    },
    /// `std_msgs/Float64MultiArray` on `/<namespace>/<controller>/commands`, to a
    /// `JointGroupVelocityController` (a `forward_command_controller`): the velocities in
    /// the cell's joint order. Such a controller keeps the last velocity it got: when the
    /// Strata process dies, the robot goes on moving until its own watchdog (if any)
    /// stops it.
    Velocity {
        /// The controller's name.
        controller: String,
    },
}

/// A ROS 2 connection to a robot of the cell.
#[derive(Debug, Clone, PartialEq)]
pub struct Ros2Options {
    /// The DDS domain (`ROS_DOMAIN_ID`), 0 to 232.
    pub domain: u16,
    /// The robot's namespace (`/tiago`; empty or `/` for none).
    pub namespace: String,
    /// Which of the cell's robots (`None`: the only one).
    pub robot: Option<String>,
    /// Control rate (Hz).
    pub rate: f64,
    /// The joint state topic, relative to the namespace.
    pub joint_states: String,
    /// How commands are sent.
    pub command: CommandMode,
    /// A mobile base's odometry topic (read) and velocity topic (sent), relative to the
    /// namespace; used when the robot has a planar base joint.
    pub odometry: String,
    /// The base's velocity topic.
    pub cmd_vel: String,
    /// The topic of `camera → body` transforms from a perception node (`None`: none).
    pub poses: Option<String>,
    /// No new joint state for this many periods stops the robot (the watchdog).
    pub deadline: f64,
    /// Read the joint state reliably (only a reliable publisher then matches).
    pub reliable_state: bool,
    /// The joints' acceleration limit (rad/s² or m/s²), which URDF does not carry.
    pub acceleration: f64,
    /// The longest wait for the first joint state (s).
    pub connect_timeout: f64,
    /// A gripper's command, `std_msgs/Float64MultiArray` on
    /// `<gripper>_controller/commands` (a forward position controller of its fingers, the
    /// gripper's name without the robot's prefix): this value to open...
    pub gripper_open: f64,
    /// ... and this to close.
    pub gripper_closed: f64,
    /// The base's top speed (m/s) and turn rate (rad/s): its velocity is scaled as a whole
    /// into them (URDF gives a planar joint none).
    pub base_speed: f64,
    /// The base's top turn rate (rad/s).
    pub base_turn: f64,
    /// Send the base's velocity as `geometry_msgs/TwistStamped` (what
    /// `diff_drive_controller` takes on Jazzy, and on Humble by default), else `Twist`.
    pub stamped_cmd_vel: bool,
    /// The robot must start within this of the plan's start on every joint (rad or m).
    pub start_tolerance: f64,
}

impl Default for Ros2Options {
    fn default() -> Self {
        Ros2Options {
            domain: 0,
            namespace: String::new(),
            robot: None,
            rate: 500.0,
            joint_states: "joint_states".into(),
            command: CommandMode::Trajectory {
                controller: "joint_trajectory_controller".into(),
                horizon: 5,
            },
            odometry: "odom".into(),
            cmd_vel: "cmd_vel".into(),
            poses: Some("tf".into()),
            deadline: 3.0,
            reliable_state: false,
            acceleration: 10.0,
            connect_timeout: 10.0,
            gripper_open: 0.0,
            gripper_closed: 1.0,
            base_speed: 1.5,
            base_turn: 2.0,
            stamped_cmd_vel: true,
            start_tolerance: 0.01,
        }
    }
}

impl Ros2Options {
    /// Fails unless every option is in its range.
    pub fn validate(&self) -> Result<(), Ros2Error> {
        let bad = |option, why: String| Err(Ros2Error::Option { option, why });
        if self.domain > 232 {
            return bad(
                "domain",
                format!("{} is past 232, the last DDS domain", self.domain),
            );
        }
        if !(self.rate.is_finite() && (1.0..=5000.0).contains(&self.rate)) {
            return bad("rate", format!("{} Hz is not in 1 to 5000 Hz", self.rate));
        }
        if !(self.deadline.is_finite() && (1.0..=1000.0).contains(&self.deadline)) {
            return bad(
                "deadline",
                format!("{} periods is not in 1 to 1000", self.deadline),
            );
        }
        if !(self.acceleration.is_finite() && self.acceleration > 0.0) {
            return bad(
                "acceleration",
                format!("{} is not a positive limit", self.acceleration),
            );
        }
        if !(self.gripper_open.is_finite() && self.gripper_closed.is_finite())
            || self.gripper_open == self.gripper_closed
        {
            return bad(
                "gripper_closed",
                format!(
                    "{} and {} are not two finite values",
                    self.gripper_open, self.gripper_closed
                ),
            );
        }
        for (option, x) in [
            ("base_speed", self.base_speed),
            ("base_turn", self.base_turn),
            ("start_tolerance", self.start_tolerance),
        ] {
            if !(x.is_finite() && x > 0.0) {
                return bad(option, format!("{x} is not a positive number"));
            }
        }
        if !(self.connect_timeout.is_finite() && (0.0..=600.0).contains(&self.connect_timeout)) {
            return bad(
                "connect_timeout",
                format!("{} s is not in 0 to 600 s", self.connect_timeout),
            );
        }
        if let CommandMode::Trajectory { horizon, .. } = self.command {
            if !(2..=1000).contains(&horizon) {
                return bad("horizon", format!("{horizon} periods is not in 2 to 1000"));
            }
        }
        topic(&self.namespace, &self.joint_states)?;
        topic(&self.namespace, &self.odometry)?;
        topic(&self.namespace, &self.cmd_vel)?;
        if let Some(p) = &self.poses {
            topic(&self.namespace, p)?;
        }
        Ok(())
    }

    /// The command topic.
    pub fn command_topic(&self) -> String {
        match &self.command {
            CommandMode::Trajectory { controller, .. } => format!("{controller}/joint_trajectory"),
            CommandMode::Velocity { controller } => format!("{controller}/commands"),
        }
    }

    /// The command topic of gripper `gripper` (its name in the robot, without the robot's
    /// prefix).
    pub fn gripper_topic(gripper: &str) -> String {
        format!("{gripper}_controller/commands")
    }

    /// The period (s).
    pub fn dt(&self) -> f64 {
        1.0 / self.rate
    }
}

/// The ROS 2 name of topic `name` in `namespace`, checked as rcl checks names.
pub fn topic(namespace: &str, name: &str) -> Result<Name, Ros2Error> {
    // `tiago` is `/tiago`, as the node's namespace is.
    let ns = namespace.trim_end_matches('/');
    let ns = if ns.is_empty() || ns.starts_with('/') {
        ns.to_string()
    } else {
        format!("/{ns}")
    };
    let full = if name.starts_with('/') {
        name.to_string()
    } else {
        format!("{ns}/{name}")
    };
    Name::parse(&full).map_err(|e| Ros2Error::Option {
        option: "topic",
        why: format!("`{full}` is not a ROS 2 topic name: {e:?}"),
    })
}

/// The DDS topic name (`rt/...`) of a ROS 2 topic, as rmw layers name it.
pub fn dds_topic(namespace: &str, name: &str) -> Result<String, Ros2Error> {
    let n = topic(namespace, name)?;
    let node = NodeName::new("/", "strata").map_err(|e| Ros2Error::Option {
        option: "namespace",
        why: format!("{e:?}"),
    })?;
    Ok(n.to_dds_name("rt", &node, ""))
}

/// A node in `domain` named `name` in `namespace`.
pub(crate) fn node(domain: u16, namespace: &str, name: &str) -> Result<Node, Ros2Error> {
    let dds = |what: &str, why: String| Ros2Error::Dds {
        what: what.to_string(),
        why,
    };
    let context = ros2_client::Context::with_options(
        ros2_client::dds::ContextOptions::new().domain_id(domain),
    )
    .map_err(|e| dds("the DDS participant", format!("{e:?}")))?;
    let ns = match namespace.trim_end_matches('/') {
        "" => "/".to_string(),
        ns if ns.starts_with('/') => ns.to_string(),
        ns => format!("/{ns}"),
    };
    let name = NodeName::new(&ns, name).map_err(|e| Ros2Error::Option {
        option: "namespace",
        why: format!("`{namespace}`: {e:?}"),
    })?;
    context
        .new_node(name, NodeOptions::new().enable_rosout(false))
        .map_err(|e| dds("the node", format!("{e:?}")))
}

/// QoS of the state topics as read: best effort, the latest sample.
pub(crate) fn state_qos(reliable: bool) -> QosProfile {
    let q = QosProfile::subscription_default()
        .history(ros2_client::qos::History::KeepLast { depth: 10 });
    if reliable {
        q.reliability_reliable(ros2_client::qos::WhenFull::DEFAULT)
    } else {
        q
    }
}

/// QoS of commands and of what the simulator node publishes: reliable, volatile, keep
/// last 10 (`rclcpp::SystemDefaultsQoS` on Fast DDS and Cyclone DDS).
pub(crate) fn reliable_qos() -> QosProfile {
    QosProfile::publisher_default()
        .reliability_reliable(ros2_client::qos::WhenFull::Wait(Duration::from_millis(2)))
        .history(ros2_client::qos::History::KeepLast { depth: 10 })
}

/// A topic of message type `M`.
pub(crate) fn make_topic<M: msg::Message>(
    node: &Node,
    namespace: &str,
    name: &str,
    qos: &QosProfile,
) -> Result<ros2_client::dds::rustdds::Topic, Ros2Error> {
    let n = topic(namespace, name)?;
    node.create_topic(&n, MessageTypeName::new(M::PACKAGE, M::NAME), qos)
        .map_err(|e| Ros2Error::Dds {
            what: format!("topic `{}`", n),
            why: format!("{e:?}"),
        })
}

/// The wall clock as ROS time (s since the Unix epoch).
pub fn ros_now() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The wire names rclcpp gives: `rt/` and the namespace before the topic, and the
    /// message type's DDS name.
    #[test]
    fn wire_names_are_those_of_rclcpp() {
        assert_eq!(
            dds_topic("/tiago", "joint_states").unwrap(),
            "rt/tiago/joint_states"
        );
        assert_eq!(dds_topic("", "joint_states").unwrap(), "rt/joint_states");
        assert_eq!(
            dds_topic("/tiago/", "joint_trajectory_controller/joint_trajectory").unwrap(),
            "rt/tiago/joint_trajectory_controller/joint_trajectory"
        );
        assert_eq!(dds_topic("/tiago", "/tf").unwrap(), "rt/tf");
        assert_eq!(
            dds_topic("tiago", "joint_states").unwrap(),
            "rt/tiago/joint_states"
        );
        assert_eq!(
            msg::dds_type_name::<msg::JointState>(),
            "sensor_msgs::msg::dds_::JointState_"
        );
        assert_eq!(
            MessageTypeName::new("trajectory_msgs", "JointTrajectory").dds_msg_type(),
            msg::dds_type_name::<msg::JointTrajectory>()
        );
        assert!(topic("/tiago", "joint states").is_err());
        assert!(topic("/tia//go", "x").is_err());
    }

    #[test]
    fn options_out_of_range_are_refused_by_name() {
        let o = Ros2Options {
            domain: 300,
            ..Ros2Options::default()
        };
        assert!(o.validate().unwrap_err().to_string().contains("`domain`"));
        let o = Ros2Options {
            rate: f64::NAN,
            ..Ros2Options::default()
        };
        assert!(o.validate().unwrap_err().to_string().contains("`rate`"));
        assert!(Ros2Options::default().validate().is_ok());
    }
}
