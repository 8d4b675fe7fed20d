//! Graphs built by hand (`cell.graph_builder()`): the factory's graph rebuilt grasp by grasp
//! plans the same plan to the bit; a graph with some grasps, or with an edge forbidden,
//! plans on what it has or fails with the per-edge report; a cut graph is refused with the
//! state it cut off named.

use crate::file;
use crate::planning::{check_plan, run_scenario};
use strata_core::graph::{Graph, GraphBuilder, GraspRules, Gripper, StateKind};
use strata_core::plan::{solve, SolveOptions};
use strata_dsl::api::{GraphRef, PlanRef, ProblemRef};
use strata_dsl::{Session, SessionOptions};

/// A scenario script up to (not including) the line `marker`, then `tail`.
fn script(name: &str, marker: &str, tail: &str) -> String {
    let text = std::fs::read_to_string(file(name)).unwrap();
    let at = text
        .find(marker)
        .unwrap_or_else(|| panic!("{name} has no line `{marker}`"));
    format!("{}{tail}", &text[..at])
}

/// Run script text as the scenarios run; the session, or the error message.
fn run(code: &str) -> Result<Session, String> {
    let mut s = Session::new(SessionOptions {
        script_dir: file("scripts"),
        capture_output: true,
        ..Default::default()
    });
    s.eval("by_hand.rhai", code)
        .map(|_| s)
        .map_err(|d| d.message)
}

fn get<T: Clone + 'static>(s: &Session, name: &str) -> T {
    s.scope
        .get_value::<T>(name)
        .unwrap_or_else(|| panic!("the script defines `{name}`"))
}

const PICK_AND_PLACE: &str = "scripts/pick_and_place.rhai";
const GRAPH_LINE: &str = "let graph = cell.graph();";

/// pick_and_place.rhai with its graph made by `graph` (a Rhai expression); without its
/// `solve` unless `solved`.
fn pick_and_place_with(graph: &str, solved: bool) -> String {
    let mut text = std::fs::read_to_string(file(PICK_AND_PLACE)).unwrap();
    if !solved {
        text = script(PICK_AND_PLACE, "let plan = problem.solve", "");
    }
    assert!(text.contains(GRAPH_LINE));
    text.replace(GRAPH_LINE, &format!("let graph = {graph};"))
}

#[test]
fn the_factory_graph_built_by_hand_gives_the_same_plan() {
    let (_, factory, factory_plan) = run_scenario(PICK_AND_PLACE);
    let s = run(&pick_and_place_with(
        "cell.graph_builder().grasp(gripper, handle).build()",
        true,
    ))
    .unwrap_or_else(|m| panic!("{m}"));
    let (problem, plan) = (get::<ProblemRef>(&s, "problem"), get::<PlanRef>(&s, "plan"));
    let (hand, cell) = problem.reach().unwrap();
    let (fac, _) = factory.reach().unwrap();
    // Same states and edges: names, kinds, grasps, from/to, along, reverses, order.
    assert_eq!(hand.graph.states, fac.graph.states);
    assert_eq!(hand.graph.edges, fac.graph.edges);
    // The same plan for seed 1, to the bit.
    assert_eq!(plan.parts().0.segments, factory_plan.parts().0.segments);
    check_plan(cell, hand, plan.parts().0);

    // The box flip's three grasps (by name, in the factory's order) make its graph too.
    let s = run(&script(
        "scripts/box_flip.rhai",
        GRAPH_LINE,
        r#"
        let b = cell.graph_builder();
        for h in ["box/top", "box/bottom", "box/side"] { b.grasp("ur5/gripper", h); }
        let hand = b.build();
        let factory = cell.graph();
        "#,
    ))
    .unwrap_or_else(|m| panic!("{m}"));
    let (hand, factory) = (get::<GraphRef>(&s, "hand"), get::<GraphRef>(&s, "factory"));
    assert_eq!(hand.graph().states, factory.graph().states);
    assert_eq!(hand.graph().edges, factory.graph().edges);
    assert_eq!(factory.graph().states.len(), 13);
}

