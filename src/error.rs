//! Input errors that point at a place in a file.
//!
//! Every user-facing file (world, robot URDF, robot TOML, images) reports problems as a
//! [`FileError`]: the file, a line and column where one is known, the field, and what to do.

use std::fmt;
use std::ops::Range;
use std::path::{Path, PathBuf};

/// A problem in one input file.
#[derive(Debug, Clone, PartialEq)]
pub struct FileError {
    /// The file the problem is in.
    pub file: PathBuf,
    /// 1-based line and column, when the problem has a place in the text.
    pub line: Option<(usize, usize)>,
    /// The field, as a dotted path (`factory.boxes[2].size`), when the problem is in one field.
    pub field: Option<String>,
    /// What is wrong, and where possible how to fix it.
    pub message: String,
}

impl FileError {
    /// A problem in `file` with no place or field yet.
    pub fn new(file: &Path, message: impl Into<String>) -> Self {
        Self {
            file: file.to_path_buf(),
            line: None,
            field: None,
            message: message.into(),
        }
    }

    /// Set the 1-based (line, column) of the problem.
    pub fn at(mut self, line_col: Option<(usize, usize)>) -> Self {
        self.line = line_col;
        self
    }

    /// Set the dotted path of the field the problem is in.
    pub fn field(mut self, field: impl Into<String>) -> Self {
        self.field = Some(field.into());
        self
    }
}

impl fmt::Display for FileError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.file.display())?;
        if let Some((l, c)) = self.line {
            write!(f, ":{l}:{c}")?;
        }
        write!(f, ": ")?;
        if let Some(field) = &self.field {
            write!(f, "field `{field}`: ")?;
        }
        write!(f, "{}", self.message)
    }
}

impl std::error::Error for FileError {}

/// 1-based (line, column) of the line that sets `key` in the table that starts at byte
/// `within.start` of `text` (up to the next table header), or of that start if the key is not
/// written there (a default, or a whole-table problem).
pub fn key_line_col(text: &str, within: Range<usize>, key: &str) -> (usize, usize) {
    let start = within.start.min(text.len());
    let mut pos = start;
    for (n, line) in text[start..].split_inclusive('\n').enumerate() {
        let t = line.trim_start();
        if n > 0 && t.starts_with('[') {
            break;
        }
        if let Some(rest) = t.strip_prefix(key)
            && rest.trim_start().starts_with('=')
        {
            return line_col(text, pos + (line.len() - t.len()));
        }
        pos += line.len();
    }
    line_col(text, start)
}

/// 1-based (line, column) of a byte offset in `text`.
pub fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let offset = offset.min(text.len());
    let before = &text[..offset];
    let line = before.matches('\n').count() + 1;
    let col = before.rfind('\n').map_or(before.chars().count(), |nl| {
        before[nl + 1..].chars().count()
    }) + 1;
    (line, col)
}

/// The TOML table path (`factory.boxes[2]`) that encloses byte `offset`, found from the headers
/// above it. Array-of-tables entries are numbered from 0 as in the field paths we print.
pub fn toml_table_at(text: &str, offset: usize) -> Option<String> {
    let mut counts: Vec<(String, usize)> = Vec::new();
    let mut current: Option<String> = None;
    let mut pos = 0usize;
    for line in text.split_inclusive('\n') {
        if pos > offset {
            break;
        }
        pos += line.len();
        let t = line.trim();
        if let Some(rest) = t.strip_prefix("[[") {
            if let Some(name) = rest.split("]]").next() {
                let name = name.trim().to_string();
                let idx = match counts.iter_mut().find(|(n, _)| *n == name) {
                    Some((_, c)) => {
                        *c += 1;
                        *c - 1
                    }
                    None => {
                        counts.push((name.clone(), 1));
                        0
                    }
                };
                current = Some(format!("{name}[{idx}]"));
            }
        } else if let Some(rest) = t.strip_prefix('[')
            && let Some(name) = rest.split(']').next()
        {
            current = Some(name.trim().to_string());
        }
    }
    current
}

/// Turn a `toml` deserialisation error into a [`FileError`] with line, column and field.
pub fn from_toml(file: &Path, text: &str, err: &toml::de::Error) -> FileError {
    let span: Option<Range<usize>> = err.span();
    let mut e = FileError::new(file, err.message().trim().to_string());
    if let Some(span) = span {
        e = e.at(Some(line_col(text, span.start)));
        let is_key = |k: &str| {
            !k.is_empty()
                && k.chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
        };
        // The span covers a key (unknown field) or a value (wrong type): in the second case the
        // key is what stands before `=` on the value's line.
        let key = text
            .get(span.clone())
            .map(str::trim)
            .filter(|k| is_key(k))
            .map(str::to_string)
            .or_else(|| {
                if err.message().contains("missing field") {
                    return None;
                }
                let line_start = text[..span.start].rfind('\n').map_or(0, |i| i + 1);
                let line = text[line_start..].lines().next().unwrap_or("");
                let (k, _) = line.split_once('=')?;
                let k = k.trim();
                is_key(k).then(|| k.to_string())
            });
        let table = toml_table_at(text, span.start);
        let field = match (table, key) {
            (Some(t), Some(k)) if t == k || t.ends_with(&format!(".{k}")) => Some(t),
            (Some(t), Some(k)) => Some(format!("{t}.{k}")),
            (Some(t), None) => Some(t),
            (None, Some(k)) => Some(k),
            (None, None) => None,
        };
        if let Some(f) = field {
            e = e.field(f);
        }
    }
    e
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn line_and_column() {
        let t = "a\nbc\ndef";
        assert_eq!(line_col(t, 0), (1, 1));
        assert_eq!(line_col(t, 3), (2, 2));
        assert_eq!(line_col(t, 5), (3, 1));
    }

    #[test]
    fn table_paths() {
        let t = "[a]\nx=1\n[[b.c]]\ny=1\n[[b.c]]\nz=2\n";
        assert_eq!(toml_table_at(t, 5).as_deref(), Some("a"));
        let z = t.find("z=").unwrap_or(0);
        assert_eq!(toml_table_at(t, z).as_deref(), Some("b.c[1]"));
    }
}
