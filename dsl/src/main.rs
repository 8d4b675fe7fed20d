//! The `strata` command-line tool.

use clap::{Parser, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;
use strata_dsl::sandbox::Limits;
use strata_dsl::{check, inspect, repl, Session, SessionOptions};

#[derive(Parser)]
#[command(
    name = "strata",
    version,
    about = "Specify, plan and run robot manipulation tasks from Rhai scripts"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run a task script.
    Run {
        /// The script.
        script: PathBuf,
        /// More folders the script may open files in (repeatable): see the book's sandbox rule.
        #[arg(long = "path", value_name = "DIR")]
        paths: Vec<PathBuf>,
        /// Operation budget before a runaway script is stopped (a positive number).
        #[arg(long, default_value_t = Limits::default().max_operations)]
        max_operations: u64,
        /// Record every `cell.execute` to this MCAP file (later runs: FILE-2.mcap, FILE-3.mcap, ...).
        #[arg(long, value_name = "FILE.mcap")]
        record: Option<PathBuf>,
        /// Record to a Rerun `.rrd` file (needs a build with the `rerun` feature).
        #[arg(long, value_name = "FILE.rrd")]
        rerun: Option<PathBuf>,
        /// Stop the whole run after this many seconds of wall-clock time; each `solve`
        /// gets at most what is left.
        #[arg(long, value_name = "SECONDS")]
        timeout: Option<f64>,
        /// What every `cell.execute(plan, rules, sim(...))` runs on: `sim`, the built-in
        /// simulator, or `ros2`, a robot driven by ros2_control over ROS 2.
        #[arg(long, value_enum, default_value_t = BackendKind::Sim)]
        backend: BackendKind,
        #[command(flatten)]
        ros: RosArgs,
        /// The control rate on the ROS 2 robot (Hz).
        #[arg(long, default_value_t = 500.0, value_name = "HZ")]
        ros_rate: f64,
        /// How the ROS 2 robot is commanded: `trajectory` (a joint_trajectory_controller,
        /// the next few periods: the robot stops if Strata dies) or `velocity` (a
        /// JointGroupVelocityController, which keeps the last velocity).
        #[arg(long, value_enum, default_value_t = RosCommand::Trajectory)]
        ros_command: RosCommand,
    },
    /// Expose the simulator of a script's first `cell.execute` (its cell, faults and rate,
    /// from the plan's start) as a ROS 2 robot: it publishes what a ros2_control robot
    /// publishes and takes its controllers' commands, until Ctrl-C.
    SimNode {
        /// The script.
        script: PathBuf,
        /// More folders the script may open files in (repeatable).
        #[arg(long = "path", value_name = "DIR")]
        paths: Vec<PathBuf>,
        #[command(flatten)]
        ros: RosArgs,
        /// Stop after this many seconds of simulated time.
        #[arg(long, value_name = "SECONDS")]
        duration: Option<f64>,
    },
    /// Parse and validate scripts without running them; report every problem.
    Check {
        /// The scripts.
        #[arg(required = true)]
        scripts: Vec<PathBuf>,
        /// More folders the scripts may open files in (repeatable).
        #[arg(long = "path", value_name = "DIR")]
        paths: Vec<PathBuf>,
    },
    /// Interactive session: line editing, history, completion, `:help NAME`, `:load FILE`.
    Repl {
        /// History file (default `$STRATA_HISTORY` or `~/.strata_history`).
        #[arg(long)]
        history: Option<PathBuf>,
        /// More folders scripts and `:load` may open files in, besides the current folder (repeatable).
        #[arg(long = "path", value_name = "DIR")]
        paths: Vec<PathBuf>,
    },
    /// Print a URDF's kinematic tree, link poses at a configuration, and a frame's Jacobian.
    Inspect {
        /// The URDF file.
        urdf: PathBuf,
        /// Configuration, comma separated (e.g. `--q=-0.5,1.2`).
        #[arg(long, allow_hyphen_values = true, value_name = "V1,V2,...")]
        q: Option<String>,
        /// Link whose 6×n Jacobian to print (needs --q).
        #[arg(long, value_name = "NAME")]
        frame: Option<String>,
        /// Print one JSON object instead of text.
        #[arg(long)]
        json: bool,
        /// A package folder for `package://` URIs, as NAME=DIR (repeatable).
        #[arg(long = "package", value_name = "NAME=DIR")]
        packages: Vec<String>,
    },
    /// Run a script with every `problem.solve` repeated over seeds, printing the median,
    /// min and max planning time and the success rate (without and with optimisation).
    Bench {
        /// The script.
        script: PathBuf,
        /// Seeds: `A..B` (inclusive) or `A,B,C`; at most 100000 of them.
        #[arg(long, default_value = "1..20")]
        seeds: String,
        /// More folders the script may open files in (repeatable): see the book's sandbox rule.
        #[arg(long = "path", value_name = "DIR")]
        paths: Vec<PathBuf>,
    },
    /// Run a script with every `cell.execute` repeated over random draws of the
    /// simulator's faults, in parallel, printing the success rate with its 95 % interval
    /// and each grasp's error distribution; `strata sweep merge` joins shards' rows.
    #[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
    Sweep {
        #[command(subcommand)]
        merge: Option<SweepCommand>,
        #[command(flatten)]
        job: SweepJob,
    },
    /// Print the DSL reference (Markdown) generated from the registered functions.
    Doc,
}

