//! The shapes of a model's links: boxes, cylinders, spheres, and meshes used through their
//! convex hulls. They are part of the model's description, so they live with it; a shape
//! is built (and a mesh read) once, when its [`Geometry`] is made, and the queries over
//! pairs of shapes and over paths are `collision`'s.
//!
//! parry speaks glam; this module and `collision` are the only places that use it, and
//! `to_parry` is the one conversion.

use crate::{Error, Result};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use parry3d_f64::shape::{Ball, ConvexPolyhedron, Cuboid, Cylinder, SharedShape};
use std::path::{Path, PathBuf};

/// The description of a collision shape, in its own frame.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
#[serde(tag = "type", rename_all = "lowercase")]
pub enum ShapeSpec {
    /// A box with full side lengths `size`, centred on the frame.
    Box {
        /// Side lengths along x, y, z (m).
        size: [f64; 3],
    },
    /// A cylinder along z, centred on the frame.
    Cylinder {
        /// Radius (m).
        radius: f64,
        /// Length along z (m).
        length: f64,
    },
    /// A sphere centred on the frame.
    Sphere {
        /// Radius (m).
        radius: f64,
    },
    /// A triangle mesh file (STL, OBJ or COLLADA), used through its convex hull.
    Mesh {
        /// The resolved file.
        path: PathBuf,
        /// Scale along x, y, z.
        scale: [f64; 3],
    },
}

/// Triangles over shared vertices.
#[derive(Debug, Clone, PartialEq)]
pub struct TriangleMesh {
    /// Vertices (m).
    pub vertices: Vec<[f64; 3]>,
    /// Vertex indices of each triangle.
    pub triangles: Vec<[u32; 3]>,
}

/// One collision shape attached to a link.
#[derive(Clone)]
pub struct Geometry {
    /// Name, unique within its link (e.g. `wrist_3_link/0`).
    pub name: String,
    /// Index of the link it is attached to (set when the model is built).
    pub link: usize,
    /// Pose of the shape's frame in the link frame.
    pub origin: Isometry3<f64>,
    /// What the shape is.
    pub spec: ShapeSpec,
    pub(crate) shape: SharedShape,
    /// Pose of parry's shape frame in the link frame (parry's cylinders run along y).
    pub(crate) placement: Isometry3<f64>,
    /// Bounding sphere in the link frame: centre and radius.
    pub(crate) center: Vector3<f64>,
    pub(crate) radius: f64,
}

impl std::fmt::Debug for Geometry {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Geometry")
            .field("name", &self.name)
            .field("link", &self.link)
            .field("spec", &self.spec)
            .finish()
    }
}

fn positive(what: &str, name: &str, x: f64) -> Result<f64> {
    if x.is_finite() && x > 0.0 {
        Ok(x)
    } else {
        Err(Error::Invalid(format!(
            "geometry `{name}`: {what} must be a positive length, got {x}"
        )))
    }
}

impl Geometry {
    /// Build the shape `spec` at `origin` (in the frame of the link it will be attached to).
    /// Mesh files are read here.
    pub fn new(name: impl Into<String>, origin: Isometry3<f64>, spec: ShapeSpec) -> Result<Self> {
        let name = name.into();
        let mut offset = Isometry3::identity();
        let (shape, center, radius) = match &spec {
            ShapeSpec::Box { size } => {
                let h = Vector3::new(
                    positive("box size x", &name, size[0])? / 2.0,
                    positive("box size y", &name, size[1])? / 2.0,
                    positive("box size z", &name, size[2])? / 2.0,
                );
                (
                    SharedShape::new(Cuboid::new(parry3d_f64::math::Vector::new(h.x, h.y, h.z))),
                    Vector3::zeros(),
                    h.norm(),
                )
            }
            ShapeSpec::Cylinder { radius, length } => {
                let (r, l) = (
                    positive("cylinder radius", &name, *radius)?,
                    positive("cylinder length", &name, *length)?,
                );
                offset = Isometry3::from_parts(
                    Translation3::identity(),
                    UnitQuaternion::from_axis_angle(
                        &Vector3::x_axis(),
                        std::f64::consts::FRAC_PI_2,
                    ),
                );
                (
                    SharedShape::new(Cylinder::new(l / 2.0, r)),
                    Vector3::zeros(),
                    (r * r + l * l / 4.0).sqrt(),
                )
            }
            ShapeSpec::Sphere { radius } => {
                let r = positive("sphere radius", &name, *radius)?;
                (SharedShape::new(Ball::new(r)), Vector3::zeros(), r)
            }
            ShapeSpec::Mesh { path, scale } => {
                for (k, s) in scale.iter().enumerate() {
                    positive(&format!("mesh scale {}", ["x", "y", "z"][k]), &name, *s)?;
                }
                let points = load_mesh_points(path, scale)?;
                let hull = ConvexPolyhedron::from_convex_hull(&points).ok_or_else(|| Error::Description {
                    path: path.clone(),
                    line: 0,
                    message: "the mesh is degenerate (flat or fewer than 4 distinct points): no convex hull".into(),
                })?;
                let (lo, hi) = points.iter().fold(
                    (
                        Vector3::repeat(f64::INFINITY),
                        Vector3::repeat(f64::NEG_INFINITY),
                    ),
                    |(lo, hi), p| {
                        let v = Vector3::new(p.x, p.y, p.z);
                        (lo.inf(&v), hi.sup(&v))
                    },
                );
                let c = (lo + hi) / 2.0;
                let r = points
                    .iter()
                    .map(|p| (Vector3::new(p.x, p.y, p.z) - c).norm())
                    .fold(0.0, f64::max);
                (SharedShape::new(hull), c, r)
            }
        };
        let center = (origin * nalgebra::Point3::from(center)).coords;
        Ok(Geometry {
            name,
            link: 0,
            placement: origin * offset,
            center,
            origin,
            spec,
            shape,
            radius,
        })
    }

