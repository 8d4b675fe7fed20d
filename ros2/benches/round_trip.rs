//! Round trip state → command over ROS 2 on loopback, inside a private network namespace
//! (the bench re-runs itself under `unshare -n`; it needs root).
//!
//! A robot participant publishes the Puma's joint states; Strata's side is a
//! [`Ros2Robot`], reading them and sending a trajectory each period. Each state carries
//! its number in its first joint's position, which the command's first point repeats, so
//! the robot knows which state a command answers. Two figures per rate:
//! - `reply`: Strata replies to each state as it arrives (the transport and both ends'
//!   serialisation: the floor of any loop);
//! - `loop`: Strata runs its control loop at the rate, a state read per period, as the
//!   executor does (the reply plus the state's wait for the tick); with the periods the
//!   loop missed.

use criterion::Criterion;
use nalgebra::{DVector, Isometry3};
use ros2_client::dds::{Publisher, Subscription};
use ros2_client::{Context, MessageTypeName, Name, NodeName, NodeOptions};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use strata_core::cell::{Base, CellBuilder};
use strata_core::exec::Robot;
use strata_core::model::urdf::UrdfOptions;
use strata_core::vision::Sensors;
use strata_ros2::msg::{self, JointState, JointTrajectory};
use strata_ros2::{Ros2Options, Ros2Robot};

const STEP: f64 = 1e-6;
const JOINTS: [&str; 6] = ["joint1", "joint2", "joint3", "joint4", "joint5", "joint6"];

/// The robot's side: publishes state `k` with position `k·STEP` on its first joint every
/// period, and times each command against the state it answers.
fn robot(domain: u16, rate: f64, stop: Arc<AtomicBool>, out: Arc<Mutex<Vec<f64>>>) {
    let ctx =
        Context::with_options(ros2_client::dds::ContextOptions::new().domain_id(domain)).unwrap();
    let mut node = ctx
        .new_node(
            NodeName::new("/bench", "robot").unwrap(),
            NodeOptions::new().enable_rosout(false),
        )
        .unwrap();
    let qos = ros2_client::QosProfile::publisher_default()
        .history(ros2_client::qos::History::KeepLast { depth: 10 });
    let t = node
        .create_topic(
            &Name::parse("/bench/joint_states").unwrap(),
            MessageTypeName::new("sensor_msgs", "JointState"),
            &qos,
        )
        .unwrap();
    let states: Publisher<JointState> = node.create_publisher(&t, None).unwrap();
    let t = node
        .create_topic(
            &Name::parse("/bench/joint_trajectory_controller/joint_trajectory").unwrap(),
            MessageTypeName::new("trajectory_msgs", "JointTrajectory"),
            &qos,
        )
        .unwrap();
    let commands: Subscription<JointTrajectory> = node.create_subscription(&t, None).unwrap();
    let mut sent: Vec<Instant> = Vec::new();
    let period = Duration::from_secs_f64(1.0 / rate);
    let mut next = Instant::now();
    while !stop.load(Ordering::Relaxed) {
        let k = sent.len();
        let mut position = vec![0.0; 6];
        position[0] = k as f64 * STEP;
        sent.push(Instant::now());
        let _ = states.publish(JointState {
            header: msg::Header {
                stamp: msg::Time::from_secs(strata_ros2::ros_now()),
                frame_id: String::new(),
            },
            name: JOINTS.iter().map(|s| s.to_string()).collect(),
            position,
            velocity: vec![0.0; 6],
            effort: Vec::new(),
        });
        next += period;
        // Take the commands as they come until the next state is due.
        loop {
            while let Ok(Some((m, _))) = commands.take() {
                let now = Instant::now();
                if let Some(p) = m.points.first() {
                    let j = (p.positions[0] / STEP).round() as usize;
                    if let Some(s) = sent.get(j) {
                        out.lock().unwrap().push((now - *s).as_secs_f64());
                    }
                }
            }
            if Instant::now() >= next {
                break;
            }
            std::thread::sleep(Duration::from_micros(50));
        }
    }
}

struct Figures {
    median: f64,
    p99: f64,
    n: usize,
}

fn figures(mut v: Vec<f64>) -> Figures {
    v.sort_by(f64::total_cmp);
    let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize];
    Figures {
        median: at(0.5),
        p99: at(0.99),
        n: v.len(),
    }
}

