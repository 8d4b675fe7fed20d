//! The parts a cell's tasks are stated with: grippers on its robots, handles on its objects
//! and obstacles, contact surfaces, cameras and tags. They are declared by name on a
//! [`CellBuilder`](super::CellBuilder), or read from a robot's or an object's SRDF (HPP's
//! `<gripper>`, `<handle>` and `<contact>`), and resolved onto the model's links when the
//! cell is built. Declaring a part again by its name replaces it.

use super::{Cell, CellBuilder};
use crate::graph::{ContactSurface, Gripper, Handle};
use crate::model::Geometry;
use crate::srdf::Srdf;
use crate::vision::{Cue, Pinhole, Tag, ViewCamera};
use crate::{Error, Result};
use nalgebra::{Isometry3, Point3, Vector3};

/// A gripper as declared: its link by full cell name.
#[derive(Debug, Clone)]
pub(super) struct GripperDecl {
    pub name: String,
    pub link: String,
    pub frame: Isometry3<f64>,
    pub clearance: f64,
}

/// A handle as declared, on the object or obstacle `object`.
#[derive(Debug, Clone)]
pub(super) struct HandleDecl {
    pub name: String,
    pub object: String,
    pub frame: Isometry3<f64>,
    pub clearance: f64,
    pub approach: Vector3<f64>,
    pub mask: [bool; 6],
}

/// A camera as declared: on a link by full cell name (`world` for a fixed one).
#[derive(Debug, Clone)]
pub(super) struct CameraDecl {
    pub name: String,
    pub link: String,
    pub frame: Isometry3<f64>,
    pub intrinsics: Pinhole,
}

/// A visual cue as declared: on a link by full cell name.
#[derive(Debug, Clone)]
pub(super) struct CueDecl {
    pub cue: Cue<()>,
    pub link: String,
}

/// A fiducial tag as declared.
#[derive(Debug, Clone)]
pub(super) struct TagDecl {
    pub id: u32,
    pub size: f64,
    pub link: String,
    pub frame: Isometry3<f64>,
}

/// A contact surface as declared: its corners in the frame of its link (a full cell link
/// name while declared). It becomes a [`ContactSurface`] when a graph's parts are taken
/// ([`Cell::graph_parts`]), where one read from an SRDF is also judged.
#[derive(Debug, Clone, PartialEq)]
pub struct Contact<L = usize> {
    /// Full name, e.g. `table/top`.
    pub name: String,
    /// The object, obstacle or robot it belongs to.
    pub owner: String,
    /// Its link.
    pub link: L,
    /// Corners in the link frame, counter-clockwise seen from outside.
    pub corners: Vec<Vector3<f64>>,
    /// On an object: a face it rests on that other objects may also be placed on.
    pub support: bool,
}

/// The parts a constraint graph is built from: grippers, handles, the surfaces objects
/// are placed on (`env`) and the faces they rest on (`faces`).
#[derive(Debug, Clone)]
pub struct GraphParts {
    /// Grippers.
    pub grippers: Vec<Gripper>,
    /// Handles.
    pub handles: Vec<Handle>,
    /// Surfaces objects are placed on: the environment's and objects' support faces.
    pub env: Vec<ContactSurface>,
    /// Objects' faces they rest on.
    pub faces: Vec<ContactSurface>,
}

/// Put `item` last in `list`, in place of the one with its name.
fn push_named<T>(list: &mut Vec<T>, name: impl Fn(&T) -> &str, item: T) {
    list.retain(|x| name(x) != name(&item));
    list.push(item);
}

/// The name of contact `k` of `polygons` of an SRDF `<contact>` called `name`: `name`
/// alone for one polygon, else `name_k`.
fn polygon_name(name: &str, polygons: usize, k: usize) -> String {
    if polygons == 1 {
        name.to_string()
    } else {
        format!("{name}_{k}")
    }
}

impl CellBuilder {
    /// Every link of the cell as it will be built, in the model's order.
    fn link_names(&self) -> Vec<String> {
        let mut out = vec![super::WORLD.to_string()];
        for r in &self.robots {
            out.extend(r.urdf.links.iter().map(|(n, _)| format!("{}/{n}", r.name)));
        }
        out.extend(
            self.objects
                .iter()
                .chain(&self.obstacles)
                .map(|o| o.name.clone()),
        );
        out
    }

