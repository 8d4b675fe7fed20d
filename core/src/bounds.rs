//! The allowed range of every numeric option and input: planning options, execution
//! options, simulator faults, cameras and plan files. Each range is checked where the
//! value enters the engine (the options' `validate`, [`crate::plan::Plan::validate`],
//! [`crate::exec::Simulator::new`]) and by the DSL when a script gives it, so that a bad
//! value is an [`Error::OutOfRange`] naming the option, never a NaN, an infinite duration
//! or a loop that does not end. Robot descriptions and models have bounds of their own
//! (sizes of files and of XML, magnitudes of origins, limits and mimics, numbers of
//! links), each far past any real cell and well short of where arithmetic or memory would
//! break. The book's reliability page lists them.

use crate::{Error, Result};
use std::io::Read;
use std::path::Path;

/// An interval of allowed values with its unit, printed as `[0, 60] s` or `(0, 1] m`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Range {
    /// Smallest allowed value (or infimum when `min_open`).
    pub min: f64,
    /// Largest allowed value.
    pub max: f64,
    /// Whether `min` itself is excluded.
    pub min_open: bool,
    /// Unit, for messages (`s`, `m`, `Hz`, `px`, or empty).
    pub unit: &'static str,
}

impl Range {
    /// `[min, max]`.
    pub const fn closed(min: f64, max: f64, unit: &'static str) -> Range {
        Range {
            min,
            max,
            min_open: false,
            unit,
        }
    }

    /// `(min, max]`.
    pub const fn above(min: f64, max: f64, unit: &'static str) -> Range {
        Range {
            min,
            max,
            min_open: true,
            unit,
        }
    }

    /// Whether `v` lies in the range (never for NaN or an infinity).
    pub fn contains(&self, v: f64) -> bool {
        let lower = if self.min_open {
            v > self.min
        } else {
            v >= self.min
        };
        lower && v <= self.max && v.is_finite()
    }

    /// `v`, or an [`Error::OutOfRange`] naming `what`.
    pub fn check(&self, what: &str, v: f64) -> Result<f64> {
        if self.contains(v) {
            Ok(v)
        } else {
            Err(Error::out_of_range(what, show(v), self))
        }
    }
}

impl std::fmt::Display for Range {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{}{}, {}]",
            if self.min_open { "(" } else { "[" },
            self.min,
            self.max
        )?;
        if !self.unit.is_empty() {
            write!(f, " {}", self.unit)?;
        }
        Ok(())
    }
}

/// `v` as a message shows it: plainly, or in exponent form when very large or small
/// (`1e308`, not 309 digits).
pub fn show(v: f64) -> String {
    if v.is_finite() && v != 0.0 && !(1e-6..1e15).contains(&v.abs()) {
        format!("{v:e}")
    } else {
        v.to_string()
    }
}

/// A finite number (any size), or an [`Error::OutOfRange`] naming `what`.
pub fn finite(what: &str, v: f64) -> Result<f64> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(Error::OutOfRange {
            what: what.to_string(),
            value: v.to_string(),
            allowed: "a finite number".into(),
        })
    }
}

// Planning (`SolveOptions`).

/// Wall-clock budget of the planner: up to a day.
pub const SOLVE_TIMEOUT: Range = Range::above(0.0, 86_400.0, "s");
/// Iteration budget of the RRT.
pub const SOLVE_ITERATIONS: Range = Range::closed(1.0, 1e8, "");
/// Shortcut attempts per segment.
pub const SOLVE_SHORTCUTS: Range = Range::closed(0.0, 1e6, "");
/// Acceleration limit of the timing: below 1e-3 a plan of a few radians lasts hours.
pub const SOLVE_ACCELERATION: Range = Range::closed(1e-3, 1e3, "rad/s² or m/s²");
/// Tolerance of an upright object's tilt: from exact to a quarter turn.
pub const UPRIGHT: Range = Range::closed(0.0, std::f64::consts::FRAC_PI_2, "rad");
/// Fraction of the URDF velocity limits the timing uses: below 1e-3, as for the
/// acceleration, a plan of a few radians lasts hours.
pub const SOLVE_VELOCITY_SCALE: Range = Range::closed(1e-3, 1.0, "");
/// Largest deviation of a corner's blend from the corner (0: no blends, a stop at every
/// waypoint); past 1 rad an arc leaves the path it replaces by more than a joint's
/// typical travel between waypoints.
pub const SOLVE_BLEND: Range = Range::closed(0.0, 1.0, "rad or m");
/// A seed given as a number (a script's numbers are exact up to 2^53).
pub const SEED: Range = Range::closed(0.0, 9_007_199_254_740_992.0, "");

