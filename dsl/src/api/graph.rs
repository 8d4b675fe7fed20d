//! The constraint graph as script values: the factory's graph of a cell, and the graph
//! built by hand.

use super::cell::{CellRef, ObjectRef};
use super::parts::{GripperRef, HandleRef};
use super::plan::check_keys;
use super::values::Config;
use super::{script_error, Fallible};
use crate::docs::Registry;
use rhai::{Array, Dynamic, Map};
use std::cell::RefCell;
use std::rc::Rc;
use strata_core::cell::Cell;
use strata_core::graph::{
    ContactSurface, Edge, Graph, GraphBuilder, GraspRules, Gripper, Handle, State,
};

/// A constraint graph of a cell.
#[derive(Clone)]
pub struct GraphRef {
    pub(super) graph: Rc<Graph>,
    pub(super) cell: Rc<Cell>,
}

/// A constraint graph being built by hand (shared: every copy is the same builder).
#[derive(Clone)]
pub struct GraphBuilderRef {
    pub(super) builder: Rc<RefCell<GraphBuilder>>,
    pub(super) cell: Rc<Cell>,
}

impl GraphBuilderRef {
    /// Apply `f` to the builder and hand the builder back, for chained calls.
    fn with(
        &self,
        f: impl FnOnce(&mut GraphBuilder) -> strata_core::Result<&mut GraphBuilder>,
    ) -> Fallible<GraphBuilderRef> {
        f(&mut self.builder.borrow_mut()).map_err(script_error)?;
        Ok(self.clone())
    }
}

impl GraphRef {
    /// The graph (for embedding and tests).
    pub fn graph(&self) -> &Graph {
        &self.graph
    }
}

pub(super) fn build_graph(c: &CellRef, opts: &Map) -> Fallible<GraphRef> {
    check_keys(
        opts,
        "graph",
        &["grippers", "handles", "forbid", "forbid_together"],
    )?;
    let names = |key: &str| -> Fallible<Option<Vec<String>>> {
        match opts.get(key) {
            None => Ok(None),
            Some(v) => {
                let arr = v
                    .read_lock::<Array>()
                    .ok_or_else(|| script_error(format!("{key}: expected an array")))?;
                arr.iter()
                    .map(|x| {
                        if let Some(g) = x.read_lock::<GripperRef>() {
                            Ok(g.name.clone())
                        } else if let Some(h) = x.read_lock::<HandleRef>() {
                            Ok(h.name.clone())
                        } else {
                            Ok(x.to_string())
                        }
                    })
                    .map(|r: Fallible<String>| r)
                    .collect::<Fallible<Vec<String>>>()
                    .map(Some)
            }
        }
    };
    let (want_g, want_h) = (names("grippers")?, names("handles")?);
    let name = |d: &Dynamic| {
        d.read_lock::<GripperRef>()
            .map(|g| g.name.clone())
            .or_else(|| d.read_lock::<HandleRef>().map(|h| h.name.clone()))
            .unwrap_or_else(|| d.to_string())
    };
    let mut rules = GraspRules::default();
    if let Some(v) = opts.get("forbid") {
        let arr = v
            .read_lock::<Array>()
            .ok_or_else(|| script_error("forbid: expected an array of [gripper, handle] pairs"))?;
        for pair in arr.iter() {
            let p = pair
                .read_lock::<Array>()
                .ok_or_else(|| script_error("forbid: expected [gripper, handle] pairs"))?;
            if p.len() != 2 {
                return Err(script_error("forbid: each entry is [gripper, handle]"));
            }
            rules.forbid.push((name(&p[0]), name(&p[1])));
        }
    }
    if let Some(v) = opts.get("forbid_together") {
        let bad = || {
            script_error(
                "forbid_together: expected an array of combinations, each an array of [gripper, handle] pairs",
            )
        };
        let arr = v.read_lock::<Array>().ok_or_else(bad)?;
        for combo in arr.iter() {
            let c = combo.read_lock::<Array>().ok_or_else(bad)?;
            let mut set = Vec::new();
            for pair in c.iter() {
                let p = pair.read_lock::<Array>().ok_or_else(bad)?;
                if p.len() != 2 {
                    return Err(bad());
                }
                set.push((name(&p[0]), name(&p[1])));
            }
            rules.forbid_together.push(set);
        }
    }
    let parts = parts(c, want_g.as_deref(), want_h.as_deref())?;
    let graph = Graph::factory(
        parts.grippers,
        parts.handles,
        parts.env,
        parts.faces,
        &rules,
    )
    .map_err(script_error)?;
    Ok(GraphRef {
        graph: Rc::new(graph),
        cell: parts.cell,
    })
}