    /// Fails unless `link` (a full cell name) will be a link of the cell.
    fn check_link(&self, link: &str) -> Result<()> {
        let names = self.link_names();
        if names.iter().any(|n| n == link) {
            return Ok(());
        }
        Err(Error::unknown(
            "link",
            link,
            names.iter().map(String::as_str),
        ))
    }

    /// The grippers and contacts of `srdf`, read for robot `robot`.
    pub(super) fn srdf_parts(&mut self, robot: &str, srdf: &Srdf) {
        for g in &srdf.grippers {
            self.grippers.push(GripperDecl {
                name: format!("{robot}/{}", g.name),
                link: format!("{robot}/{}", g.link),
                frame: g.frame,
                clearance: g.clearance,
            });
        }
        for ct in &srdf.contacts {
            for (k, poly) in ct.polygons.iter().enumerate() {
                self.contacts.push(Contact {
                    name: format!("{robot}/{}", polygon_name(&ct.name, ct.polygons.len(), k)),
                    owner: robot.into(),
                    link: format!("{robot}/{}", ct.link),
                    corners: poly.clone(),
                    support: false,
                });
            }
        }
    }

    /// Declare gripper `name` (full name `robot/name`) on link `link` of robot `robot`:
    /// `frame` in the link frame coincides with a handle's frame at a grasp; `clearance`
    /// (m) is kept free in front of it on the approach.
    pub fn gripper(
        &mut self,
        robot: &str,
        name: &str,
        link: &str,
        frame: Isometry3<f64>,
        clearance: f64,
    ) -> Result<&mut Self> {
        let known: Vec<String> = self.robots.iter().map(|r| r.name.clone()).collect();
        let r = self
            .robots
            .iter()
            .find(|r| r.name == robot)
            .ok_or_else(|| Error::unknown("robot", robot, known.iter().map(String::as_str)))?;
        if !r.urdf.links.iter().any(|(n, _)| n == link) {
            return Err(Error::unknown(
                "link",
                link,
                r.urdf.links.iter().map(|(n, _)| n.as_str()),
            ));
        }
        let g = Gripper {
            name: format!("{robot}/{name}"),
            link: 0,
            frame,
            clearance,
        };
        g.validate()?;
        push_named(
            &mut self.grippers,
            |g: &GripperDecl| &g.name,
            GripperDecl {
                name: g.name,
                link: format!("{robot}/{link}"),
                frame,
                clearance,
            },
        );
        Ok(self)
    }

    /// Declare handle `name` (full name `owner/name`) on object or obstacle `owner`, at
    /// `frame` in its frame, approached along `approach` (in the handle frame, made a unit
    /// vector) with `clearance` (m); `mask` says which components of the grasp are
    /// constrained (`x y z rx ry rz`). On an obstacle it is a task (a hole, a point to
    /// touch), nothing to carry.
    #[allow(clippy::too_many_arguments)]
    pub fn handle(
        &mut self,
        owner: &str,
        name: &str,
        frame: Isometry3<f64>,
        clearance: f64,
        approach: Vector3<f64>,
        mask: [bool; 6],
    ) -> Result<&mut Self> {
        self.body(owner)?;
        let full = format!("{owner}/{name}");
        let approach = approach.try_normalize(1e-12).ok_or_else(|| {
            Error::Invalid(format!("handle `{full}`: `approach` must not be zero"))
        })?;
        let h = Handle {
            name: full.clone(),
            object: owner.into(),
            link: 0,
            frame,
            clearance,
            approach,
            mask,
            fixed: false,
        };
        h.validate()?;
        push_named(
            &mut self.handles,
            |h: &HandleDecl| &h.name,
            HandleDecl {
                name: full,
                object: owner.into(),
                frame,
                clearance,
                approach,
                mask,
            },
        );
        Ok(self)
    }

    /// Fails unless `owner` is an object or an obstacle of the cell.
    fn body(&self, owner: &str) -> Result<()> {
        if self
            .objects
            .iter()
            .chain(&self.obstacles)
            .any(|o| o.name == owner)
        {
            return Ok(());
        }
        Err(Error::unknown(
            "object or obstacle",
            owner,
            self.objects
                .iter()
                .chain(&self.obstacles)
                .map(|o| o.name.as_str()),
        ))
    }

