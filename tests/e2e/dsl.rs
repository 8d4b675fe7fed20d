//! The DSL end to end: the main script, sandbox limits, located errors, static checks,
//! the REPL, and docs for every registered function.

use crate::{file, root};
use strata_dsl::repl::{Repl, Reply};
use strata_dsl::{check, Session, SessionOptions};

fn session() -> Session {
    Session::new(SessionOptions {
        script_dir: file("scripts"),
        capture_output: true,
        ..Default::default()
    })
}

#[test]
fn hello_cell_prints_poses_jacobian_and_collisions() {
    let mut s = session();
    let _ = s
        .run_file(&file("scripts/hello_cell.rhai"))
        .unwrap_or_else(|d| panic!("{}", d.render("")));
    let out = s.take_output().join("\n");
    // Tool pose at home, by hand from the UR5 parameters: upper arm vertical, forearm
    // horizontal, tool pointing down: x = a3 + d5 = 0.39225 + 0.09465, y = d4 = 0.10915,
    // z = d1 + |a2| − 0.1373 (tool offset beyond wrist 3) = 0.089159 + 0.425 − 0.1373.
    assert!(
        out.contains("tool pose: Pose(xyz: [0.486900, 0.109150, 0.376859]"),
        "{out}"
    );
    assert!(out.contains("in collision: false []"), "{out}");
    assert!(out.contains("in collision: true"), "{out}");
    assert!(out.contains("\"b\": \"table\""), "{out}");
    assert!(
        out.contains("straight path home -> down is free: false"),
        "{out}"
    );
    // The Jacobian's first column at home: pan axis z through the origin, tool at
    // (0.4869, 0.10915): v = z × p = (−0.10915, 0.4869, 0).
    assert!(out.contains("[ -0.109150   0.287700"), "{out}");
}

#[test]
fn runaway_scripts_stop_with_a_located_error() {
    let mut s = Session::new(SessionOptions {
        capture_output: true,
        limits: Some(strata_dsl::sandbox::Limits {
            max_operations: 100_000,
            ..Default::default()
        }),
        ..Default::default()
    });
    let d = s
        .eval("loop.rhai", "let x = 0;\nloop {\n  x += 1;\n}\n")
        .unwrap_err();
    assert!(
        d.message.to_lowercase().contains("too many operations"),
        "{}",
        d.message
    );
    assert!(d.line >= 2, "{d}");
    assert!(d.help.as_deref().unwrap_or("").contains("--max-operations"));
    let d = s
        .eval("deep.rhai", "fn f(n) { f(n + 1) }\nf(0)")
        .unwrap_err();
    assert!(
        d.help.as_deref().unwrap_or("").contains("recursion"),
        "{d:?}"
    );
    let d = s
        .eval("big.rhai", "let s = \"x\";\nfor i in 0..30 { s += s; }")
        .unwrap_err();
    assert!(
        d.message.to_lowercase().contains("too large") || d.message.contains("length"),
        "{d:?}"
    );
}

#[test]
fn files_outside_the_allowed_folders_are_refused() {
    let mut s = session();
    let d = s
        .eval(
            "x.rhai",
            "let c = cell(\"c\");\nc.robot(\"r\", \"/etc/hostname\");",
        )
        .unwrap_err();
    assert!(d.message.contains("access denied"), "{}", d.message);
    assert_eq!((d.line, d.column), (2, 3), "{d}");
    let d = s
        .eval("x.rhai", "import \"/etc/passwd\" as p;")
        .unwrap_err();
    assert!(
        d.message.contains("access denied") || d.message.contains("not found"),
        "{}",
        d.message
    );
}

#[test]
fn engine_errors_carry_script_positions_and_hints() {
    let mut s = session();
    let src = "let c = cell(\"c\");\nlet r = c.robot(\"ur5\", \"robots/ur5_gripper.urdf\");\nlet q = r.config([0.0, 0.0, 0.0, 0.0, 0.0, 0.0]);\nprint(r.fk(\"gripper_fram\", q));";
    let d = s.eval("e.rhai", src).unwrap_err();
    assert_eq!(d.line, 4);
    assert!(
        d.message
            .contains("unknown link `gripper_fram`; did you mean `gripper_frame`"),
        "{}",
        d.message
    );
    let d = s
        .eval(
            "e.rhai",
            "let c = cell(\"c\");\nc.robot(\"ur5\", \"robots/ur5_gripper.urdf\").config([1.0]);",
        )
        .unwrap_err();
    assert!(
        d.message.contains("expected 6 values, got 1"),
        "{}",
        d.message
    );
    let d = s.eval("e.rhai", "box(1, -2, 3)").unwrap_err();
    assert!(
        d.message.contains("box y must be a positive length"),
        "{}",
        d.message
    );
    let rendered = d.render("box(1, -2, 3)");
    assert!(rendered.starts_with("e.rhai:1:1: error:"), "{rendered}");
}