/// What `cell.execute` runs on.
#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum BackendKind {
    /// The built-in simulator.
    Sim,
    /// A robot over ROS 2.
    Ros2,
}

/// How the ROS 2 robot is commanded.
#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum RosCommand {
    /// `trajectory_msgs/JointTrajectory` to `joint_trajectory_controller`.
    Trajectory,
    /// `std_msgs/Float64MultiArray` to `velocity_controller`.
    Velocity,
}

/// Where the ROS 2 robot is.
#[derive(clap::Args)]
struct RosArgs {
    /// The DDS domain (ROS_DOMAIN_ID), 0 to 232.
    #[arg(long, default_value_t = 0, value_name = "ID")]
    ros_domain: u16,
    /// The robot's namespace (e.g. `/tiago`).
    #[arg(long, default_value = "", value_name = "NS")]
    ros_namespace: String,
}

/// What counts as a successful run.
#[derive(clap::Args)]
struct Judge {
    /// Largest gripper-to-handle distance at every grasp for a run to succeed (m).
    #[arg(
        long,
        default_value_t = 0.002,
        value_name = "M",
        allow_hyphen_values = true
    )]
    tolerance: f64,
    /// Largest angle at every grasp for a run to succeed (rad; default: not judged).
    #[arg(long, value_name = "RAD", allow_hyphen_values = true)]
    angle_tolerance: Option<f64>,
}

impl Judge {
    fn tolerance(&self) -> Result<strata_core::sweep::Tolerance, String> {
        let ok = |v: f64| v.is_finite() && v > 0.0;
        if !ok(self.tolerance) {
            return Err(format!(
                "--tolerance {}: give a positive distance in m",
                self.tolerance
            ));
        }
        if let Some(a) = self.angle_tolerance.filter(|a| !ok(*a)) {
            return Err(format!(
                "--angle-tolerance {a}: give a positive angle in rad"
            ));
        }
        Ok(strata_core::sweep::Tolerance {
            position: self.tolerance,
            angle: self.angle_tolerance.unwrap_or(f64::INFINITY),
        })
    }
}

#[derive(Subcommand)]
enum SweepCommand {
    /// Join the rows of a sweep's shards and print the summary of the whole sweep.
    Merge {
        /// The shards' CSV files.
        #[arg(required = true)]
        files: Vec<PathBuf>,
        /// Write the joined rows, in draw order, here.
        #[arg(long, value_name = "FILE.csv")]
        out: Option<PathBuf>,
        #[command(flatten)]
        judge: Judge,
    },
}

fn script_dir(p: &std::path::Path) -> PathBuf {
    p.parent().map(PathBuf::from).unwrap_or_default()
}