// Execution (`ExecOptions`).

/// Position error below which a camera-measured task has converged.
pub const EXEC_THRESHOLD: Range = Range::above(0.0, 1.0, "m");
/// How long the error stays below the threshold.
pub const EXEC_DWELL: Range = Range::closed(0.0, 60.0, "s");
/// Longest wait for convergence after a segment's time.
pub const EXEC_SETTLE: Range = Range::closed(0.0, 60.0, "s");
/// Oldest measurement used.
pub const EXEC_MAX_AGE: Range = Range::above(0.0, 60.0, "s");
/// Oldest robot state accepted before the watchdog stops the robot.
pub const EXEC_WATCHDOG: Range = Range::above(0.0, 60.0, "s");
/// Age at which a camera measurement is stale.
pub const EXEC_STALE: Range = Range::above(0.0, 60.0, "s");
/// Damping parameters of the null-space solver.
pub const EXEC_DAMPING: Range = Range::closed(0.0, 1e3, "");

// The simulator (`Faults`, the control rate).

/// Control rate of the simulator.
pub const SIM_RATE: Range = Range::closed(1.0, 10_000.0, "Hz");
/// Control period of the simulator (the inverse of [`SIM_RATE`]).
pub const SIM_TIME_STEP: Range = Range::closed(1e-4, 1.0, "s");
/// Each component of the base localisation error `[dx, dy, dθ]`.
pub const SIM_BASE_ERROR: Range = Range::closed(-10.0, 10.0, "m or rad");
/// Each component of the slip at a grasp `[x, y, z, rx, ry, rz]`.
pub const SIM_SLIP: Range = Range::closed(-1.0, 1.0, "m or rad");
/// An encoder offset.
pub const SIM_JOINT_OFFSET: Range = Range::closed(-1.0, 1.0, "rad or m");
/// Each translation component of a joint origin error.
pub const SIM_ORIGIN_ERROR: Range = Range::closed(-1.0, 1.0, "m");
/// Pixel noise σ of tag corners.
pub const SIM_CAMERA_NOISE: Range = Range::closed(0.0, 100.0, "px");
/// Camera latency.
pub const SIM_LATENCY: Range = Range::closed(0.0, 10.0, "s");
/// Camera frame rate.
pub const SIM_CAMERA_RATE: Range = Range::above(0.0, 1_000.0, "Hz");
/// Probability that a camera frame is lost.
pub const SIM_DROP_RATE: Range = Range::closed(0.0, 1.0, "");
/// How long a relocalisation holds the robot still to measure.
pub const RELOCALISE_TIME: Range = Range::above(0.0, 60.0, "s");
/// How many times a run plans again after hand-backs.
pub const REPLAN_RETRIES: Range = Range::closed(0.0, 10.0, "");
/// Time the link to the robot is lost.
pub const SIM_LINK_LOST_AT: Range = Range::closed(0.0, 86_400.0, "s");

// Cameras.

/// Image width and height.
pub const CAMERA_PIXELS: Range = Range::closed(1.0, 16_384.0, "px");

// Grippers and handles.

/// Clearance of a gripper or a handle.
pub const CLEARANCE: Range = Range::closed(0.0, 1.0, "m");

// Plans.