    /// Declare contact surface `name` (full name `owner/name`) on object or obstacle
    /// `owner`: a flat convex polygon of `corners` in its frame, counter-clockwise seen
    /// from outside. Judged now: flat, convex, and its normal out of the body's shapes.
    /// `support`: on an object, a face it rests on that other objects may be placed on.
    pub fn contact(
        &mut self,
        owner: &str,
        name: &str,
        corners: Vec<Vector3<f64>>,
        support: bool,
    ) -> Result<&mut Self> {
        self.body(owner)?;
        let full = format!("{owner}/{name}");
        let mut surface = ContactSurface::new(name, owner, 0, &corners)?;
        surface.name = full.clone();
        if let Some(shapes) = self.shapes(owner) {
            let geometries = super::body_geometries(owner, shapes)?;
            let refs: Vec<&Geometry> = geometries.iter().collect();
            surface.check_outward(owner, &refs)?;
        }
        push_named(
            &mut self.contacts,
            |c: &Contact<String>| &c.name,
            Contact {
                name: full,
                owner: owner.into(),
                link: owner.into(),
                corners,
                support,
            },
        );
        Ok(self)
    }

    /// Declare camera `name` on link `link` (a full cell name; `world` for a fixed one),
    /// its frame at `frame` in the link's (z along the optical axis); a camera declared
    /// again by name replaces the old one.
    pub fn camera(
        &mut self,
        name: &str,
        link: &str,
        frame: Isometry3<f64>,
        intrinsics: Pinhole,
    ) -> Result<&mut Self> {
        crate::graph::check_frame("camera", name, &frame)?;
        self.check_link(link)?;
        push_named(
            &mut self.cameras,
            |c: &CameraDecl| &c.name,
            CameraDecl {
                name: name.into(),
                link: link.into(),
                frame,
                intrinsics,
            },
        );
        Ok(self)
    }

    /// Declare a fixed camera known by its view parameters only (camera-space
    /// manipulation); declared again by name, it replaces the old one. Its `world`
    /// placement, if any, is for a simulator only.
    pub fn view_camera(&mut self, camera: ViewCamera) -> Result<&mut Self> {
        crate::bounds::CAMERA_PIXELS.check(
            &format!("view camera `{}`: `width`", camera.name),
            camera.width as f64,
        )?;
        crate::bounds::CAMERA_PIXELS.check(
            &format!("view camera `{}`: `height`", camera.name),
            camera.height as f64,
        )?;
        if let Some(d) = camera.distance {
            if !(d.is_finite() && d > 0.0 && d < 1e3) {
                return Err(Error::Invalid(format!(
                    "view camera `{}`: `distance` must be a positive number of metres, got {d}",
                    camera.name
                )));
            }
        }
        if let Some((pose, lens)) = &camera.world {
            crate::graph::check_frame("view camera", &camera.name, pose)?;
            lens.check()?;
        }
        push_named(&mut self.view_cameras, |c: &ViewCamera| &c.name, camera);
        Ok(self)
    }

    /// Declare visual cue `cue` (its `link` ignored) on link `link` (a full cell name).
    /// Cue names are unique in a cell.
    pub fn cue(&mut self, cue: Cue<()>, link: &str) -> Result<&mut Self> {
        cue.check()?;
        self.check_link(link)?;
        if self.cues.iter().any(|c| c.cue.name == cue.name) {
            return Err(Error::Duplicate {
                kind: "cue",
                name: cue.name,
            });
        }
        self.cues.push(CueDecl {
            cue,
            link: link.into(),
        });
        Ok(self)
    }

    /// Declare fiducial tag `id`, `size` (m) across, on link `link` (a full cell name) at
    /// `frame` in the link's.
    pub fn tag(
        &mut self,
        id: u32,
        size: f64,
        link: &str,
        frame: Isometry3<f64>,
    ) -> Result<&mut Self> {
        if !(size > 0.0 && size.is_finite()) {
            return Err(Error::Invalid(format!(
                "tag {id}: size must be positive, got {size}"
            )));
        }
        crate::graph::check_frame("tag", &id.to_string(), &frame)?;
        self.check_link(link)?;
        if self.tags.iter().any(|t| t.id == id) {
            return Err(Error::Duplicate {
                kind: "tag",
                name: id.to_string(),
            });
        }
        self.tags.push(TagDecl {
            id,
            size,
            link: link.into(),
            frame,
        });
        Ok(self)
    }

