//! Collecting a graph file's problems, each at its line and column, and the small checks
//! on names that every part of validation shares.

use std::path::Path;

use crate::error::{Diagnostic, GraphError, LineIndex, Location};

/// The problems found so far in one file (or in the overrides given with it).
pub(crate) struct Ctx<'a> {
    path: &'a Path,
    pub(crate) index: LineIndex<'a>,
    pub(crate) diags: Vec<(usize, Diagnostic)>,
}

impl<'a> Ctx<'a> {
    pub(crate) fn new(path: &'a Path, text: &'a str) -> Self {
        Ctx {
            path,
            index: LineIndex::new(text),
            diags: Vec::new(),
        }
    }

    /// A problem at byte `offset` of the file.
    pub(crate) fn at(&mut self, offset: usize, message: String) {
        let (line, column) = self.index.position(offset);
        let location = Location::File {
            path: self.path.to_path_buf(),
            line,
            column,
        };
        self.diags.push((offset, Diagnostic { location, message }));
    }

    /// A problem with the override `arg`.
    pub(crate) fn arg(&mut self, arg: &str, message: String) {
        let location = Location::Override {
            arg: arg.to_string(),
        };
        self.diags
            .push((usize::MAX, Diagnostic { location, message }));
    }
}

/// Every problem found, in file order (overrides last).
pub(crate) fn finish(mut ctx: Ctx<'_>) -> GraphError {
    ctx.diags.sort_by_key(|(o, _)| *o);
    GraphError {
        diagnostics: ctx.diags.into_iter().map(|(_, d)| d).collect(),
    }
}

/// A node or host name: a letter, then letters, digits, `_` or `-`.
pub(crate) fn valid_id(id: &str) -> bool {
    let mut chars = id.chars();
    chars.next().is_some_and(|c| c.is_ascii_alphabetic())
        && chars.all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
}

/// `"; did you mean \"x\"?"` when a candidate is close enough, else empty.
pub(crate) fn did_you_mean<'a>(word: &str, candidates: impl Iterator<Item = &'a str>) -> String {
    let best = candidates
        .map(|c| (strsim::jaro_winkler(word, c), c))
        .filter(|(s, c)| {
            *s > 0.8 || strsim::osa_distance(word, c) <= (word.chars().count() / 3).max(1)
        })
        .max_by(|a, b| a.0.total_cmp(&b.0));
    match best {
        Some((_, c)) => format!("; did you mean \"{c}\"?"),
        None => String::new(),
    }
}
