//! A small structural reader for RON text that knows where every field sits.
//!
//! serde gives us typed scenes but no positions for values that parse and then fail validation,
//! and `--set path=value` needs to edit a scene by field path. This module parses the *shape* of a
//! RON document (structs, tuples, lists, maps, scalars) with byte spans, so that:
//! - [`RonDoc::locate`] turns a field path (`params.k_adh`, `stages[1].steps`) into a line and
//!   column for error messages;
//! - [`RonDoc::path_at`] names the innermost field around a byte offset (for serde's errors);
//! - [`set_path`] rewrites the value at a path, inserting the field (and its parents) when the
//!   scene leaves it at its default.

use std::fmt::Write as _;

/// A byte span `[start, end)` into the document.
pub type Span = (usize, usize);

/// A parsed RON value with its span.
#[derive(Clone, Debug)]
pub struct Node {
    /// Span of the whole value, including a struct or variant name.
    pub span: Span,
    /// What the value is.
    pub kind: Kind,
}

/// The shape of a RON value.
#[derive(Clone, Debug)]
pub enum Kind {
    /// `Name(field: value, ...)` or `(field: value, ...)`; `open` is the offset just after `(`.
    Struct {
        /// Fields in order: name, span of the name, value.
        fields: Vec<(String, Span, Node)>,
        /// Offset just after the opening parenthesis.
        open: usize,
    },
    /// `Name(value, ...)`, `(value, ...)` or `[value, ...]`.
    Seq(Vec<Node>),
    /// `{ key: value, ... }`.
    Map(Vec<(Node, Node)>),
    /// A number, string, char, bool or unit variant.
    Scalar,
}

/// A RON document parsed for its structure.
#[derive(Clone, Debug)]
pub struct RonDoc<'a> {
    text: &'a str,
    /// The top-level value.
    pub root: Node,
}

/// One step of a field path.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Segment {
    /// `.name`
    Field(String),
    /// `[index]`
    Index(usize),
}

/// Why a `--set` path could not be parsed or set.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum PathError {
    /// No path at all.
    #[error("empty field path")]
    Empty,
    /// A `[` without its `]`.
    #[error("unclosed `[` in path `{0}`")]
    Unclosed(String),
    /// What is between `[` and `]` is not a number: the text in brackets, the whole path.
    #[error("`{0}` is not an index in path `{1}`")]
    Index(String, String),
    /// A segment is not a field name: the segment, the whole path.
    #[error("`{0}` is not a field name in path `{1}`")]
    Field(String, String),
    /// The scene text does not parse: 1-based line and column, and what is wrong.
    #[error("{0}:{1}: {2}")]
    Parse(usize, usize, String),
    /// The path leads through something that cannot take it (no such field, not a list, an
    /// index out of range, a list element to create).
    #[error("{0}")]
    Target(String),
}

/// Parses `a.b[2].c` into segments.
///
/// # Errors
/// The path is empty or malformed.
pub fn parse_path(path: &str) -> Result<Vec<Segment>, PathError> {
    let mut out = Vec::new();
    let mut rest = path.trim();
    if rest.is_empty() {
        return Err(PathError::Empty);
    }
    while !rest.is_empty() {
        if let Some(r) = rest.strip_prefix('[') {
            let close = r
                .find(']')
                .ok_or_else(|| PathError::Unclosed(path.into()))?;
            let idx = r[..close]
                .trim()
                .parse::<usize>()
                .map_err(|_| PathError::Index(r[..close].into(), path.into()))?;
            out.push(Segment::Index(idx));
            rest = &r[close + 1..];
        } else {
            let r = rest.strip_prefix('.').unwrap_or(rest);
            let end = r.find(['.', '[']).unwrap_or(r.len());
            let name = &r[..end];
            if name.is_empty() || !name.chars().all(|c| c.is_alphanumeric() || c == '_') {
                return Err(PathError::Field(name.into(), path.into()));
            }
            out.push(Segment::Field(name.to_string()));
            rest = &r[end..];
        }
    }
    Ok(out)
}

