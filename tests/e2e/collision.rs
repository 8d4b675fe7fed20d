//! Collision and distance queries against closed forms; path validation against dense
//! sampling; the allowed-collision matrix.

use crate::file;
use nalgebra::{DVector, Isometry3};
use strata_core::cell::{Base, Cell, CellBuilder};
use strata_core::collision::{PathCheck, PathValidation};
use strata_core::model::urdf::UrdfOptions;
use strata_core::model::ShapeSpec;

fn boxed(x: f64, y: f64, z: f64) -> ShapeSpec {
    ShapeSpec::Box { size: [x, y, z] }
}

/// A unit box at the origin and one free object made of `shape`.
fn box_and(shape: ShapeSpec) -> Cell {
    let mut b = CellBuilder::new("probe");
    b.obstacle(
        "block",
        vec![(boxed(1.0, 1.0, 1.0), Isometry3::identity())],
        Isometry3::identity(),
    )
    .unwrap();
    b.object(
        "probe",
        vec![(shape, Isometry3::identity())],
        Isometry3::translation(3.0, 0.0, 0.0),
    )
    .unwrap();
    b.build().unwrap()
}

fn at(cell: &Cell, x: f64, y: f64, z: f64) -> DVector<f64> {
    let mut q = cell.default_q.clone();
    cell.set_object_pose(&mut q, "probe", &Isometry3::translation(x, y, z))
        .unwrap();
    q
}

#[test]
fn distances_match_closed_forms() {
    let cell = box_and(ShapeSpec::Sphere { radius: 0.1 });
    let mut data = cell.data();
    let d = |x, y, z, data: &mut _| {
        cell.checker
            .distance(&cell.model, data, &at(&cell, x, y, z))
            .distance
    };
    assert!((d(2.0, 0.0, 0.0, &mut data) - 1.4).abs() < 1e-9);
    // Nearest feature an edge: |(0.5, 0.5)| away from (1, 1, 0), minus the radius.
    assert!((d(1.0, 1.0, 0.0, &mut data) - (0.5f64.hypot(0.5) - 0.1)).abs() < 1e-9);
    // A corner.
    assert!((d(1.0, 1.0, 1.0, &mut data) - (3.0f64 * 0.25).sqrt() + 0.1).abs() < 1e-9);
    assert!(!cell
        .checker
        .in_collision(&cell.model, &mut data, &at(&cell, 0.61, 0.0, 0.0)));
    assert!(cell
        .checker
        .in_collision(&cell.model, &mut data, &at(&cell, 0.59, 0.0, 0.0)));
    let cyl = box_and(ShapeSpec::Cylinder {
        radius: 0.2,
        length: 1.0,
    });
    let mut data = cyl.data();
    // The cylinder's axis is z: 0.2 from its side along x, 0.5 from its cap along z.
    let q = at(&cyl, 1.0, 0.0, 0.0);
    assert!((cyl.checker.distance(&cyl.model, &mut data, &q).distance - 0.3).abs() < 1e-9);
    let q = at(&cyl, 0.0, 0.0, 1.5);
    assert!((cyl.checker.distance(&cyl.model, &mut data, &q).distance - 0.5).abs() < 1e-9);
}

#[test]
fn meshes_load_as_their_convex_hulls() {
    for (name, scale, side) in [
        ("cube.stl", 1.0, 0.1),
        ("cube.obj", 1.0, 0.1),
        ("cube.dae", 2.0, 0.2),
    ] {
        let cell = box_and(ShapeSpec::Mesh {
            path: file(&format!("tests/fixtures/{name}")),
            scale: [scale; 3],
        });
        let mut data = cell.data();
        let d = cell
            .checker
            .distance(&cell.model, &mut data, &at(&cell, 1.0, 0.0, 0.0))
            .distance;
        assert!((d - (1.0 - 0.5 - side / 2.0)).abs() < 1e-6, "{name}: {d}");
    }
}

#[test]
fn paths_through_thin_walls_are_caught() {
    let mut b = CellBuilder::new("wall");
    b.obstacle(
        "wall",
        vec![(boxed(0.01, 2.0, 2.0), Isometry3::identity())],
        Isometry3::identity(),
    )
    .unwrap();
    b.object(
        "ball",
        vec![(ShapeSpec::Sphere { radius: 0.02 }, Isometry3::identity())],
        Isometry3::identity(),
    )
    .unwrap();
    let cell = b.build().unwrap();
    let mut data = cell.data();
    let place = |x: f64, y: f64| {
        let mut q = cell.default_q.clone();
        cell.set_object_pose(&mut q, "ball", &Isometry3::translation(x, y, 0.0))
            .unwrap();
        q
    };
    let (a, z) = (place(-1.0, 0.0), place(1.0, 0.0));
    assert!(
        !cell.checker.in_collision(&cell.model, &mut data, &a)
            && !cell.checker.in_collision(&cell.model, &mut data, &z)
    );
    match cell
        .checker
        .validate_path(&cell.model, &cell.space, &mut data, &a, &z)
    {
        PathValidation::Collision { s, .. } => {
            assert!((s - 0.4875).abs() < 0.01, "stopped at s = {s}")
        }
        free => panic!("tunnelled through the wall: {free:?}"),
    }
    // Alongside the wall, 5 cm clear of it: free.
    let (a, z) = (place(-0.075, -0.9), place(-0.075, 0.9));
    assert!(cell
        .checker
        .validate_path(&cell.model, &cell.space, &mut data, &a, &z)
        .is_free());
}

