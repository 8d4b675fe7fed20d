//! Poses, shapes, configurations and matrices as script values.

use super::{number, numbers, script_error, Fallible};
use crate::docs::Registry;
use nalgebra::{DMatrix, DVector, Isometry3, Quaternion, Unit, UnitQuaternion, Vector3};
use rhai::{Array, Dynamic};
use strata_core::math;
use strata_core::model::ShapeSpec;

/// A rigid transform (translation + rotation).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose(pub Isometry3<f64>);

/// A collision shape description.
#[derive(Debug, Clone, PartialEq)]
pub struct Shape(pub ShapeSpec);

/// A configuration vector of a whole cell.
#[derive(Debug, Clone, PartialEq)]
pub struct Config {
    /// The coordinates.
    pub q: DVector<f64>,
    /// Names of the coordinates.
    pub names: std::rc::Rc<Vec<String>>,
}

impl Config {
    /// Whether this configuration has the shape of `cell`; if not, an error that says what
    /// changed since it was made (parts added to the cell after it), and what to do.
    pub fn fits(&self, cell: &strata_core::cell::Cell) -> Fallible<()> {
        let now = cell.model.q_names();
        if self.q.len() == now.len() {
            return Ok(());
        }
        let parts = |names: Vec<&String>| -> Vec<String> {
            let mut p: Vec<String> = names
                .into_iter()
                .map(|n| format!("`{}`", n.split('/').next().unwrap_or(n)))
                .collect();
            p.dedup();
            p
        };
        let added = parts(now.iter().filter(|n| !self.names.contains(n)).collect());
        let gone = parts(self.names.iter().filter(|n| !now.contains(n)).collect());
        let why = if !added.is_empty() && gone.is_empty() {
            format!(
                "the cell changed since it was made: {} {} added after it",
                added.join(", "),
                if added.len() == 1 { "was" } else { "were" }
            )
        } else {
            format!(
                "it was made for another cell (with {})",
                if gone.is_empty() {
                    "other parts".into()
                } else {
                    gone.join(", ")
                }
            )
        };
        Err(script_error(format!(
            "this configuration has {} coordinates but the cell `{}` has {}: {why}. Make configurations once every part is declared: call `robot.config(...)` or `cell.config(...)` again",
            self.q.len(),
            cell.name,
            now.len()
        )))
    }
}

/// A matrix of numbers (Jacobians).
#[derive(Debug, Clone, PartialEq)]
pub struct Matrix(pub DMatrix<f64>);

/// Six decimals, with values that round to zero printed without a sign.
fn fmt_num(x: f64) -> String {
    format!("{:.6}", if x.abs() < 5e-7 { 0.0 } else { x })
}

fn fmt_vec(v: impl IntoIterator<Item = f64>) -> String {
    format!(
        "[{}]",
        v.into_iter().map(fmt_num).collect::<Vec<_>>().join(", ")
    )
}

impl std::fmt::Display for Pose {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let t = self.0.translation.vector;
        let (r, p, y) = self.0.rotation.euler_angles();
        write!(
            f,
            "Pose(xyz: {}, rpy: {})",
            fmt_vec(t.iter().copied()),
            fmt_vec([r, p, y])
        )
    }
}

impl std::fmt::Display for Config {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Config{}", fmt_vec(self.q.iter().copied()))
    }
}

impl std::fmt::Display for Matrix {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let m = &self.0;
        for r in 0..m.nrows() {
            let row: Vec<String> = (0..m.ncols())
                .map(|c| format!("{:>10}", fmt_num(m[(r, c)])))
                .collect();
            writeln!(f, "[{}]", row.join(" "))?;
        }
        Ok(())
    }
}

impl std::fmt::Display for Shape {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match &self.0 {
            ShapeSpec::Box { size } => write!(f, "box{}", fmt_vec(size.iter().copied())),
            ShapeSpec::Cylinder { radius, length } => {
                write!(f, "cylinder(radius: {radius}, length: {length})")
            }
            ShapeSpec::Sphere { radius } => write!(f, "sphere(radius: {radius})"),
            ShapeSpec::Mesh { path, scale } => write!(
                f,
                "mesh({}, scale: {})",
                path.display(),
                fmt_vec(scale.iter().copied())
            ),
        }
    }
}