/// Formats segments back as a path.
#[must_use]
pub fn format_path(segments: &[Segment]) -> String {
    let mut s = String::new();
    for seg in segments {
        match seg {
            Segment::Field(f) if s.is_empty() => s.push_str(f),
            Segment::Field(f) => {
                let _ = write!(s, ".{f}");
            }
            Segment::Index(i) => {
                let _ = write!(s, "[{i}]");
            }
        }
    }
    s
}

impl<'a> RonDoc<'a> {
    /// Parses the structure of `text`.
    ///
    /// # Errors
    /// A message with the byte offset where the text stops looking like RON.
    pub fn parse(text: &'a str) -> Result<Self, (usize, String)> {
        let mut p = Parser {
            s: text.as_bytes(),
            i: 0,
        };
        p.skip_ws_and_attributes();
        let root = p.value()?;
        p.skip_ws();
        if p.i < p.s.len() {
            return Err((p.i, "unexpected text after the scene".into()));
        }
        Ok(Self { text, root })
    }

    /// 1-based line and column of a byte offset.
    #[must_use]
    pub fn line_col(&self, offset: usize) -> (usize, usize) {
        line_col(self.text, offset)
    }

    /// The node at `path`, if the document spells it out.
    #[must_use]
    pub fn node(&self, path: &[Segment]) -> Option<&Node> {
        let mut node = &self.root;
        for seg in path {
            node = child(node, seg)?;
        }
        Some(node)
    }

    /// Line and column of the value at `path`, or of its nearest spelled-out ancestor.
    #[must_use]
    pub fn locate(&self, path: &[Segment]) -> (usize, usize) {
        let mut node = &self.root;
        for seg in path {
            match child(node, seg) {
                Some(c) => node = c,
                None => break,
            }
        }
        self.line_col(node.span.0)
    }

    /// The innermost field path whose value contains byte `offset`.
    #[must_use]
    pub fn path_at(&self, offset: usize) -> Vec<Segment> {
        let mut path = Vec::new();
        let mut node = &self.root;
        'descend: loop {
            match &node.kind {
                Kind::Struct { fields, .. } => {
                    for (name, name_span, value) in fields {
                        if (name_span.0 <= offset && offset <= value.span.1)
                            || contains(value.span, offset)
                        {
                            path.push(Segment::Field(name.clone()));
                            node = value;
                            continue 'descend;
                        }
                    }
                }
                Kind::Seq(items) => {
                    for (k, item) in items.iter().enumerate() {
                        if contains(item.span, offset) {
                            path.push(Segment::Index(k));
                            node = item;
                            continue 'descend;
                        }
                    }
                }
                Kind::Map(_) | Kind::Scalar => {}
            }
            return path;
        }
    }
}

fn contains(span: Span, offset: usize) -> bool {
    span.0 <= offset && offset < span.1.max(span.0 + 1)
}

fn child<'n>(node: &'n Node, seg: &Segment) -> Option<&'n Node> {
    match (&node.kind, seg) {
        (Kind::Struct { fields, .. }, Segment::Field(f)) => {
            fields.iter().find(|(n, _, _)| n == f).map(|(_, _, v)| v)
        }
        (Kind::Seq(items), Segment::Index(i)) => items.get(*i),
        // A newtype wrapper such as `Some(x)` or `Variant(x)`: look through it.
        (Kind::Seq(items), Segment::Field(_)) if items.len() == 1 => child(&items[0], seg),
        _ => None,
    }
}

/// 1-based line and column (in characters) of byte `offset` in `text`.
#[must_use]
pub fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let mut offset = offset.min(text.len());
    while !text.is_char_boundary(offset) {
        offset -= 1;
    }
    let before = &text[..offset];
    let line = before.matches('\n').count() + 1;
    let col = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    (line, col)
}