/// Total duration of a plan: a day.
pub const PLAN_DURATION: Range = Range::closed(0.0, 86_400.0, "s");
/// Acceleration fraction of each piece of a plan's profile (accelerate for this fraction
/// of the piece's time, brake for as long: at most half).
pub const PLAN_FRACTION: Range = Range::closed(0.0, 0.5, "");
/// Blend of a plan's corner (the arc's reach along each piece); [`MAX_LENGTH`], and at
/// most half of each piece beside it (checked against the cell).
pub const PLAN_BLEND: Range = Range::closed(0.0, MAX_LENGTH, "rad or m");
/// Arc length along a segment's path at a timing knot: far past any path between joint
/// limits, short of where `s²` loses precision.
pub const PLAN_ARC_LENGTH: Range = Range::closed(0.0, 1e9, "rad or m");
/// Path speed `ṡ` at a timing knot.
pub const PLAN_PATH_SPEED: Range = Range::closed(0.0, 1e9, "rad/s or m/s");
/// How far past a joint limit a plan's waypoint may lie (rad or m).
pub const PLAN_LIMIT_TOLERANCE: f64 = 1e-9;
/// A quaternion shorter than this cannot be normalised.
pub const MIN_QUATERNION_NORM: f64 = 1e-6;

// Robot descriptions and models.

/// Largest robot description (URDF, SRDF) read, in bytes. The biggest URDFs in use
/// (humanoids with inline meshes) are a few MB.
pub const MAX_DESCRIPTION_BYTES: u64 = 64 << 20;
/// Deepest element nesting in a description. URDFs nest about six levels.
pub const MAX_XML_DEPTH: usize = 128;
/// Most attributes on one element (the XML reader checks duplicates pairwise).
pub const MAX_XML_ATTRIBUTES: usize = 256;
/// Most links in one model or cell.
pub const MAX_LINKS: usize = 10_000;
/// Most moving joints between the root and any link: each link keeps the list of the joints
/// that move it, so this bound keeps a model's memory linear in its links.
pub const MAX_CHAIN: usize = 512;
/// Largest distance (m) in a description: joint origins, shape sizes, positions.
pub const MAX_LENGTH: f64 = 1e4;
/// Largest joint limit magnitude (rad or m). Leave a limit out for none (URDF 1.2).
pub const MAX_LIMIT: f64 = 1e4;
/// Largest mimic multiplier magnitude.
pub const MAX_MIMIC_MULTIPLIER: f64 = 1e3;

/// Largest script (a `.rhai` file, an import, a REPL entry) read, in bytes. Rhai looks up
/// each new variable among those declared before it, so parsing grows with the square of
/// a script's declarations: this bound keeps the worst case to a few seconds. Real task
/// scripts are a few kB.
pub const MAX_SCRIPT_BYTES: u64 = 256 << 10;

/// Read a description file whole, refusing anything that is not a regular file (a device
/// such as `/dev/urandom` never ends) or is larger than [`MAX_DESCRIPTION_BYTES`].
pub fn read_description(path: &Path) -> Result<String> {
    read_text(path, MAX_DESCRIPTION_BYTES, "a description")
}

/// Read a text file whole: a regular file of at most `max` bytes, UTF-8 (`what` names
/// the kind of file in the error).
pub fn read_text(path: &Path, max: u64, what: &str) -> Result<String> {
    let io = |source| Error::Io {
        path: path.to_path_buf(),
        source,
    };
    let file = std::fs::File::open(path).map_err(io)?;
    let meta = file.metadata().map_err(io)?;
    if !meta.is_file() {
        return Err(Error::Description {
            path: path.to_path_buf(),
            line: 0,
            message: "not a regular file".into(),
        });
    }
    let mut bytes = Vec::new();
    file.take(max + 1).read_to_end(&mut bytes).map_err(io)?;
    if bytes.len() as u64 > max {
        return Err(Error::Description {
            path: path.to_path_buf(),
            line: 0,
            message: format!("larger than {} kB, the most {what} may be", max >> 10),
        });
    }
    String::from_utf8(bytes).map_err(|e| Error::Description {
        path: path.to_path_buf(),
        line: 0,
        message: format!("not UTF-8 text: {e}"),
    })
}

