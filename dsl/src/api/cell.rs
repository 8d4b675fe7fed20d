//! Cells, robots, objects and obstacles as script values.
//!
//! A cell is declared step by step; it is assembled (URDFs merged, pairs chosen) the
//! first time a query needs it, and again after any later change.

use super::values::{to_array, Config, Matrix, Pose, Shape};
use super::{number, numbers, script_error, Fallible, Shared};
use crate::docs::Registry;
use nalgebra::{DMatrix, DVector, Isometry3};
use rand::SeedableRng;
use rhai::{Array, Dynamic, Map};
use std::cell::RefCell;
use std::path::PathBuf;
use std::rc::Rc;
use strata_core::cell::{Base, Cell, CellBuilder};
use strata_core::collision::{CollisionData, PathCheck};
use strata_core::model::urdf::UrdfOptions;
use strata_core::model::{forward_kinematics, frame_jacobian, ReferenceFrame};

pub(crate) struct CellState {
    pub(crate) builder: CellBuilder,
    built: Option<(Rc<Cell>, Rc<Vec<String>>)>,
    data: Option<CollisionData>,
    pub(crate) shared: Rc<RefCell<Shared>>,
}

/// A cell being declared or queried.
#[derive(Clone)]
pub struct CellRef(pub(crate) Rc<RefCell<CellState>>);

/// A robot of a cell.
#[derive(Clone)]
pub struct RobotRef {
    pub(crate) cell: CellRef,
    pub(crate) name: String,
}

/// A free object of a cell.
#[derive(Clone)]
pub struct ObjectRef {
    pub(crate) cell: CellRef,
    pub(crate) name: String,
}

/// A static obstacle of a cell.
#[derive(Clone)]
pub struct ObstacleRef {
    pub(crate) cell: CellRef,
    pub(crate) name: String,
}

impl CellRef {
    pub(crate) fn declare(
        &self,
        f: impl FnOnce(&mut CellBuilder, &Shared) -> strata_core::Result<()>,
    ) -> Fallible<()> {
        let mut s = self.0.borrow_mut();
        let shared = s.shared.clone();
        let shared = shared.borrow();
        f(&mut s.builder, &shared).map_err(script_error)?;
        s.built = None;
        s.data = None;
        Ok(())
    }

    /// Run `f` on the assembled cell and its query buffers.
    pub(crate) fn query<R>(
        &self,
        f: impl FnOnce(&Cell, &mut CollisionData, &Rc<Vec<String>>) -> Fallible<R>,
    ) -> Fallible<R> {
        let mut s = self.0.borrow_mut();
        if s.built.is_none() {
            let cell = s.builder.build().map_err(script_error)?;
            let names = Rc::new(cell.model.q_names().to_vec());
            s.data = Some(cell.data());
            s.built = Some((Rc::new(cell), names));
        }
        let (cell, names) = s.built.clone().expect("assembled above");
        let data = s.data.as_mut().expect("assembled above");
        f(&cell, data, &names)
    }

    /// The assembled cell (for embedding and tests).
    pub fn cell(&self) -> Fallible<Rc<Cell>> {
        self.query(|_, _, _| Ok(()))?;
        Ok(self.0.borrow().built.as_ref().expect("assembled").0.clone())
    }
}

fn config(cell: &Cell, names: &Rc<Vec<String>>, q: DVector<f64>) -> Config {
    debug_assert_eq!(q.len(), cell.model.nq());
    Config {
        q,
        names: names.clone(),
    }
}

fn check_config(cell: &Cell, q: &Config) -> Fallible<()> {
    q.fits(cell)?;
    cell.model.check_configuration(&q.q).map_err(script_error)
}

fn full_from_array(cell: &Cell, a: &Array) -> Fallible<DVector<f64>> {
    let mut v = DVector::from_vec(numbers(a, "q")?);
    // Finite, of the cell's size, quaternions not zero: those typed or read back are
    // scaled to unit length.
    cell.model
        .normalize_configuration(&mut v)
        .map_err(script_error)?;
    Ok(v)
}

