//! A robot over ROS 2 as a script value: `ros2(#{ ... })`, what `cell.execute` runs on
//! instead of `sim(...)`.

use super::plan::{check_keys, opt_num};
use super::{script_error, whole, Fallible};
use crate::docs::Registry;
use rhai::Map;
use strata_ros2::{CommandMode, Ros2Options};

/// A ROS 2 connection to a robot, as a script value.
#[derive(Clone)]
pub struct Ros2Ref(pub(crate) Ros2Options);

fn text(m: &Map, key: &str) -> Fallible<Option<String>> {
    m.get(key)
        .map(|v| {
            v.clone().into_string().map_err(|t| {
                script_error(format!("ros2 option `{key}`: expected a string, got {t}"))
            })
        })
        .transpose()
}

/// `ros2(#{ ... })`.
pub(crate) fn ros2(m: &Map) -> Fallible<Ros2Ref> {
    check_keys(
        m,
        "ros2",
        &[
            "domain",
            "namespace",
            "robot",
            "rate",
            "command",
            "controller",
            "horizon",
            "joint_states",
            "odometry",
            "cmd_vel",
            "poses",
            "deadline",
            "reliable_state",
            "acceleration",
            "connect_timeout",
            "gripper_open",
            "gripper_closed",
            "base_speed",
            "base_turn",
            "stamped_cmd_vel",
            "start_tolerance",
        ],
    )?;
    let d = Ros2Options::default();
    let range = |lo, hi| strata_core::bounds::Range::closed(lo, hi, "");
    let domain = match m.get("domain") {
        Some(v) => whole(v, "ros2 option `domain`", range(0.0, 232.0))? as u16,
        None => d.domain,
    };
    let horizon = match m.get("horizon") {
        Some(v) => whole(v, "ros2 option `horizon`", range(2.0, 1000.0))? as usize,
        None => 5,
    };
    let controller = text(m, "controller")?;
    let command = match text(m, "command")?.as_deref() {
        None | Some("trajectory") => CommandMode::Trajectory {
            controller: controller.unwrap_or_else(|| "joint_trajectory_controller".into()),
            horizon,
        },
        Some("velocity") => {
            if m.contains_key("horizon") {
                return Err(script_error(
                    "ros2 option `horizon`: a velocity command has no horizon (it holds until the next); drop it or use `command: \"trajectory\"`",
                ));
            }
            CommandMode::Velocity {
                controller: controller.unwrap_or_else(|| "velocity_controller".into()),
            }
        }
        Some(other) => {
            return Err(script_error(format!(
                "ros2 option `command`: expected \"trajectory\" or \"velocity\", got \"{other}\""
            )))
        }
    };
    let poses = match m.get("poses") {
        None => d.poses.clone(),
        Some(v) if v.is_unit() => None,
        Some(_) => text(m, "poses")?,
    };
    let flag = |key: &str, default: bool| -> Fallible<bool> {
        match m.get(key) {
            None => Ok(default),
            Some(v) => v.as_bool().map_err(|t| {
                script_error(format!(
                    "ros2 option `{key}`: expected true or false, got {t}"
                ))
            }),
        }
    };
    let reliable_state = flag("reliable_state", d.reliable_state)?;
    let o = Ros2Options {
        domain,
        namespace: text(m, "namespace")?.unwrap_or(d.namespace.clone()),
        robot: text(m, "robot")?,
        rate: opt_num(m, "rate", d.rate)?,
        joint_states: text(m, "joint_states")?.unwrap_or(d.joint_states.clone()),
        command,
        odometry: text(m, "odometry")?.unwrap_or(d.odometry.clone()),
        cmd_vel: text(m, "cmd_vel")?.unwrap_or(d.cmd_vel.clone()),
        poses,
        deadline: opt_num(m, "deadline", d.deadline)?,
        reliable_state,
        acceleration: opt_num(m, "acceleration", d.acceleration)?,
        connect_timeout: opt_num(m, "connect_timeout", d.connect_timeout)?,
        gripper_open: opt_num(m, "gripper_open", d.gripper_open)?,
        gripper_closed: opt_num(m, "gripper_closed", d.gripper_closed)?,
        base_speed: opt_num(m, "base_speed", d.base_speed)?,
        base_turn: opt_num(m, "base_turn", d.base_turn)?,
        stamped_cmd_vel: flag("stamped_cmd_vel", d.stamped_cmd_vel)?,
        start_tolerance: opt_num(m, "start_tolerance", d.start_tolerance)?,
    };
    o.validate().map_err(script_error)?;
    Ok(Ros2Ref(o))
}