/// The declared grippers, handles and contacts of a cell, on its model.
struct Parts {
    cell: Rc<Cell>,
    grippers: Vec<Gripper>,
    handles: Vec<Handle>,
    env: Vec<ContactSurface>,
    faces: Vec<ContactSurface>,
}

/// The declared parts (all grippers and handles, or those named).
fn parts(c: &CellRef, want_g: Option<&[String]>, want_h: Option<&[String]>) -> Fallible<Parts> {
    let cell = c.cell()?;
    let p = cell.graph_parts(want_g, want_h).map_err(script_error)?;
    Ok(Parts {
        cell,
        grippers: p.grippers,
        handles: p.handles,
        env: p.env,
        faces: p.faces,
    })
}

/// A gripper or handle given by its full name.
fn part_name(d: &Dynamic, what: &str) -> Fallible<String> {
    d.clone()
        .into_immutable_string()
        .map(|s| s.to_string())
        .map_err(|t| {
            script_error(format!(
                "grasp: expected a {what} or its full name, got {t}"
            ))
        })
}

/// An edge as a script map `#{name, from, to, kind}`.
fn edge_map(states: &[State], e: &Edge) -> Map {
    let mut m = Map::new();
    m.insert("name".into(), e.name.clone().into());
    m.insert("from".into(), states[e.from].name.clone().into());
    m.insert("to".into(), states[e.to].name.clone().into());
    m.insert("kind".into(), format!("{:?}", e.kind).to_lowercase().into());
    m
}