fn ur5_and_table() -> CellBuilder {
    let mut b = CellBuilder::new("ur5 and table");
    b.robot(
        "ur5",
        &file("robots/ur5_gripper.urdf"),
        Base::Fixed(Isometry3::identity()),
        &UrdfOptions::default(),
    )
    .unwrap();
    b.obstacle(
        "table",
        vec![(boxed(0.6, 1.0, 0.04), Isometry3::identity())],
        Isometry3::translation(0.45, 0.0, -0.02),
    )
    .unwrap();
    b
}

fn ur5_cell() -> Cell {
    ur5_and_table().build().unwrap()
}

/// The validator's verdict against a dense discrete reference: if it says free, no sample
/// collides; if blocked at s, no sample before s does and the path does collide.
#[test]
fn robot_path_validation_agrees_with_dense_sampling() {
    let cell = ur5_cell();
    let mut data = cell.data();
    let h = std::f64::consts::FRAC_PI_2;
    let q = |v: [f64; 6]| {
        let mut q = cell.default_q.clone();
        cell.set_robot_q(&mut q, "ur5", &v).unwrap();
        q
    };
    let home = q([0.0, -h, h, -h, -h, 0.0]);
    let cases = [
        (home.clone(), q([0.0, 0.3, 0.9, -h, -h, 0.0])),
        (home.clone(), q([1.0, -h, h, -h, -h, 0.5])),
        (home, q([0.0, -1.0, 2.4, -h, -h, 0.0])),
    ];
    let mut verdicts = Vec::new();
    for (a, b) in &cases {
        let verdict = cell
            .checker
            .validate_path(&cell.model, &cell.space, &mut data, a, b);
        let n = 4000;
        let first_hit = (0..=n).map(|i| i as f64 / n as f64).find(|&s| {
            let qs = cell.space.interpolate(a, b, s);
            cell.checker.in_collision(&cell.model, &mut data, &qs)
        });
        match (verdict, first_hit) {
            (PathValidation::Free { .. }, None) => verdicts.push(false),
            (PathValidation::Collision { s, .. }, Some(hit)) => {
                assert!(
                    s <= hit + 1e-9,
                    "validator stopped at {s}, after the first sampled collision {hit}"
                );
                verdicts.push(true);
            }
            (PathValidation::Collision { s, pair, .. }, None) => {
                // Allowed only within the tolerance of contact.
                let qs = cell.space.interpolate(a, b, s);
                let d = cell.checker.distance(&cell.model, &mut data, &qs).distance;
                assert!(
                    d < 2.0 * cell.checker.tolerance,
                    "blocked at {s} by {pair:?} with clearance {d}"
                );
                verdicts.push(true);
            }
            (v, Some(hit)) => panic!("validator said {v:?} but s = {hit} collides"),
        }
    }
    assert_eq!(
        verdicts,
        [true, false, true],
        "expected: into the table, a free swing, elbow into the table"
    );
}

#[test]
fn allowed_pairs_come_from_adjacency_srdf_and_the_user() {
    let cell = ur5_cell();
    let name = |g: usize| {
        cell.model.links()[cell.model.geometries[g].link]
            .name
            .clone()
    };
    let pairs: Vec<(String, String)> = cell
        .checker
        .pairs()
        .iter()
        .map(|&(a, b)| (name(a), name(b)))
        .collect();
    let has = |a: &str, b: &str| {
        pairs
            .iter()
            .any(|(x, y)| (x == a && y == b) || (x == b && y == a))
    };
    // Adjacent through one joint: never checked.
    assert!(!has("ur5/upper_arm_link", "ur5/forearm_link"));
    // Listed in the SRDF beside the URDF.
    assert!(!has("ur5/wrist_1_link", "ur5/wrist_3_link"));
    // Static against static: the base is bolted to the world like the table.
    assert!(!has("ur5/base_link", "table"));
    // Checked: arm against table, and forearm against the gripper.
    assert!(has("ur5/forearm_link", "table"));
    assert!(has("ur5/forearm_link", "ur5/gripper_base_link"));
    let mut b = ur5_and_table();
    b.allow_collision("ur5/forearm_link", "table");
    let allowed = b.build().unwrap();
    assert_eq!(
        allowed.checker.pairs().len()
            + cell
                .model
                .geometries
                .iter()
                .filter(|g| cell.model.links()[g.link].name == "ur5/forearm_link")
                .count(),
        cell.checker.pairs().len()
    );
    let mut bad = CellBuilder::new("bad");
    bad.allow_collision("nope", "table");
    assert!(bad
        .build()
        .unwrap_err()
        .to_string()
        .contains("unknown link `nope`"));
}