/// A robot's coordinates given as an array (in order) or a map (by joint name).
fn robot_values(cell: &Cell, robot: &str, values: &Dynamic) -> Fallible<Vec<f64>> {
    let info = cell.robot(robot).map_err(script_error)?;
    if let Some(a) = values.read_lock::<Array>() {
        return numbers(&a, &format!("configuration of `{robot}`"));
    }
    if let Some(m) = values.read_lock::<Map>() {
        let q0 = cell.robot_q(&cell.default_q, robot).map_err(script_error)?;
        let mut out = q0;
        for (k, v) in m.iter() {
            let i = info
                .q_names
                .iter()
                .position(|n| n == k.as_str())
                .ok_or_else(|| {
                    script_error(strata_core::Error::unknown(
                        "joint",
                        k,
                        info.q_names.iter().map(String::as_str),
                    ))
                })?;
            out[i] = number(v, k)?;
        }
        return Ok(out);
    }
    Err(script_error(format!(
        "configuration of `{robot}`: expected an array or a map of joint values, got {}",
        values.type_name()
    )))
}

fn frame_name(cell: &Cell, owner: &str, link: &str) -> Fallible<usize> {
    let full = format!("{owner}/{link}");
    cell.model
        .link_id(&full)
        .or_else(|_| cell.model.link_id(link))
        .map_err(|_| {
            let info = cell.robot(owner).ok();
            let known: Vec<&str> = info
                .map(|i| i.links.iter().map(String::as_str).collect())
                .unwrap_or_default();
            script_error(strata_core::Error::unknown("link", link, known))
        })
}

fn parse_frame(s: &str) -> Fallible<ReferenceFrame> {
    match s {
        "world" => Ok(ReferenceFrame::World),
        "local" => Ok(ReferenceFrame::Local),
        "local_world_aligned" => Ok(ReferenceFrame::LocalWorldAligned),
        other => Err(script_error(format!(
            "unknown Jacobian frame `{other}`: use \"world\", \"local\" or \"local_world_aligned\""
        ))),
    }
}

impl RobotRef {
    fn cell_q(&self, cell: &Cell, q: &Dynamic) -> Fallible<DVector<f64>> {
        if let Some(c) = q.read_lock::<Config>() {
            check_config(cell, &c)?;
            return Ok(c.q.clone());
        }
        let vals = robot_values(cell, &self.name, q)?;
        let mut full = cell.default_q.clone();
        cell.set_robot_q(&mut full, &self.name, &vals)
            .map_err(script_error)?;
        Ok(full)
    }

    fn jacobian(&self, link: &str, q: &Dynamic, frame: ReferenceFrame) -> Fallible<Matrix> {
        self.cell.query(|cell, data, _| {
            let q = self.cell_q(cell, q)?;
            let l = frame_name(cell, &self.name, link)?;
            let kin = &mut data.kinematics;
            forward_kinematics(&cell.model, kin, &q);
            frame_jacobian(&cell.model, kin, l, frame);
            let cols = &cell.robot(&self.name).map_err(script_error)?.v_indices;
            Ok(Matrix(DMatrix::from_fn(6, cols.len(), |r, c| {
                kin.jacobian[(r, cols[c])]
            })))
        })
    }
}

fn pose_of(d: &Dynamic, what: &str) -> Fallible<Isometry3<f64>> {
    d.read_lock::<Pose>()
        .map(|p| p.0)
        .ok_or_else(|| script_error(format!("{what}: expected a Pose, got {}", d.type_name())))
}

fn robot_options(
    m: &Map,
    files: &crate::sandbox::FileAccess,
) -> Fallible<(Base, Option<PathBuf>, UrdfOptions)> {
    let mut at = Isometry3::identity();
    let mut mobile = false;
    let mut srdf = None;
    let mut opts = urdf_options(files);
    for (k, v) in m {
        match k.as_str() {
            "base" => at = pose_of(v, "base")?,
            "mobile" => {
                mobile = v
                    .as_bool()
                    .map_err(|t| script_error(format!("mobile: expected true or false, got {t}")))?
            }
            "srdf" => srdf = Some(files.resolve(&v.to_string()).map_err(script_error)?),
            "packages" => {
                let pm = v.read_lock::<Map>().ok_or_else(|| {
                    script_error("packages: expected a map of package name to folder")
                })?;
                for (name, dir) in pm.iter() {
                    // Like every name a script gives: inside the allowed folders.
                    let dir = files
                        .resolve_dir(&dir.to_string())
                        .map_err(|e| script_error(format!("package `{name}`: {e}")))?;
                    opts.packages.push((name.to_string(), dir));
                }
            }
            other => {
                return Err(script_error(format!(
                    "unknown robot option `{other}`: use base, mobile, srdf, packages"
                )));
            }
        }
    }
    Ok((
        if mobile {
            Base::Planar(at)
        } else {
            Base::Fixed(at)
        },
        srdf,
        opts,
    ))
}