pub(super) fn register(reg: &mut Registry<'_>) {
    reg.section("Manipulation: the constraint graph");
    reg.doc("cell.graph() -> Graph", "The constraint graph of every declared gripper, handle and contact (HPP's factory: states are combinations of grasps; pre-grasp, grasp-while-placed, pre-place waypoints when the object rests, a pre-grasp only for a handover).")
        .register_fn("graph", |c: &mut CellRef| build_graph(c, &Map::new()));
    reg.doc("cell.graph(options: map) -> Graph", "The graph of some grippers and handles (`grippers`, `handles`: arrays) with `forbid`: [[gripper, handle], ...] (grasps never taken) and `forbid_together`: [[[gripper, handle], ...], ...] (combinations of grasps never held at once).")
        .register_fn("graph", |c: &mut CellRef, m: Map| build_graph(c, &m));
    reg.doc("graph.resting(config: Config, object: Object) -> string", "The contact surface `object` rests on at `config` (`table/top`, or another object's support face such as `a/top`), or () when it rests on none (held, or off every surface by more than 1 mm).")
        .register_fn("resting", |g: &mut GraphRef, q: Config, o: ObjectRef| -> Fallible<Dynamic> {
            q.fits(&g.cell)?;
            g.cell.model.check_configuration(&q.q).map_err(script_error)?;
            g.cell.object(&o.name).map_err(script_error)?;
            let mut data = strata_core::model::Data::new(&g.cell.model);
            Ok(match strata_core::graph::resting(&g.cell.model, &g.graph, &mut data, &q.q, &o.name) {
                Ok(r) => Dynamic::from(g.graph.env_surfaces[r.env].name.clone()),
                Err(_) => Dynamic::UNIT,
            })
        });
    reg.doc("graph.states() -> array", "Names of the graph's states.")
        .register_fn("states", |g: &mut GraphRef| {
            g.graph
                .states
                .iter()
                .map(|s| Dynamic::from(s.name.clone()))
                .collect::<Array>()
        });
    reg.doc(
        "graph.edges() -> array",
        "The edges as maps `#{name, from, to, kind}`.",
    )
    .register_fn("edges", |g: &mut GraphRef| {
        g.graph
            .edges
            .iter()
            .map(|e| Dynamic::from_map(edge_map(&g.graph.states, e)))
            .collect::<Array>()
    });
    reg.doc(
        "graph.edge(name: string) -> map",
        "One edge with the constraints that hold along it and at its target, as text.",
    )
    .register_fn("edge", |g: &mut GraphRef, name: &str| -> Fallible<Map> {
        let gr = &g.graph;
        let e = &gr.edges[gr.edge(name).map_err(script_error)?];
        let mut m = edge_map(&gr.states, e);
        m.insert("along".into(), gr.states[e.along].name.clone().into());
        m.insert(
            "constraints".into(),
            Dynamic::from_array(gr.describe_edge(e).into_iter().map(Dynamic::from).collect()),
        );
        Ok(m)
    });
    reg.doc(
        "graph.dot() -> string",
        "The graph in Graphviz DOT (render with `dot -Tsvg`).",
    )
    .register_fn("dot", |g: &mut GraphRef| g.graph.to_dot());
    reg.doc(
        "to_string(graph: Graph) -> string",
        "A summary: states and edges.",
    )
    .register_fn("to_string", |g: &mut GraphRef| {
        format!(
            "Graph: {} states, {} edges",
            g.graph.states.len(),
            g.graph.edges.len()
        )
    });

    reg.section("Manipulation: building the graph by hand");
    reg.doc(
        "cell.graph_builder() -> GraphBuilder",
        "Start a graph by hand (HPP's `ConstraintGraph`) over every declared gripper, handle and contact: it holds `free` and its transit loop; add grasps, then `build`.",
    )
    .register_fn("graph_builder", |c: &mut CellRef| -> Fallible<GraphBuilderRef> {
        let p = parts(c, None, None)?;
        Ok(GraphBuilderRef {
            builder: Rc::new(RefCell::new(GraphBuilder::new(p.grippers, p.handles, p.env, p.faces))),
            cell: p.cell,
        })
    });
    reg.doc(
        "builder.grasp(gripper: Gripper, handle: Handle) -> GraphBuilder",
        "Add the chain of one grasp as the factory makes it, HPP's names included: pre-grasp, grasp while placed, pre-place and grasped states (pre-grasp and grasped for a handle on the environment), the edges both ways and the transfer loop.",
    )
    .register_fn(
        "grasp",
        |b: &mut GraphBuilderRef, g: Dynamic, h: Dynamic| -> Fallible<GraphBuilderRef> {
            let g = match g.read_lock::<GripperRef>() {
                Some(g) => g.name.clone(),
                None => part_name(&g, "gripper")?,
            };
            let h = match h.read_lock::<HandleRef>() {
                Some(h) => h.name.clone(),
                None => part_name(&h, "handle")?,
            };
            b.with(|x| x.grasp(&g, &h))
        },
    );
    // The function above also takes names (mixed with values): the same, documented.
    reg.doc(
        "builder.grasp(gripper: string, handle: string) -> GraphBuilder",
        "The same by full names (`ur5/gripper`, `box/handle`); values and names mix.",
    );
    reg.doc(
        "builder.forbid_edge(name: string) -> GraphBuilder",
        "Remove an edge and its reverse: the planner never takes them (`build` refuses the graph if a state can then no longer be reached).",
    )
    .register_fn("forbid_edge", |b: &mut GraphBuilderRef, name: &str| {
        b.with(|x| x.forbid_edge(name))
    });
    reg.doc(
        "builder.rename_state(old: string, new: string) -> GraphBuilder",
        "Rename a state (names stay unique; plans and reports use the new name).",
    )
    .register_fn(
        "rename_state",
        |b: &mut GraphBuilderRef, old: &str, new: &str| b.with(|x| x.rename_state(old, new)),
    );
    reg.doc(
        "builder.rename_edge(old: string, new: string) -> GraphBuilder",
        "Rename an edge (its reverse keeps its own name).",
    )
    .register_fn(
        "rename_edge",
        |b: &mut GraphBuilderRef, old: &str, new: &str| b.with(|x| x.rename_edge(old, new)),
    );
    reg.doc("builder.states() -> array", "Names of the states so far.")
        .register_fn("states", |b: &mut GraphBuilderRef| {
            b.builder
                .borrow()
                .states()
                .iter()
                .map(|s| Dynamic::from(s.name.clone()))
                .collect::<Array>()
        });
    reg.doc(
        "builder.edges() -> array",
        "The edges so far as maps `#{name, from, to, kind}` (forbidden ones left out).",
    )
    .register_fn("edges", |b: &mut GraphBuilderRef| {
        let b = b.builder.borrow();
        b.edges()
            .map(|e| Dynamic::from_map(edge_map(b.states(), e)))
            .collect::<Array>()
    });
    reg.doc(
        "builder.build() -> Graph",
        "Check the graph and make it: names unique, every edge's reverse present, every state reachable from `free` and able to return; an error names the state or edge at fault.",
    )
    .register_fn("build", |b: &mut GraphBuilderRef| -> Fallible<GraphRef> {
        let graph = b.builder.borrow().clone().build().map_err(script_error)?;
        Ok(GraphRef {
            graph: Rc::new(graph),
            cell: b.cell.clone(),
        })
    });
    reg.doc(
        "to_string(builder: GraphBuilder) -> string",
        "A summary: states and edges so far.",
    )
    .register_fn("to_string", |b: &mut GraphBuilderRef| {
        let b = b.builder.borrow();
        format!(
            "GraphBuilder: {} states, {} edges",
            b.states().len(),
            b.edges().count()
        )
    });
}