#[test]
fn a_full_arm_check_sees_self_collisions() {
    let cell = ur5_cell();
    let mut data = cell.data();
    let mut q = cell.default_q.clone();
    // Elbow folded fully back: forearm into the upper arm's far end is adjacent (allowed),
    // but the wrist reaches the shoulder.
    cell.set_robot_q(
        &mut q,
        "ur5",
        &[0.0, -std::f64::consts::FRAC_PI_2, 3.1, 0.0, 0.0, 0.0],
    )
    .unwrap();
    let hits = cell.checker.collisions(&cell.model, &mut data, &q, 0.0);
    assert!(
        hits.iter()
            .any(|c| c.links.0.starts_with("ur5/") && c.links.1.starts_with("ur5/")),
        "{hits:?}"
    );
}

/// A mesh's hull as a viewer draws it: a cube's 8 corners and 12 triangles, at ±side/2.
/// Primitive shapes have none.
#[test]
fn mesh_hulls_are_their_cubes_triangles() {
    use strata_core::model::Geometry;
    for (name, scale, side) in [("cube.stl", 1.0, 0.1), ("cube.dae", 2.0, 0.2)] {
        let g = Geometry::new(
            "m",
            Isometry3::identity(),
            ShapeSpec::Mesh {
                path: file(&format!("tests/fixtures/{name}")),
                scale: [scale; 3],
            },
        )
        .unwrap();
        let mesh = g.hull_triangles().unwrap();
        assert_eq!(mesh.vertices.len(), 8, "{name}");
        assert_eq!(mesh.triangles.len(), 12, "{name}");
        for v in &mesh.vertices {
            assert!(
                v.iter().all(|c| (c.abs() - side / 2.0).abs() < 1e-6),
                "{name}: {v:?}"
            );
        }
        assert!(mesh.triangles.iter().flatten().all(|&i| i < 8));
    }
    let ball = Geometry::new(
        "b",
        Isometry3::identity(),
        ShapeSpec::Sphere { radius: 0.1 },
    )
    .unwrap();
    assert!(ball.hull_triangles().is_none());
}

/// Lines of sight against a shape (what hides a tag from a camera): a 0.2 m box at
/// (1, 0, 0) on a link that is itself moved 1 m up.
#[test]
fn segments_are_blocked_only_by_what_they_cross() {
    use nalgebra::Point3;
    use strata_core::model::Geometry;
    let g = Geometry::new(
        "box",
        Isometry3::translation(1.0, 0.0, 0.0),
        boxed(0.2, 0.2, 0.2),
    )
    .unwrap();
    let link = Isometry3::translation(0.0, 0.0, 1.0);
    let p = |x: f64, y: f64, z: f64| Point3::new(x, y, z);
    assert!(
        g.blocks(&link, &p(0.0, 0.0, 1.0), &p(2.0, 0.0, 1.0)),
        "straight through"
    );
    assert!(
        !g.blocks(&link, &p(0.0, 0.2, 1.0), &p(2.0, 0.2, 1.0)),
        "0.1 m beside it"
    );
    assert!(
        !g.blocks(&link, &p(0.0, 0.0, 1.0), &p(0.85, 0.0, 1.0)),
        "stops 5 cm short"
    );
    assert!(
        g.blocks(&link, &p(1.0, 0.0, 1.0), &p(3.0, 0.0, 1.0)),
        "starts inside"
    );
    assert!(
        !g.blocks(&link, &p(1.0, 0.0, 0.0), &p(1.0, 0.0, 0.85)),
        "below, the link moved it up"
    );
    // A point on its face counts as touching it, 1 mm off within a 2 mm margin, 3 mm not.
    assert!(g.touches(&link, &p(1.1, 0.0, 1.0), 1e-9));
    assert!(g.touches(&link, &p(1.0, 0.0, 1.0), 0.0), "inside");
    assert!(g.touches(&link, &p(1.101, 0.05, 1.0), 2e-3));
    assert!(!g.touches(&link, &p(1.103, 0.05, 1.0), 2e-3));
}