/// Refuse a command line whose arguments cannot be what the user meant, before anything
/// runs: every `--path` an existing folder, a positive `--max-operations`.
fn check_arguments(command: &Command) -> Result<(), String> {
    let paths = match command {
        Command::Run { paths, .. }
        | Command::SimNode { paths, .. }
        | Command::Check { paths, .. }
        | Command::Repl { paths, .. }
        | Command::Bench { paths, .. }
        | Command::Sweep {
            job: SweepJob { paths, .. },
            ..
        } => paths.as_slice(),
        _ => &[],
    };
    for p in paths {
        if p.as_os_str().is_empty() {
            return Err("--path: give a folder, not an empty name".into());
        }
        if !p.is_dir() {
            return Err(format!(
                "--path {}: {}",
                p.display(),
                if p.exists() {
                    "not a folder"
                } else {
                    "no such folder"
                }
            ));
        }
    }
    if let Command::Run {
        timeout: Some(t), ..
    } = command
    {
        if !(t.is_finite() && *t > 0.0 && *t <= 86_400.0) {
            return Err(format!(
                "--timeout {t}: give a number of seconds in (0, 86400]"
            ));
        }
    }
    if let Command::Run {
        max_operations: 0, ..
    } = command
    {
        return Err(format!(
            "--max-operations 0: use a positive number (the default is {})",
            Limits::default().max_operations
        ));
    }
    Ok(())
}

/// `NAME=DIR` of `--package`: a name and an existing folder.
fn parse_package(p: &str) -> strata_core::Result<(String, PathBuf)> {
    let bad = |why: &str| strata_core::Error::Invalid(format!("--package `{p}`: {why}"));
    let (name, dir) = p.split_once('=').ok_or_else(|| bad("write NAME=DIR"))?;
    let (name, dir) = (name.trim(), dir.trim());
    if name.is_empty() || dir.is_empty() {
        return Err(bad("write NAME=DIR, with a package name and a folder"));
    }
    if name.contains('/') {
        return Err(bad("a package name has no `/`"));
    }
    if !std::path::Path::new(dir).is_dir() {
        return Err(bad(&format!("{dir} is not a folder")));
    }
    Ok((name.to_string(), PathBuf::from(dir)))
}