#[test]
fn check_reports_every_problem_with_its_place() {
    let s = session();
    let src = "let a = at(1, 2, 3);\nlet b = a.rpyy(0, 0, 0);\nlet c = box(\"wide\", 1, 1);\nlet d = sphere(1, 2);\nnot_a_function(3);\nlet e = a * a;\n";
    let found = check::check(&s, "bad.rhai", src);
    let lines: Vec<(usize, &str)> = found.iter().map(|d| (d.line, d.message.as_str())).collect();
    assert_eq!(found.len(), 4, "{lines:?}");
    assert!(
        found[0].line == 2
            && found[0]
                .message
                .contains("unknown method `rpyy`; did you mean `rpy`"),
        "{lines:?}"
    );
    assert!(
        found[1].line == 3
            && found[1]
                .message
                .contains("argument 1 of `box` must be number, but is a string"),
        "{lines:?}"
    );
    assert!(
        found[2].line == 4 && found[2].message.contains("takes 1 argument(s), not 2"),
        "{lines:?}"
    );
    assert!(
        found[3].line == 5
            && found[3]
                .message
                .contains("unknown function `not_a_function`"),
        "{lines:?}"
    );
    assert!(found.iter().all(|d| d.column > 0));
    let syntax = check::check(&s, "syn.rhai", "let x = (1 + ;\n");
    assert_eq!(syntax.len(), 1);
    assert_eq!(syntax[0].line, 1);
    let undefined = check::check(&s, "u.rhai", "let x = 1;\nprint(y);\n");
    assert!(
        undefined[0].line == 2 && undefined[0].message.contains("y"),
        "{undefined:?}"
    );
    for script in [
        "hello_cell.rhai",
        "pick_and_place.rhai",
        "pick_and_place_hpp.rhai",
        "pick_and_place_symmetric.rhai",
        "box_flip.rhai",
        "deburring.rhai",
        "relocalisation.rhai",
        "replanning.rhai",
        "handover.rhai",
        "two_boxes.rhai",
        "pick_and_place_upright.rhai",
        "finger_gaiting.rhai",
        "csm_approach.rhai",
        "pick_and_place_csm.rhai",
        "eye_vergence.rhai",
    ] {
        let src = std::fs::read_to_string(file(&format!("scripts/{script}"))).unwrap();
        assert!(
            check::check(&s, script, &src).is_empty(),
            "{script}: {:?}",
            check::check(&s, script, &src)
        );
    }
}

#[test]
fn repl_keeps_state_gathers_lines_and_survives_errors() {
    let mut r = Repl::new(session());
    assert_eq!(r.feed("let p = at(1, 2, 3);"), Reply::Nothing);
    assert_eq!(r.feed("p.x + p.y"), Reply::Out("=> 3.0".into()));
    // Multi-line input: nothing runs until the braces close.
    assert_eq!(r.feed("fn twice(v) {"), Reply::Nothing);
    assert!(r.pending());
    assert_eq!(r.feed("  v * 2"), Reply::Nothing);
    assert_eq!(r.feed("}"), Reply::Nothing);
    assert_eq!(r.feed("twice(21)"), Reply::Out("=> 42".into()));
    match r.feed("p.nope()") {
        Reply::Err(e) => assert!(e.contains("<repl>:1:"), "{e}"),
        other => panic!("{other:?}"),
    }
    assert_eq!(r.feed("p.z"), Reply::Out("=> 3.0".into()));
    match r.feed(":help fk") {
        Reply::Out(h) => assert!(
            h.contains("robot.fk(link: string, q: Config) -> Pose") && h.contains("World pose"),
            "{h}"
        ),
        other => panic!("{other:?}"),
    }
    assert!(matches!(r.feed(":help fq"), Reply::Err(e) if e.contains("did you mean `fk`")));
    assert!(r.completions("path_").contains(&"path_free".to_string()));
    assert!(r.completions("tw").is_empty() || r.completions("p").contains(&"p".to_string()));
    match r.feed(&format!(
        ":load {}",
        file("scripts/hello_cell.rhai").display()
    )) {
        Reply::Out(o) => assert!(o.contains("tool pose"), "{o}"),
        other => panic!("{other:?}"),
    }
    assert_eq!(r.feed(":quit"), Reply::Quit);
}

