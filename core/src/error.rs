//! The engine's one error type. Every variant says where the problem is (file and
//! element, name, index) and, where it helps, what to do.

use std::path::PathBuf;

/// A result with the engine's [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Everything that can go wrong in the engine, as values a person can act on.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A file could not be read.
    #[error("{}: cannot read file: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The operating system's reason.
        source: std::io::Error,
    },
    /// A robot description (URDF, SRDF, mesh) is malformed.
    #[error("{}:{line}: {message}", path.display())]
    Description {
        /// The file.
        path: PathBuf,
        /// 1-based line of the offending element (0 when unknown).
        line: u32,
        /// What is wrong, naming the element.
        message: String,
    },
    /// A xacro file (one that still uses xacro macros or substitutions) was given where a
    /// URDF is expected. A URDF that xacro generated and that only keeps the `xmlns:xacro`
    /// declaration is a plain URDF and loads.
    #[error("{}:{line}: this file uses xacro ({what}); run xacro first (`xacro {} > robot.urdf`) and load the URDF it prints", path.display(), path.display())]
    Xacro {
        /// The file.
        path: PathBuf,
        /// 1-based line of the first xacro construct.
        line: u32,
        /// What was found there (`<xacro:property>`, `${...}`, ...).
        what: String,
    },
    /// A kinematic tree is inconsistent (cycles, two roots, unknown parent, ...).
    #[error("model `{model}`: {message}")]
    Model {
        /// The model's name.
        model: String,
        /// What is wrong.
        message: String,
    },
    /// A name (link, joint, robot, object, ...) that does not exist.
    #[error("unknown {kind} `{name}`{}", hint(.candidates))]
    Unknown {
        /// What kind of thing was looked up.
        kind: &'static str,
        /// The name asked for.
        name: String,
        /// The closest existing names, best first.
        candidates: Vec<String>,
    },
    /// A vector has the wrong length.
    #[error("{what}: expected {expected} values, got {got}")]
    Dimension {
        /// What vector.
        what: String,
        /// The length it must have.
        expected: usize,
        /// The length it has.
        got: usize,
    },
    /// A parameter is out of its domain (a negative size, a NaN, an unbounded sample...).
    #[error("{0}")]
    Invalid(String),
    /// Two things of one kind share a name (or an id) that must be unique.
    #[error("{kind} `{name}` is declared twice")]
    Duplicate {
        /// What kind of thing (`tag`, `task`, `state`, a part of the cell).
        kind: &'static str,
        /// The name (or id) given twice.
        name: String,
    },
    /// A constraint graph that cannot be built, or cannot be used as asked: an edge
    /// without its reverse, a state with no way back, a handle no gripper may hold.
    #[error("graph: {0}")]
    Graph(String),
    /// A plan, or the controllers compiled for one, that does not fit what it is used
    /// with (another cell, another graph, another plan), or is not a plan at all.
    #[error("{0}")]
    PlanMismatch(String),
    /// A pose could not be estimated from a camera's pixels (degenerate or hidden
    /// corners, an unobservable pose): the measurement is to be skipped, not the run.
    #[error("{what}: {reason}")]
    Estimation {
        /// What was estimated: `tag pose`, `body pose`, `tag pose covariance`.
        what: &'static str,
        /// Why it could not be.
        reason: String,
    },
    /// A recording (an MCAP file) could not be created, written or finished.
    #[error("{}: {message}", path.display())]
    Record {
        /// The recording's file.
        path: PathBuf,
        /// What failed, with the operating system's or the MCAP writer's reason.
        message: String,
    },
    /// A file outside the folders a script may open (whether it exists or not).
    #[error("{}: access denied: it is outside the allowed folders ({}); scripts open files only under them, add one with `--path DIR`", path.display(), allowed)]
    AccessDenied {
        /// The file asked for.
        path: PathBuf,
        /// The allowed folders, listed.
        allowed: String,
    },
    /// A contact surface whose corners go clockwise seen from outside its body: the right-
    /// hand rule over them gives its normal, which then points into the body, and nothing
    /// can rest on it (or it on anything).
    #[error("the corners of contact `{contact}` go clockwise seen from outside (its normal points into `{link}`): list them counter-clockwise, or reverse them")]
    ContactInward {
        /// The contact surface.
        contact: String,
        /// The link whose shapes the normal points into.
        link: String,
    },
    /// A number outside its allowed range (an option, a field of a file, an argument).
    #[error("{what} must be in {allowed}, got {value}")]
    OutOfRange {
        /// What it is: the option, field or argument, and where.
        what: String,
        /// The value given.
        value: String,
        /// The allowed values, with their unit (`(0, 60] s`).
        allowed: String,
    },
}

fn hint(candidates: &[String]) -> String {
    if candidates.is_empty() {
        String::new()
    } else {
        format!(
            "; did you mean {}?",
            candidates
                .iter()
                .map(|c| format!("`{c}`"))
                .collect::<Vec<_>>()
                .join(" or ")
        )
    }
}

impl Error {
    /// An [`Error::OutOfRange`] for `what` = `value`, allowed in `allowed`.
    pub fn out_of_range(
        what: impl Into<String>,
        value: impl std::fmt::Display,
        allowed: impl std::fmt::Display,
    ) -> Self {
        Error::OutOfRange {
            what: what.into(),
            value: value.to_string(),
            allowed: allowed.to_string(),
        }
    }

    /// An [`Error::Unknown`] for `name`, with the up to three closest of `known` as hints.
    pub fn unknown<'a>(
        kind: &'static str,
        name: &str,
        known: impl IntoIterator<Item = &'a str>,
    ) -> Self {
        let limit = (name.len() / 2).max(2);
        // The distance is at least the difference in length: names that far off are no
        // hint, and are left out before the quadratic distance is computed (a script's
        // 100 000-character name against every link of a cell took seconds).
        let chars = name.chars().count();
        let mut scored: Vec<(usize, &str)> = known
            .into_iter()
            .filter(|k| k.chars().count().abs_diff(chars) <= limit)
            .map(|k| (edit_distance(name, k), k))
            .collect();
        scored.sort();
        // Overloads and repeated names are one suggestion.
        scored.dedup();
        let candidates = scored
            .into_iter()
            .filter(|(d, _)| *d <= limit)
            .take(3)
            .map(|(_, k)| k.to_string())
            .collect();
        Error::Unknown {
            kind,
            name: name.to_string(),
            candidates,
        }
    }
}

/// Levenshtein distance, for "did you mean" hints.
pub fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut row: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut prev = row[0];
        row[0] = i + 1;
        for (j, cb) in b.iter().enumerate() {
            let cur = row[j + 1];
            row[j + 1] = (prev + usize::from(ca != *cb)).min(row[j] + 1).min(cur + 1);
            prev = cur;
        }
    }
    row[b.len()]
}
