//! Targets: where a step along each kind of edge goes. A transit or a transfer goes toward
//! the sample with its leaf kept (carried objects put back in their grippers); a grasp's
//! chain to its pre-grasp, onto the handle and off the surface; a release to a new resting
//! place or onto the other tree's leaf ([`Hint`]). Every target is a projection
//! onto the target state's constraints, from the node's arm or the sample's.

use super::*;
use crate::graph::Grasp;

impl Planner<'_> {
    /// Whether the grasp `state`'s chain takes is of an object none of its held grasps holds
    /// while it holds some: the grasp of a second object, not a handover.
    pub(super) fn other_object(&self, state: usize) -> bool {
        let s = &self.graph.states[state];
        let Some(Grasp { handle: h, .. }) = s.grasp else {
            return false;
        };
        let object = &self.graph.handles[h].object;
        !s.held.is_empty()
            && s.held
                .iter()
                .all(|&Grasp { handle: x, .. }| &self.graph.handles[x].object != object)
    }

    /// Whether every object but `except` (an index in `cell.objects`) and those `state`
    /// carries (they move with their grippers) rests at one pose in `a` and `b`.
    fn others_alike(
        &self,
        a: &DVector<f64>,
        b: &DVector<f64>,
        except: usize,
        state: usize,
    ) -> bool {
        let carried = &self.carried_objects[state];
        self.cell
            .objects
            .iter()
            .enumerate()
            .all(|(i, o)| i == except || carried.contains(&i) || same_pose(a, b, o.q_index))
    }

    /// Leaf-aware target generation. When edge `e` from `near` (a node configuration of
    /// `tree`) starts a grasp of a handle with free components, or a release, and the other
    /// tree has leaves that chain can end on and this tree has not — grasped by that
    /// handle, or the object resting where it can be put down held so, everything else as
    /// at `near` — aim, with probability [`HINT_PROBABILITY`], at one of them drawn at
    /// random. A free component is a continuum of leaves, as resting poses are: the trees
    /// would otherwise meet there with probability zero.
    pub(super) fn choose_hint(
        &mut self,
        trees: &[Vec<Node>; 2],
        tree: usize,
        e: usize,
        near: &DVector<f64>,
    ) -> Option<Hint> {
        let ed = &self.graph.edges[e];
        let (from, to) = (&self.graph.states[ed.from], &self.graph.states[ed.to]);
        let other = 1 - tree;
        // The leaves of `kind` (and `grasp`) only the other tree has, by a node on each.
        let theirs = |p: &Self, kind: StateKind, grasp: Option<Grasp>, object: usize| {
            p.leaves
                .iter()
                .filter(|l| l.nodes[tree].is_empty())
                .filter_map(|l| l.nodes[other].first().copied())
                .filter(|&m| {
                    let n = &trees[other][m];
                    let s = &p.graph.states[n.state];
                    s.kind == kind
                        && (kind == StateKind::Free || s.grasp == grasp)
                        && p.others_alike(&n.q, near, object, n.state)
                })
                .collect::<Vec<usize>>()
        };
        match (from.kind, to.kind) {
            (StateKind::Free, StateKind::Pregrasp) => {
                let grasp = to.grasp?;
                let h = &self.graph.handles[grasp.handle];
                if h.fixed || h.mask.iter().all(|&m| m) {
                    return None;
                }
                let object = self.object_of_grasp(grasp);
                let cands = theirs(self, StateKind::Grasped, Some(grasp), object);
                if cands.is_empty() || !self.rng.random_bool(HINT_PROBABILITY) {
                    return None;
                }
                let m = cands[self.rng.random_range(0..cands.len())];
                // Every component, so the hint carries the free ones too.
                let mut c = self.graph.grasp_constraint(grasp, false);
                c.mask = [true; 6];
                forward_kinematics(&self.cell.model, &mut self.kin, &trees[other][m].q);
                Some(Hint::Grasp {
                    grasp,
                    err: c.error(&self.kin),
                })
            }
            (StateKind::Grasped, StateKind::Preplace) => {
                // The released grasp is the pre-place's; the release ends in `free`, or,
                // out of a state where each gripper holds its own object, in the state
                // of the grasp that stays (one kept: see `plannable`).
                let grasp = to.grasp.or(from.grasp)?;
                let object = self.object_of_grasp(grasp);
                let name = self.cell.objects[object].name.clone();
                let (kind, kept) = match to.held.as_slice() {
                    [] => (StateKind::Free, None),
                    [g] => (StateKind::Grasped, Some(*g)),
                    _ => return None,
                };
                let mut leaves = theirs(self, kind, kept, object);
                // When a stacked object moves between start and goal, the other objects
                // of the other tree's root (the goal, say) are seldom as here (one is taken
                // off another first): aim at where the root has this object, so it gets
                // there exactly.
                if leaves.is_empty() && self.unstack {
                    leaves.push(0);
                }
                let cands: Vec<(usize, Resting)> = leaves
                    .into_iter()
                    .filter_map(|m| {
                        let q = &trees[other][m].q;
                        let rest = resting(&self.cell.model, self.graph, &mut self.kin, q, &name);
                        let rest = rest.ok()?;
                        // Not onto an object this state carries (it moves with its gripper).
                        let on_carried = self.carried_objects[ed.from].iter().any(|&i| {
                            self.cell.objects[i].name == self.graph.env_surfaces[rest.env].owner
                        });
                        (self.face_open(grasp, rest.face) && !on_carried).then_some((m, rest))
                    })
                    .collect();
                if cands.is_empty() || !self.rng.random_bool(HINT_PROBABILITY) {
                    return None;
                }
                let (m, rest) = cands[self.rng.random_range(0..cands.len())];
                forward_kinematics(&self.cell.model, &mut self.kin, &trees[other][m].q);
                let c = placement(
                    &self.graph.env_surfaces[rest.env],
                    &self.graph.object_surfaces[rest.face],
                    Anchor {
                        link: self.cell.objects[object].link,
                        offset: Isometry3::identity(),
                    },
                    0.0,
                );
                Some(Hint::Place {
                    env: rest.env,
                    face: rest.face,
                    err: c.error(&self.kin),
                })
            }
            _ => None,
        }
    }

    /// A target on `edge` from node configuration `near` (see the module docs). On a
    /// handover's edges the gripper that carries the object stays where it is, so the
    /// object does too and the other gripper is solved for against it.
    pub(super) fn target(
        &mut self,
        edge: usize,
        near: &DVector<f64>,
        rand: &DVector<f64>,
    ) -> Option<DVector<f64>> {
        let e = &self.graph.edges[edge];
        let handover = closed(self.graph, e.from) || closed(self.graph, e.to) || {
            let (from, to) = (&self.graph.states[e.from], &self.graph.states[e.to]);
            [from, to]
                .iter()
                .any(|s| s.kind == StateKind::Pregrasp && !s.held.is_empty())
        };
        self.keep = if handover {
            edge_carried(self.graph, e).map(|g| g.gripper)
        } else {
            None
        };
        let q = self.target_on(edge, near, rand);
        self.keep = None;
        // A target where an upright object is held is turned upright (placement-derived
        // targets already are); in a handover the other gripper's chain decides, so a
        // tilted target is dropped.
        let to = e.to;
        match q {
            Some(q) if !handover => self.make_upright(q, to, near),
            Some(q) if !self.upright_ok(&q, to) => None,
            q => q,
        }
    }

    fn target_on(
        &mut self,
        edge: usize,
        near: &DVector<f64>,
        rand: &DVector<f64>,
    ) -> Option<DVector<f64>> {
        let e = &self.graph.edges[edge];
        let rising = rank(self.graph, e.to) > rank(self.graph, e.from);
        let moving = self.moving(edge);
        let (from, to) = (&self.graph.states[e.from], &self.graph.states[e.to]);
        let with_rand = |near: &DVector<f64>, robot_q: &[usize]| {
            let mut q = near.clone();
            for &i in robot_q {
                q[i] = rand[i];
            }
            q
        };
        let mut q = match (from.kind, to.kind) {
            (StateKind::Free, StateKind::Free) => with_rand(near, &moving),
            (StateKind::Preplace | StateKind::Grasped, StateKind::Grasped) => {
                // Every object the state carries goes with its gripper.
                let grasps = self.carried[e.to].clone();
                if grasps.is_empty() {
                    return None;
                }
                let mut q = with_rand(near, &moving);
                self.carry_all(&mut q, &grasps, near);
                q
            }
            // The grasp of a resting object while other grippers carry theirs: as from
            // `free`, the carrying arms still (`moving`, and `keep` in the projection).
            (StateKind::Free, StateKind::Pregrasp)
            | (StateKind::Pregrasp, StateKind::Intersec)
            | (StateKind::Grasped, StateKind::Pregrasp)
                if from.kind != StateKind::Grasped || (rising && self.other_object(e.to)) =>
            {
                let Grasp {
                    gripper: gi,
                    handle: hi,
                } = to.grasp.expect("waypoints have a grasp");
                let h = &self.graph.handles[hi];
                let pre = to.kind == StateKind::Pregrasp;
                let mut c = self.graph.grasp_constraint(Grasp::new(gi, hi), pre);
                // Free components keep their value at `near` on the approach (same leaf).
                // Mostly from the node's own arm: the projection then ends on the IK
                // solution nearest it (the arm's branch), so the grasp and the release
                // reached from the start and the goal are on the same branch and the
                // object is carried the short way between them; from a random arm
                // sometimes, so that a branch that is blocked near one node is not the
                // only one tried.
                let start = if pre && !self.rng.random_bool(LOCAL_IK_PROBABILITY) {
                    with_rand(near, &moving)
                } else {
                    near.clone()
                };
                let mut rhs = DVector::zeros(6);
                if !pre {
                    forward_kinematics(&self.cell.model, &mut self.kin, near);
                    let err = c.error(&self.kin);
                    for k in 0..6 {
                        if !h.mask[k] {
                            rhs[k] = err[k];
                        }
                    }
                }
                match self.hint {
                    // Held as the other tree holds it: every component of its grasp error,
                    // which at the pre-grasp (backed off along the approach) is the same
                    // error relative to the pre-grasp target.
                    Some(Hint::Grasp { grasp, err }) if to.grasp == Some(grasp) => {
                        c.mask = [true; 6];
                        self.project_precise(&start, vec![c], DVector::from_row_slice(&err))?
                    }
                    _ => {
                        if pre {
                            let dim = c.dim();
                            rhs = DVector::zeros(dim);
                        } else {
                            c.mask = [true; 6];
                        }
                        self.project(&start, vec![c], rhs)?
                    }
                }
            }
            (StateKind::Intersec, StateKind::Preplace) => {
                // Lift straight off the surface it rests on by the handle's clearance.
                let grasp = to.grasp.expect("waypoints have a grasp");
                let h = &self.graph.handles[grasp.handle];
                let rest =
                    resting(&self.cell.model, self.graph, &mut self.kin, near, &h.object).ok()?;
                let lift = h.clearance;
                self.along_normal(near, grasp, (rest.env, rest.face), lift)?
            }
            (StateKind::Grasped, StateKind::Preplace) => {
                // Release somewhere new: a face of the object over a surface, chosen at
                // random, lifted by the clearance; x, y and yaw follow the sample. The
                // released grasp is the pre-place's (a state holding several has none).
                let grasp = to.grasp.or(from.grasp)?;
                let h = &self.graph.handles[grasp.handle];
                // From the node's arm mostly, as for a pre-grasp: the release then stays on
                // the arm's branch.
                let start = if self.rng.random_bool(LOCAL_IK_PROBABILITY) {
                    near.clone()
                } else {
                    with_rand(near, &moving)
                };
                if let Some(Hint::Place { env, face, err }) = self.hint {
                    // Over the other tree's resting pose, lifted by the clearance.
                    let carrier = self.carrier(near, grasp);
                    let c = placement(
                        &self.graph.env_surfaces[env],
                        &self.graph.object_surfaces[face],
                        carrier,
                        h.clearance,
                    );
                    let rhs = DVector::from_vec(vec![err[0], err[1], 0.0, err[3], err[4], err[5]]);
                    let mut q = self.project_precise(&start, vec![c], rhs)?;
                    self.carry(&mut q, grasp, near);
                    q
                } else {
                    let mut faces: Vec<usize> = (0..self.graph.object_surfaces.len())
                        .filter(|&f| self.graph.object_surfaces[f].owner == h.object)
                        .collect();
                    if faces.iter().any(|&f| self.face_open(grasp, f)) {
                        faces.retain(|&f| self.face_open(grasp, f));
                    }
                    let face = faces[self.rng.random_range(0..faces.len())];
                    let envs = self.placeable(near, e.from, self.object_of_grasp(grasp));
                    if envs.is_empty() {
                        return None;
                    }
                    let env = envs[self.rng.random_range(0..envs.len())];
                    let carrier = self.carrier(near, grasp);
                    let c = placement(
                        &self.graph.env_surfaces[env],
                        &self.graph.object_surfaces[face],
                        carrier,
                        h.clearance,
                    );
                    // The spot is drawn inside the polygon (a small surface is as likely as a
                    // large one) with a random yaw; the arm is solved for it from the sample.
                    let poly = &self.graph.env_surfaces[env].polygon;
                    let (lo, hi) = poly.iter().fold(
                        (
                            nalgebra::Vector2::repeat(f64::INFINITY),
                            nalgebra::Vector2::repeat(f64::NEG_INFINITY),
                        ),
                        |(l, u), p| (l.inf(p), u.sup(p)),
                    );
                    let spot = loop {
                        let p = nalgebra::Vector2::new(
                            self.rng.random_range(lo.x..=hi.x),
                            self.rng.random_range(lo.y..=hi.y),
                        );
                        if self.graph.env_surfaces[env].contains(&p) {
                            break p;
                        }
                    };
                    let yaw = self
                        .rng
                        .random_range(-std::f64::consts::PI..std::f64::consts::PI);
                    // In the error's frame (the surface turned half a turn about x), y is mirrored.
                    let rhs = DVector::from_vec(vec![spot.x, -spot.y, 0.0, 0.0, 0.0, yaw]);
                    let mut q = self.project(&start, vec![c], rhs)?;
                    self.carry(&mut q, grasp, near);
                    q
                }
            }
            (StateKind::Preplace, StateKind::Intersec) => {
                // Put it down straight along the normal, 0.1 mm short of contact.
                let grasp = from.grasp.expect("waypoints have a grasp");
                let carrier = self.carrier(near, grasp);
                if let Some(Hint::Place { env, face, err }) = self.hint {
                    // Exactly at the other tree's resting pose.
                    let c = placement(
                        &self.graph.env_surfaces[env],
                        &self.graph.object_surfaces[face],
                        carrier,
                        0.0,
                    );
                    let mut q =
                        self.project_precise(near, vec![c], DVector::from_row_slice(&err))?;
                    self.carry(&mut q, grasp, near);
                    q
                } else {
                    let contact = self.lifted(near, grasp, carrier)?;
                    self.along_normal(near, grasp, contact, PLACE_GAP)?
                }
            }
            (StateKind::Intersec, StateKind::Pregrasp) => {
                // Back off along the approach, the object resting where it was put.
                self.back_off(near, from.grasp.expect("waypoints have a grasp"), 1.0)?
            }
            (StateKind::Pregrasp, StateKind::Free) => {
                // The end of a release: retreat as far again along the approach, a short
                // motion that leaves the object where it was put (a motion to the sample
                // would mostly collide, and the new resting place be lost).
                self.back_off(near, from.grasp.expect("waypoints have a grasp"), 2.0)?
            }
            (StateKind::Grasped, StateKind::Pregrasp)
                if rising && !from.held.is_empty() && !self.other_object(e.to) =>
            {
                // A handover: the other gripper goes to its pre-grasp of the carried object,
                // its arm from the sample, the carrying arm (and the object) still.
                let grasp = to.grasp.expect("waypoints have a grasp");
                let c = self.graph.grasp_constraint(grasp, true);
                let mut start = near.clone();
                for &i in &self.gripper_q[grasp.gripper] {
                    start[i] = rand[i];
                }
                if let Some(k) = self.keep {
                    for &i in &self.gripper_q[k] {
                        start[i] = near[i];
                    }
                }
                let dim = c.dim();
                // Inverse kinematics from a random arm often does not converge in the
                // projector's iterations; from where the arm is, it mostly does.
                match self.project(&start, vec![c.clone()], DVector::zeros(dim)) {
                    Some(q) => q,
                    None => self.project(near, vec![c], DVector::zeros(dim))?,
                }
            }
            (StateKind::Pregrasp, StateKind::Grasped)
                if rising
                    && from
                        .grasp
                        .is_some_and(|Grasp { handle: h, .. }| !self.graph.handles[h].fixed) =>
            {
                // The handover's approach: onto the handle, free components as at `near`.
                let grasp = from.grasp.expect("waypoints have a grasp");
                let mask = self.graph.handles[grasp.handle].mask;
                let mut c = self.graph.grasp_constraint(grasp, false);
                c.mask = [true; 6];
                forward_kinematics(&self.cell.model, &mut self.kin, near);
                let err = c.error(&self.kin);
                let rhs =
                    DVector::from_iterator(6, (0..6).map(|k| if mask[k] { 0.0 } else { err[k] }));
                self.project(near, vec![c], rhs)?
            }
            (StateKind::Grasped, StateKind::Pregrasp)
                if to
                    .grasp
                    .is_some_and(|Grasp { handle: h, .. }| !self.graph.handles[h].fixed) =>
            {
                // The release that ends a handover: back off along the approach, the other
                // gripper holding the object.
                self.back_off(near, to.grasp.expect("waypoints have a grasp"), 1.0)?
            }
            (StateKind::Pregrasp, StateKind::Grasped)
                if from
                    .grasp
                    .is_some_and(|Grasp { handle: h, .. }| !self.graph.handles[h].fixed) =>
            {
                // And retreat as far again.
                self.back_off(near, from.grasp.expect("waypoints have a grasp"), 2.0)?
            }
            _ => return None,
        };
        if !self.within_limits(&mut q) {
            self.stats[edge].out_of_bounds += 1;
            return None;
        }
        // Into a state where two grippers hold the object, the one that carried it along
        // the edge carries it on (the other has just been solved for against it).
        let to = self.graph.edges[edge].to;
        let carriers: Vec<Grasp> = if closed(self.graph, to) {
            edge_carried(self.graph, &self.graph.edges[edge])
                .into_iter()
                .collect()
        } else {
            self.carried[to].clone()
        };
        self.carry_all(&mut q, &carriers, near);
        Some(q)
    }

    /// The robot coordinates a target on `edge` takes from the sample: every robot's with
    /// one gripper; with several, those of the gripper whose grasp the edge's chain takes
    /// or releases, of the grippers that carry along a transfer, or of one gripper drawn
    /// at random on a transit (two arms drawn at once collide far more often than one, and
    /// an arm left where it is stays out of the other's way).
    fn moving(&mut self, edge: usize) -> Vec<usize> {
        if self.graph.grippers.len() < 2 {
            return self.robot_q.clone();
        }
        let e = &self.graph.edges[edge];
        let (from, to) = (&self.graph.states[e.from], &self.graph.states[e.to]);
        let grippers: Vec<usize> = match (from.kind, to.kind) {
            (StateKind::Free, StateKind::Free) => {
                vec![self.rng.random_range(0..self.graph.grippers.len())]
            }
            (StateKind::Grasped, StateKind::Grasped) if e.from == e.to => {
                from.held.iter().map(|g| g.gripper).collect()
            }
            _ => to
                .grasp
                .or(from.grasp)
                .map(|g| g.gripper)
                .into_iter()
                .collect(),
        };
        let mut q: Vec<usize> = grippers
            .iter()
            .flat_map(|&g| self.gripper_q[g].iter().copied())
            .collect();
        q.sort();
        q.dedup();
        q
    }

    /// The gripper backed off from the handle of `grasp` along its approach, `factor` times
    /// the pre-grasp distance, free components (of a symmetric handle) as at `near`.
    fn back_off(&mut self, near: &DVector<f64>, grasp: Grasp, factor: f64) -> Option<DVector<f64>> {
        let mut c = self.graph.grasp_constraint(grasp, true);
        c.target.translation.vector *= factor;
        let mask = std::mem::replace(&mut c.mask, [true; 6]);
        forward_kinematics(&self.cell.model, &mut self.kin, near);
        let err = c.error(&self.kin);
        let rhs = DVector::from_iterator(6, (0..6).map(|k| if mask[k] { 0.0 } else { err[k] }));
        self.project(near, vec![c], rhs)
    }

    /// Move the held object along the normal of `contact` (env surface, object face) to
    /// `height` above it, keeping its x, y and yaw there (the leaf of the lift).
    fn along_normal(
        &mut self,
        near: &DVector<f64>,
        grasp: Grasp,
        contact: (usize, usize),
        height: f64,
    ) -> Option<DVector<f64>> {
        let carrier = self.carrier(near, grasp);
        let c = placement(
            &self.graph.env_surfaces[contact.0],
            &self.graph.object_surfaces[contact.1],
            carrier,
            height,
        );
        forward_kinematics(&self.cell.model, &mut self.kin, near);
        let err = c.error(&self.kin);
        let rhs = DVector::from_vec(vec![err[0], err[1], 0.0, 0.0, 0.0, err[5]]);
        let mut q = self.project(near, vec![c], rhs)?;
        self.carry(&mut q, grasp, near);
        Some(q)
    }

    /// The contact surface and face over which the carried object is lifted at `q`.
    fn lifted(
        &mut self,
        q: &DVector<f64>,
        grasp: Grasp,
        carrier: Anchor,
    ) -> Option<(usize, usize)> {
        let lift = self.graph.handles[grasp.handle].clearance;
        let object = &self.graph.handles[grasp.handle].object;
        forward_kinematics(&self.cell.model, &mut self.kin, q);
        for (fi, face) in self
            .graph
            .object_surfaces
            .iter()
            .enumerate()
            .filter(|(_, f)| &f.owner == object)
        {
            for (ei, env) in self
                .graph
                .env_surfaces
                .iter()
                .enumerate()
                .filter(|(_, s)| &s.owner != object)
            {
                let e = placement(env, face, carrier, lift).error(&self.kin);
                if e[2].abs().max(e[3].abs()).max(e[4].abs()) < 1e-6
                    && env.contains(&nalgebra::Vector2::new(e[0], -e[1]))
                {
                    return Some((ei, fi));
                }
            }
        }
        None
    }
}