/// Returns `text` with the value at `path` replaced by `value` (RON text). A field the document
/// leaves out is inserted into its struct, creating parent structs `name: (...)` as needed.
///
/// # Errors
/// The text does not parse, the path runs through a non-struct, or an index is out of range.
pub fn set_path(text: &str, path: &[Segment], value: &str) -> Result<String, PathError> {
    let doc = RonDoc::parse(text).map_err(|(at, message)| {
        let (line, column) = line_col(text, at);
        PathError::Parse(line, column, message)
    })?;
    let mut node = &doc.root;
    for (depth, seg) in path.iter().enumerate() {
        if let Some(c) = child(node, seg) {
            node = c;
            continue;
        }
        let here = format_path(&path[..depth]);
        let where_ = if here.is_empty() {
            "the scene".to_string()
        } else {
            format!("`{here}`")
        };
        // `()` (or `Name()`) parses as an empty tuple: it takes fields like an empty struct.
        let empty_parens = matches!(&node.kind, Kind::Seq(items) if items.is_empty())
            .then(|| {
                let s = &text[node.span.0..node.span.1];
                s.ends_with(')').then(|| s.find('(')).flatten()
            })
            .flatten()
            .map(|k| node.span.0 + k + 1);
        let as_struct = match (&node.kind, empty_parens) {
            (Kind::Struct { fields, open }, _) => Some((fields.is_empty(), *open)),
            (_, Some(open)) => Some((true, open)),
            _ => None,
        };
        return match (as_struct, &node.kind, seg) {
            (Some((no_fields, open)), _, Segment::Field(_)) => {
                // Build `a: (b: (c: value))` for the missing tail.
                let mut insert = value.to_string();
                for s in path[depth + 1..].iter().rev() {
                    match s {
                        Segment::Field(f) => insert = format!("({f}: {insert})"),
                        Segment::Index(_) => {
                            return Err(PathError::Target(format!(
                                "cannot create list element `{}`: {where_} has no such list",
                                format_path(path)
                            )));
                        }
                    }
                }
                let Segment::Field(f) = seg else {
                    unreachable!()
                };
                let sep = if no_fields { "" } else { ", " };
                let mut out = String::with_capacity(text.len() + insert.len() + 8);
                out.push_str(&text[..open]);
                let _ = write!(out, "{f}: {insert}{sep}");
                out.push_str(&text[open..]);
                Ok(out)
            }
            (_, Kind::Seq(items), Segment::Index(i)) => Err(PathError::Target(format!(
                "index {i} is out of range: {where_} has {} element(s)",
                items.len()
            ))),
            (_, _, Segment::Field(f)) => Err(PathError::Target(format!(
                "{where_} has no field `{f}` to set"
            ))),
            (_, _, Segment::Index(i)) => Err(PathError::Target(format!(
                "{where_} is not a list (index [{i}])"
            ))),
        };
    }
    let mut out = String::with_capacity(text.len() + value.len());
    out.push_str(&text[..node.span.0]);
    out.push_str(value);
    out.push_str(&text[node.span.1..]);
    Ok(out)
}

/// `text` without the struct field at `path` (its name, value and one separating comma);
/// `text` as it is when there is no such field.
///
/// # Errors
/// The text does not parse.
pub fn remove_field(text: &str, path: &[Segment]) -> Result<String, PathError> {
    let Some((Segment::Field(name), parent)) = path.split_last() else {
        return Ok(text.to_string());
    };
    let doc = RonDoc::parse(text).map_err(|(at, message)| {
        let (line, column) = line_col(text, at);
        PathError::Parse(line, column, message)
    })?;
    let Some(Node {
        kind: Kind::Struct { fields, .. },
        ..
    }) = doc.node(parent)
    else {
        return Ok(text.to_string());
    };
    let Some((_, name_span, value)) = fields.iter().find(|f| &f.0 == name) else {
        return Ok(text.to_string());
    };
    let b = text.as_bytes();
    let (mut start, mut end) = (name_span.0, value.span.1);
    let mut after = end;
    while after < b.len() && b[after].is_ascii_whitespace() {
        after += 1;
    }
    if after < b.len() && b[after] == b',' {
        // A comma after it goes with it, and the space up to the next field.
        end = after + 1;
        while end < b.len() && b[end].is_ascii_whitespace() {
            end += 1;
        }
    } else {
        // The last field: the comma before it goes instead.
        let mut before = start;
        while before > 0 && b[before - 1].is_ascii_whitespace() {
            before -= 1;
        }
        if before > 0 && b[before - 1] == b',' {
            start = before - 1;
        }
    }
    Ok(format!("{}{}", &text[..start], &text[end..]))
}