/// URDF options for a script: meshes only from the allowed folders.
fn urdf_options(files: &crate::sandbox::FileAccess) -> UrdfOptions {
    UrdfOptions {
        allowed_roots: Some(files.roots().to_vec()),
        ..UrdfOptions::default()
    }
}

/// An object from a rigid URDF, its handles and contacts from the SRDF given in `opts`
/// or, without one, from the SRDF beside the URDF.
fn add_urdf_object(
    c: &CellRef,
    name: &str,
    urdf: &str,
    pose: Isometry3<f64>,
    opts: &Map,
) -> Fallible<ObjectRef> {
    let files = c.0.borrow().shared.borrow().files.clone();
    let path = files.resolve(urdf).map_err(script_error)?;
    let mut srdf = None;
    let mut uo = urdf_options(&files);
    for (k, v) in opts {
        match k.as_str() {
            "srdf" => srdf = Some(files.resolve(&v.to_string()).map_err(script_error)?),
            "packages" => {
                let (_, _, o) = robot_options(&Map::from_iter([(k.clone(), v.clone())]), &files)?;
                uo = o;
            }
            other => {
                return Err(script_error(format!(
                    "unknown object option `{other}`: use srdf, packages"
                )))
            }
        }
    }
    // HPP's <handle> and <contact> tags, from the SRDF given or the one beside the URDF.
    c.declare(|b, _| {
        b.object_urdf(name, &path, pose, srdf.as_deref(), &uo)
            .map(|_| ())
    })?;
    Ok(ObjectRef {
        cell: c.clone(),
        name: name.to_string(),
    })
}