    /// Add a free object from a rigid URDF (every joint fixed) at `path`, starting at
    /// `pose`, with the handles and contacts of `srdf` or, without one, of the SRDF
    /// beside the URDF (under `options.allowed_roots` when given).
    pub fn object_urdf(
        &mut self,
        name: &str,
        path: &std::path::Path,
        pose: Isometry3<f64>,
        srdf: Option<&std::path::Path>,
        options: &crate::model::urdf::UrdfOptions,
    ) -> Result<&mut Self> {
        let robot = crate::model::urdf::parse_file(path, options)?;
        let (_, shapes, poses) = robot.rigid()?;
        self.object(name, shapes, pose)?;
        let srdf = match srdf {
            Some(s) => Some(s.to_path_buf()),
            None => crate::fs::companion(path, "srdf", options.allowed_roots.as_deref())?,
        };
        let Some(srdf) = srdf else {
            return Ok(self);
        };
        let s = Srdf::from_file(&srdf)?;
        let at = |link: &str| -> Result<Isometry3<f64>> {
            poses
                .iter()
                .find(|(n, _)| n == link)
                .map(|(_, p)| *p)
                .ok_or_else(|| Error::unknown("link", link, poses.iter().map(|(n, _)| n.as_str())))
        };
        for h in &s.handles {
            self.handles.push(HandleDecl {
                name: format!("{name}/{}", h.name),
                object: name.into(),
                frame: at(&h.link)? * h.frame,
                clearance: h.clearance,
                approach: h.approach,
                mask: h.mask,
            });
        }
        for ct in &s.contacts {
            let off = at(&ct.link)?;
            for (k, poly) in ct.polygons.iter().enumerate() {
                self.contacts.push(Contact {
                    name: format!("{name}/{}", polygon_name(&ct.name, ct.polygons.len(), k)),
                    owner: name.into(),
                    link: name.into(),
                    corners: poly
                        .iter()
                        .map(|p| (off * Point3::from(*p)).coords)
                        .collect(),
                    support: false,
                });
            }
        }
        Ok(self)
    }

    /// Names of the grippers declared so far, in order.
    pub fn gripper_names(&self) -> Vec<&str> {
        self.grippers.iter().map(|g| g.name.as_str()).collect()
    }

    /// Names of the handles declared so far, in order.
    pub fn handle_names(&self) -> Vec<&str> {
        self.handles.iter().map(|h| h.name.as_str()).collect()
    }

    /// Names of the contact surfaces declared so far, in order.
    pub fn contact_names(&self) -> Vec<&str> {
        self.contacts.iter().map(|c| c.name.as_str()).collect()
    }

    /// The declared parts, on the links of `model`.
    pub(super) fn resolve_parts(&self, cell: &mut Cell) -> Result<()> {
        let model = &cell.model;
        for g in &self.grippers {
            cell.grippers.push(Gripper {
                name: g.name.clone(),
                link: model.link_id(&g.link)?,
                frame: g.frame,
                clearance: g.clearance,
            });
        }
        for h in &self.handles {
            cell.handles.push(Handle {
                name: h.name.clone(),
                object: h.object.clone(),
                link: model.link_id(&h.object)?,
                frame: h.frame,
                clearance: h.clearance,
                approach: h.approach,
                mask: h.mask,
                fixed: !cell.objects.iter().any(|o| o.name == h.object),
            });
        }
        for c in &self.contacts {
            cell.contacts.push(Contact {
                name: c.name.clone(),
                owner: c.owner.clone(),
                link: model.link_id(&c.link)?,
                corners: c.corners.clone(),
                support: c.support,
            });
        }
        for c in &self.cameras {
            cell.cameras.push(crate::vision::Camera {
                name: c.name.clone(),
                intrinsics: c.intrinsics,
                link: model.link_id(&c.link)?,
                offset: c.frame,
            });
        }
        cell.view_cameras = self.view_cameras.clone();
        for c in &self.cues {
            cell.cues.push(Cue {
                name: c.cue.name.clone(),
                link: model.link_id(&c.link)?,
                point: c.cue.point,
                unique: c.cue.unique,
                normal: c.cue.normal,
            });
        }
        for t in &self.tags {
            cell.tags.push(Tag {
                id: t.id,
                size: t.size,
                link: model.link_id(&t.link)?,
                offset: t.frame,
            });
        }
        Ok(())
    }
}

