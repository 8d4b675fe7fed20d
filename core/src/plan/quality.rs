//! What a plan does, measured as a user sees it: how long it takes, how far each tool and
//! each object travels, how far an object tilts and how high it goes, and how long the path
//! is in the robots' coordinates.
//!
//! Everything but the joint-space length is read from [`Plan::at`] at evenly spaced times
//! (the carried objects where their grippers hold them, as execution sees them); distances
//! are sums of the straight lines between consecutive samples, so they approach the true
//! arc length from below as the samples get denser.

use super::Plan;
use crate::cell::Cell;
use crate::graph::Graph;
use crate::model::{forward_kinematics, Data};
use nalgebra::{DVector, Isometry3, Vector3};

/// Positions, one per tool or object.
type Points = Vec<Vector3<f64>>;

/// Samples of [`quality`]: intervals of equal time over the plan.
pub const QUALITY_SAMPLES: usize = 2000;

/// A frame on a link whose travel is measured: a gripper's frame, say.
#[derive(Debug, Clone, PartialEq)]
pub struct Tool {
    /// Its name (a gripper's full name).
    pub name: String,
    /// The link it is fixed to.
    pub link: usize,
    /// Its frame in the link: the point measured is this frame's origin.
    pub frame: Isometry3<f64>,
}

/// The tools of a graph: its grippers' frames.
pub fn tools(graph: &Graph) -> Vec<Tool> {
    graph
        .grippers
        .iter()
        .map(|g| Tool {
            name: g.name.clone(),
            link: g.link,
            frame: g.frame,
        })
        .collect()
}

/// How far a tool's frame origin travelled.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ToolQuality {
    /// The tool.
    pub name: String,
    /// Length of the path of its frame's origin (m).
    pub travel: f64,
}

/// What happened to one object of the cell.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ObjectQuality {
    /// The object.
    pub name: String,
    /// Length of the path of its frame's origin (m).
    pub travel: f64,
    /// The largest angle between its z axis and its z axis at the plan's start (rad, in
    /// [0, π]): how far it tipped from the way it stood; a turn about its own z axis does
    /// not count.
    pub max_tilt: f64,
    /// The highest its frame's origin went, in the world frame (m).
    pub max_height: f64,
}

/// The quality measures of a plan (see [`quality`]).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Quality {
    /// The plan's duration (s).
    pub duration: f64,
    /// Length of the path in the robots' coordinates: the sum over the pieces between
    /// waypoints of the Euclidean norm of the robots' coordinate change (rad and m mixed,
    /// as the planner measures its paths). Exact, not sampled: every piece is a straight
    /// line in these coordinates.
    pub joint_length: f64,
    /// Per tool, in the order given.
    pub tools: Vec<ToolQuality>,
    /// Per object of the cell, in the cell's order.
    pub objects: Vec<ObjectQuality>,
    /// Times the plan was sampled at.
    pub samples: usize,
}

impl Quality {
    /// The measures of one object, by name.
    pub fn object(&self, name: &str) -> Option<&ObjectQuality> {
        self.objects.iter().find(|o| o.name == name)
    }

    /// The measures of one tool, by name.
    pub fn tool(&self, name: &str) -> Option<&ToolQuality> {
        self.tools.iter().find(|t| t.name == name)
    }
}

/// The angle between two unit vectors, accurate near 0 and π (where `acos` of the dot
/// product loses half the digits).
fn angle(a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    a.cross(b).norm().atan2(a.dot(b))
}

/// Measure `plan` on `cell` (see [`Quality`]), the travel of each of `tools` included;
/// sampled at [`QUALITY_SAMPLES`] + 1 evenly spaced times from 0 to the plan's duration.
/// The plan must fit the cell ([`Plan::check`]); a plan made for it by the planner does.
pub fn quality(cell: &Cell, plan: &Plan, tools: &[Tool]) -> Quality {
    let duration = plan.duration();
    let mut kin = Data::new(&cell.model);
    let n = QUALITY_SAMPLES;
    let mut tool_travel = vec![0.0; tools.len()];
    let mut objects: Vec<ObjectQuality> = cell
        .objects
        .iter()
        .map(|o| ObjectQuality {
            name: o.name.clone(),
            travel: 0.0,
            max_tilt: 0.0,
            max_height: f64::NEG_INFINITY,
        })
        .collect();
    // The tools' and the objects' positions at the sample before.
    let mut previous: Option<(Points, Points)> = None;
    let mut start_z: Vec<Vector3<f64>> = Vec::new();
    for k in 0..=n {
        let t = duration * k as f64 / n as f64;
        let q = plan.at_with(cell, &mut kin, t);
        forward_kinematics(&cell.model, &mut kin, &q);
        let tool_at: Vec<Vector3<f64>> = tools
            .iter()
            .map(|tl| (kin.link_poses[tl.link] * tl.frame).translation.vector)
            .collect();
        let poses: Vec<Isometry3<f64>> = cell
            .objects
            .iter()
            .map(|o| crate::model::space::pose_in(&q, o.q_index))
            .collect();
        let object_at: Vec<Vector3<f64>> = poses.iter().map(|p| p.translation.vector).collect();
        let z: Vec<Vector3<f64>> = poses.iter().map(|p| p.rotation * Vector3::z()).collect();
        if k == 0 {
            start_z = z.clone();
        }
        for (i, o) in objects.iter_mut().enumerate() {
            o.max_tilt = o.max_tilt.max(angle(&start_z[i], &z[i]));
            o.max_height = o.max_height.max(object_at[i].z);
        }
        if let Some((tp, op)) = &previous {
            for (i, d) in tool_travel.iter_mut().enumerate() {
                *d += (tool_at[i] - tp[i]).norm();
            }
            for (i, o) in objects.iter_mut().enumerate() {
                o.travel += (object_at[i] - op[i]).norm();
            }
        }
        previous = Some((tool_at, object_at));
    }
    Quality {
        duration,
        joint_length: joint_length(cell, plan),
        tools: tools
            .iter()
            .zip(tool_travel)
            .map(|(tl, travel)| ToolQuality {
                name: tl.name.clone(),
                travel,
            })
            .collect(),
        objects,
        samples: n + 1,
    }
}