pub(super) fn register(reg: &mut Registry<'_>, shared: Rc<RefCell<Shared>>) {
    reg.engine()
        .register_type_with_name::<CellRef>("Cell")
        .register_type_with_name::<RobotRef>("Robot")
        .register_type_with_name::<ObjectRef>("Object")
        .register_type_with_name::<ObstacleRef>("Obstacle");

    reg.section("Cells");
    reg.doc("cell(name: string) -> Cell", "A new, empty robot cell.")
        .register_fn("cell", move |name: &str| {
            CellRef(Rc::new(RefCell::new(CellState {
                builder: CellBuilder::new(name),
                built: None,
                data: None,
                shared: shared.clone(),
            })))
        });
    let add_robot = |c: &CellRef, name: &str, urdf: &str, opts: &Map| -> Fallible<RobotRef> {
        let path =
            c.0.borrow()
                .shared
                .borrow()
                .files
                .resolve(urdf)
                .map_err(script_error)?;
        let (base, srdf, uo) = robot_options(opts, &c.0.borrow().shared.borrow().files)?;
        c.declare(|b, _| {
            b.robot(name, &path, base, &uo)?;
            if let Some(s) = &srdf {
                b.robot_srdf(name, s)?;
            }
            Ok(())
        })?;
        Ok(RobotRef {
            cell: c.clone(),
            name: name.to_string(),
        })
    };
    reg.doc("cell.robot(name: string, urdf: string) -> Robot", "Add the robot of a URDF file at the world origin; an SRDF beside it gives its allowed collisions.")
        .register_fn("robot", move |c: &mut CellRef, name: &str, urdf: &str| add_robot(c, name, urdf, &Map::new()));
    reg.doc(
        "cell.robot(name: string, urdf: string, options: map) -> Robot",
        "Add a robot with options: `base` (Pose), `mobile` (bool: planar base x, y, θ), `srdf` (file), `packages` (map of package folders).",
    )
    .register_fn("robot", move |c: &mut CellRef, name: &str, urdf: &str, opts: Map| add_robot(c, name, urdf, &opts));
    let add_object =
        |c: &CellRef, name: &str, shape: &Shape, at: Isometry3<f64>| -> Fallible<ObjectRef> {
            c.declare(|b, _| {
                b.object(name, vec![(shape.0.clone(), Isometry3::identity())], at)
                    .map(|_| ())
            })?;
            Ok(ObjectRef {
                cell: c.clone(),
                name: name.to_string(),
            })
        };
    reg.doc(
        "cell.object(name: string, shape: Shape) -> Object",
        "Add a free object (6-DoF) at the world origin.",
    )
    .register_fn("object", move |c: &mut CellRef, name: &str, s: Shape| {
        add_object(c, name, &s, Isometry3::identity())
    });
    reg.doc(
        "cell.object(name: string, shape: Shape, pose: Pose) -> Object",
        "Add a free object starting at `pose`.",
    )
    .register_fn(
        "object",
        move |c: &mut CellRef, name: &str, s: Shape, p: Pose| add_object(c, name, &s, p.0),
    );
    reg.doc(
        "cell.object(name: string, urdf: string, pose: Pose) -> Object",
        "Add a free object described by a rigid URDF (its shapes), starting at `pose`; an SRDF beside it declares its handles and contacts.",
    )
    .register_fn("object", |c: &mut CellRef, name: &str, urdf: &str, p: Pose| {
        add_urdf_object(c, name, urdf, p.0, &Map::new())
    });
    reg.doc(
        "cell.object(name: string, urdf: string, pose: Pose, options: map) -> Object",
        "Add a free object described by a rigid URDF, with options: `srdf` (file: its handles and contacts, instead of the SRDF beside the URDF), `packages` (map of package folders).",
    )
    .register_fn("object", |c: &mut CellRef, name: &str, urdf: &str, p: Pose, opts: Map| {
        add_urdf_object(c, name, urdf, p.0, &opts)
    });
    reg.doc(
        "cell.obstacle(name: string, shape: Shape, pose: Pose) -> Obstacle",
        "Add a static obstacle at `pose`.",
    )
    .register_fn(
        "obstacle",
        |c: &mut CellRef, name: &str, s: Shape, p: Pose| -> Fallible<ObstacleRef> {
            c.declare(|b, _| {
                b.obstacle(name, vec![(s.0.clone(), Isometry3::identity())], p.0)
                    .map(|_| ())
            })?;
            Ok(ObstacleRef {
                cell: c.clone(),
                name: name.to_string(),
            })
        },
    );
    reg.doc("cell.allow_collision(link_a: string, link_b: string)", "Never check these two links (full names, e.g. `ur5/wrist_3_link`, `box`) against each other.")
        .register_fn("allow_collision", |c: &mut CellRef, a: &str, b: &str| -> Fallible<()> {
            c.declare(|bld, _| {
                bld.allow_collision(a, b);
                Ok(())
            })
        });
    reg.doc(
        "cell.bounds(coordinate: string, lower: number, upper: number)",
        "Bound a coordinate for sampling, e.g. `box/root_joint/x`.",
    )
    .register_fn(
        "bounds",
        |c: &mut CellRef, name: &str, lo: Dynamic, hi: Dynamic| -> Fallible<()> {
            let (lo, hi) = (
                super::number_or_infinite(&lo, "lower")?,
                super::number_or_infinite(&hi, "upper")?,
            );
            c.declare(|bld, _| {
                bld.bounds(name, lo, hi);
                Ok(())
            })
        },
    );
    reg.doc("cell.config(parts: map) -> Config", "A cell configuration: robots by name (array or map of joint values), objects by name (Pose); the rest as declared.")
        .register_fn("config", |c: &mut CellRef, parts: Map| -> Fallible<Config> {
            c.query(|cell, _, names| {
                let mut q = cell.default_q.clone();
                for (k, v) in parts.iter() {
                    if cell.robot(k).is_ok() {
                        let vals = robot_values(cell, k, v)?;
                        cell.set_robot_q(&mut q, k, &vals).map_err(script_error)?;
                    } else if cell.object(k).is_ok() {
                        cell.set_object_pose(&mut q, k, &pose_of(v, k)?).map_err(script_error)?;
                    } else {
                        let known = cell.robots.iter().map(|r| r.name.as_str()).chain(cell.objects.iter().map(|o| o.name.as_str()));
                        return Err(script_error(strata_core::Error::unknown("robot or object", k, known)));
                    }
                }
                Ok(config(cell, names, q))
            })
        });
    reg.doc(
        "cell.config(q: array) -> Config",
        "A cell configuration from all its coordinates, in the order of `cell.q_names`.",
    )
    .register_fn("config", |c: &mut CellRef, a: Array| -> Fallible<Config> {
        c.query(|cell, _, names| Ok(config(cell, names, full_from_array(cell, &a)?)))
    });
    reg.doc(
        "cell.default_config() -> Config",
        "The configuration everything was declared in (robots at zero, clamped to their limits).",
    )
    .register_fn("default_config", |c: &mut CellRef| {
        c.query(|cell, _, names| Ok(config(cell, names, cell.default_q.clone())))
    });
    reg.doc(
        "cell.in_collision(q: Config) -> bool",
        "Whether any checked pair of bodies overlaps at q.",
    )
    .register_fn("in_collision", |c: &mut CellRef, q: Config| {
        c.query(|cell, data, _| {
            check_config(cell, &q)?;
            Ok(cell.checker.in_collision(&cell.model, data, &q.q))
        })
    });
    reg.doc(
        "cell.collisions(q: Config) -> array",
        "Every colliding pair at q, as maps `#{a: link, b: link}`.",
    )
    .register_fn("collisions", |c: &mut CellRef, q: Config| {
        c.query(|cell, data, _| {
            check_config(cell, &q)?;
            let mut contacts = cell.checker.collisions(&cell.model, data, &q.q, 0.0);
            // Several shapes of one link may touch; report each link pair once.
            contacts.dedup_by(|a, b| a.links == b.links);
            Ok(contacts
                .into_iter()
                .map(|ct| {
                    let mut m = Map::new();
                    m.insert("a".into(), ct.links.0.into());
                    m.insert("b".into(), ct.links.1.into());
                    Dynamic::from_map(m)
                })
                .collect::<Array>())
        })
    });
    reg.doc(
        "cell.distance(q: Config) -> float",
        "Smallest distance between checked pairs at q (m); 0 when in contact.",
    )
    .register_fn("distance", |c: &mut CellRef, q: Config| {
        c.query(|cell, data, _| {
            check_config(cell, &q)?;
            Ok(cell.checker.distance(&cell.model, data, &q.q).distance)
        })
    });
    reg.doc("cell.path_free(a: Config, b: Config) -> bool", "Whether the straight path from a to b is collision-free, with a guaranteed bound (no tunnelling).")
        .register_fn("path_free", |c: &mut CellRef, a: Config, b: Config| {
            c.query(|cell, data, _| {
                check_config(cell, &a)?;
                check_config(cell, &b)?;
                Ok(cell.checker.validate_path(&cell.model, &cell.space, data, &a.q, &b.q).is_free())
            })
        });
    reg.doc(
        "cell.sample(seed: int) -> Config",
        "A configuration drawn uniformly within the bounds; the same seed gives the same sample.",
    )
    .register_fn("sample", |c: &mut CellRef, seed: i64| {
        c.query(|cell, _, names| {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed as u64);
            Ok(config(
                cell,
                names,
                cell.space.sample(&mut rng).map_err(script_error)?,
            ))
        })
    });
    reg.doc(
        "cell.interpolate(a: Config, b: Config, s: number) -> Config",
        "The point at fraction s of the path from a to b (objects along SE(3)).",
    )
    .register_fn(
        "interpolate",
        |c: &mut CellRef, a: Config, b: Config, s: Dynamic| {
            let s = number(&s, "s")?;
            c.query(|cell, _, names| {
                check_config(cell, &a)?;
                check_config(cell, &b)?;
                Ok(config(cell, names, cell.space.interpolate(&a.q, &b.q, s)))
            })
        },
    );
    reg.doc(
        "cell.config_distance(a: Config, b: Config) -> float",
        "Distance between two configurations in the cell's metric.",
    )
    .register_fn(
        "config_distance",
        |c: &mut CellRef, a: Config, b: Config| {
            c.query(|cell, _, _| {
                check_config(cell, &a)?;
                check_config(cell, &b)?;
                Ok(cell.space.distance(&a.q, &b.q))
            })
        },
    );
    reg.doc(
        "cell.fk(link: string, q: Config) -> Pose",
        "World pose of a link given by its full cell name (`ur5/tool0`, `box`).",
    )
    .register_fn("fk", |c: &mut CellRef, link: &str, q: Config| {
        c.query(|cell, data, _| {
            check_config(cell, &q)?;
            let l = cell.model.link_id(link).map_err(script_error)?;
            forward_kinematics(&cell.model, &mut data.kinematics, &q.q);
            Ok(Pose(*data.kinematics.pose(l)))
        })
    });
    reg.doc(
        "cell.q_names: array",
        "Names of the cell's configuration coordinates, in order.",
    )
    .register_get("q_names", |c: &mut CellRef| {
        c.query(|_, _, names| {
            Ok(names
                .iter()
                .map(|n| Dynamic::from(n.clone()))
                .collect::<Array>())
        })
    });
    reg.doc("cell.links: array", "Names of every link in the cell.")
        .register_get("links", |c: &mut CellRef| {
            c.query(|cell, _, _| {
                Ok(cell
                    .model
                    .links()
                    .iter()
                    .map(|l| Dynamic::from(l.name.clone()))
                    .collect::<Array>())
            })
        });
    reg.doc("cell.nq: int", "Number of configuration coordinates.")
        .register_get("nq", |c: &mut CellRef| {
            c.query(|cell, _, _| Ok(cell.model.nq() as i64))
        });
    reg.doc("cell.nv: int", "Number of velocity coordinates.")
        .register_get("nv", |c: &mut CellRef| {
            c.query(|cell, _, _| Ok(cell.model.nv() as i64))
        });
    reg.doc("cell.name: string", "The cell's name.")
        .register_get("name", |c: &mut CellRef| c.0.borrow().builder_name());
    reg.doc(
        "cell.warnings: array",
        "Problems found while loading that did not stop it (missing meshes, ...).",
    )
    .register_get("warnings", |c: &mut CellRef| {
        c.query(|cell, _, _| {
            Ok(cell
                .model
                .warnings
                .iter()
                .map(|w| Dynamic::from(w.clone()))
                .collect::<Array>())
        })
    });
    reg.doc(
        "to_debug(cell: Cell) -> string",
        "`Cell(name)`, as inside arrays and maps.",
    )
    .register_fn("to_debug", |c: &mut CellRef| {
        format!("Cell({})", c.0.borrow().builder_name())
    });
    reg.doc("to_string(cell: Cell) -> string", "A summary: robots, objects, obstacles, coordinates, checked pairs.")
        .register_fn("to_string", |c: &mut CellRef| -> Fallible<String> {
            c.query(|cell, _, _| {
                Ok(format!(
                    "Cell `{}`: robots [{}], objects [{}], obstacles [{}]; nq = {}, nv = {}; {} collision pairs checked",
                    cell.name,
                    cell.robots.iter().map(|r| r.name.as_str()).collect::<Vec<_>>().join(", "),
                    cell.objects.iter().map(|r| r.name.as_str()).collect::<Vec<_>>().join(", "),
                    cell.obstacles.join(", "),
                    cell.model.nq(),
                    cell.model.nv(),
                    cell.checker.pairs().len()
                ))
            })
        });

    reg.section("Robots, objects, obstacles");
    reg.doc(
        "robot.fk(link: string, q: Config) -> Pose",
        "World pose of the robot's link (name without prefix) at the cell configuration q.",
    )
    .register_fn("fk", |r: &mut RobotRef, link: &str, q: Config| {
        robot_fk(r, link, &Dynamic::from(q))
    });
    reg.doc(
        "robot.fk(link: string, q: array) -> Pose",
        "World pose of the link with the robot's coordinates q (the rest of the cell as declared).",
    )
    .register_fn("fk", |r: &mut RobotRef, link: &str, q: Array| {
        robot_fk(r, link, &Dynamic::from_array(q))
    });
    reg.doc(
        "robot.jacobian(link: string, q: Config) -> Matrix",
        "6×dof Jacobian of the link: rows vx, vy, vz, wx, wy, wz in world axes at the link origin.",
    )
    .register_fn("jacobian", |r: &mut RobotRef, link: &str, q: Config| {
        r.jacobian(link, &Dynamic::from(q), ReferenceFrame::LocalWorldAligned)
    });
    reg.doc(
        "robot.jacobian(link: string, q: array) -> Matrix",
        "The same with the robot's coordinates.",
    )
    .register_fn("jacobian", |r: &mut RobotRef, link: &str, q: Array| {
        r.jacobian(
            link,
            &Dynamic::from_array(q),
            ReferenceFrame::LocalWorldAligned,
        )
    });
    reg.doc(
        "robot.jacobian(link: string, q: Config, frame: string) -> Matrix",
        "The Jacobian in frame \"world\" (spatial, at the world origin), \"local\" (body) or \"local_world_aligned\".",
    )
    .register_fn("jacobian", |r: &mut RobotRef, link: &str, q: Config, frame: &str| r.jacobian(link, &Dynamic::from(q), parse_frame(frame)?));
    reg.doc("robot.config(values: array) -> Config", "The declared cell configuration with this robot's coordinates set (in `robot.joints` order).")
        .register_fn("config", |r: &mut RobotRef, v: Array| robot_config(r, &Dynamic::from_array(v)));
    reg.doc(
        "robot.config(values: map) -> Config",
        "The same with joint values by name; unnamed joints stay as declared.",
    )
    .register_fn("config", |r: &mut RobotRef, v: Map| {
        robot_config(r, &Dynamic::from_map(v))
    });
    reg.doc(
        "robot.q(q: Config) -> array",
        "The robot's own coordinates in a cell configuration.",
    )
    .register_fn("q", |r: &mut RobotRef, q: Config| {
        r.cell.query(|cell, _, _| {
            check_config(cell, &q)?;
            Ok(to_array(cell.robot_q(&q.q, &r.name).map_err(script_error)?))
        })
    });
    reg.doc("robot.name: string", "The robot's name in the cell.")
        .register_get("name", |r: &mut RobotRef| r.name.clone());
    reg.doc(
        "robot.joints: array",
        "Names of the robot's coordinates, in order.",
    )
    .register_get("joints", |r: &mut RobotRef| robot_names(r, |i| &i.q_names));
    reg.doc(
        "robot.states: array",
        "Names of the robot's named configurations (its SRDF's `<group_state>`s).",
    )
    .register_get("states", |r: &mut RobotRef| {
        r.cell.query(|cell, _, _| {
            let info = cell.robot(&r.name).map_err(script_error)?;
            Ok(info
                .states
                .iter()
                .map(|(n, _)| Dynamic::from(n.clone()))
                .collect::<Array>())
        })
    });
    reg.doc(
        "robot.state(name: string) -> map",
        "A named configuration of the SRDF (`<group_state name=...>`, the values of every group of that name) as #{ joint: value }: give it to `robot.config` or `cell.config(#{ robot: ... })` as a start or goal.",
    )
    .register_fn("state", |r: &mut RobotRef, name: &str| -> Fallible<Map> {
        r.cell.query(|cell, _, _| {
            let info = cell.robot(&r.name).map_err(script_error)?;
            let (_, values) = info
                .states
                .iter()
                .find(|(n, _)| n == name)
                .ok_or_else(|| {
                    let e = strata_core::Error::unknown(
                        "named state",
                        name,
                        info.states.iter().map(|(n, _)| n.as_str()),
                    );
                    if info.states.is_empty() {
                        script_error(format!(
                            "robot `{}` has no named states: its SRDF has no <group_state>",
                            r.name
                        ))
                    } else {
                        script_error(format!("robot `{}`: {e}", r.name))
                    }
                })?;
            let mut m = Map::new();
            for (joint, v) in values {
                if !info.q_names.contains(joint) {
                    return Err(script_error(format!(
                        "state `{name}` of robot `{}` sets joint `{joint}`, which is not one of its coordinates ({})",
                        r.name,
                        info.q_names.join(", ")
                    )));
                }
                m.insert(joint.as_str().into(), Dynamic::from(*v));
            }
            Ok(m)
        })
    });
    reg.doc("robot.links: array", "Names of the robot's links.")
        .register_get("links", |r: &mut RobotRef| robot_names(r, |i| &i.links));
    reg.doc("robot.dof: int", "Number of the robot's coordinates.")
        .register_get("dof", |r: &mut RobotRef| {
            r.cell.query(|cell, _, _| {
                Ok(cell.robot(&r.name).map_err(script_error)?.q_indices.len() as i64)
            })
        });
    reg.doc(
        "robot.lower: array",
        "Lower position limits of the robot's coordinates.",
    )
    .register_get("lower", |r: &mut RobotRef| robot_limits(r, false));
    reg.doc(
        "robot.upper: array",
        "Upper position limits of the robot's coordinates.",
    )
    .register_get("upper", |r: &mut RobotRef| robot_limits(r, true));
    reg.doc(
        "to_string(robot: Robot) -> string",
        "A summary: name, file, coordinates, links, grippers.",
    )
    .register_fn("to_string", |r: &mut RobotRef| -> Fallible<String> {
        let grippers = r.cell.parts_of(&r.name);
        r.cell.query(|cell, _, _| {
            let info = cell.robot(&r.name).map_err(script_error)?;
            Ok(format!(
                "Robot `{}`{} from {}: {} coordinates [{}], {} links [{}]{}",
                info.name,
                if info.mobile { " (mobile base)" } else { "" },
                info.source.display(),
                info.q_names.len(),
                info.q_names.join(", "),
                info.links.len(),
                info.links.join(", "),
                grippers
            ))
        })
    });
    reg.doc(
        "to_debug(robot: Robot) -> string",
        "`Robot(name)`, as inside arrays and maps.",
    )
    .register_fn("to_debug", |r: &mut RobotRef| format!("Robot({})", r.name));
    reg.doc(
        "object.pose(q: Config) -> Pose",
        "The object's pose in a cell configuration.",
    )
    .register_fn("pose", |o: &mut ObjectRef, q: Config| {
        o.cell.query(|cell, _, _| {
            check_config(cell, &q)?;
            Ok(Pose(cell.object_pose(&q.q, &o.name).map_err(script_error)?))
        })
    });
    reg.doc(
        "object.upright(tolerance: number) -> Object",
        "Keep the object upright whenever a gripper holds it: its z axis within `tolerance` rad ([0, π/2]) of the world's z axis, on every motion of a plan (a cup of liquid, a tray).",
    )
    .register_fn("upright", |o: &mut ObjectRef, tol: Dynamic| -> Fallible<ObjectRef> {
        let tol = number(&tol, "upright tolerance")?;
        let name = o.name.clone();
        o.cell.declare(|b, _| b.upright(&name, tol).map(|_| ()))?;
        Ok(o.clone())
    });
    reg.doc(
        "object.name: string",
        "The object's name (also its link's name).",
    )
    .register_get("name", |o: &mut ObjectRef| o.name.clone());
    reg.doc(
        "to_string(object: Object) -> string",
        "A summary: name, handles, contact surfaces.",
    )
    .register_fn("to_string", |o: &mut ObjectRef| {
        format!("Object `{}`{}", o.name, o.cell.parts_of(&o.name))
    });
    reg.doc(
        "to_debug(object: Object) -> string",
        "`Object(name)`, as inside arrays and maps.",
    )
    .register_fn("to_debug", |o: &mut ObjectRef| {
        format!("Object({})", o.name)
    });
    reg.doc(
        "obstacle.name: string",
        "The obstacle's name (also its link's name).",
    )
    .register_get("name", |o: &mut ObstacleRef| o.name.clone());
    reg.doc(
        "to_string(obstacle: Obstacle) -> string",
        "A summary: name, handles, contact surfaces.",
    )
    .register_fn("to_string", |o: &mut ObstacleRef| {
        format!("Obstacle `{}`{}", o.name, o.cell.parts_of(&o.name))
    });
    reg.doc(
        "to_debug(obstacle: Obstacle) -> string",
        "`Obstacle(name)`, as inside arrays and maps.",
    )
    .register_fn("to_debug", |o: &mut ObstacleRef| {
        format!("Obstacle({})", o.name)
    });
}