/// Numbers of an array as `Dynamic`s.
pub fn to_array(v: impl IntoIterator<Item = f64>) -> Array {
    v.into_iter().map(Dynamic::from_float).collect()
}

fn rows(m: &nalgebra::Matrix3<f64>) -> Array {
    (0..3)
        .map(|r| Dynamic::from_array(to_array((0..3).map(|c| m[(r, c)]))))
        .collect()
}

fn rpy(r: f64, p: f64, y: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_euler_angles(r, p, y)
}

fn with_rotation(p: Pose, r: UnitQuaternion<f64>) -> Pose {
    Pose(Isometry3::from_parts(p.0.translation, r))
}

/// The pose, unless a computation overflowed (composing poses a 1e308 m apart): a pose of
/// a script is always finite.
pub(super) fn finite_pose(p: Isometry3<f64>, what: &str) -> Fallible<Pose> {
    let finite = p.translation.vector.iter().all(|v| v.is_finite())
        && p.rotation.coords.iter().all(|v| v.is_finite());
    if finite {
        Ok(Pose(p))
    } else {
        Err(script_error(format!(
            "{what}: the result is not a finite pose (numbers too large)"
        )))
    }
}

/// `v` scaled to unit length (scaled down first so that huge entries do not overflow),
/// or `None` when it is zero.
fn unit4(v: [f64; 4]) -> Option<[f64; 4]> {
    let m = v.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    if !(m > 0.0 && m.is_finite()) {
        return None;
    }
    let s = v.map(|x| x / m);
    let n = s.iter().map(|x| x * x).sum::<f64>().sqrt();
    (m * n > 1e-12).then(|| s.map(|x| x / n))
}

fn positive(x: &Dynamic, what: &str) -> Fallible<f64> {
    let v = number(x, what)?;
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(script_error(format!(
            "{what} must be a positive length, got {v}"
        )))
    }
}

fn c_index(names: &[String], name: &str) -> Option<usize> {
    names.iter().position(|n| n == name)
}

/// Three numbers `[x, y, z]`.
pub(super) fn vec3(a: &Array, what: &str) -> Fallible<Vector3<f64>> {
    let v = numbers(a, what)?;
    if v.len() != 3 {
        return Err(script_error(format!(
            "{what}: expected 3 numbers, got {}",
            v.len()
        )));
    }
    Ok(Vector3::new(v[0], v[1], v[2]))
}