/// Length of `plan`'s path in the robots' coordinates (see [`Quality::joint_length`]).
pub fn joint_length(cell: &Cell, plan: &Plan) -> f64 {
    let cols: Vec<usize> = cell
        .robots
        .iter()
        .flat_map(|r| r.v_indices.iter().copied())
        .collect();
    plan.segments
        .iter()
        .flat_map(|s| s.waypoints.windows(2))
        .map(|w| {
            let a = DVector::from_column_slice(&w[0]);
            let b = DVector::from_column_slice(&w[1]);
            let d = cell.space.difference(&a, &b);
            cols.iter().map(|&k| d[k] * d[k]).sum::<f64>().sqrt()
        })
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cell::{Base, CellBuilder};
    use crate::model::urdf::UrdfOptions;
    use crate::model::ShapeSpec;
    use crate::plan::Segment;
    use nalgebra::{Translation3, UnitQuaternion};

    /// A slide along x at height 0.5 carrying a turn about x: the `turn` link's origin
    /// stays on the line y = 0, z = 0.5 and the link rolls about it.
    const SLIDE_TURN: &str = r#"<robot name="st">
      <link name="base"/><link name="carriage"/><link name="turn"/>
      <joint name="slide" type="prismatic"><parent link="base"/><child link="carriage"/>
        <origin xyz="0 0 0.5"/><axis xyz="1 0 0"/>
        <limit lower="-2" upper="2" velocity="1" effort="1"/></joint>
      <joint name="roll" type="revolute"><parent link="carriage"/><child link="turn"/>
        <axis xyz="1 0 0"/><limit lower="-4" upper="4" velocity="1" effort="1"/></joint>
    </robot>"#;

    fn cell() -> Cell {
        // One folder per call: the tests run in parallel threads of one process, and one
        // removing a shared folder would take another's file away before it is read.
        static CALLS: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
        let call = CALLS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let dir =
            std::env::temp_dir().join(format!("strata-quality-{}-{call}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let urdf = dir.join("slide_turn.urdf");
        std::fs::write(&urdf, SLIDE_TURN).unwrap();
        let mut b = CellBuilder::new("quality");
        b.robot(
            "st",
            &urdf,
            Base::Fixed(Isometry3::identity()),
            &UrdfOptions::default(),
        )
        .unwrap();
        b.object(
            "box",
            vec![(ShapeSpec::Box { size: [0.05; 3] }, Isometry3::identity())],
            Isometry3::translation(0.0, 0.0, 0.5),
        )
        .unwrap();
        let cell = b.build().unwrap();
        std::fs::remove_dir_all(&dir).ok();
        cell
    }

    /// The configuration with the slide at `x`, the roll at `phi` and the box at `pose`.
    fn config(cell: &Cell, x: f64, phi: f64, pose: &Isometry3<f64>) -> Vec<f64> {
        let mut q = cell.default_q.clone();
        cell.set_robot_q(&mut q, "st", &[x, phi]).unwrap();
        cell.set_object_pose(&mut q, "box", pose).unwrap();
        q.as_slice().to_vec()
    }

    /// Carried 1 m along x while rolling by φ = 1.2 rad, over 4 s; then put down, the
    /// slide going back 0.5 m over 2 s with the box resting.
    #[test]
    fn a_box_carried_along_a_line_while_rolling_is_measured_as_built() {
        let cell = cell();
        let phi = 1.2;
        let start = Isometry3::translation(0.0, 0.0, 0.5);
        let end = Isometry3::from_parts(
            Translation3::new(1.0, 0.0, 0.5),
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), phi),
        );
        let turn = cell.model.link_id("st/turn").unwrap();
        let obj = cell.object("box").unwrap().q_index;
        let carried = Segment {
            edge: "carry".into(),
            from: "held".into(),
            to: "held".into(),
            waypoints: vec![
                config(&cell, 0.0, 0.0, &start),
                config(&cell, 1.0, phi, &end),
            ],
            times: vec![0.0, 4.0],
            fractions: vec![0.3],
            // Held at the turn link's origin, unrotated.
            carried: vec![(obj, turn, [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])],
            flow: None,
            blends: Vec::new(),
            knots: Vec::new(),
        };
        let back = Segment {
            edge: "back".into(),
            from: "held".into(),
            to: "free".into(),
            waypoints: vec![config(&cell, 1.0, phi, &end), config(&cell, 0.5, phi, &end)],
            times: vec![4.0, 6.0],
            fractions: vec![0.5],
            carried: Vec::new(),
            flow: None,
            blends: Vec::new(),
            knots: Vec::new(),
        };
        let plan = Plan {
            segments: vec![carried, back],
            q_names: cell.model.q_names().to_vec(),
            planning_time: 0.0,
            optimization_time: 0.0,
            seed: 0,
        };
        plan.check(&cell).unwrap();
        // A tool 0.1 m off the roll axis: a helix of pitch 1 m per φ, radius 0.1 m, then
        // 0.5 m straight back.
        let tool = Tool {
            name: "pen".into(),
            link: turn,
            frame: Isometry3::translation(0.0, 0.0, 0.1),
        };
        let q = quality(&cell, &plan, &[tool]);
        assert_eq!(q.samples, QUALITY_SAMPLES + 1);
        assert_eq!(q.duration, 6.0);
        let b = q.object("box").unwrap();
        // The box's origin on the axis: 1 m straight, then it rests.
        assert!((b.travel - 1.0).abs() < 1e-9, "{}", b.travel);
        // Its z axis turned by φ about x.
        assert!((b.max_tilt - phi).abs() < 1e-9, "{}", b.max_tilt);
        assert!((b.max_height - 0.5).abs() < 1e-12, "{}", b.max_height);
        // Both joints follow one profile, so the helix is uniform: √(1 + (0.1 φ)²) + 0.5;
        // chords of 2000 samples fall short of it by far less than 1e-6.
        let helix = (1.0 + (0.1 * phi).powi(2)).sqrt();
        let pen = q.tool("pen").unwrap().travel;
        assert!((pen - (helix + 0.5)).abs() < 1e-6, "{pen}");
        assert!(pen <= helix + 0.5 + 1e-12);
        // In joint space: √(1 + φ²) then 0.5.
        let joints = (1.0 + phi * phi).sqrt() + 0.5;
        assert!(
            (q.joint_length - joints).abs() < 1e-12,
            "{}",
            q.joint_length
        );
    }

    /// Tipped over: the tilt reaches π, and a turn about the object's own z axis alone is
    /// no tilt.
    #[test]
    fn tilt_is_the_angle_of_the_z_axis_only() {
        let cell = cell();
        let turn = cell.model.link_id("st/turn").unwrap();
        let obj = cell.object("box").unwrap().q_index;
        let pose = Isometry3::translation(0.0, 0.0, 0.5);
        let seg = |rot: UnitQuaternion<f64>| Segment {
            edge: "e".into(),
            from: "a".into(),
            to: "a".into(),
            waypoints: vec![
                config(&cell, 0.0, 0.0, &pose),
                config(&cell, 0.0, std::f64::consts::PI, &pose),
            ],
            times: vec![0.0, 1.0],
            fractions: vec![0.5],
            carried: vec![(obj, turn, [0.0, 0.0, 0.0, rot.i, rot.j, rot.k, rot.w])],
            flow: None,
            blends: Vec::new(),
            knots: Vec::new(),
        };
        let plan = |rot| Plan {
            segments: vec![seg(rot)],
            q_names: cell.model.q_names().to_vec(),
            planning_time: 0.0,
            optimization_time: 0.0,
            seed: 0,
        };
        // Held upright, rolled by π about x: upside down.
        let q = quality(&cell, &plan(UnitQuaternion::identity()), &[]);
        assert!((q.objects[0].max_tilt - std::f64::consts::PI).abs() < 1e-9);
        // Held with its z along the roll axis: the roll spins it about its own z.
        let along =
            UnitQuaternion::from_axis_angle(&Vector3::y_axis(), std::f64::consts::FRAC_PI_2);
        let q = quality(&cell, &plan(along), &[]);
        assert!(q.objects[0].max_tilt < 1e-9, "{}", q.objects[0].max_tilt);
        assert!(q.objects[0].travel < 1e-12);
    }
}