/// Run Strata's side at `rate` for `seconds`, replying at once (`reply`) or on its loop;
/// the round trips and the periods the loop missed.
fn run(
    cell: &strata_core::cell::Cell,
    domain: u16,
    rate: f64,
    seconds: f64,
    reply: bool,
) -> (Figures, usize, usize) {
    let stop = Arc::new(AtomicBool::new(false));
    let out = Arc::new(Mutex::new(Vec::new()));
    let robot_side = {
        let (stop, out) = (stop.clone(), out.clone());
        std::thread::spawn(move || robot(domain, rate, stop, out))
    };
    let options = Ros2Options {
        domain,
        namespace: "/bench".into(),
        rate,
        poses: None,
        // Plenty: a bench measures, a watchdog would stop it.
        deadline: 1000.0,
        ..Ros2Options::default()
    };
    let mut strata =
        Ros2Robot::connect(cell, &Sensors::default(), &options).expect("the robot's states");
    let mut q = DVector::zeros(cell.model.nq());
    let v = DVector::zeros(cell.model.nv());
    let start = Instant::now();
    let mut last = f64::NAN;
    // Discovery and the first exchanges settle before anything is counted.
    std::thread::sleep(Duration::from_millis(300));
    strata.step().unwrap();
    out.lock().unwrap().clear();
    let missed0 = strata.stats().missed;
    let periods0 = strata.stats().periods;
    while start.elapsed().as_secs_f64() < seconds {
        let stamp = strata.read(&mut q).unwrap_or(f64::NAN);
        if reply {
            if stamp != last {
                last = stamp;
                strata.command(&v).unwrap();
            } else {
                std::hint::spin_loop();
            }
        } else {
            strata.command(&v).unwrap();
            strata.step().unwrap();
        }
    }
    let stats = strata.stats();
    stop.store(true, Ordering::Relaxed);
    robot_side.join().unwrap();
    let v = std::mem::take(&mut *out.lock().unwrap());
    (figures(v), stats.missed - missed0, stats.periods - periods0)
}

fn round_trip(c: &mut Criterion) {
    let mut b = CellBuilder::new("bench");
    b.robot(
        "puma",
        &PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../robots/puma560.urdf"),
        Base::Fixed(Isometry3::identity()),
        &UrdfOptions::default(),
    )
    .unwrap();
    let cell = b.build().unwrap();
    let mut g = c.benchmark_group("ros2");
    g.sample_size(10);
    for (k, rate) in [500.0, 1000.0].into_iter().enumerate() {
        for reply in [true, false] {
            let what = if reply { "reply" } else { "loop" };
            let domain = 20 + 2 * k as u16 + reply as u16;
            let (f, missed, periods) = run(&cell, domain, rate, 5.0, reply);
            eprintln!(
                "ros2 round trip, {what} at {rate} Hz: median {:.0} µs, p99 {:.0} µs over {} commands{}",
                f.median * 1e6,
                f.p99 * 1e6,
                f.n,
                if reply { String::new() } else { format!("; loop missed {missed} of {periods} periods") }
            );
        }
        // Criterion's own figure: one command's serialisation and send, Strata's side.
        let options = Ros2Options {
            domain: 30 + k as u16,
            namespace: "/bench".into(),
            rate,
            poses: None,
            deadline: 1e3,
            ..Ros2Options::default()
        };
        let stop = Arc::new(AtomicBool::new(false));
        let robot_side = {
            let stop = stop.clone();
            std::thread::spawn(move || {
                robot(30 + k as u16, rate, stop, Arc::new(Mutex::new(Vec::new())))
            })
        };
        let mut strata = Ros2Robot::connect(&cell, &Sensors::default(), &options).unwrap();
        let v = DVector::zeros(cell.model.nv());
        let mut q = DVector::zeros(cell.model.nq());
        // One tick's work on Strata's side: a new state read, the command built, limited
        // and sent (each timed once the state has arrived, so as not to flood the link).
        g.bench_function(format!("read_and_command_{rate}hz"), |bench| {
            bench.iter_custom(|iters| {
                let mut total = Duration::ZERO;
                let mut last = strata.read(&mut q).unwrap_or(f64::NAN);
                for _ in 0..iters {
                    let start = Instant::now();
                    while start.elapsed() < Duration::from_millis(50) {
                        if strata.read(&mut q).is_ok_and(|s| s != last) {
                            break;
                        }
                        std::hint::spin_loop();
                    }
                    let t = Instant::now();
                    last = strata.read(&mut q).unwrap_or(f64::NAN);
                    let _ = strata.command(&v);
                    total += t.elapsed();
                }
                total
            })
        });
        drop(strata);
        stop.store(true, Ordering::Relaxed);
        robot_side.join().unwrap();
    }
    g.finish();
}

fn main() {
    // DDS discovery multicasts: the bench runs in a network namespace of its own, with
    // only loopback, made by re-running itself under `unshare -n`.
    if std::env::var_os("STRATA_PRIVATE_NETWORK").is_none() {
        let exe = std::env::current_exe().expect("the bench's own path");
        let status = std::process::Command::new("unshare")
            .args(["-n", "sh", "-c", "ip link set lo up && ip link set lo multicast on && ip route add multicast 224.0.0.0/4 dev lo && exec \"$0\" \"$@\""])
            .arg(exe)
            .args(std::env::args_os().skip(1))
            .env("STRATA_PRIVATE_NETWORK", "1")
            .status();
        match status {
            Ok(s) if s.success() => return,
            Ok(s) => {
                eprintln!("the ROS 2 bench failed in its private network namespace ({s}); it needs root for `unshare -n`");
                std::process::exit(s.code().unwrap_or(1));
            }
            Err(e) => {
                eprintln!("no `unshare` ({e}): the ROS 2 bench needs a private network namespace");
                std::process::exit(1);
            }
        }
    }
    let mut c = Criterion::default().configure_from_args();
    round_trip(&mut c);
    c.final_summary();
}
