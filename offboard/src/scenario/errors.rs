//! What is wrong with a scenario: [`ScenarioError`] naming the file, the field (dotted path)
//! and the value, and the translation of a TOML error into one (file:line:column and the
//! field path at the error's position).

use std::fmt;
use std::path::{Path, PathBuf};

/// A scenario that cannot be used, with where and why.
#[derive(Debug, Clone, PartialEq)]
pub enum ScenarioError {
    /// The file could not be read.
    Io {
        /// The file.
        file: PathBuf,
        /// The I/O error, in words.
        reason: String,
    },
    /// TOML syntax or a field of the wrong type / unknown name (stage 1).
    Parse {
        /// The file.
        file: PathBuf,
        /// Line of the error (1-based).
        line: usize,
        /// Column (1-based).
        column: usize,
        /// Dotted path of the field.
        field: String,
        /// What is wrong.
        reason: String,
    },
    /// A well-formed file with a value that does not make sense (stage 2).
    Invalid {
        /// The file.
        file: PathBuf,
        /// Dotted path of the field.
        field: String,
        /// The offending value, as text.
        value: String,
        /// What is wrong.
        reason: String,
    },
}

impl ScenarioError {
    /// The dotted path of the offending field (empty for I/O errors).
    pub fn field(&self) -> &str {
        match self {
            ScenarioError::Io { .. } => "",
            ScenarioError::Parse { field, .. } | ScenarioError::Invalid { field, .. } => field,
        }
    }
}

impl fmt::Display for ScenarioError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ScenarioError::Io { file, reason } => {
                write!(f, "{}: cannot read scenario: {reason}", file.display())
            }
            ScenarioError::Parse {
                file,
                line,
                column,
                field,
                reason,
            } => {
                write!(f, "{}:{line}:{column}: ", file.display())?;
                if !field.is_empty() {
                    write!(f, "field `{field}`: ")?;
                }
                write!(f, "{reason}")
            }
            ScenarioError::Invalid {
                file,
                field,
                value,
                reason,
            } => {
                write!(f, "{}: field `{field}` = {value}: {reason}", file.display())
            }
        }
    }
}

impl std::error::Error for ScenarioError {}

/// Turn a toml error into file:line:col, the dotted field path and the message.
pub(super) fn toml_error(src: &str, file: &Path, e: &toml::de::Error) -> ScenarioError {
    let start = e.span().map(|s| s.start).unwrap_or(0).min(src.len());
    let (line, column) = line_col(src, start);
    ScenarioError::Parse {
        file: file.to_path_buf(),
        line,
        column,
        field: field_path_at(src, start),
        reason: e.message().trim().to_string(),
    }
}

fn line_col(src: &str, offset: usize) -> (usize, usize) {
    let before = &src[..offset];
    let line = before.matches('\n').count() + 1;
    let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    (line, column)
}

/// Best-effort dotted path of the key at `offset`: the enclosing `[table]` / `[[array]]`
/// header (array-of-tables entries indexed from 0) plus the key of the line.
fn field_path_at(src: &str, offset: usize) -> String {
    let mut header = String::new();
    let mut counts: Vec<(String, usize)> = Vec::new();
    let mut pos = 0;
    let mut key = String::new();
    for line in src.split_inclusive('\n') {
        let end = pos + line.len();
        let t = line.trim();
        if let Some(name) = t.strip_prefix("[[").and_then(|r| r.split("]]").next()) {
            let name = name.trim().to_string();
            let k = match counts.iter_mut().find(|(n, _)| *n == name) {
                Some((_, c)) => {
                    *c += 1;
                    *c
                }
                None => {
                    counts.push((name.clone(), 0));
                    0
                }
            };
            header = format!("{name}[{k}]");
        } else if let Some(name) = t.strip_prefix('[').and_then(|r| r.split(']').next()) {
            let name = name.trim();
            // A sub-table of the latest array entry keeps its index: [phases.offsets].
            header = match counts
                .iter()
                .find(|(n, _)| name.starts_with(&format!("{n}.")))
            {
                Some((n, c)) => format!("{n}[{c}]{}", &name[n.len()..]),
                None => name.to_string(),
            };
        }
        if offset < end || end == src.len() {
            if !t.starts_with('[') {
                if let Some((k, _)) = t.split_once('=') {
                    key = k.trim().to_string();
                }
            }
            break;
        }
        pos = end;
    }
    match (header.is_empty(), key.is_empty()) {
        (true, _) => key,
        (false, true) => header,
        (false, false) => format!("{header}.{key}"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn field_path_follows_array_of_tables() {
        let src = "name = \"a\"\n[[phases]]\nstart_s = 0\n[[phases]]\nstart_s = 1\nofsets = 3\n";
        let at = src.find("ofsets").unwrap();
        assert_eq!(field_path_at(src, at), "phases[1].ofsets");
        let src = "[graph]\nkind = \"path\"\nfoo = 1\n";
        assert_eq!(field_path_at(src, src.find("foo").unwrap()), "graph.foo");
    }
}