    /// Radius of a sphere about [`Geometry::center`] that contains the shape.
    pub fn bounding_radius(&self) -> f64 {
        self.radius
    }
    /// Centre of the bounding sphere, in the link frame.
    pub fn center(&self) -> Vector3<f64> {
        self.center
    }

    /// Whether the straight segment `from → to` (world frame) passes through the shape when
    /// its link is at `link_pose`: what blocks a camera's line of sight to a point. A
    /// segment that starts inside the shape is blocked.
    pub fn blocks(
        &self,
        link_pose: &Isometry3<f64>,
        from: &nalgebra::Point3<f64>,
        to: &nalgebra::Point3<f64>,
    ) -> bool {
        let d = to - from;
        let len = d.norm();
        if len < 1e-9 {
            return false;
        }
        // The bounding sphere first: most shapes are nowhere near the line.
        let c = link_pose * nalgebra::Point3::from(self.center);
        let along = ((c - from).dot(&d) / (len * len)).clamp(0.0, 1.0);
        if (c - (from + d * along)).norm() > self.radius {
            return false;
        }
        let u = d / len;
        let ray = parry3d_f64::query::Ray::new(
            parry3d_f64::math::Vector::new(from.x, from.y, from.z),
            parry3d_f64::math::Vector::new(u.x, u.y, u.z),
        );
        self.shape
            .cast_ray(&to_parry(&(link_pose * self.placement)), &ray, len, true)
            .is_some()
    }

    /// Whether the world point `p` is inside the shape or within `margin` of its surface,
    /// its link being at `link_pose`.
    pub fn touches(
        &self,
        link_pose: &Isometry3<f64>,
        p: &nalgebra::Point3<f64>,
        margin: f64,
    ) -> bool {
        let c = link_pose * nalgebra::Point3::from(self.center);
        if (c - p).norm() > self.radius + margin {
            return false;
        }
        self.shape.distance_to_point(
            &to_parry(&(link_pose * self.placement)),
            parry3d_f64::math::Vector::new(p.x, p.y, p.z),
            true,
        ) <= margin
    }

    /// For a mesh: the convex hull that collision checking uses, in the shape's frame
    /// (`origin`) — what a viewer should draw to show what the checker sees. `None` for
    /// the primitive shapes.
    pub fn hull_triangles(&self) -> Option<TriangleMesh> {
        let hull = self.shape.as_convex_polyhedron()?;
        let (points, triangles) = hull.to_trimesh();
        Some(TriangleMesh {
            vertices: points.iter().map(|p| [p.x, p.y, p.z]).collect(),
            triangles,
        })
    }
}

/// Vertices of every mesh in the file, scaled.
fn load_mesh_points(path: &Path, scale: &[f64; 3]) -> Result<Vec<parry3d_f64::math::Vector>> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase)
        .unwrap_or_default();
    let loader = mesh_loader::Loader::default();
    let bytes = std::fs::read(path).map_err(|source| Error::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let scene = match ext.as_str() {
        "stl" => loader.load_stl_from_slice(&bytes, path),
        "obj" => loader.load_obj_from_slice(&bytes, path),
        "dae" => loader.load_collada_from_slice(&bytes, path),
        other => {
            return Err(Error::Description {
                path: path.to_path_buf(),
                line: 0,
                message: format!(
                    "unsupported mesh format `.{other}`: use STL, OBJ or COLLADA (.dae)"
                ),
            })
        }
    }
    .map_err(|e| Error::Description {
        path: path.to_path_buf(),
        line: 0,
        message: format!("cannot parse mesh: {e}"),
    })?;
    let points: Vec<_> = scene
        .meshes
        .iter()
        .flat_map(|m| m.vertices.iter())
        .map(|v| {
            parry3d_f64::math::Vector::new(
                v[0] as f64 * scale[0],
                v[1] as f64 * scale[1],
                v[2] as f64 * scale[2],
            )
        })
        .collect();
    if points.is_empty() {
        return Err(Error::Description {
            path: path.to_path_buf(),
            line: 0,
            message: "the mesh has no vertices".into(),
        });
    }
    Ok(points)
}

/// nalgebra → parry pose.
pub(crate) fn to_parry(m: &Isometry3<f64>) -> parry3d_f64::math::Pose {
    let t = m.translation.vector;
    let r = m.rotation.quaternion();
    parry3d_f64::math::Pose::from_parts(
        parry3d_f64::math::Vector::new(t.x, t.y, t.z),
        parry3d_f64::math::Rotation::from_xyzw(r.i, r.j, r.k, r.w),
    )
}