fn describe(o: &Ros2Options) -> String {
    let ns = if o.namespace.is_empty() {
        "/"
    } else {
        o.namespace.as_str()
    };
    format!(
        "ROS 2 robot (domain {}, namespace {ns}, {} Hz, commands on {})",
        o.domain,
        o.rate,
        o.command_topic()
    )
}

pub(super) fn register(reg: &mut Registry<'_>) {
    reg.engine().register_type_with_name::<Ros2Ref>("Ros2");
    reg.section("On a real robot (ROS 2)");
    reg.doc(
        "ros2(options: map) -> Ros2",
        "A robot driven by ros2_control over ROS 2, for `cell.execute(plan, rules, ros2(...))` in place of `sim(...)`; no ROS installation is needed. Options: `domain` (the DDS domain, 0 to 232, default 0), `namespace` (`\"/tiago\"`), `robot` (which of the cell's robots; default the only one), `rate` (control rate, Hz, default 500), `command` (`\"trajectory\"`, the default: a short `trajectory_msgs/JointTrajectory` to a joint_trajectory_controller, so that the robot stops at its end if Strata dies; or `\"velocity\"`: `std_msgs/Float64MultiArray` to a JointGroupVelocityController, which keeps the last velocity: see the book's \"On a real robot\"), `controller` (its name; default `joint_trajectory_controller` or `velocity_controller`), `horizon` (periods each trajectory holds the commanded velocity before braking to rest at the acceleration limits, 2 to 1000, default 5), `joint_states`, `odometry`, `cmd_vel` (topics relative to the namespace; defaults `joint_states`, `odom`, `cmd_vel`), `poses` (the `tf2_msgs/TFMessage` topic of `camera → body` transforms, default `tf`; `()` for none), `deadline` (periods without a joint state before the robot is stopped, default 3), `reliable_state` (read the joint states reliably; default best effort, which matches either publisher), `acceleration` (the joints' acceleration limit, rad/s², default 10: URDF has none), `connect_timeout` (s to wait for the first joint state, default 10), `gripper_open`, `gripper_closed` (what a gripper's controller is sent, as `std_msgs/Float64MultiArray` on `<gripper>_controller/commands`, one value per finger joint the model has of it (one if none), to open and close it; default 0 and 1), `base_speed` (m/s, default 1.5), `base_turn` (rad/s, default 2: a mobile base's velocity is scaled into them; set them to the base's, and plan within them), `stamped_cmd_vel` (send the base's velocity as `geometry_msgs/TwistStamped`, as diff_drive_controller takes it; default true, false for `Twist`), `start_tolerance` (rad or m, default 0.01: a run refuses to start unless the robot is that close to the plan's start on every joint).",
    )
    .register_fn("ros2", |m: Map| ros2(&m));
    reg.doc(
        "ros2() -> Ros2",
        "A robot over ROS 2 with every option at its default (domain 0, no namespace).",
    )
    .register_fn("ros2", || ros2(&Map::new()));
    reg.doc(
        "to_string(robot: Ros2) -> string",
        "A one-line description.",
    )
    .register_fn("to_string", |r: &mut Ros2Ref| describe(&r.0));
    reg.doc("to_debug(robot: Ros2) -> string", "The same.")
        .register_fn("to_debug", |r: &mut Ros2Ref| describe(&r.0));
    reg.doc("ros2.domain -> int", "Its DDS domain.")
        .register_get("domain", |r: &mut Ros2Ref| r.0.domain as i64);
    reg.doc("ros2.namespace -> string", "Its namespace.")
        .register_get("namespace", |r: &mut Ros2Ref| r.0.namespace.clone());
    reg.doc("ros2.rate -> float", "Its control rate (Hz).")
        .register_get("rate", |r: &mut Ros2Ref| r.0.rate);
    reg.doc(
        "ros2.command_topic -> string",
        "The topic commands go to, relative to the namespace.",
    )
    .register_get("command_topic", |r: &mut Ros2Ref| r.0.command_topic());
}