struct Parser<'s> {
    s: &'s [u8],
    i: usize,
}

type PResult<T> = Result<T, (usize, String)>;

impl Parser<'_> {
    fn peek(&self) -> Option<u8> {
        self.s.get(self.i).copied()
    }

    /// The unread text (empty past the end: escapes may step over it).
    fn rest(&self) -> &[u8] {
        &self.s[self.i.min(self.s.len())..]
    }

    fn skip_ws(&mut self) {
        loop {
            while self.peek().is_some_and(|c| c.is_ascii_whitespace()) {
                self.i += 1;
            }
            if self.rest().starts_with(b"//") {
                while self.peek().is_some_and(|c| c != b'\n') {
                    self.i += 1;
                }
            } else if self.rest().starts_with(b"/*") {
                let mut depth = 0usize;
                while self.i < self.s.len() {
                    if self.rest().starts_with(b"/*") {
                        depth += 1;
                        self.i += 2;
                    } else if self.rest().starts_with(b"*/") {
                        depth -= 1;
                        self.i += 2;
                        if depth == 0 {
                            break;
                        }
                    } else {
                        self.i += 1;
                    }
                }
            } else {
                return;
            }
        }
    }

    fn skip_ws_and_attributes(&mut self) {
        loop {
            self.skip_ws();
            if self.rest().starts_with(b"#!") {
                while self.peek().is_some_and(|c| c != b']') {
                    self.i += 1;
                }
                self.i += 1;
            } else {
                return;
            }
        }
    }

    fn ident(&mut self) -> Option<Span> {
        let start = self.i;
        if self.rest().starts_with(b"r#") {
            self.i += 2;
        }
        while self
            .peek()
            .is_some_and(|c| c.is_ascii_alphanumeric() || c == b'_')
        {
            self.i += 1;
        }
        if self.i == start || self.s[start].is_ascii_digit() {
            self.i = start;
            None
        } else {
            Some((start, self.i))
        }
    }

    fn expect(&mut self, c: u8) -> PResult<()> {
        self.skip_ws();
        if self.peek() == Some(c) {
            self.i += 1;
            Ok(())
        } else {
            Err((self.i, format!("expected `{}`", c as char)))
        }
    }

    fn value(&mut self) -> PResult<Node> {
        self.skip_ws();
        let start = self.i;
        match self.peek() {
            None => Err((self.i, "unexpected end of text".into())),
            Some(b'(') => self.paren(start),
            Some(b'[') => {
                self.i += 1;
                let items = self.items(b']')?;
                Ok(Node {
                    span: (start, self.i),
                    kind: Kind::Seq(items),
                })
            }
            Some(b'{') => {
                self.i += 1;
                let mut entries = Vec::new();
                loop {
                    self.skip_ws();
                    if self.peek() == Some(b'}') {
                        self.i += 1;
                        break;
                    }
                    let k = self.value()?;
                    self.expect(b':')?;
                    let v = self.value()?;
                    entries.push((k, v));
                    self.skip_ws();
                    if self.peek() == Some(b',') {
                        self.i += 1;
                    }
                }
                Ok(Node {
                    span: (start, self.i),
                    kind: Kind::Map(entries),
                })
            }
            Some(b'"') => {
                self.string()?;
                Ok(self.scalar(start))
            }
            Some(b'\'') => {
                self.i += 1;
                while let Some(c) = self.peek() {
                    self.i += 1;
                    if c == b'\\' {
                        self.i += 1;
                    } else if c == b'\'' {
                        break;
                    }
                }
                Ok(self.scalar(start))
            }
            Some(c) if c.is_ascii_digit() || c == b'-' || c == b'+' || c == b'.' => {
                self.i += 1;
                while self.peek().is_some_and(|c| {
                    c.is_ascii_alphanumeric() || matches!(c, b'.' | b'_' | b'+' | b'-')
                }) {
                    self.i += 1;
                }
                Ok(self.scalar(start))
            }
            Some(_) => {
                if self.rest().starts_with(b"r\"") || self.rest().starts_with(b"r#\"") {
                    self.raw_string()?;
                    return Ok(self.scalar(start));
                }
                if self.ident().is_none() {
                    return Err((self.i, "unexpected character".into()));
                }
                let after_name = self.i;
                self.skip_ws();
                if self.peek() == Some(b'(') {
                    self.paren(start)
                } else {
                    self.i = after_name;
                    Ok(self.scalar(start))
                }
            }
        }
    }

    fn scalar(&self, start: usize) -> Node {
        Node {
            span: (start, self.i),
            kind: Kind::Scalar,
        }
    }

    fn string(&mut self) -> PResult<()> {
        let start = self.i;
        self.i += 1;
        while let Some(c) = self.peek() {
            self.i += 1;
            if c == b'\\' {
                self.i += 1;
            } else if c == b'"' {
                return Ok(());
            }
        }
        Err((start, "unterminated string".into()))
    }

    fn raw_string(&mut self) -> PResult<()> {
        let start = self.i;
        self.i += 1;
        let mut hashes = 0;
        while self.peek() == Some(b'#') {
            hashes += 1;
            self.i += 1;
        }
        self.i += 1;
        let close: Vec<u8> = std::iter::once(b'"')
            .chain(std::iter::repeat_n(b'#', hashes))
            .collect();
        while self.i < self.s.len() {
            if self.rest().starts_with(&close) {
                self.i += close.len();
                return Ok(());
            }
            self.i += 1;
        }
        Err((start, "unterminated raw string".into()))
    }

    /// After an optional name, at `(`: a struct if the first entry is `ident:`, else a tuple.
    fn paren(&mut self, start: usize) -> PResult<Node> {
        self.i += 1;
        let open = self.i;
        self.skip_ws();
        let save = self.i;
        let is_struct = if let Some(_name) = self.ident() {
            self.skip_ws();
            let colon = self.peek() == Some(b':') && self.s.get(self.i + 1) != Some(&b':');
            self.i = save;
            colon
        } else {
            false
        };
        if !is_struct {
            self.i = open;
            let items = self.items(b')')?;
            return Ok(Node {
                span: (start, self.i),
                kind: Kind::Seq(items),
            });
        }
        let mut fields = Vec::new();
        loop {
            self.skip_ws();
            if self.peek() == Some(b')') {
                self.i += 1;
                break;
            }
            let name = self
                .ident()
                .ok_or_else(|| (self.i, "expected a field name".to_string()))?;
            self.expect(b':')?;
            let v = self.value()?;
            let text = String::from_utf8_lossy(&self.s[name.0..name.1]);
            fields.push((text.trim_start_matches("r#").to_string(), name, v));
            self.skip_ws();
            match self.peek() {
                Some(b',') => self.i += 1,
                Some(b')') => {}
                _ => return Err((self.i, "expected `,` or `)`".into())),
            }
        }
        Ok(Node {
            span: (start, self.i),
            kind: Kind::Struct { fields, open },
        })
    }

    fn items(&mut self, close: u8) -> PResult<Vec<Node>> {
        let mut items = Vec::new();
        loop {
            self.skip_ws();
            if self.peek() == Some(close) {
                self.i += 1;
                return Ok(items);
            }
            items.push(self.value()?);
            self.skip_ws();
            match self.peek() {
                Some(b',') => self.i += 1,
                Some(c) if c == close => {}
                _ => return Err((self.i, format!("expected `,` or `{}`", close as char))),
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const SCENE: &str = "// a scene\nScene(\n  seed: 7,\n  box: Periodic(side: 46.0),\n  stages: [Passive(steps: 10), Active(steps: 20)],\n)\n";

    #[test]
    fn locates_fields_and_list_elements() {
        let doc = RonDoc::parse(SCENE).unwrap();
        assert_eq!(doc.locate(&parse_path("seed").unwrap()), (3, 9));
        assert_eq!(doc.locate(&parse_path("box.side").unwrap()), (4, 23));
        assert_eq!(doc.locate(&parse_path("stages[1].steps").unwrap()), (5, 46));
        let off = SCENE.find("20").unwrap();
        assert_eq!(format_path(&doc.path_at(off)), "stages[1].steps");
    }

    #[test]
    fn set_replaces_and_inserts() {
        let p = parse_path("stages[1].steps").unwrap();
        let out = set_path(SCENE, &p, "1000").unwrap();
        assert!(out.contains("Active(steps: 1000)"), "{out}");
        let p = parse_path("params.k_adh").unwrap();
        let out = set_path(SCENE, &p, "30").unwrap();
        assert!(
            out.contains("Scene(params: (k_adh: 30), \n  seed: 7"),
            "{out}"
        );
        let out2 = set_path(&out, &parse_path("params.k_s").unwrap(), "100").unwrap();
        assert!(out2.contains("params: (k_s: 100, k_adh: 30)"), "{out2}");
        assert!(set_path(SCENE, &parse_path("stages[5].steps").unwrap(), "1").is_err());
        assert!(set_path(SCENE, &parse_path("seed.x").unwrap(), "1").is_err());
    }

    #[test]
    fn set_inserts_into_an_empty_unit_section() {
        let text = "Scene(seed: 1, analysis: (), output: ( ))";
        let out = set_path(text, &parse_path("analysis.from").unwrap(), "300000").unwrap();
        assert_eq!(out, "Scene(seed: 1, analysis: (from: 300000), output: ( ))");
        let out = set_path(&out, &parse_path("analysis.to").unwrap(), "400000").unwrap();
        assert_eq!(
            out,
            "Scene(seed: 1, analysis: (to: 400000, from: 300000), output: ( ))"
        );
        let out = set_path(text, &parse_path("output.cells").unwrap(), "Never").unwrap();
        assert!(out.contains("output: (cells: Never )"), "{out}");
        // An empty list is not a struct.
        let err = set_path("(a: [])", &parse_path("a.b").unwrap(), "1").unwrap_err();
        assert!(err.to_string().contains("has no field `b`"), "{err}");
    }

    #[test]
    fn bad_paths_are_rejected() {
        assert!(parse_path("").is_err());
        assert!(parse_path("a[x]").is_err());
        assert!(parse_path("a.b-c").is_err());
        assert_eq!(
            parse_path("a[2].b").unwrap(),
            vec![
                Segment::Field("a".into()),
                Segment::Index(2),
                Segment::Field("b".into())
            ]
        );
    }

    #[test]
    fn a_field_is_removed_with_one_comma() {
        let p = parse_path("params.k_adh").unwrap();
        for (text, want) in [
            (
                "(params: (k_adh: 3.0, p_tilde: 0.2))",
                "(params: (p_tilde: 0.2))",
            ),
            (
                "(params: (p_tilde: 0.2, k_adh: 3.0))",
                "(params: (p_tilde: 0.2))",
            ),
            (
                "(params: (p_tilde: 0.2,\n  k_adh: 3.0,\n))",
                "(params: (p_tilde: 0.2,\n  ))",
            ),
            ("(params: (k_adh: 3.0))", "(params: ())"),
            ("(params: (p_tilde: 0.2))", "(params: (p_tilde: 0.2))"),
        ] {
            assert_eq!(remove_field(text, &p).unwrap(), want, "{text}");
        }
    }
}
