//! The `strata` binary as a user runs it.

use std::path::PathBuf;
use std::process::{Command, Stdio};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn strata(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_strata"))
        .args(args)
        .current_dir(root())
        .output()
        .unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into(),
        String::from_utf8_lossy(&out.stderr).into(),
    )
}

#[test]
fn run_prints_the_main_scenario() {
    let (ok, out, err) = strata(&["run", "scripts/hello_cell.rhai"]);
    assert!(ok, "{err}");
    assert!(
        out.contains("in collision: false") && out.contains("in collision: true"),
        "{out}"
    );
}

#[test]
fn run_fails_with_a_located_error() {
    let dir = std::env::temp_dir().join("strata-cli-test");
    std::fs::create_dir_all(&dir).unwrap();
    let script = dir.join("bad.rhai");
    std::fs::write(&script, "let a = 1;\nlet b = a.nope();\n").unwrap();
    let (ok, _, err) = strata(&["run", script.to_str().unwrap()]);
    assert!(!ok);
    assert!(err.contains("bad.rhai:2:"), "{err}");
    let (ok, _, err) = strata(&["check", script.to_str().unwrap()]);
    assert!(!ok);
    assert!(
        err.contains("bad.rhai:2:11: error: unknown method `nope`"),
        "{err}"
    );
    let (ok, out, _) = strata(&["check", "scripts/hello_cell.rhai"]);
    assert!(ok && out.contains("ok"), "{out}");
}