pub(super) fn register(reg: &mut Registry<'_>) {
    reg.engine()
        .register_type_with_name::<Pose>("Pose")
        .register_type_with_name::<Shape>("Shape")
        .register_type_with_name::<Config>("Config")
        .register_type_with_name::<Matrix>("Matrix");

    reg.section("Poses");
    reg.doc(
        "at(x: number, y: number, z: number) -> Pose",
        "A pose at translation (x, y, z) with no rotation.",
    )
    .register_fn(
        "at",
        |x: Dynamic, y: Dynamic, z: Dynamic| -> Fallible<Pose> {
            Ok(Pose(Isometry3::translation(
                number(&x, "x")?,
                number(&y, "y")?,
                number(&z, "z")?,
            )))
        },
    );
    reg.doc("identity() -> Pose", "The identity pose.")
        .register_fn("identity", || Pose(Isometry3::identity()));
    reg.doc(
        "pose.rpy(roll: number, pitch: number, yaw: number) -> Pose",
        "The same translation with rotation Rz(yaw)·Ry(pitch)·Rx(roll), as URDF's rpy.",
    )
    .register_fn(
        "rpy",
        |p: Pose, r: Dynamic, pi: Dynamic, y: Dynamic| -> Fallible<Pose> {
            Ok(with_rotation(
                p,
                rpy(
                    number(&r, "roll")?,
                    number(&pi, "pitch")?,
                    number(&y, "yaw")?,
                ),
            ))
        },
    );
    reg.doc(
        "pose.quat(w: number, x: number, y: number, z: number) -> Pose",
        "The same translation with the rotation of the quaternion (w, x, y, z), normalised.",
    )
    .register_fn(
        "quat",
        |p: Pose, w: Dynamic, x: Dynamic, y: Dynamic, z: Dynamic| -> Fallible<Pose> {
            let [w, x, y, z] = unit4([
                number(&w, "w")?,
                number(&x, "x")?,
                number(&y, "y")?,
                number(&z, "z")?,
            ])
            .ok_or_else(|| script_error("quat: the quaternion must not be zero"))?;
            Ok(with_rotation(
                p,
                UnitQuaternion::new_unchecked(Quaternion::new(w, x, y, z)),
            ))
        },
    );
    reg.doc(
        "pose.axis_angle(axis: array, angle: number) -> Pose",
        "The same translation with a rotation of `angle` rad about `axis` (normalised).",
    )
    .register_fn(
        "axis_angle",
        |p: Pose, axis: Array, angle: Dynamic| -> Fallible<Pose> {
            let a = vec3(&axis, "axis")?;
            let [x, y, z, _] = unit4([a.x, a.y, a.z, 0.0])
                .ok_or_else(|| script_error("axis_angle: the axis must not be zero"))?;
            let a = Unit::new_unchecked(Vector3::new(x, y, z));
            Ok(with_rotation(
                p,
                UnitQuaternion::from_axis_angle(&a, number(&angle, "angle")?),
            ))
        },
    );
    reg.doc(
        "pose_exp(twist: array) -> Pose",
        "The SE(3) exponential of the twist [vx, vy, vz, wx, wy, wz].",
    )
    .register_fn("pose_exp", |xi: Array| -> Fallible<Pose> {
        let v = numbers(&xi, "twist")?;
        if v.len() != 6 {
            return Err(script_error(format!(
                "pose_exp: expected 6 numbers, got {}",
                v.len()
            )));
        }
        finite_pose(
            math::exp_se3(&nalgebra::Vector6::from_row_slice(&v)),
            "pose_exp",
        )
    });
    reg.doc(
        "*(a: Pose, b: Pose) -> Pose",
        "Composition a·b: b expressed in a's frame, mapped to a's parent.",
    )
    .register_fn("*", |a: Pose, b: Pose| finite_pose(a.0 * b.0, "a * b"));
    reg.doc(
        "a.compose(b: Pose) -> Pose",
        "Composition a·b, the same as `a * b`.",
    )
    .register_fn("compose", |a: Pose, b: Pose| {
        finite_pose(a.0 * b.0, "compose")
    });
    reg.doc("pose.inverse() -> Pose", "The inverse transform.")
        .register_fn("inverse", |p: Pose| finite_pose(p.0.inverse(), "inverse"));
    reg.doc("a.error(b: Pose) -> array", "The pose error log(a⁻¹·b) = [vx, vy, vz, wx, wy, wz]: the body twist in a's frame carrying a to b in unit time.")
        .register_fn("error", |a: Pose, b: Pose| to_array(math::pose_error(&a.0, &b.0).iter().copied()));
    reg.doc(
        "pose.log() -> array",
        "The SE(3) logarithm [vx, vy, vz, wx, wy, wz] of the pose.",
    )
    .register_fn("log", |p: Pose| {
        to_array(math::log_se3(&p.0).iter().copied())
    });
    reg.doc(
        "pose.transform(point: array) -> array",
        "The point [x, y, z] mapped by the pose.",
    )
    .register_fn("transform", |p: Pose, pt: Array| -> Fallible<Array> {
        let v = vec3(&pt, "point")?;
        let out = (p.0 * nalgebra::Point3::from(v)).coords;
        if !out.iter().all(|x| x.is_finite()) {
            return Err(script_error(
                "transform: the result is not finite (numbers too large)",
            ));
        }
        Ok(to_array(out.iter().copied()))
    });
    reg.doc(
        "a.distance(b: Pose) -> float",
        "Distance between the two poses' origins (m).",
    )
    .register_fn("distance", |a: Pose, b: Pose| {
        (a.0.translation.vector - b.0.translation.vector).norm()
    });
    reg.doc(
        "a.angle(b: Pose) -> float",
        "Angle of the rotation between the two poses (rad).",
    )
    .register_fn("angle", |a: Pose, b: Pose| {
        a.0.rotation.angle_to(&b.0.rotation)
    });
    reg.doc("pose.x: float", "Translation along x.")
        .register_get("x", |p: &mut Pose| p.0.translation.x);
    reg.doc("pose.y: float", "Translation along y.")
        .register_get("y", |p: &mut Pose| p.0.translation.y);
    reg.doc("pose.z: float", "Translation along z.")
        .register_get("z", |p: &mut Pose| p.0.translation.z);
    reg.doc("pose.translation: array", "The translation [x, y, z].")
        .register_get("translation", |p: &mut Pose| {
            to_array(p.0.translation.vector.iter().copied())
        });
    reg.doc("pose.rotation: array", "The rotation matrix as three rows.")
        .register_get("rotation", |p: &mut Pose| {
            rows(p.0.rotation.to_rotation_matrix().matrix())
        });
    reg.doc(
        "pose.quaternion: array",
        "The rotation as a unit quaternion [w, x, y, z].",
    )
    .register_get("quaternion", |p: &mut Pose| {
        let q = p.0.rotation.quaternion();
        to_array([q.w, q.i, q.j, q.k])
    });
    reg.doc(
        "pose.rpy_angles: array",
        "The rotation as [roll, pitch, yaw] (URDF convention).",
    )
    .register_get("rpy_angles", |p: &mut Pose| {
        let (r, pi, y) = p.0.rotation.euler_angles();
        to_array([r, pi, y])
    });
    reg.doc(
        "to_string(pose: Pose) -> string",
        "`Pose(xyz: [...], rpy: [...])`, six decimals.",
    )
    .register_fn("to_string", |p: &mut Pose| p.to_string());
    reg.doc("to_debug(pose: Pose) -> string", "Same as to_string.")
        .register_fn("to_debug", |p: &mut Pose| p.to_string());

    reg.section("Shapes");
    reg.doc(
        "box(x: number, y: number, z: number) -> Shape",
        "A box with side lengths x, y, z (m), centred on its frame.",
    )
    .register_fn(
        "box",
        |x: Dynamic, y: Dynamic, z: Dynamic| -> Fallible<Shape> {
            Ok(Shape(ShapeSpec::Box {
                size: [
                    positive(&x, "box x")?,
                    positive(&y, "box y")?,
                    positive(&z, "box z")?,
                ],
            }))
        },
    );
    reg.doc(
        "cylinder(radius: number, length: number) -> Shape",
        "A cylinder along z, centred on its frame.",
    )
    .register_fn("cylinder", |r: Dynamic, l: Dynamic| -> Fallible<Shape> {
        Ok(Shape(ShapeSpec::Cylinder {
            radius: positive(&r, "cylinder radius")?,
            length: positive(&l, "cylinder length")?,
        }))
    });
    reg.doc(
        "sphere(radius: number) -> Shape",
        "A sphere centred on its frame.",
    )
    .register_fn("sphere", |r: Dynamic| -> Fallible<Shape> {
        Ok(Shape(ShapeSpec::Sphere {
            radius: positive(&r, "sphere radius")?,
        }))
    });
    reg.doc(
        "to_string(shape: Shape) -> string",
        "A readable description of the shape.",
    )
    .register_fn("to_string", |s: &mut Shape| s.to_string());
    reg.doc("to_debug(shape: Shape) -> string", "Same as to_string.")
        .register_fn("to_debug", |s: &mut Shape| s.to_string());

    reg.section("Numbers");
    reg.doc(
        "fmt(x: number, digits: int) -> string",
        "`x` with `digits` decimals (0 to 12), rounded: `fmt(PI, 3)` is `3.142`. A figure there is none of prints as `NaN` (a run's `final_errors()` on a robot, which has no ground truth).",
    )
    .register_fn("fmt", |x: Dynamic, digits: i64| -> Fallible<String> {
        let x = super::any_number(&x, "fmt: x")?;
        let d = strata_core::bounds::Range::closed(0.0, 12.0, "")
            .check("fmt: digits", digits as f64)
            .map_err(script_error)? as usize;
        Ok(format_fixed(x, d))
    });

    reg.section("Configurations and matrices");
    reg.doc(
        "q.to_array() -> array",
        "The coordinates as an array of floats.",
    )
    .register_fn("to_array", |c: &mut Config| to_array(c.q.iter().copied()));
    reg.doc("q.len: int", "Number of coordinates.")
        .register_get("len", |c: &mut Config| c.q.len() as i64);
    reg.doc(
        "q.names: array",
        "Names of the coordinates (`robot/joint`, `object/root_joint/x`, ...).",
    )
    .register_get("names", |c: &mut Config| {
        c.names
            .iter()
            .map(|n| Dynamic::from(n.clone()))
            .collect::<Array>()
    });
    reg.doc(
        "q.get(name: string) -> float",
        "The coordinate called `name`.",
    )
    .register_fn("get", |c: &mut Config, name: &str| -> Fallible<f64> {
        let i = c.names.iter().position(|n| n == name).ok_or_else(|| {
            script_error(strata_core::Error::unknown(
                "coordinate",
                name,
                c.names.iter().map(String::as_str),
            ))
        })?;
        Ok(c.q[i])
    });
    reg.doc(
        "q.set(name: string, value: number) -> Config",
        "A copy with the coordinate `name` set to `value` (`with` is a Rhai keyword).",
    )
    .register_fn(
        "set",
        |c: &mut Config, name: &str, v: Dynamic| -> Fallible<Config> {
            let i = c.names.iter().position(|n| n == name).ok_or_else(|| {
                script_error(strata_core::Error::unknown(
                    "coordinate",
                    name,
                    c.names.iter().map(String::as_str),
                ))
            })?;
            let mut out = c.clone();
            out.q[i] = number(&v, name)?;
            // A floating joint's quaternion `.../qx` .. `.../qw` must stay normalisable.
            if let Some((joint, _)) = name
                .rsplit_once('/')
                .filter(|(_, c)| ["qx", "qy", "qz", "qw"].contains(c))
            {
                let norm = ["qx", "qy", "qz", "qw"]
                    .iter()
                    .filter_map(|c| c_index(&out.names, &format!("{joint}/{c}")))
                    .map(|k| out.q[k] * out.q[k])
                    .sum::<f64>()
                    .sqrt();
                if norm < strata_core::bounds::MIN_QUATERNION_NORM {
                    return Err(script_error(format!(
                        "set `{name}`: the quaternion of `{joint}` would be zero"
                    )));
                }
            }
            Ok(out)
        },
    );
    reg.doc(
        "to_string(q: Config) -> string",
        "`Config[...]`, six decimals.",
    )
    .register_fn("to_string", |c: &mut Config| c.to_string());
    reg.doc("to_debug(q: Config) -> string", "Same as to_string.")
        .register_fn("to_debug", |c: &mut Config| c.to_string());
    reg.doc("m.rows: int", "Number of rows.")
        .register_get("rows", |m: &mut Matrix| m.0.nrows() as i64);
    reg.doc("m.cols: int", "Number of columns.")
        .register_get("cols", |m: &mut Matrix| m.0.ncols() as i64);
    reg.doc(
        "m.get(row: int, col: int) -> float",
        "The entry at (row, col), 0-based.",
    )
    .register_fn("get", |m: &mut Matrix, r: i64, c: i64| -> Fallible<f64> {
        let (nr, nc) = m.0.shape();
        if r < 0 || c < 0 || r as usize >= nr || c as usize >= nc {
            return Err(script_error(format!(
                "matrix index ({r}, {c}) is outside {nr}×{nc}"
            )));
        }
        Ok(m.0[(r as usize, c as usize)])
    });
    reg.doc("m.to_array() -> array", "The rows as arrays of floats.")
        .register_fn("to_array", |m: &mut Matrix| {
            (0..m.0.nrows())
                .map(|r| Dynamic::from_array(to_array(m.0.row(r).iter().copied())))
                .collect::<Array>()
        });
    reg.doc(
        "to_string(m: Matrix) -> string",
        "One line per row, six decimals.",
    )
    .register_fn("to_string", |m: &mut Matrix| m.to_string());
    reg.doc("to_debug(m: Matrix) -> string", "Same as to_string.")
        .register_fn("to_debug", |m: &mut Matrix| m.to_string());
}

/// `x` rounded to `digits` decimals; never `-0.000`, which reads as a sign error.
pub fn format_fixed(x: f64, digits: usize) -> String {
    let s = format!("{x:.digits$}");
    match s.strip_prefix('-') {
        Some(rest) if rest.chars().all(|c| c == '0' || c == '.') => rest.to_string(),
        _ => s,
    }
}