impl CellRef {
    /// `; grippers [...]; handles [...]; contacts [...]` of the part called `owner`, the
    /// lists that are not empty.
    fn parts_of(&self, owner: &str) -> String {
        let s = self.0.borrow();
        let prefix = format!("{owner}/");
        let mine = |names: Vec<&str>| -> Vec<String> {
            names
                .into_iter()
                .filter(|n| n.starts_with(&prefix))
                .map(String::from)
                .collect()
        };
        let b = &s.builder;
        let lists = [
            ("grippers", mine(b.gripper_names())),
            ("handles", mine(b.handle_names())),
            ("contacts", mine(b.contact_names())),
        ];
        lists
            .iter()
            .filter(|(_, l)| !l.is_empty())
            .map(|(k, l)| format!("; {k} [{}]", l.join(", ")))
            .collect()
    }
}

impl CellState {
    fn builder_name(&self) -> String {
        self.built
            .as_ref()
            .map(|(c, _)| c.name.clone())
            .unwrap_or_else(|| self.builder.name().to_string())
    }
}

/// The robot's lower or upper position limits, as a script array.
fn robot_limits(r: &RobotRef, upper: bool) -> Fallible<Array> {
    r.cell.query(|cell, _, _| {
        let bound = if upper {
            &cell.space.upper
        } else {
            &cell.space.lower
        };
        Ok(to_array(
            cell.robot(&r.name)
                .map_err(script_error)?
                .q_indices
                .iter()
                .map(|&i| bound[i]),
        ))
    })
}

/// A list of names of the robot's, as a script array.
fn robot_names(
    r: &RobotRef,
    pick: impl Fn(&strata_core::cell::RobotInfo) -> &Vec<String>,
) -> Fallible<Array> {
    r.cell.query(|cell, _, _| {
        let info = cell.robot(&r.name).map_err(script_error)?;
        Ok(pick(info)
            .iter()
            .map(|n| Dynamic::from(n.clone()))
            .collect())
    })
}

fn robot_fk(r: &RobotRef, link: &str, q: &Dynamic) -> Fallible<Pose> {
    r.cell.query(|cell, data, _| {
        let q = r.cell_q(cell, q)?;
        let l = frame_name(cell, &r.name, link)?;
        forward_kinematics(&cell.model, &mut data.kinematics, &q);
        Ok(Pose(*data.kinematics.pose(l)))
    })
}

fn robot_config(r: &RobotRef, v: &Dynamic) -> Fallible<Config> {
    r.cell.query(|cell, _, names| {
        let q = r.cell_q(cell, v)?;
        cell.model.check_configuration(&q).map_err(script_error)?;
        Ok(config(cell, names, q))
    })
}