#[test]
fn one_grasp_of_the_box_flip_plans_a_pick_and_place() {
    let s = run(&script(
        "scripts/box_flip.rhai",
        GRAPH_LINE,
        r#"
        let graph = cell.graph_builder().grasp("ur5/gripper", "box/top").build();
        let home = [0.0, -PI / 2, PI / 2, -PI / 2, -PI / 2, 0.0];
        let start = cell.config(#{ ur5: home, box: at(0.4, -0.25, 0.0251) });
        let goal = cell.config(#{ ur5: home, box: at(0.4, 0.25, 0.0251) });
        let problem = cell.problem(graph, start, goal);
        let plan = problem.solve(#{ seed: 1, timeout: 60.0 });
        "#,
    ))
    .unwrap_or_else(|m| panic!("{m}"));
    let (problem, plan) = (get::<ProblemRef>(&s, "problem"), get::<PlanRef>(&s, "plan"));
    let (problem, cell) = problem.reach().unwrap();
    let graph = &problem.graph;
    // The other two handles are declared but not grasped.
    assert_eq!(graph.handles.len(), 3);
    assert_eq!(graph.states.len(), 5);
    assert_eq!(graph.edges.len(), 10);
    let (plan, _) = plan.parts();
    check_plan(cell, problem, plan);
    for seg in &plan.segments {
        assert!(
            seg.edge.starts_with("Loop | ") || seg.edge.contains("box/top"),
            "`{}` is not an edge of the top grasp",
            seg.edge
        );
    }
    assert!(plan.segments.iter().any(|s| s.edge == "Loop | 0-0"));
    // Same seed, same plan.
    let again = solve(
        cell,
        problem,
        &SolveOptions {
            seed: 1,
            timeout: 60.0,
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(again.segments, plan.segments);
}

#[test]
fn a_forbidden_edge_is_never_planned_on() {
    // The factory's plan for seed 1 moves along `Loop | f` ...
    let (_, _, factory_plan) = run_scenario(PICK_AND_PLACE);
    let transit = |p: &strata_core::plan::Plan| p.segments.iter().any(|s| s.edge == "Loop | f");
    assert!(transit(factory_plan.parts().0));
    // ... without it, the arm reaches the pre-grasp straight from home (the `_01` edge
    // moves in free too) and comes back the same way.
    let s = run(&pick_and_place_with(
        r#"cell.graph_builder().grasp(gripper, handle).forbid_edge("Loop | f").build()"#,
        true,
    ))
    .unwrap_or_else(|m| panic!("{m}"));
    let (problem, plan) = (get::<ProblemRef>(&s, "problem"), get::<PlanRef>(&s, "plan"));
    let (problem, cell) = problem.reach().unwrap();
    assert!(problem.graph.edge("Loop | f").is_err());
    assert_eq!(problem.graph.edges.len(), 9);
    let (plan, _) = plan.parts();
    assert!(
        !transit(plan),
        "{:?}",
        plan.segments.iter().map(|s| &s.edge).collect::<Vec<_>>()
    );
    check_plan(cell, problem, plan);

    // Without the transfer loop the box can be taken but not carried: the search fails
    // with its per-edge report, in which the forbidden edge has no line.
    let s = run(&pick_and_place_with(
        r#"cell.graph_builder().grasp(gripper, handle).forbid_edge("Loop | 0-0").build()"#,
        false,
    ))
    .unwrap_or_else(|m| panic!("{m}"));
    let problem = get::<ProblemRef>(&s, "problem");
    let (problem, cell) = problem.reach().unwrap();
    let f = solve(
        cell,
        problem,
        &SolveOptions {
            seed: 1,
            max_iterations: 300,
            ..Default::default()
        },
    );
    let f = match f {
        Err(f) => f,
        Ok(p) => panic!("planned without a transfer loop: {:?}", p.segments),
    };
    assert!(f.reason.contains("iteration budget of 300"), "{}", f.reason);
    assert!(f.edges.iter().all(|e| e.edge != "Loop | 0-0"), "{f}");
    let report = f.to_string();
    assert!(
        report.contains("ur5/gripper > box/handle | f_34"),
        "{report}"
    );
    assert!(!report.contains("Loop | 0-0"), "{report}");
}

#[test]
fn a_graph_with_a_state_cut_off_is_refused_naming_it() {
    let head = script(PICK_AND_PLACE, GRAPH_LINE, "");
    let err = |tail: &str| run(&format!("{head}{tail}")).err().unwrap_or_default();
    let m = err(
        r#"cell.graph_builder().grasp(gripper, handle).forbid_edge("ur5/gripper > box/handle | f_12").build();"#,
    );
    assert!(
        m.contains("state `ur5/gripper > box/handle | f_intersec` cannot be reached from `free`")
            && m.contains("(forbidden: `ur5/gripper > box/handle | f_12`)")
            && m.contains("neither can `ur5/gripper > box/handle | f_preplace`, `ur5/gripper grasps box/handle`"),
        "{m}"
    );
    // Forbidding the reverse forbids the pair: the same cut.
    let m = err(
        r#"cell.graph_builder().grasp(gripper, handle).forbid_edge("ur5/gripper < box/handle | 0-0_21").build();"#,
    );
    assert!(
        m.contains("`ur5/gripper > box/handle | f_intersec` cannot be reached"),
        "{m}"
    );
    // Only `free`, and its loop forbidden: nothing can move.
    let m = err(r#"cell.graph_builder().forbid_edge("Loop | f").build();"#);
    assert!(m.contains("state `free` has no edge"), "{m}");
    // Mistakes name what they are about.
    let m = err(r#"cell.graph_builder().grasp(gripper, "box/handel");"#);
    assert!(
        m.contains("unknown handle `box/handel`; did you mean `box/handle`?"),
        "{m}"
    );
    let m = err("cell.graph_builder().grasp(gripper, handle).grasp(gripper, handle);");
    assert!(
        m.contains("already in the graph (state `ur5/gripper grasps box/handle`)"),
        "{m}"
    );
    let m = err(
        r#"let b = cell.graph_builder(); b.forbid_edge("Loop | f"); b.forbid_edge("Loop | f");"#,
    );
    assert!(m.contains("edge `Loop | f` is forbidden"), "{m}");
    let m = err(
        r#"cell.graph_builder().grasp(gripper, handle).rename_state("ur5/gripper grasps box/handle", "free");"#,
    );
    assert!(m.contains("a state is already named `free`"), "{m}");
    let m = err(r#"cell.graph_builder().rename_edge("Loop | x", "transit");"#);
    assert!(
        m.contains("unknown edge `Loop | x`; did you mean `Loop | f`?"),
        "{m}"
    );
    // Renamed states and edges are what plans and graphs then say.
    let s = run(&format!(
        "{head}{}",
        r#"let graph = cell.graph_builder().grasp(gripper, handle)
            .rename_state("free", "placement").rename_edge("Loop | f", "transit").build();"#
    ))
    .unwrap_or_else(|m| panic!("{m}"));
    let g = get::<GraphRef>(&s, "graph");
    assert_eq!(g.graph().states[0].name, "placement");
    assert_eq!(g.graph().states[0].kind, StateKind::Free);
    assert_eq!(g.graph().edges[0].name, "transit");
}

#[test]
fn the_core_builder_checks_names() {
    // Two grippers of one name (the DSL keeps names unique; the core API need not).
    let g = Gripper {
        name: "arm/gripper".into(),
        link: 1,
        frame: nalgebra::Isometry3::identity(),
        clearance: 0.0,
    };
    let (_, problem, _) = run_scenario(PICK_AND_PLACE);
    let graph = &problem.reach().unwrap().0.graph;
    let err = Graph::factory(
        vec![g.clone(), g],
        graph.handles.clone(),
        graph.env_surfaces.clone(),
        graph.object_surfaces.clone(),
        &GraspRules::default(),
    )
    .unwrap_err()
    .to_string();
    assert!(
        err.contains("two states are named `arm/gripper > box/handle | f_pregrasp`"),
        "{err}"
    );
    // Reverses point at each other after forbidden edges are dropped.
    let mut b = GraphBuilder::new(
        graph.grippers.clone(),
        graph.handles.clone(),
        graph.env_surfaces.clone(),
        graph.object_surfaces.clone(),
    );
    b.grasp("ur5/gripper", "box/handle").unwrap();
    b.forbid_edge("Loop | f").unwrap();
    let g = b.build().unwrap();
    for (i, e) in g.edges.iter().enumerate() {
        let r = &g.edges[e.reverse];
        assert!(
            r.reverse == i && r.from == e.to && r.to == e.from,
            "{}",
            e.name
        );
    }
}
