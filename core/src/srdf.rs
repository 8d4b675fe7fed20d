//! Reading SRDF semantic descriptions: MoveIt's `<disable_collisions>` pairs.

use crate::collision::AllowedCollisions;
use crate::{Error, Result};
use std::path::Path;

/// The parts of an SRDF the engine uses.
#[derive(Debug, Clone, Default)]
pub struct Srdf {
    /// `(link1, link2, reason)` of every `<disable_collisions>`.
    pub disabled: Vec<(String, String, String)>,
}

impl Srdf {
    /// Read an SRDF file.
    pub fn from_file(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|source| Error::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse(&text, path)
    }

    /// Parse SRDF text; `path` names it in errors.
    pub fn parse(text: &str, path: &Path) -> Result<Self> {
        let doc = roxmltree::Document::parse(text).map_err(|e| Error::Description {
            path: path.to_path_buf(),
            line: e.pos().row,
            message: format!("malformed XML: {e}"),
        })?;
        let mut out = Srdf::default();
        for n in doc
            .root_element()
            .children()
            .filter(|n| n.has_tag_name("disable_collisions"))
        {
            let get = |a: &str| {
                n.attribute(a)
                    .map(str::to_string)
                    .ok_or_else(|| Error::Description {
                        path: path.to_path_buf(),
                        line: doc.text_pos_at(n.range().start).row,
                        message: format!("<disable_collisions> needs the attribute `{a}`"),
                    })
            };
            out.disabled.push((
                get("link1")?,
                get("link2")?,
                n.attribute("reason").unwrap_or("").to_string(),
            ));
        }
        Ok(out)
    }

    /// Add the disabled pairs to `allowed`, link names prefixed with `prefix`.
    pub fn allow_into(&self, allowed: &mut AllowedCollisions, prefix: &str) {
        for (a, b, _) in &self.disabled {
            allowed.allow(&format!("{prefix}{a}"), &format!("{prefix}{b}"));
        }
    }
}
