//! `strata run --backend ros2` against `strata sim-node`, over real DDS traffic, each test
//! inside a private network namespace of its own that has only loopback (`unshare -n`,
//! multicast routed on `lo`): nothing leaves it, and tests running at once do not meet.
//! The namespace needs root (CI runs as root); elsewhere these tests say they skip.

use std::path::{Path, PathBuf};
use std::process::Command;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// A scratch folder, removed when dropped.
struct Scratch(PathBuf);

impl Scratch {
    fn new(name: &str) -> Scratch {
        let d = std::env::temp_dir().join(format!("strata-ros2-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        Scratch(d)
    }
    fn read(&self, file: &str) -> String {
        std::fs::read_to_string(self.0.join(file)).unwrap_or_default()
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// Whether private network namespaces can be made here: root and `unshare`. As root,
/// failing to make one is an error, not a skip.
fn namespaces() -> bool {
    let ok = Command::new("unshare")
        .args(["-n", "true"])
        .status()
        .is_ok_and(|s| s.success());
    let root = Command::new("id")
        .arg("-u")
        .output()
        .is_ok_and(|o| o.stdout.starts_with(b"0"));
    if root {
        assert!(ok, "running as root, but `unshare -n` fails");
    } else if !ok {
        eprintln!("skipped: a private network namespace needs root (`unshare -n`)");
    }
    ok
}

/// Run `body` (bash, `$S` the strata binary, `$D` the scratch folder, started in the
/// fixture's folder) in a private network namespace with loopback only.
/// One at a time: two runs of real-time loops at once on two cores would measure the
/// machine, not the link.
static ONE: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn in_private_network(d: &Scratch, body: &str) {
    let _one = ONE.lock().unwrap_or_else(|e| e.into_inner());
    let script = format!(
        "set -u\nip link set lo up\nip link set lo multicast on\nip route add multicast 224.0.0.0/4 dev lo\nS={}\nD={}\ncd {}\n{body}\n",
        env!("CARGO_BIN_EXE_strata"),
        d.0.display(),
        root().join("tests/fixtures/ros2").display(),
    );
    std::fs::write(d.0.join("ns.sh"), script).unwrap();
    let status = Command::new("timeout")
        .args(["180", "unshare", "-n", "bash"])
        .arg(d.0.join("ns.sh"))
        .status()
        .unwrap();
    assert!(status.success(), "the namespace's script failed: {status}");
}

const SIM_NODE: &str = "$S sim-node drill.rhai --path ../../.. --ros-domain 7 --ros-namespace /tiago > $D/node.log 2>&1 &\nNODE=$!";
const RUN: &str = "$S run drill.rhai --path ../../.. --backend ros2 --ros-domain 7 --ros-namespace /tiago --record $D/run.mcap > $D/run.log 2>&1";

/// The camera-measured tool-to-hole error at the end of the approach into the hole.
fn hole_error(out: &str) -> f64 {
    out.lines()
        .find(|l| l.contains("f_12 ended_by converged gripper-rel-object"))
        .and_then(|l| l.rsplit(' ').next())
        .and_then(|x| x.parse().ok())
        .unwrap_or_else(|| panic!("no converged approach in:\n{out}"))
}

/// The `/event` texts of a recording; it must be complete (its summary read back).
fn recorded_events(path: &Path) -> Vec<String> {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let summary = mcap::Summary::read(&bytes).expect("a readable recording");
    assert!(
        summary.is_some(),
        "the recording has no summary: it was not finished"
    );
    mcap::MessageStream::new(&bytes)
        .unwrap()
        .filter_map(|m| m.ok())
        .filter(|m| m.channel.topic == "/event")
        .map(|m| {
            let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
            v["text"].as_str().unwrap_or_default().to_string()
        })
        .collect()
}

/// The same script and plan reach the same errors on the robot over ROS 2 as on the
/// in-process simulator: the approach into the hole converges, measured through the
/// poses the node's camera publishes on `tf`, within the threshold and within 1 mm of the
/// in-process run's.
#[test]
fn a_plan_runs_over_ros2_as_on_the_simulator() {
    if !namespaces() {
        return;
    }
    let out = {
        // Not while another test's robot runs in real time.
        let _one = ONE.lock().unwrap_or_else(|e| e.into_inner());
        Command::new(env!("CARGO_BIN_EXE_strata"))
            .args(["run", "drill.rhai", "--path", "../../.."])
            .current_dir(root().join("tests/fixtures/ros2"))
            .output()
            .unwrap()
    };
    let here = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(here.contains("status: completed"), "{here}");
    let d = Scratch::new("same");
    in_private_network(
        &d,
        &format!("{SIM_NODE}\n{RUN}\necho \"rc=$?\" >> $D/run.log\nkill -INT $NODE; wait $NODE"),
    );
    let there = d.read("run.log");
    assert!(
        there.contains("status: completed") && there.contains("rc=0"),
        "{there}\n{}",
        d.read("node.log")
    );
    let (a, b) = (hole_error(&here), hole_error(&there));
    eprintln!(
        "tool-to-hole error, measured: in-process {:.3} mm, over ROS 2 {:.3} mm",
        a * 1e3,
        b * 1e3
    );
    assert!(a < 2e-3 && b < 2e-3 && (a - b).abs() < 1e-3, "{a} {b}");
    // The robot did what the commands said, as the node saw it: one per period.
    let node = d.read("node.log");
    assert!(node.contains("sim-node: served"), "{node}");
    assert!(recorded_events(&d.0.join("run.mcap")).is_empty());
}

/// How old the last state was when the run stopped (s), from its stop event: the robot's
/// `link lost (no state since t = X s)` at the event's time, or the executor's `watchdog:
/// state A s old`, whichever saw it first.
fn state_age_at_stop(out: &str) -> f64 {
    let line = out
        .lines()
        .find(|l| l.starts_with("event ") && l.contains("run stopped"))
        .unwrap_or_else(|| panic!("no stop event in:\n{out}"));
    let number =
        |after: &str| -> Option<f64> { line.split(after).nth(1)?.split(' ').next()?.parse().ok() };
    if let Some(age) = number("watchdog: state ") {
        return age;
    }
    let at: f64 = line.split(' ').nth(1).unwrap().parse().unwrap();
    at - number("no state since t = ").unwrap_or_else(|| panic!("{line}"))
}

/// The robot's side gone mid-segment (the node killed): no state for 3 periods (6 ms at
/// 500 Hz) stops the run; the stop is in the report and in the recording, which is
/// complete.
#[test]
fn killing_the_robot_stops_the_run_within_the_deadline() {
    if !namespaces() {
        return;
    }
    let d = Scratch::new("robot");
    in_private_network(&d, &format!("{SIM_NODE}\n{RUN} &\nRUN=$!\nsleep 3\nkill -KILL $NODE\nwait $RUN; echo \"rc=$?\" >> $D/run.log"));
    let out = d.read("run.log");
    assert!(
        out.contains("status: aborted: robot link lost")
            || out.contains("status: aborted: watchdog"),
        "{out}"
    );
    let age = state_age_at_stop(&out);
    eprintln!("stopped {:.1} ms after the last state", age * 1e3);
    // The deadline (6 ms), plus the period of the tick that sees it, plus scheduling;
    // the age is on the run's clock, which counts its periods.
    assert!(age > 0.0 && age < 0.012, "{age}");
    let events = recorded_events(&d.0.join("run.mcap"));
    assert!(
        events
            .iter()
            .any(|e| e.contains("run stopped (link lost)") || e.contains("run stopped (watchdog)")),
        "{events:?}"
    );
}

/// `commands stopped at t = … s, the fastest joint at S; the robot coasted D (largest
/// joint L) over T s to rest`: (S, L, T).
fn coasts(node: &str) -> Vec<(f64, f64, f64)> {
    node.lines()
        .filter(|l| l.contains("the robot coasted"))
        .map(|l| {
            let after = |k: &str| -> f64 {
                let rest = l.split(k).nth(1).unwrap_or_else(|| panic!("{l}"));
                let x = rest.split([' ', ';', ')']).next().unwrap_or_default();
                x.parse().unwrap_or_else(|_| panic!("{l}"))
            };
            (
                after("fastest joint at "),
                after("(largest joint "),
                after(") over "),
            )
        })
        .collect()
}

/// Strata killed mid-segment: the robot runs out of trajectory, its horizon (5 periods, 10
/// ms) and the braking at the acceleration limit that ends it: it goes no further.
#[test]
fn killing_strata_leaves_the_robot_stopping_at_the_horizon() {
    if !namespaces() {
        return;
    }
    let d = Scratch::new("strata");
    in_private_network(&d, &format!("{SIM_NODE}\n{RUN} &\nRUN=$!\nsleep 3\nkill -KILL $RUN\nsleep 1\nkill -INT $NODE; wait $NODE"));
    let node = d.read("node.log");
    let c = coasts(&node);
    assert_eq!(c.len(), 1, "{node}");
    let (speed, largest, time) = c[0];
    eprintln!(
        "at {speed:.4} rad/s, coasted {largest:.6} rad over {:.1} ms",
        time * 1e3
    );
    // No further than the horizon's 10 ms at the speed it had and its braking at 10
    // rad/s² (v²/2a), to 20 % (the follower lags its trajectory); at rest within the
    // horizon, the braking time and a few of the follower's 20 ms time constants.
    assert!(speed > 0.01, "the robot was not moving: {node}");
    let reach = speed * 0.010 + speed * speed / 20.0;
    assert!(largest <= reach * 1.2 + 1e-5, "{largest} > {reach}: {node}");
    assert!(time < 0.010 + speed / 10.0 + 0.15, "{node}");
    // The killed side's recording is cut where it was killed: what was written before
    // reads back (its chunks are whole), the end is missing.
    let bytes = std::fs::read(d.0.join("run.mcap")).unwrap();
    let states =
        mcap::MessageStream::new_with_options(&bytes, mcap::read::Options::IgnoreEndMagic.into())
            .unwrap()
            .map_while(|m| m.ok())
            .filter(|m| m.channel.topic == "/joint_state")
            .count();
    eprintln!("{states} joint states read back from the killed run's recording");
    assert!(states > 100, "{states}");
}

/// Ctrl-C on Strata is an operator abort: the robot is told to rest at once (it coasts
/// less than the horizon), the stop is an event of the report and of the complete
/// recording.
#[test]
fn ctrl_c_stops_the_robot_and_says_so() {
    if !namespaces() {
        return;
    }
    let d = Scratch::new("ctrl-c");
    in_private_network(&d, &format!("{SIM_NODE}\n{RUN} &\nRUN=$!\nsleep 3\nkill -INT $RUN\nwait $RUN\nsleep 0.5\nkill -INT $NODE; wait $NODE"));
    let out = d.read("run.log");
    assert!(out.contains("operator abort"), "{out}");
    let events = recorded_events(&d.0.join("run.mcap"));
    assert!(
        events
            .iter()
            .any(|e| e.contains("run stopped (operator abort)")),
        "{events:?}"
    );
    let node = d.read("node.log");
    let c = coasts(&node);
    assert!(!c.is_empty(), "{node}");
    assert!(c[0].1 < 0.01, "{node}");
}

/// In velocity mode (a JointGroupVelocityController) the run completes as well.
#[test]
fn velocity_commands_run_the_plan_too() {
    if !namespaces() {
        return;
    }
    let d = Scratch::new("velocity");
    in_private_network(
        &d,
        &format!("{SIM_NODE}\n{RUN} --ros-command velocity\necho \"rc=$?\" >> $D/run.log\nkill -INT $NODE; wait $NODE"),
    );
    let out = d.read("run.log");
    let node = d.read("node.log");
    assert!(
        out.contains("status: completed") && out.contains("rc=0"),
        "{out}\n{node}"
    );
    assert!(hole_error(&out) < 2e-3);
    // Velocities it got, not trajectories.
    assert!(
        node.contains(" 0 trajectories, ") && !node.contains(" 0 velocity commands"),
        "{node}"
    );
}

/// Against a stock DDS: a robot node written on Eclipse Cyclone DDS (what rmw_cyclonedds
/// runs on), with the ROS 2 type and topic names and rclcpp's default QoS written out by
/// hand. Strata finds its joint states, drives it with trajectories of the horizon's 5
/// points (50 ms at 100 Hz) and a braking tail, each ending at rest, and reads its states
/// to the bit.
#[test]
fn a_robot_on_cyclone_dds_is_driven() {
    if !namespaces() {
        return;
    }
    let cyclone = {
        // Loading Python and the DDS library is not done while another test's robot runs.
        let _one = ONE.lock().unwrap_or_else(|e| e.into_inner());
        Command::new("python3")
            .args(["-c", "import cyclonedds"])
            .status()
    };
    if !cyclone.is_ok_and(|s| s.success()) {
        eprintln!("skipped: no Cyclone DDS for Python (`pip install cyclonedds==11.0.1`, the README's install step)");
        return;
    }
    let d = Scratch::new("cyclone");
    in_private_network(
        &d,
        "python3 cyclone_robot.py 7 /ur5 6 0.0,-1.2,1.2,-1.5,-1.5,0.0 > $D/robot.log 2>&1 &\nROBOT=$!\n$S run ur5_move.rhai --path ../../.. --backend ros2 --ros-domain 7 --ros-namespace /ur5 --ros-rate 100 > $D/run.log 2>&1\necho \"rc=$?\" >> $D/run.log\nwait $ROBOT",
    );
    let out = d.read("run.log");
    assert!(
        out.contains("status: completed") && out.contains("rc=0"),
        "{out}\n{}",
        d.read("robot.log")
    );
    let heard: serde_json::Value = serde_json::from_str(d.read("robot.log").trim())
        .unwrap_or_else(|e| panic!("{e}: {}", d.read("robot.log")));
    assert!(heard["trajectories"].as_u64().unwrap() > 50, "{heard}");
    assert_eq!(
        heard["names"],
        serde_json::json!([
            "shoulder_pan_joint",
            "shoulder_lift_joint",
            "elbow_joint",
            "wrist_1_joint",
            "wrist_2_joint",
            "wrist_3_joint"
        ])
    );
    // 5 points at speed (50 ms at 100 Hz), then braking to rest at 10 rad/s².
    assert!(heard["points"].as_u64().unwrap() > 5, "{heard}");
    assert!(heard["horizon"].as_f64().unwrap() > 0.05, "{heard}");
    assert_eq!(heard["last_velocity_zero"], true);
    // Strata's last reading is the robot's last state.
    let final_q: Vec<f64> = out
        .lines()
        .find_map(|l| l.strip_prefix("final: "))
        .map(|l| {
            l.trim_matches(['[', ']'])
                .split(", ")
                .map(|x| x.parse().unwrap())
                .collect()
        })
        .unwrap();
    // Strata's last reading is one of the states the robot published, to the bit (the
    // robot then brakes on past it).
    let published: Vec<Vec<f64>> = heard["published"]
        .as_array()
        .unwrap()
        .iter()
        .map(|q| {
            q.as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect()
        })
        .collect();
    assert!(published.contains(&final_q), "{final_q:?}");
    // Near the goal (0.5, -1.0, 1.0, -1.4, -1.5, 0.3): open loop, ended on time, it lags
    // the plan by the loop's latency at the end.
    let goal = [0.5, -1.0, 1.0, -1.4, -1.5, 0.3];
    let off = final_q
        .iter()
        .zip(goal)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    eprintln!("Cyclone robot ends {off:.4} rad from the plan's end");
    assert!(off < 0.05, "{final_q:?}");
}

/// How far the node's box really ended from the pick-and-place's goal (0.45, 0.25,
/// 0.0251), from the node's `sim-node: object box at (x, y, z)`.
fn box_off_its_goal(node: &str) -> f64 {
    let at: Vec<f64> = node
        .lines()
        .find_map(|l| l.strip_prefix("sim-node: object box at ("))
        .map(|l| {
            l.trim_end_matches(')')
                .split(", ")
                .map(|x| x.parse().unwrap())
                .collect()
        })
        .unwrap_or_else(|| panic!("{node}"));
    ((at[0] - 0.45).powi(2) + (at[1] - 0.25).powi(2) + (at[2] - 0.0251).powi(2)).sqrt()
}

/// Grippers over the wire: the pick-and-place plan, open loop, told to close and open by
/// `gripper_controller/commands`; the node's simulator really carries the box to within
/// 0.5 mm of where it goes (0.45, 0.25, 0.0251): the gripper closes and opens once the
/// arm is within 0.2 mrad of the grasp on every joint, a tenth of a millimetre or so at the
/// UR5's reach per joint.
#[test]
fn a_gripper_told_over_ros2_carries_the_box() {
    if !namespaces() {
        return;
    }
    let d = Scratch::new("pick");
    in_private_network(
        &d,
        "$S sim-node pick.rhai --path ../../.. --ros-domain 7 > $D/node.log 2>&1 &\nNODE=$!\n$S run pick.rhai --path ../../.. --backend ros2 --ros-domain 7 > $D/run.log 2>&1\necho \"rc=$?\" >> $D/run.log\nkill -INT $NODE; wait $NODE",
    );
    let out = d.read("run.log");
    let node = d.read("node.log");
    assert!(
        out.contains("status: completed") && out.contains("rc=0"),
        "{out}\n{node}"
    );
    assert!(
        out.contains("ur5/gripper closes on box/handle")
            && out.contains("ur5/gripper opens, releasing box/handle"),
        "{out}"
    );
    let off = box_off_its_goal(&node);
    eprintln!("the box ends {:.3} mm from its goal", off * 1e3);
    assert!(off < 5e-4, "{node}");
}

#[allow(dead_code)]
#[path = "../../ros2/examples/on_a_robot.rs"]
mod on_a_robot;

/// The book's Rust listing (`ros2/examples/on_a_robot.rs`) against the simulator node:
/// it runs inside a private network of its own, this test run again there.
#[test]
fn the_books_rust_example_drives_a_robot() {
    if std::env::var_os("STRATA_PRIVATE_NETWORK").is_some() {
        let node = Command::new(env!("CARGO_BIN_EXE_strata"))
            .args([
                "sim-node",
                "pick.rhai",
                "--path",
                "../../..",
                "--ros-domain",
                "9",
            ])
            .current_dir(root().join("tests/fixtures/ros2"))
            .stdout(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        let report = on_a_robot::on_a_robot(&root().join("robots"), 9, "");
        let _ = Command::new("kill")
            .args(["-INT", &node.id().to_string()])
            .status();
        let out = node.wait_with_output().unwrap();
        let node_log = String::from_utf8_lossy(&out.stdout);
        let report = report.unwrap_or_else(|e| panic!("{e}\n{node_log}"));
        assert_eq!(
            report.status,
            strata_core::exec::RunStatus::Completed,
            "{:?}\n{node_log}",
            report.events
        );
        assert_eq!(report.events.len(), 2, "{:?}", report.events);
        assert!(box_off_its_goal(&node_log) < 5e-4, "{node_log}");
        return;
    }
    if !namespaces() {
        return;
    }
    let _one = ONE.lock().unwrap_or_else(|e| e.into_inner());
    let exe = std::env::current_exe().unwrap();
    let status = Command::new("unshare")
        .args([
            "-n",
            "sh",
            "-c",
            "ip link set lo up && ip link set lo multicast on && ip route add multicast 224.0.0.0/4 dev lo && exec \"$0\" --exact the_books_rust_example_drives_a_robot --nocapture",
        ])
        .arg(exe)
        .env("STRATA_PRIVATE_NETWORK", "1")
        .status()
        .unwrap();
    assert!(status.success());
}

/// The deburring script, unchanged, on the robot: `strata run scripts/deburring.rhai
/// --backend ros2 --ros-domain 7 --ros-namespace /tiago` against `strata sim-node` of the
/// same script. Its three runs (open loop, base held, whole body; 56 s of robot time)
/// complete; its table of real errors says `NaN`, a robot having no ground truth.
#[test]
fn the_deburring_script_runs_unchanged_on_a_robot() {
    if !namespaces() {
        return;
    }
    let d = Scratch::new("deburring");
    in_private_network(
        &d,
        "cd ../../..\n$S sim-node scripts/deburring.rhai --ros-domain 7 --ros-namespace /tiago > $D/node.log 2>&1 &\nNODE=$!\n$S run scripts/deburring.rhai --backend ros2 --ros-domain 7 --ros-namespace /tiago > $D/run.log 2>&1\necho \"rc=$?\" >> $D/run.log\nkill -INT $NODE; wait $NODE",
    );
    let out = d.read("run.log");
    assert!(out.contains("rc=0"), "{out}\n{}", d.read("node.log"));
    assert_eq!(
        out.matches("camera measurements, completed").count(),
        3,
        "{out}"
    );
    assert!(out.contains("part/hole_1   NaN mm"), "{out}");
}