/// The first place where XML text goes past [`MAX_XML_DEPTH`] or [`MAX_XML_ATTRIBUTES`]:
/// its line and what is wrong. Every XML reader at hand (roxmltree's tokenizer, RustyXML
/// under urdf-rs) recurses per level and checks attributes pairwise, so the text is
/// scanned flat, in linear time, before any of them sees it.
pub fn xml_too_big(text: &str) -> Option<(u32, String)> {
    let b = text.as_bytes();
    let line_at = |i: usize| b[..i].iter().filter(|&&c| c == b'\n').count() as u32 + 1;
    let skip_to = |from: usize, end: &[u8]| {
        b[from..]
            .windows(end.len())
            .position(|w| w == end)
            .map_or(b.len(), |k| from + k + end.len())
    };
    let (mut i, mut depth) = (0, 0usize);
    while i < b.len() {
        if b[i] != b'<' {
            i += 1;
            continue;
        }
        let rest = &b[i..];
        if rest.starts_with(b"<!--") {
            i = skip_to(i, b"-->");
        } else if rest.starts_with(b"<![CDATA[") {
            i = skip_to(i, b"]]>");
        } else if rest.starts_with(b"<?") {
            i = skip_to(i, b"?>");
        } else if rest.starts_with(b"<!") {
            i = skip_to(i, b">");
        } else if rest.starts_with(b"</") {
            depth = depth.saturating_sub(1);
            i = skip_to(i, b">");
        } else {
            // A start tag: find its end outside quoted attribute values.
            let (mut j, mut quote, mut attributes) = (i + 1, None, 0usize);
            while j < b.len() {
                match (quote, b[j]) {
                    (None, b'"' | b'\'') => quote = Some(b[j]),
                    (Some(q), c) if c == q => quote = None,
                    (None, b'=') => attributes += 1,
                    (None, b'>') => break,
                    _ => {}
                }
                j += 1;
            }
            if attributes > MAX_XML_ATTRIBUTES {
                return Some((
                    line_at(i),
                    format!(
                        "an element with {attributes} attributes (at most {MAX_XML_ATTRIBUTES})"
                    ),
                ));
            }
            if j < b.len() && b[j - 1] != b'/' {
                depth += 1;
                if depth > MAX_XML_DEPTH {
                    return Some((
                        line_at(i),
                        format!("elements nested {depth} deep (at most {MAX_XML_DEPTH})"),
                    ));
                }
            }
            i = j + 1;
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_refuse_nan_infinities_and_their_open_ends() {
        assert!(SOLVE_TIMEOUT.contains(10.0) && SOLVE_TIMEOUT.contains(86_400.0));
        for v in [0.0, -1.0, f64::NAN, f64::INFINITY, 1e308] {
            assert!(!SOLVE_TIMEOUT.contains(v), "{v}");
        }
        assert!(EXEC_SETTLE.contains(0.0));
        let e = SOLVE_ACCELERATION.check("acceleration", 0.0).unwrap_err();
        assert_eq!(
            e.to_string(),
            "acceleration must be in [0.001, 1000] rad/s² or m/s², got 0"
        );
        assert_eq!(SIM_CAMERA_RATE.to_string(), "(0, 1000] Hz");
        assert!(finite("x", f64::NAN).is_err() && finite("x", 1e308).is_ok());
        assert_eq!(
            SIM_LATENCY.check("latency", 1e308).unwrap_err().to_string(),
            "latency must be in [0, 10] s, got 1e308"
        );
        assert_eq!(
            (show(1e9), show(-1e-9), show(0.5)),
            ("1000000000".into(), "-1e-9".into(), "0.5".into())
        );
    }
}