impl Cell {
    /// The gripper called `name` (full name, e.g. `ur5/gripper`).
    pub fn gripper(&self, name: &str) -> Result<&Gripper> {
        self.grippers
            .iter()
            .find(|g| g.name == name)
            .ok_or_else(|| {
                Error::unknown(
                    "gripper",
                    name,
                    self.grippers.iter().map(|g| g.name.as_str()),
                )
            })
    }

    /// The parts to build a constraint graph from: every gripper and handle, or those
    /// named in `grippers` and `handles`; every contact surface, each judged flat, convex
    /// and (on the shapes of its link) facing out.
    pub fn graph_parts(
        &self,
        grippers: Option<&[String]>,
        handles: Option<&[String]>,
    ) -> Result<GraphParts> {
        let model = &self.model;
        let grippers = self
            .grippers
            .iter()
            .filter(|g| grippers.is_none_or(|w| w.contains(&g.name)))
            .cloned()
            .collect();
        let handles = self
            .handles
            .iter()
            .filter(|h| handles.is_none_or(|w| w.contains(&h.name)))
            .cloned()
            .collect();
        let (mut env, mut faces) = (Vec::new(), Vec::new());
        for ct in &self.contacts {
            let l = ct.link;
            let s = ContactSurface::new(&ct.name, &ct.owner, l, &ct.corners)?;
            // Those read from an SRDF are judged here, on the link's shapes.
            let shapes: Vec<&Geometry> = model.geometries.iter().filter(|g| g.link == l).collect();
            s.check_outward(&model.links()[l].name, &shapes)?;
            if self.object(&ct.owner).is_ok() {
                // A support face is also a surface on the object's link: placements on it
                // follow the object by forward kinematics.
                if ct.support {
                    env.push(s.clone());
                }
                faces.push(s);
            } else {
                env.push(s);
            }
        }
        Ok(GraphParts {
            grippers,
            handles,
            env,
            faces,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::ShapeSpec;
    use nalgebra::{Quaternion, Translation3, UnitQuaternion};

    fn builder() -> CellBuilder {
        let mut b = CellBuilder::new("parts");
        let cube = vec![(ShapeSpec::Box { size: [0.1; 3] }, Isometry3::identity())];
        b.object("box", cube.clone(), Isometry3::identity())
            .unwrap();
        b.obstacle("table", cube, Isometry3::translation(0.0, 0.0, -0.1))
            .unwrap();
        b
    }

    /// A link belongs to the robot whose name is its prefix up to the `/`: `p10/link6` is
    /// p10's, not p1's, and an object's link is no robot's.
    #[test]
    fn links_belong_to_the_robot_they_are_prefixed_by() {
        let mut b = builder();
        let urdf = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../robots/puma560.urdf");
        for name in ["p1", "p10"] {
            b.robot(
                name,
                &urdf,
                super::super::Base::Fixed(Isometry3::identity()),
                &crate::model::urdf::UrdfOptions::default(),
            )
            .unwrap();
        }
        let cell = b.build().unwrap();
        let link = |n: &str| cell.model.link_id(n).unwrap();
        let index = |n: &str| cell.robots.iter().position(|r| r.name == n);
        assert_eq!(cell.robot_of_link(link("p1/link6")), index("p1"));
        assert_eq!(cell.robot_of_link(link("p10/link6")), index("p10"));
        assert_ne!(index("p1"), index("p10"));
        assert_eq!(cell.robot_of_link(link("box")), None);
        assert_eq!(cell.robot_of_link(usize::MAX), None);
    }

    /// Parts are judged where they are declared, naming the part: a frame with a NaN or a
    /// quaternion that is not a unit one, a tag declared twice or of no size, a link or a
    /// body the cell will not have, a zero approach.
    #[test]
    fn bad_parts_are_refused_where_declared() {
        let mut b = builder();
        let pinhole = Pinhole::new(500.0, 500.0, 320.0, 240.0, 640, 480).unwrap();
        let nan = Isometry3::from_parts(
            Translation3::new(f64::NAN, 0.0, 0.0),
            UnitQuaternion::identity(),
        );
        let squashed = Isometry3::from_parts(
            Translation3::identity(),
            UnitQuaternion::new_unchecked(Quaternion::new(2.0, 0.0, 0.0, 0.0)),
        );
        let e = b.camera("top", "world", nan, pinhole).unwrap_err();
        assert_eq!(
            e.to_string(),
            "camera `top`: the frame is not a finite pose"
        );
        let e = b.tag(3, 0.05, "box", squashed).unwrap_err();
        assert_eq!(e.to_string(), "tag `3`: the frame is not a finite pose");
        let e = b
            .tag(3, f64::NAN, "box", Isometry3::identity())
            .unwrap_err();
        assert_eq!(e.to_string(), "tag 3: size must be positive, got NaN");
        b.tag(3, 0.05, "box", Isometry3::identity()).unwrap();
        let e = b.tag(3, 0.05, "table", Isometry3::identity()).unwrap_err();
        assert!(matches!(&e, Error::Duplicate { kind: "tag", name } if name == "3"));
        assert_eq!(e.to_string(), "tag `3` is declared twice");
        let e = b
            .camera("top", "bxo", Isometry3::identity(), pinhole)
            .unwrap_err();
        assert!(
            e.to_string().contains("`bxo`") && e.to_string().contains("box"),
            "{e}"
        );
        let e = b
            .handle(
                "cup",
                "h",
                Isometry3::identity(),
                0.0,
                Vector3::x(),
                [true; 6],
            )
            .unwrap_err();
        assert!(e.to_string().contains("`cup`"), "{e}");
        let e = b
            .handle(
                "box",
                "h",
                Isometry3::identity(),
                0.0,
                Vector3::zeros(),
                [true; 6],
            )
            .unwrap_err();
        assert_eq!(e.to_string(), "handle `box/h`: `approach` must not be zero");
        let e = b
            .handle(
                "box",
                "h",
                Isometry3::identity(),
                f64::NAN,
                Vector3::x(),
                [true; 6],
            )
            .unwrap_err();
        assert!(e.to_string().contains("handle `box/h`: `clearance`"), "{e}");
    }

    /// Declared by name, resolved at build onto the model's links; a part declared again
    /// under its name replaces the first (and goes last), as a script's redeclaration does.
    #[test]
    fn parts_resolve_onto_links_and_a_redeclaration_replaces() {
        let mut b = builder();
        let pinhole = Pinhole::new(500.0, 500.0, 320.0, 240.0, 640, 480).unwrap();
        b.camera("a", "world", Isometry3::identity(), pinhole)
            .unwrap();
        b.camera("b", "table", Isometry3::identity(), pinhole)
            .unwrap();
        b.camera("a", "box", Isometry3::translation(0.0, 0.0, 1.0), pinhole)
            .unwrap();
        b.handle(
            "box",
            "h",
            Isometry3::identity(),
            0.01,
            Vector3::new(0.0, 0.0, 2.0),
            [true; 6],
        )
        .unwrap();
        b.handle(
            "table",
            "hole",
            Isometry3::identity(),
            0.0,
            Vector3::x(),
            [true; 6],
        )
        .unwrap();
        let cell = b.build().unwrap();
        let names: Vec<&str> = cell.cameras.iter().map(|c| c.name.as_str()).collect();
        assert_eq!(names, ["b", "a"]);
        assert_eq!(cell.cameras[1].link, cell.model.link_id("box").unwrap());
        assert_eq!(cell.cameras[1].offset.translation.vector.z, 1.0);
        let (h, hole) = (&cell.handles[0], &cell.handles[1]);
        assert_eq!(h.approach, Vector3::z());
        assert!(!h.fixed && hole.fixed);
        assert_eq!(hole.link, cell.model.link_id("table").unwrap());
    }
}