#[test]
fn every_registered_function_has_a_doc_and_the_reference_is_current() {
    let s = session();
    let registered = s.engine.gen_fn_signatures(false);
    assert!(registered.len() > 50);
    for sig in &registered {
        let name = &sig[..sig.find('(').unwrap()];
        let arity = sig.matches(": ").count();
        assert!(
            s.docs
                .iter()
                .any(|d| d.name == name && d.arity.is_none_or(|a| a == arity)),
            "`{sig}` is registered without a doc of the same arity"
        );
    }
    for d in s.docs.iter() {
        assert!(!d.doc.is_empty(), "{} has an empty doc", d.signature);
        assert!(
            registered
                .iter()
                .any(|sig| sig.starts_with(&format!("{}(", d.name))),
            "doc for `{}` names nothing registered",
            d.signature
        );
    }
    let generated = strata_dsl::docs::reference_markdown(&s.docs);
    let book = std::fs::read_to_string(root().join("book/src/reference.md")).unwrap_or_default();
    assert!(
        book == generated,
        "book/src/reference.md is stale: run `cargo run --release -- doc > book/src/reference.md`"
    );
}

#[test]
fn plans_are_saved_and_loaded_back() {
    let dir = std::env::temp_dir().join(format!("strata-plan-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mut s = Session::new(SessionOptions {
        script_dir: file("scripts"),
        paths: vec![dir.clone()],
        capture_output: true,
        ..Default::default()
    });
    let src = std::fs::read_to_string(file("scripts/pick_and_place.rhai")).unwrap();
    let _ = s
        .eval("pick_and_place.rhai", &src)
        .unwrap_or_else(|d| panic!("{}", d.render(&src)));
    let out = dir.join("plan.json");
    let more = format!(
        "plan.save({0:?});\nlet back = cell.load_plan({0:?});\nif back.duration != plan.duration || cell.config_distance(back.at(3.3), plan.at(3.3)) != 0.0 {{ throw \"differs\"; }}\nback.segments.len()",
        out.display().to_string()
    );
    let n = s
        .eval("more.rhai", &more)
        .unwrap_or_else(|d| panic!("{}", d.render(&more)));
    assert_eq!(n.as_int().unwrap(), 10);
    // A plan for another cell is refused with the reason.
    let other = format!("let c2 = cell(\"other\");\nc2.robot(\"ur5\", \"robots/ur5_gripper.urdf\");\nc2.load_plan({:?})", out.display().to_string());
    let d = s.eval("other.rhai", &other).unwrap_err();
    assert!(
        d.message
            .contains("the plan does not fit this cell: it has coordinates"),
        "{}",
        d.message
    );
    // A plan file whose carried object sits on a link the cell does not have is refused,
    // before anything samples it.
    let mut json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    let seg = json["segments"]
        .as_array_mut()
        .unwrap()
        .iter_mut()
        .find(|s| s["carried"].as_array().is_some_and(|c| !c.is_empty()))
        .expect("a segment carries the box");
    seg["carried"][0][1] = serde_json::json!(999);
    let bad = dir.join("bad_plan.json");
    std::fs::write(&bad, json.to_string()).unwrap();
    let d = s
        .eval(
            "bad.rhai",
            &format!("cell.load_plan({:?})", bad.display().to_string()),
        )
        .unwrap_err();
    assert!(d.message.contains("on link 999"), "{}", d.message);
    // Writing outside the allowed folders is refused.
    let d = s
        .eval("w.rhai", "plan.save(\"/etc/strata-plan.json\")")
        .unwrap_err();
    assert!(d.message.contains("access denied"), "{}", d.message);
    let _ = std::fs::remove_dir_all(&dir);
}

/// `fmt` rounds to the decimals asked, keeps no minus sign on a zero, and prints a
/// figure there is none of (a NaN, as `final_errors()` gives on a robot without ground
/// truth) as `NaN` instead of failing the script at its last line.
#[test]
fn fmt_rounds_and_prints_a_missing_figure_as_nan() {
    let mut s = session();
    let out = |s: &mut Session, code: &str| s.eval("fmt", code).unwrap().cast::<String>();
    assert_eq!(out(&mut s, "fmt(PI, 3)"), "3.142");
    assert_eq!(out(&mut s, "fmt(-0.0001, 2)"), "0.00");
    assert_eq!(out(&mut s, "fmt(parse_float(\"NaN\"), 2)"), "NaN");
    assert_eq!(out(&mut s, "fmt(parse_float(\"inf\"), 1)"), "inf");
    assert!(s.eval("fmt", "fmt(1.0, 13)").is_err());
}