/// Ctrl-C (or SIGTERM) stops the runs safely: the robot is commanded to rest and the stop
/// logged; a second one ends the process at once.
fn stop_on_interrupt() {
    let handler = ctrlc::set_handler(|| {
        if strata_core::exec::stop_requested() {
            std::process::exit(130);
        }
        eprintln!("strata: interrupted: stopping the robot (again to quit at once)");
        strata_core::exec::request_stop();
    });
    if let Err(e) = handler {
        eprintln!("strata: no Ctrl-C handler ({e}): an interrupt kills the process");
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    if let Err(e) = check_arguments(&cli.command) {
        eprintln!("error: {e}");
        return ExitCode::FAILURE;
    }
    match cli.command {
        Command::SimNode {
            script,
            paths,
            ros,
            duration,
        } => {
            if let Some(d) = duration {
                if !(d.is_finite() && d > 0.0) {
                    eprintln!("error: --duration {d}: give a positive number of seconds");
                    return ExitCode::FAILURE;
                }
            }
            stop_on_interrupt();
            let mut s = Session::new(SessionOptions {
                script_dir: script_dir(&script),
                paths,
                sim_node: Some(strata_ros2::SimNodeOptions {
                    domain: ros.ros_domain,
                    namespace: ros.ros_namespace,
                    duration,
                    ..Default::default()
                }),
                ..Default::default()
            });
            let outcome = s.run_file(&script);
            if s.served().is_some() {
                return ExitCode::SUCCESS;
            }
            match outcome {
                Ok(_) => {
                    eprintln!(
                        "error: {}: the script has no `cell.execute` on a simulator to serve",
                        script.display()
                    );
                    ExitCode::FAILURE
                }
                Err(d) => {
                    let source = strata_dsl::session::read_script(&script).unwrap_or_default();
                    eprintln!("{}", d.render(&source));
                    ExitCode::FAILURE
                }
            }
        }
        Command::Run {
            script,
            paths,
            max_operations,
            record,
            rerun,
            timeout,
            backend,
            ros,
            ros_rate,
            ros_command,
        } => {
            let backend = match backend {
                BackendKind::Sim => None,
                BackendKind::Ros2 => {
                    let o = strata_ros2::Ros2Options {
                        domain: ros.ros_domain,
                        namespace: ros.ros_namespace,
                        rate: ros_rate,
                        command: match ros_command {
                            RosCommand::Trajectory => strata_ros2::CommandMode::Trajectory {
                                controller: "joint_trajectory_controller".into(),
                                horizon: 5,
                            },
                            RosCommand::Velocity => strata_ros2::CommandMode::Velocity {
                                controller: "velocity_controller".into(),
                            },
                        },
                        ..Default::default()
                    };
                    if let Err(e) = o.validate() {
                        eprintln!("error: {e}");
                        return ExitCode::FAILURE;
                    }
                    Some(o)
                }
            };
            stop_on_interrupt();
            if let (Some(r), false) = (&rerun, cfg!(feature = "rerun")) {
                eprintln!(
                    "error: --rerun {}: {}",
                    r.display(),
                    strata_dsl::api::NO_RERUN
                );
                return ExitCode::FAILURE;
            }
            let limits = Limits {
                max_operations,
                ..Limits::default()
            };
            let mut s = Session::new(SessionOptions {
                script_dir: script_dir(&script),
                paths,
                limits: Some(limits),
                record,
                rerun,
                timeout,
                backend,
                ..Default::default()
            });
            match s.run_file(&script) {
                Ok(_) => ExitCode::SUCCESS,
                Err(d) => {
                    let source = strata_dsl::session::read_script(&script).unwrap_or_default();
                    eprintln!("{}", d.render(&source));
                    ExitCode::FAILURE
                }
            }
        }
        Command::Check { scripts, paths } => {
            let mut failed = false;
            for script in scripts {
                let s = Session::new(SessionOptions {
                    script_dir: script_dir(&script),
                    paths: paths.clone(),
                    ..Default::default()
                });
                let name = script.display().to_string();
                match strata_dsl::session::read_script(&script) {
                    Ok(source) => {
                        let found = check::check(&s, &name, &source);
                        if found.is_empty() {
                            println!("{name}: ok");
                        } else {
                            failed = true;
                            eprintln!("{}", check::render_all(&found, &source));
                            eprintln!("{name}: {} problem(s)", found.len());
                        }
                    }
                    Err(e) => {
                        failed = true;
                        eprintln!("{name}: cannot read: {e}");
                    }
                }
            }
            if failed {
                ExitCode::FAILURE
            } else {
                ExitCode::SUCCESS
            }
        }
        Command::Repl { history, paths } => {
            let s = Session::new(SessionOptions {
                script_dir: std::env::current_dir().unwrap_or_default(),
                paths,
                ..Default::default()
            });
            let r = repl::Repl::new(s);
            if std::io::IsTerminal::is_terminal(&std::io::stdin()) {
                let history = history.unwrap_or_else(repl::terminal::default_history);
                if let Err(e) = repl::terminal::run(r, &history) {
                    eprintln!("repl: {e}");
                    return ExitCode::FAILURE;
                }
                ExitCode::SUCCESS
            } else {
                piped(r)
            }
        }
        Command::Inspect {
            urdf,
            q,
            frame,
            json,
            packages,
        } => {
            let run = || -> strata_core::Result<inspect::Inspection> {
                let q = q.as_deref().map(inspect::parse_q).transpose()?;
                let packages = packages
                    .iter()
                    .map(|p| parse_package(p))
                    .collect::<strata_core::Result<Vec<_>>>()?;
                inspect::inspect(&urdf, q.as_deref(), frame.as_deref(), &packages)
            };
            match run() {
                Ok(i) => {
                    for w in &i.warnings {
                        eprintln!("warning: {w}");
                    }
                    if json {
                        println!(
                            "{}",
                            serde_json::to_string_pretty(&i.json).unwrap_or_default()
                        );
                    } else {
                        print!("{}", i.text);
                    }
                    ExitCode::SUCCESS
                }
                Err(e) => {
                    eprintln!("error: {e}");
                    ExitCode::FAILURE
                }
            }
        }
        Command::Bench {
            script,
            seeds,
            paths,
        } => {
            let seeds = match parse_seeds(&seeds) {
                Ok(s) => s,
                Err(e) => {
                    eprintln!("error: {e}");
                    return ExitCode::FAILURE;
                }
            };
            let mut s = Session::new(SessionOptions {
                script_dir: script_dir(&script),
                paths,
                bench_seeds: Some(seeds),
                ..Default::default()
            });
            match s.run_file(&script) {
                Ok(_) => ExitCode::SUCCESS,
                Err(d) => {
                    eprintln!(
                        "{}",
                        d.render(&strata_dsl::session::read_script(&script).unwrap_or_default())
                    );
                    ExitCode::FAILURE
                }
            }
        }
        Command::Sweep {
            merge: Some(SweepCommand::Merge { files, out, judge }),
            ..
        } => report(merge(&files, out.as_deref(), &judge)),
        Command::Sweep { merge: None, job } => sweep(job),
        Command::Doc => {
            let s = Session::new(SessionOptions::default());
            print!("{}", strata_dsl::docs::reference_markdown(&s.docs));
            ExitCode::SUCCESS
        }
    }
}

/// Most seeds one `strata bench` runs.
const MAX_SEEDS: u64 = 100_000;

/// `A..B` (inclusive) or a comma-separated list, at most [`MAX_SEEDS`] seeds.
fn parse_seeds(text: &str) -> Result<Vec<u64>, String> {
    let bad = || format!("--seeds `{text}`: write A..B or A,B,C with non-negative integers");
    let too_many = |n: String| {
        format!("--seeds `{text}`: {n} seeds, at most {MAX_SEEDS} are run: give a shorter range")
    };
    if let Some((a, b)) = text.split_once("..") {
        let (a, b): (u64, u64) = (
            a.trim().parse().map_err(|_| bad())?,
            b.trim().parse().map_err(|_| bad())?,
        );
        if a > b {
            return Err(format!(
                "--seeds `{text}`: the range is empty ({a} > {b}); write A..B with A ≤ B"
            ));
        }
        // Counted before anything is allocated: `0..u64::MAX` has 2^64 seeds.
        if b - a >= MAX_SEEDS {
            return Err(too_many(format!("{}", (b - a) as u128 + 1)));
        }
        Ok((a..=b).collect())
    } else {
        let parts: Vec<&str> = text.split(',').collect();
        if parts.len() as u64 > MAX_SEEDS {
            return Err(too_many(parts.len().to_string()));
        }
        parts
            .iter()
            .map(|x| x.trim().parse().map_err(|_| bad()))
            .collect()
    }
}

/// The REPL on piped input: the same session, no line editing. Exits non-zero when any
/// input failed, so scripts of REPL input can be tested.
fn piped(mut r: repl::Repl) -> ExitCode {
    use std::io::BufRead;
    let mut failed = false;
    for line in std::io::stdin().lock().lines() {
        let Ok(line) = line else { break };
        match r.feed(&line) {
            repl::Reply::Nothing => {}
            repl::Reply::Out(s) => println!("{s}"),
            repl::Reply::Err(s) => {
                failed = true;
                eprintln!("{s}");
            }
            repl::Reply::Quit => break,
        }
    }
    if failed {
        ExitCode::FAILURE
    } else {
        ExitCode::SUCCESS
    }
}

/// An outcome as the exit status, its error on stderr.
fn report(r: Result<(), String>) -> ExitCode {
    match r {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}

/// What `strata sweep SCRIPT` was given.
#[derive(clap::Args)]
struct SweepJob {
    /// The script.
    #[arg(required = true)]
    script: Option<PathBuf>,
    /// Draws in the whole sweep (every shard).
    #[arg(long, required = true)]
    runs: Option<usize>,
    /// The faults drawn, e.g. `base_error = [uniform(-0.1, 0.1), uniform(-0.1, 0.1),
    /// uniform(-0.05, 0.05)]; camera_noise_px = uniform(0, 1)`: see the book's "Fault
    /// sweeps".
    #[arg(long, required = true, allow_hyphen_values = true)]
    faults: Option<String>,
    /// The sweep's seed: draw d is the same for the same seed on any machine.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Run only share K of N (from 0): the draws d with d mod N = K.
    #[arg(long, value_name = "K/N")]
    shard: Option<String>,
    /// Write one CSV row per run here (for `strata sweep merge`, or pandas).
    #[arg(long, value_name = "FILE.csv")]
    out: Option<PathBuf>,
    #[command(flatten)]
    judge: Judge,
    /// Threads (default: one per core).
    #[arg(long, default_value_t = 0)]
    threads: usize,
    /// More folders the script may open files in (repeatable).
    #[arg(long = "path", value_name = "DIR")]
    paths: Vec<PathBuf>,
}

/// Run the script in sweep mode, then write its rows.
fn sweep(job: SweepJob) -> ExitCode {
    use strata_core::sweep::{FaultSpace, Shard, Sweep};
    let (Some(script), Some(runs), Some(faults)) = (&job.script, job.runs, &job.faults) else {
        eprintln!("error: give the script, --runs and --faults");
        return ExitCode::FAILURE;
    };
    let setup = || -> Result<Sweep, String> {
        let space = FaultSpace::parse(faults).map_err(|e| format!("--faults: {e}"))?;
        let shard = match &job.shard {
            Some(s) => Shard::parse(s).map_err(|e| format!("--shard: {e}"))?,
            None => Shard::default(),
        };
        Sweep::new(space, runs, job.seed, shard).map_err(|e| format!("--runs: {e}"))
    };
    let (sweep, tolerance) = match setup().and_then(|s| Ok((s, job.judge.tolerance()?))) {
        Ok(x) => x,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::FAILURE;
        }
    };
    if job.threads > 1024 {
        eprintln!("error: --threads {}: at most 1024", job.threads);
        return ExitCode::FAILURE;
    }
    let mut s = Session::new(SessionOptions {
        script_dir: script_dir(script),
        paths: job.paths.clone(),
        sweep: Some(strata_dsl::api::SweepState {
            sweep,
            threads: job.threads,
            tolerance,
            executes: 0,
            rows: Vec::new(),
        }),
        ..Default::default()
    });
    let outcome = s.run_file(script);
    // The rows so far are written whatever the script did afterwards: a failure late in a
    // long sweep loses nothing.
    let (rows, executes) = s
        .sweep()
        .map(|st| (st.rows, st.executes))
        .unwrap_or_default();
    let mut code = ExitCode::SUCCESS;
    if let Err(d) = outcome {
        let source = strata_dsl::session::read_script(script).unwrap_or_default();
        eprintln!("{}", d.render(&source));
        code = ExitCode::FAILURE;
    } else if executes == 0 {
        eprintln!("error: the script ran no `cell.execute`: there is nothing to sweep");
        code = ExitCode::FAILURE;
    } else if rows.is_empty() {
        // An array of more tasks than draws: this one has none, and that is no failure.
        eprintln!("sweep: this shard has none of the {runs} draws");
    }
    if let Some(out) = &job.out {
        if let Err(e) = write_rows(out, &rows) {
            eprintln!("error: {e}");
            code = ExitCode::FAILURE;
        }
    }
    code
}

fn write_rows(out: &std::path::Path, rows: &[strata_core::sweep::Row]) -> Result<(), String> {
    strata_core::fs::write_replacing(out, strata_core::sweep::to_csv(rows).as_bytes())
        .map_err(|e| format!("--out {}: {e}", out.display()))?;
    eprintln!("sweep: {} rows written to {}", rows.len(), out.display());
    Ok(())
}

/// Largest rows file `strata sweep merge` reads (a million rows of a long plan).
const MAX_ROWS_BYTES: u64 = 4 << 30;

/// `strata sweep merge`: join the shards' rows, print the whole sweep's summary.
fn merge(files: &[PathBuf], out: Option<&std::path::Path>, judge: &Judge) -> Result<(), String> {
    let tolerance = judge.tolerance()?;
    let mut rows = Vec::new();
    for f in files {
        let text = strata_core::bounds::read_text(f, MAX_ROWS_BYTES, "a sweep's rows")
            .map_err(|e| e.to_string())?;
        rows.extend(
            strata_core::sweep::from_csv(&text, &f.display().to_string())
                .map_err(|e| e.to_string())?,
        );
    }
    if rows.is_empty() {
        return Err("the files have no rows: nothing to merge".into());
    }
    let summary = strata_core::sweep::summarize(&rows, &tolerance).map_err(|e| e.to_string())?;
    for s in &summary {
        print!("{s}");
    }
    if let Some(out) = out {
        rows.sort_by_key(|r| (r.execute, r.draw));
        write_rows(out, &rows)?;
    }
    Ok(())
}