#[test]
fn inspect_json_has_exactly_the_documented_keys() {
    let (ok, out, err) = strata(&[
        "inspect",
        "robots/puma560.urdf",
        "--q=-0.5,1.2,-0.3,0.4,-0.2,0.1",
        "--frame",
        "flange",
        "--json",
    ]);
    assert!(ok, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let mut keys: Vec<&str> = v.as_object().unwrap().keys().map(String::as_str).collect();
    keys.sort();
    assert_eq!(keys, ["frames", "jacobian", "joints", "q_names"]);
    assert_eq!(v["q_names"].as_array().unwrap().len(), 6);
    let j0 = &v["joints"][0];
    for k in [
        "name", "type", "parent", "child", "axis", "lower", "upper", "velocity", "effort", "mimic",
    ] {
        assert!(j0.get(k).is_some(), "joint lacks `{k}`");
    }
    let rows = v["jacobian"]["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 6);
    assert!(rows.iter().all(|r| r.as_array().unwrap().len() == 6));
    // The flange pose against the DH chain (at q1 = −0.5 the first column is z × p).
    let t = &v["frames"]["flange"]["translation"];
    let (px, py) = (t[0].as_f64().unwrap(), t[1].as_f64().unwrap());
    assert!(
        (rows[0][0].as_f64().unwrap() + py).abs() < 1e-12
            && (rows[1][0].as_f64().unwrap() - px).abs() < 1e-12
    );
    let r = &v["frames"]["flange"]["rotation"];
    assert_eq!(r.as_array().unwrap().len(), 3);
    // Without --q: only the tree.
    let (ok, out, _) = strata(&["inspect", "robots/panda.urdf", "--json"]);
    assert!(ok);
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let mut keys: Vec<&str> = v.as_object().unwrap().keys().map(String::as_str).collect();
    keys.sort();
    assert_eq!(keys, ["joints", "q_names"]);
    let mimic = v["joints"]
        .as_array()
        .unwrap()
        .iter()
        .find(|j| j["name"] == "panda_finger_joint2")
        .unwrap();
    assert_eq!(mimic["mimic"]["joint"], "panda_finger_joint1");
}

#[test]
fn inspect_warns_on_missing_meshes_and_rejects_bad_input() {
    let (ok, out, err) = strata(&["inspect", "tests/fixtures/nomesh.urdf", "--q=0.1,-0.2"]);
    assert!(ok, "{err}");
    assert!(
        err.contains("warning:") && err.contains("not found"),
        "{err}"
    );
    assert!(out.contains("link poses"), "{out}");
    let (ok, _, err) = strata(&["inspect", "robots/puma560.urdf", "--q=1,2"]);
    assert!(!ok && err.contains("expected 6 values, got 2"), "{err}");
    let (ok, _, err) = strata(&["inspect", "robots/puma560.urdf", "--q=1,x,3,4,5,6"]);
    assert!(!ok && err.contains("is not a number"), "{err}");
    let (ok, _, err) = strata(&["inspect", "tests/fixtures/bad.urdf"]);
    assert!(!ok && err.contains("bad.urdf:"), "{err}");
}

#[test]
fn repl_reads_piped_input() {
    let mut child = Command::new(env!("CARGO_BIN_EXE_strata"))
        .arg("repl")
        .current_dir(root())
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    use std::io::Write;
    child
        .stdin
        .take()
        .unwrap()
        .write_all(b"let p = at(1, 2, 3);\np.nope()\np.x + p.z\n:help at\n")
        .unwrap();
    let out = child.wait_with_output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("=> 4.0"), "{stdout}");
    assert!(
        stdout.contains("at(x: number, y: number, z: number) -> Pose"),
        "{stdout}"
    );
    assert!(
        !out.status.success(),
        "an input failed, so the exit code says so"
    );
}

#[test]
fn run_records_every_execution_to_mcap() {
    let dir = std::env::temp_dir().join(format!("strata-cli-record-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("run.mcap");
    let (ok, out, err) = strata(&[
        "run",
        "scripts/deburring.rhai",
        "--record",
        file.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    assert!(out.contains("part/hole_4"), "{out}");
    // Two runs in the script: run.mcap and run-2.mcap (not run.mcap.2), both whole MCAP
    // files of zstd chunks, their log times Unix nanoseconds of when they ran, the robot's
    // URDF attached.
    assert!(!dir.join("run.mcap.2").exists());
    let urdf = std::fs::read(root().join("robots/mobile_manipulator.urdf")).unwrap();
    let since = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_nanos() as u64
        - 600_000_000_000;
    let mut last_start = 0;
    for f in [file.clone(), dir.join("run-2.mcap")] {
        let bytes = std::fs::read(&f).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
        assert!(
            bytes.len() > 100_000,
            "{}: {} bytes",
            f.display(),
            bytes.len()
        );
        assert_eq!(&bytes[..8], b"\x89MCAP0\r\n");
        assert_eq!(&bytes[bytes.len() - 8..], b"\x89MCAP0\r\n");
        let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
        assert!(summary
            .chunk_indexes
            .iter()
            .all(|c| c.compression == "zstd"));
        let stats = summary.stats.unwrap();
        // Within the last ten minutes, and the second run started after the first (a
        // simulated run is faster than real time: its times may reach past the next start).
        assert!(
            stats.message_start_time > since,
            "{}",
            stats.message_start_time
        );
        assert!(stats.message_start_time > last_start);
        last_start = stats.message_start_time;
        let attached: Vec<_> = summary
            .attachment_indexes
            .iter()
            .map(|a| mcap::read::attachment(&bytes, a).unwrap())
            .collect();
        assert_eq!(attached.len(), 1);
        assert_eq!(attached[0].name, "tiago.urdf");
        assert_eq!(&attached[0].data[..], &urdf[..]);
        let mut schemas: Vec<String> = summary.schemas.values().map(|s| s.name.clone()).collect();
        schemas.sort();
        for want in [
            "foxglove.FrameTransforms",
            "foxglove.Log",
            "foxglove.PoseInFrame",
            "foxglove.PosesInFrame",
            "foxglove.SceneUpdate",
            "strata.JointState",
            "strata.TaskError",
        ] {
            assert!(
                schemas.iter().any(|s| s == want),
                "{want} not in {schemas:?}"
            );
        }
        // The head camera's sightings of the part and of the drill, in its frame.
        let count = |topic: &str| {
            let id = summary
                .channels
                .values()
                .find(|c| c.topic == topic)
                .unwrap_or_else(|| panic!("no {topic}"))
                .id;
            stats.channel_message_counts.get(&id).copied().unwrap_or(0)
        };
        for topic in [
            "/tf",
            "/log",
            "/sightings/head",
            "/sightings/head/part",
            "/sightings/head/tiago/drill_tip",
        ] {
            assert!(count(topic) > 0, "{}: nothing on {topic}", f.display());
        }
        assert!(
            count("/sightings/head")
                <= count("/sightings/head/part") + count("/sightings/head/tiago/drill_tip")
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// Without the `rerun` feature: a clear refusal, before anything runs.
#[cfg(not(feature = "rerun"))]
#[test]
fn rerun_is_refused_by_a_build_without_it() {
    let (ok, out, err) = strata(&["run", "scripts/deburring.rhai", "--rerun", "x.rrd"]);
    assert!(!ok && out.is_empty(), "{out}");
    assert!(err.contains("no Rerun writer"), "{err}");
}

/// The issue's command, `--record run.mcap --rerun run.rrd`, read back with Rerun's own
/// decoder: every scene frame, both tool paths, the error series and the log are there.
#[cfg(feature = "rerun")]
#[test]
fn run_records_every_execution_to_rerun() {
    let dir = std::env::temp_dir().join(format!("strata-cli-rerun-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (mcap, rrd) = (dir.join("run.mcap"), dir.join("run.rrd"));
    let (ok, _, err) = strata(&[
        "run",
        "scripts/deburring.rhai",
        "--record",
        mcap.to_str().unwrap(),
        "--rerun",
        rrd.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    for (mcap, rrd) in [
        (mcap.clone(), rrd.clone()),
        (dir.join("run-2.mcap"), dir.join("run-2.rrd")),
    ] {
        // The frames the writer must have kept: joint states 1/50 s apart, from the MCAP.
        let bytes = std::fs::read(&mcap).unwrap();
        let (mut frames, mut next, mut errors, mut log) = (0, 0.0, 0, 0);
        for m in mcap::MessageStream::new(&bytes).unwrap() {
            let m = m.unwrap();
            let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
            match m.channel.topic.as_str() {
                "/joint_state" => {
                    let t = v["t"].as_f64().unwrap();
                    if t >= next {
                        next = t + 1.0 / strata_dsl::rrd::SCENE_RATE;
                        frames += 1;
                    }
                }
                "/task_error" => errors += v["levels"].as_array().unwrap().len(),
                "/segment" | "/event" => log += 1,
                _ => {}
            }
        }
        assert!(frames > 100, "{frames}");
        let rows = strata_dsl::rrd::read_rows(&rrd).unwrap();
        // The drill tip moves with the base and the arm: a pose in every frame.
        let tip = rows
            .iter()
            .find(|(k, _)| k.starts_with("/world/") && k.ends_with("drill_tip"))
            .unwrap_or_else(|| panic!("{rows:?}"));
        assert_eq!(*tip.1, frames, "{rows:?}");
        let logged: usize = rows
            .iter()
            .filter(|(k, _)| k.starts_with("/errors/"))
            .map(|(_, n)| n)
            .sum();
        assert_eq!(logged, errors);
        assert_eq!(rows.get("/log"), Some(&log), "{rows:?}");
        assert!(rows.keys().any(|k| k.starts_with("/plan/")), "{rows:?}");
        assert!(rows.keys().any(|k| k.starts_with("/executed/")), "{rows:?}");
        // No scratch MCAP left beside the `.rrd`.
        assert!(!PathBuf::from(format!("{}.mcap", rrd.display())).exists());
    }
    // Without --record the MCAP it is written from is a scratch file, gone afterwards.
    let only = dir.join("only.rrd");
    let (ok, _, err) = strata(&[
        "run",
        "scripts/deburring.rhai",
        "--rerun",
        only.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    assert!(strata_dsl::rrd::read_rows(&only)
        .unwrap()
        .contains_key("/log"));
    let left: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().to_string())
        .filter(|n| n.contains("scratch"))
        .collect();
    assert!(left.is_empty(), "{left:?}");
    // Bad input names the file.
    let e = strata_dsl::rrd::read_rows(&mcap).unwrap_err().to_string();
    assert!(
        e.contains("run.mcap") && e.contains("not a Rerun recording"),
        "{e}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// Arguments that cannot be what the user meant are refused, naming the
/// argument, before anything runs; a seed range is bounded before anything is allocated.
#[test]
fn bad_arguments_are_refused_naming_them() {
    let hello = "scripts/hello_cell.rhai";
    for (args, want) in [
        (
            vec!["run", "--max-operations", "0", hello],
            "--max-operations 0: use a positive number",
        ),
        (
            vec!["run", "--path", "/nonexistent", hello],
            "--path /nonexistent: no such folder",
        ),
        (vec!["run", "--path", hello, hello], "not a folder"),
        (
            vec!["check", "--path", "/nonexistent", hello],
            "--path /nonexistent: no such folder",
        ),
        (
            vec!["bench", hello, "--path", "/nonexistent"],
            "--path /nonexistent: no such folder",
        ),
        (
            vec!["inspect", "robots/puma560.urdf", "--package", "="],
            "--package `=`: write NAME=DIR, with a package name and a folder",
        ),
        (
            vec!["inspect", "robots/puma560.urdf", "--package", "x=/nonexistent"],
            "--package `x=/nonexistent`: /nonexistent is not a folder",
        ),
        (
            vec!["inspect", "robots/puma560.urdf", "--q=1e308,0,0,0,0,0"],
            "--q: joint `joint1` (coordinate 0) must be in [-2.7925, 2.7925] (its limits), got 1e308",
        ),
        (
            vec!["inspect", "robots/puma560.urdf", "--q=0,0,0,0,0,NaN"],
            "is NaN",
        ),
        (
            vec!["bench", hello, "--seeds", "0..18446744073709551615"],
            "--seeds `0..18446744073709551615`: 18446744073709551616 seeds, at most 100000",
        ),
        (
            vec!["bench", hello, "--seeds", "1..1000000000"],
            "1000000000 seeds, at most 100000 are run",
        ),
        (vec!["bench", hello, "--seeds", "5..1"], "the range is empty (5 > 1)"),
        (vec!["bench", hello, "--seeds", ""], "write A..B or A,B,C"),
        (vec!["bench", hello, "--seeds", "1,,2"], "write A..B or A,B,C"),
        (
            vec!["sweep", hello, "--runs", "3", "--faults", "base_eror = uniform(0, 1)"],
            "--faults: faults, column 1: `base_eror` is not a fault a sweep draws",
        ),
        (
            vec!["sweep", hello, "--runs", "3", "--faults", "drop_rate = uniform(0, 2)"],
            "`drop_rate` would be drawn in [0, 2], outside [0, 1]",
        ),
        (
            vec!["sweep", hello, "--runs", "3", "--faults", "latency = 0", "--shard", "3/3"],
            "--shard: shard `3/3`: K counts from 0 to N - 1 = 2",
        ),
        (
            vec!["sweep", hello, "--runs", "3", "--faults", "latency = 0", "--shard", "0/0"],
            "--shard: shard `0/0`: N is the number of shares, at least 1",
        ),
        (
            vec!["sweep", hello, "--runs", "0", "--faults", "latency = 0"],
            "a sweep has 1 to 1000000 runs, not 0",
        ),
        (
            vec!["sweep", hello, "--runs", "3", "--faults", "latency = 0", "--tolerance", "-1"],
            "--tolerance -1: give a positive distance",
        ),
        (
            vec!["sweep", hello, "--runs", "3", "--faults", "latency = 0"],
            "the script ran no `cell.execute`: there is nothing to sweep",
        ),
        (vec!["sweep", "merge", hello], "line 1: not a sweep's rows"),
        (vec!["sweep", "merge", "/nonexistent.csv"], "/nonexistent.csv"),
    ] {
        let (ok, out, err) = strata(&args);
        assert!(!ok, "{args:?} was accepted: {out}");
        assert!(err.contains(want), "{args:?}: expected `{want}` in `{err}`");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
    }
    // The largest range allowed is parsed (not run here: the script has no `solve`).
    let (ok, _, err) = strata(&["bench", hello, "--seeds", "0..99999"]);
    assert!(ok, "{err}");
}

/// A device given as a script never ends (`/dev/urandom`) or ends after gigabytes
/// (`/dev/zero`): `run`, `check` and `bench` refuse it at once, before reading it.
#[test]
fn devices_as_scripts_are_refused_not_read() {
    for dev in ["/dev/urandom", "/dev/zero"] {
        if !std::path::Path::new(dev).exists() {
            continue;
        }
        for cmd in ["run", "check", "bench"] {
            let (ok, _, err) = strata(&[cmd, dev]);
            assert!(!ok, "{cmd} {dev}");
            assert!(err.contains("not a regular file"), "{cmd} {dev}: {err}");
        }
    }
}

/// The REPL in a pseudo-terminal: line editing and tab completion are live (rustyline
/// only turns them on for a terminal), so this is the session a user has.
#[cfg(unix)]
#[test]
fn repl_in_a_terminal_completes_methods_shows_values_and_explains_errors() {
    use std::io::{Read, Write};
    use std::sync::mpsc;
    use std::time::{Duration, Instant};

    let size = nix::pty::Winsize {
        ws_row: 40,
        ws_col: 200,
        ws_xpixel: 0,
        ws_ypixel: 0,
    };
    let pty = nix::pty::openpty(&size, None).unwrap();
    let history = std::env::temp_dir().join(format!("strata-pty-history-{}", std::process::id()));
    let mut child = Command::new(env!("CARGO_BIN_EXE_strata"))
        .args(["repl", "--history", history.to_str().unwrap()])
        .current_dir(root())
        .env("TERM", "xterm")
        .stdin(Stdio::from(pty.slave.try_clone().unwrap()))
        .stdout(Stdio::from(pty.slave.try_clone().unwrap()))
        .stderr(Stdio::from(pty.slave))
        .spawn()
        .unwrap();
    let mut master = std::fs::File::from(pty.master);
    let mut reader = master.try_clone().unwrap();
    let (tx, rx) = mpsc::channel::<Vec<u8>>();
    std::thread::spawn(move || {
        let mut buf = [0u8; 4096];
        while let Ok(n) = reader.read(&mut buf) {
            if n == 0 || tx.send(buf[..n].to_vec()).is_err() {
                break;
            }
        }
    });
    let mut seen = String::new();
    // Everything the terminal showed since the last wait, once `want` is among it.
    let mut wait_for = |want: &str| -> String {
        let deadline = Instant::now() + Duration::from_secs(60);
        while !seen.contains(want) {
            let left = deadline.saturating_duration_since(Instant::now());
            match rx.recv_timeout(left) {
                Ok(bytes) => seen.push_str(&String::from_utf8_lossy(&bytes)),
                Err(_) => panic!("the terminal never showed {want:?}; it showed:\n{seen}"),
            }
        }
        let at = seen.find(want).unwrap() + want.len();
        let shown = seen[..at].to_string();
        seen = seen[at..].to_string();
        shown
    };
    let mut send = |keys: &str| master.write_all(keys.as_bytes()).unwrap();
    wait_for("strata> ");
    send("let cell = cell(\"demo\");\r");
    wait_for("strata> ");
    send("let ur5 = cell.robot(\"ur5\", \"robots/ur5_gripper.urdf\");\r");
    wait_for("strata> ");
    // Tab after `ur5.upp`: the Robot's `upper`, the only method of a Robot so named.
    send("ur5.upp\t");
    wait_for("ur5.upper");
    send("\r");
    let shown = wait_for("strata> ");
    assert!(shown.contains("=> [3.14159265, 3.14159265"), "{shown}");
    // After `cell.ro`, a Cell's only method starting with ro (every name starting with ro
    // would offer `rotation`, ... first).
    send("cell.ro\t");
    wait_for("cell.robot");
    send("(\"ur5b\", \"robots/ur5_gripper.urdf\")\r");
    let shown = wait_for("strata> ");
    assert!(shown.contains("=> Robot `ur5b`"), "{shown}");
    send("ur5\r");
    let shown = wait_for("strata> ");
    assert!(
        shown.contains("=> Robot `ur5`") && shown.contains("12 links [base_link,"),
        "{shown}"
    );
    send(":help ur5.fk\r");
    let shown = wait_for("strata> ");
    assert!(
        shown.contains("robot.fk(link: string, q: Config) -> Pose"),
        "{shown}"
    );
    send("ur5.fkk(\"gripper_frame\", 1)\r");
    let shown = wait_for("strata> ");
    assert!(
        shown.contains("unknown method `fkk` of Robot; did you mean `fk`?"),
        "{shown}"
    );
    assert!(!shown.contains("strata repl"), "{shown}");
    send(":quit\r");
    let deadline = Instant::now() + Duration::from_secs(30);
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        assert!(Instant::now() < deadline, "the REPL did not leave on :quit");
        std::thread::sleep(Duration::from_millis(50));
    };
    assert!(status.success());
    // The session's lines were kept for the next one.
    let kept = std::fs::read_to_string(&history).unwrap_or_default();
    assert!(kept.contains(":help ur5.fk"), "{kept}");
    let _ = std::fs::remove_file(&history);
}

/// A new user's first script, written outside the repository: `strata run` says where it
/// looked for `robots/...` and to pass `--path`; with the repository as `--path` it runs.
#[test]
fn a_script_outside_the_repository_is_told_about_path() {
    let dir = std::env::temp_dir().join(format!("strata-cli-outside-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(
        dir.join("my_cell.rhai"),
        "let cell = cell(\"mine\");\nlet ur5 = cell.robot(\"ur5\", \"robots/ur5_gripper.urdf\");\nprint(ur5.dof);\n",
    )
    .unwrap();
    let run = |args: &[&str]| {
        let out = Command::new(env!("CARGO_BIN_EXE_strata"))
            .args(args)
            .current_dir(&dir)
            .output()
            .unwrap();
        (
            out.status.success(),
            String::from_utf8_lossy(&out.stdout).to_string(),
            String::from_utf8_lossy(&out.stderr).to_string(),
        )
    };
    let (ok, _, err) = run(&["run", "my_cell.rhai"]);
    assert!(!ok);
    assert!(
        err.contains("my_cell.rhai:2:")
            && err.contains("file `robots/ur5_gripper.urdf` not found")
            && err.contains("`--path DIR`"),
        "{err}"
    );
    let repo = root().canonicalize().unwrap();
    let (ok, out, err) = run(&["run", "my_cell.rhai", "--path", repo.to_str().unwrap()]);
    assert!(ok, "{err}");
    assert_eq!(out.trim(), "6");
    let _ = std::fs::remove_dir_all(&dir);
}

/// The long options in `text`: every `--name` (`--help` and `--version` aside).
fn long_options(text: &str) -> Vec<String> {
    let mut out: Vec<String> = text
        .split(|c: char| !(c.is_ascii_alphanumeric() || c == '-'))
        .filter(|w| w.starts_with("--") && w.len() > 2)
        .map(str::to_string)
        .filter(|w| w != "--help" && w != "--version")
        .collect();
    out.sort();
    out.dedup();
    out
}

/// The book's command-line table has a row for every subcommand,
/// with exactly the options its `--help` lists.
#[test]
fn the_books_command_table_matches_the_help() {
    let book = std::fs::read_to_string(root().join("book/src/cli.md")).unwrap();
    let (ok, help, err) = strata(&["--help"]);
    assert!(ok, "{err}");
    let commands: Vec<&str> = help
        .split("Commands:")
        .nth(1)
        .and_then(|r| r.split("Options:").next())
        .unwrap_or_default()
        .lines()
        .filter_map(|l| l.split_whitespace().next())
        .filter(|c| *c != "help")
        .collect();
    assert_eq!(
        commands,
        ["run", "sim-node", "check", "repl", "inspect", "bench", "sweep", "doc"]
    );
    for c in commands {
        let row = book
            .lines()
            .find(|l| l.starts_with(&format!("| `strata {c}")))
            .unwrap_or_else(|| panic!("cli.md has no row for `strata {c}`"));
        let usage = row.split('|').nth(1).unwrap_or_default();
        let (ok, sub_help, err) = strata(&[c, "--help"]);
        assert!(ok, "{err}");
        let options = sub_help.split("Options:").nth(1).unwrap_or_default();
        assert_eq!(long_options(usage), long_options(options), "`strata {c}`");
    }
}

/// The faults of the deburring sweeps: the whole range of the book's table.
const DEBURRING_FAULTS: &str = "base_error = [uniform(-0.1, 0.1), uniform(-0.1, 0.1), uniform(-0.05, 0.05)]; camera_noise_px = uniform(0, 1); latency = uniform(0, 0.05); drop_rate = uniform(0, 0.3)";

/// The lines of a sweep's summaries in `out` (the script's own prints left out).
fn summaries(out: &str) -> Vec<String> {
    let mut keep = false;
    out.lines()
        .filter(|l| {
            if l.starts_with("sweep, execute") {
                keep = true;
            } else if !l.starts_with("  ") {
                keep = false;
            }
            keep
        })
        .map(str::to_string)
        .collect()
}

/// A sweep split into shards and merged gives the rows and the summary of the sweep run
/// whole, on any number of threads.
#[test]
fn sweep_shards_merge_into_the_whole_sweep() {
    let dir = std::env::temp_dir().join(format!("strata-sweep-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = |n: &str| dir.join(n).to_str().unwrap().to_string();
    let sweep = |extra: &[&str], out: &str| {
        let mut args = vec![
            "sweep",
            "scripts/deburring.rhai",
            "--runs",
            "5",
            "--seed",
            "11",
            "--faults",
            DEBURRING_FAULTS,
            "--out",
            out,
        ];
        args.extend_from_slice(extra);
        let (ok, out, err) = strata(&args);
        assert!(ok, "{err}");
        out
    };
    let whole = sweep(&["--threads", "1"], &file("whole.csv"));
    sweep(&["--shard", "0/2"], &file("a.csv"));
    sweep(&["--shard", "1/2", "--threads", "2"], &file("b.csv"));
    let (ok, merged, err) = strata(&[
        "sweep",
        "merge",
        &file("b.csv"),
        &file("a.csv"),
        "--out",
        &file("merged.csv"),
    ]);
    assert!(ok, "{err}");
    let read = |n: &str| std::fs::read_to_string(dir.join(n)).unwrap();
    assert_eq!(read("merged.csv"), read("whole.csv"));
    assert_eq!(summaries(&merged), summaries(&whole));
    // The three `cell.execute`s of the script, each over the 5 draws; shard 0 has draws 0,
    // 2 and 4.
    let rows = strata_core::sweep::from_csv(&read("whole.csv"), "whole.csv").unwrap();
    assert_eq!(rows.len(), 15);
    let a = strata_core::sweep::from_csv(&read("a.csv"), "a.csv").unwrap();
    assert_eq!(
        a.iter().map(|r| (r.execute, r.draw)).collect::<Vec<_>>(),
        [
            (1, 0),
            (1, 2),
            (1, 4),
            (2, 0),
            (2, 2),
            (2, 4),
            (3, 0),
            (3, 2),
            (3, 4)
        ]
    );
    // A shard alone says which draws it lacks; the same shard twice is refused.
    let (ok, alone, _) = strata(&["sweep", "merge", &file("a.csv")]);
    assert!(
        ok && alone.contains("2 of the sweep's 5 draws have no row (draws 1, 3)"),
        "{alone}"
    );
    let (ok, _, err) = strata(&["sweep", "merge", &file("a.csv"), &file("a.csv")]);
    assert!(
        !ok && err.contains("draw 0 of execute 1 is given twice"),
        "{err}"
    );
    // A shard's own summary is of its draws; an array task with no draw succeeds.
    let shard = sweep(&["--shard", "1/2"], &file("b2.csv"));
    assert!(!shard.contains("have no row"), "{shard}");
    let (ok, _, err) = strata(&[
        "sweep",
        "scripts/deburring.rhai",
        "--runs",
        "5",
        "--faults",
        "latency = 0",
        "--shard",
        "7/8",
    ]);
    assert!(
        ok && err.contains("this shard has none of the 5 draws"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// Deburring over 50 draws of the whole error range (base ±10 cm and ±0.05 rad, up to
/// 1 px of noise, 50 ms of latency, 30 % of frames dropped): at least 95 % of the runs
/// servoed with the whole body complete with every hole within 2 mm; with the base holding
/// its plan fewer do, open loop none. The summary printed agrees with the rows written.
#[test]
fn deburring_succeeds_over_the_whole_error_range() {
    let dir = std::env::temp_dir().join(format!("strata-sweep50-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("rows.csv");
    let (ok, text, err) = strata(&[
        "sweep",
        "scripts/deburring.rhai",
        "--runs",
        "50",
        "--faults",
        DEBURRING_FAULTS,
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    let rows =
        strata_core::sweep::from_csv(&std::fs::read_to_string(&out).unwrap(), "rows.csv").unwrap();
    let s = strata_core::sweep::summarize(&rows, &Default::default()).unwrap();
    let (open_loop, base_held, servoed) = (&s[0], &s[1], &s[2]);
    assert_eq!((open_loop.rows, base_held.rows, servoed.rows), (50, 50, 50));
    assert_eq!(open_loop.successes, 0, "{open_loop}");
    assert!(servoed.successes >= 48, "{servoed}");
    assert!(base_held.successes + 10 < servoed.successes, "{base_held}");
    assert!(servoed.grasps.iter().all(|g| g.reached >= 48), "{servoed}");
    assert!(text.contains(&format!(
        "sweep, execute 3: {} of 50 runs succeeded",
        servoed.successes
    )));
    // Every base error was drawn in its range, each draw with its own simulator seed.
    for r in &rows {
        let v = |c: &str| r.values.iter().find(|(n, _)| n == c).unwrap().1;
        assert!(v("base_error[0]").abs() <= 0.1 && v("base_error[2]").abs() <= 0.05);
        assert!((0.0..=0.3).contains(&v("drop_rate")));
    }
    let mut seeds: Vec<u64> = rows.iter().map(|r| r.sim_seed).collect();
    seeds.sort_unstable();
    seeds.dedup();
    assert_eq!(seeds.len(), 50);
    let _ = std::fs::remove_dir_all(&dir);
}

/// Every `--faults` the book writes is one the sweep accepts.
#[test]
fn the_books_fault_spaces_parse() {
    let mut n = 0;
    for page in ["book/src/execution.md", "book/src/cli.md"] {
        let text = std::fs::read_to_string(root().join(page)).unwrap();
        for part in text.split("--faults '").skip(1) {
            let spec = part.split('\'').next().unwrap_or_default();
            strata_core::sweep::FaultSpace::parse(spec)
                .unwrap_or_else(|e| panic!("{page}: `{spec}`: {e}"));
            n += 1;
        }
    }
    assert!(n >= 2, "{n}");
}

/// A sweep relocalises every draw on its own simulator: over base errors of up to 10 cm
/// the relocalised open-loop runs reach every hole within 2 mm, the plan made before none.
#[test]
fn a_sweep_relocalises_every_draw() {
    let (ok, out, err) = strata(&[
        "sweep",
        "scripts/relocalisation.rhai",
        "--runs",
        "4",
        "--faults",
        "base_error = [uniform(-0.1, 0.1), uniform(-0.1, 0.1), uniform(-0.05, 0.05)]; camera_noise_px = 0.5",
    ]);
    assert!(ok, "{err}");
    assert!(
        out.contains("sweep, execute 1: 0 of 4 runs succeeded"),
        "{out}"
    );
    assert!(
        out.contains("sweep, execute 2: 4 of 4 runs succeeded"),
        "{out}"
    );
}

/// A sweep plans again every draw's hand-back: over base errors of up to 10 cm, the draws
/// whose first approach does not converge with the base holding its plan (aborted without
/// `replan`) complete with it, each after one hand-back, as the rows and the summary say.
#[test]
fn a_sweep_plans_again_every_hand_back() {
    let out_csv = std::env::temp_dir().join(format!("strata-replan-{}.csv", std::process::id()));
    let (ok, out, err) = strata(&[
        "sweep",
        "scripts/replanning.rhai",
        "--runs",
        "4",
        "--seed",
        "1",
        "--faults",
        "base_error = [uniform(-0.1, 0.1), uniform(-0.1, 0.1), uniform(-0.05, 0.05)]; camera_noise_px = 0.5",
        "--out",
        out_csv.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    let text = std::fs::read_to_string(&out_csv).unwrap();
    let _ = std::fs::remove_file(&out_csv);
    let rows = strata_core::sweep::from_csv(&text, "rows.csv").unwrap();
    let of = |e: usize| rows.iter().filter(move |r| r.execute == e);
    let aborted: Vec<usize> = of(1)
        .filter(|r| r.status == "aborted")
        .map(|r| r.draw)
        .collect();
    assert!(!aborted.is_empty(), "{out}");
    for r in of(2) {
        assert_eq!(r.status, "completed", "{r:?}");
        assert_eq!(r.replans, usize::from(aborted.contains(&r.draw)), "{r:?}");
    }
    assert!(
        out.contains(
            "sweep, execute 2: 4 of 4 runs succeeded (100.0 %, 95 % interval 51.0 % to 100.0 %)"
        ),
        "{out}"
    );
    assert!(
        out.contains(&format!(
            "runs: completed 4; {n} planned again after a hand-back ({n} hand-backs)",
            n = aborted.len()
        )),
        "{out}"
    );
}

/// An eye-vergence run to Rerun, read back with Rerun's own decoder: a picture of each
/// camera at the image rate under its pinhole, the estimated and the true spheres'
/// outlines over each, the frequency response's signals every frame, the robot moving.
#[cfg(feature = "rerun")]
#[test]
fn eye_vergence_records_pictures_and_plots_to_rerun() {
    let dir = std::env::temp_dir().join(format!("strata-cli-verge-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (script, rrd) = (dir.join("verge.rhai"), dir.join("verge.rrd"));
    let urdf = root().join("robots/panda_stereo.urdf");
    std::fs::write(
        &script,
        format!(
            r#"
let cell = cell("v");
let panda = cell.robot("panda", "{}");
let q = panda.config([0.0, -0.3, 0.0, -2.0, 0.0, 1.7, 0.785, 0.0, 0.0, 0.0, 0.0]);
let m = marker();
m.moves(|t| at(0.45, 0.15 * cos(1.256 * t), 0.0));
let run = cell.eye_vergence(panda, m, pose_tracker(), #{{ start: q, relation: at(0.0, 0.0, 0.595).rpy(PI, 0.0, PI / 2), duration: 1.0, image_rate: 10.0 }});
print(run.rerun);
"#,
            urdf.display()
        ),
    )
    .unwrap();
    let (ok, out, err) = strata(&[
        "run",
        script.to_str().unwrap(),
        "--path",
        root().join("robots").to_str().unwrap(),
        "--rerun",
        rrd.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    assert!(out.contains("verge.rrd"), "{out}");
    let rows = strata_dsl::rrd::read_rows(&rrd).unwrap();
    for side in ["left", "right"] {
        // The link `panda/left_camera` is one part of the path: its slash escaped.
        let image = format!("/world/panda\\/{side}_camera/image");
        // The pinhole (static) and 11 pictures: every third frame of 31.
        assert_eq!(rows.get(&image), Some(&12), "{rows:?}");
        for overlay in ["model", "truth"] {
            assert_eq!(
                rows.get(&format!("{image}/{overlay}")),
                Some(&11),
                "{rows:?}"
            );
        }
    }
    for signal in ["target", "estimate", "hand", "gaze"] {
        assert_eq!(
            rows.get(&format!("/plots/y/{signal}")),
            Some(&31),
            "{rows:?}"
        );
    }
    assert_eq!(rows.get("/tracker/position_error"), Some(&31), "{rows:?}");
    assert_eq!(
        rows.get("/world/panda\\/panda_link7"),
        Some(&31),
        "{rows:?}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
