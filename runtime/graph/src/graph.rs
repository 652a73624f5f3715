//! Parsing and validating graph files.
//!
//! A graph file is TOML:
//!
//! ```toml
//! [graph]
//! name = "demo"
//! input = "source.path"      # optional: what `smrun --input` sets (a string or a list)
//! query = "query.text"       # optional: what `smrun --query` sets
//!
//! [[node]]
//! id = "source"
//! kind = "source.scene"
//! [node.params]
//! path = "scenes/demo"
//!
//! [[node]]
//! id = "sink"
//! kind = "sink.rerun"
//! [node.inputs]
//! frames = "source/frames"
//! ```
//!
//! Nodes may be placed on several hosts (`host = "NAME"`, `[hosts.NAME]`; see [`crate::hosts`]).
//!
//! Validation collects every problem it can find in one pass so that a user fixes a file
//! in one go; each problem carries its line and column.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

use serde::Deserialize;
use toml::Spanned;

use crate::descriptor::{ParamDecl, ParamType, PortKind, StageDescriptor};
use crate::diagnose::{did_you_mean, finish, valid_id, Ctx};
use crate::error::{Diagnostic, GraphError, LineIndex, Location};
use crate::hosts::{check_hosts, Host, HostRepr, Wire};
use crate::registry::Registry;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FileRepr {
    graph: Option<Spanned<GraphHeader>>,
    #[serde(default)]
    node: Vec<Spanned<NodeRepr>>,
    #[serde(default)]
    hosts: BTreeMap<Spanned<String>, Spanned<HostRepr>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct GraphHeader {
    name: Option<String>,
    description: Option<String>,
    input: Option<Spanned<OneOrMany>>,
    query: Option<Spanned<String>>,
}

/// `input = "a.b"` or `input = ["a.b", "c.d"]`.
#[derive(Deserialize)]
#[serde(
    untagged,
    expecting = "a \"node.param\" string or a list of them, e.g. input = \"source.path\""
)]
enum OneOrMany {
    One(String),
    Many(Vec<String>),
}

impl OneOrMany {
    fn items(&self) -> Vec<String> {
        match self {
            OneOrMany::One(s) => vec![s.clone()],
            OneOrMany::Many(v) => v.clone(),
        }
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct NodeRepr {
    id: Spanned<String>,
    kind: Spanned<String>,
    #[serde(default)]
    params: BTreeMap<Spanned<String>, Spanned<toml::Value>>,
    #[serde(default)]
    inputs: BTreeMap<Spanned<String>, Spanned<String>>,
    host: Option<Spanned<String>>,
}

/// A validated node.
#[derive(Debug, Clone, PartialEq)]
pub struct Node {
    pub id: String,
    pub kind: String,
    /// Parameters with defaults filled in (JSON object).
    pub params: serde_json::Value,
    /// Input port -> (producing node, its output port).
    pub inputs: BTreeMap<String, (String, String)>,
    /// The host it runs on ([`crate::hosts::LOCAL_HOST`] unless the graph places it).
    pub host: String,
}

/// A validated graph.
#[derive(Debug, Clone, PartialEq)]
pub struct Graph {
    pub name: String,
    pub description: Option<String>,
    /// The file it came from.
    pub path: PathBuf,
    /// `node.param`s that `--input` sets (empty when the graph declares none).
    pub input_params: Vec<String>,
    /// `node.param` that `--query` sets, if declared.
    pub query_param: Option<String>,
    pub nodes: Vec<Node>,
    /// Every host a node may be placed on, [`crate::hosts::LOCAL_HOST`] always among them.
    pub hosts: BTreeMap<String, Host>,
}

/// One `--set NODE.PARAM=VALUE` override.
#[derive(Debug, Clone, PartialEq)]
pub struct Override {
    pub node: String,
    pub param: String,
    pub value: toml::Value,
    /// The argument as the user wrote it, for error messages.
    pub arg: String,
}

impl Override {
    /// Parses `NODE.PARAM=VALUE`; VALUE is read as a TOML value, or as a string when it is
    /// not one (so `--set source.path=scenes/a` needs no quotes).
    pub fn parse(arg: &str) -> Result<Self, GraphError> {
        let fail = |message: String| GraphError {
            diagnostics: vec![Diagnostic {
                location: Location::Override {
                    arg: arg.to_string(),
                },
                message,
            }],
        };
        let (key, value) = arg
            .split_once('=')
            .ok_or_else(|| fail("expected NODE.PARAM=VALUE".to_string()))?;
        let (node, param) = key
            .split_once('.')
            .filter(|(n, p)| !n.is_empty() && !p.is_empty())
            .ok_or_else(|| fail(format!("expected NODE.PARAM before '=', found \"{key}\"")))?;
        let value = parse_value_literal(value);
        Ok(Override {
            node: node.to_string(),
            param: param.to_string(),
            value,
            arg: arg.to_string(),
        })
    }

    /// An override built by the CLI for `--input` / `--query`.
    pub fn from_target(target: &str, value: toml::Value, arg: &str) -> Result<Self, GraphError> {
        let mut o = Override::parse(&format!("{target}=x"))?;
        o.value = value;
        o.arg = arg.to_string();
        Ok(o)
    }
}

/// What a table header written with the wrong brackets should be (the TOML parser only
/// says which type it expected).
fn table_hint(line: &str) -> &'static str {
    if line.starts_with("[node]") {
        "; each node is its own [[node]] table (two brackets)"
    } else if line.starts_with("[[graph]]") {
        "; the header is one [graph] table (one bracket)"
    } else {
        ""
    }
}

/// Parameter `p`'s declared default as a node gets it (a relative path is resolved against
/// `base_dir`), or the type it is not; `Ok(Null)` for a required parameter.
pub fn default_value(p: &ParamDecl, base_dir: &Path) -> Result<serde_json::Value, String> {
    match p.default {
        Some(lit) => convert(&parse_value_literal(lit), p.ty, base_dir, true),
        None => Ok(serde_json::Value::Null),
    }
}

/// A stage kind's declared defaults as the JSON object a node gets when its graph sets
/// nothing (required parameters left out), the same conversion the graph loader makes:
/// stages' tests decode it into their parameter structs.
pub fn default_params(d: &StageDescriptor) -> Result<serde_json::Value, String> {
    let mut m = serde_json::Map::new();
    for p in d.params.iter().filter(|p| p.default.is_some()) {
        let v = default_value(p, Path::new(""))
            .map_err(|expected| format!("{}.{}: default is not {expected}", d.kind, p.name))?;
        m.insert(p.name.to_string(), v);
    }
    Ok(serde_json::Value::Object(m))
}

fn parse_value_literal(text: &str) -> toml::Value {
    let doc = format!("v = {text}");
    match toml::from_str::<toml::Table>(&doc) {
        Ok(mut t) => t
            .remove("v")
            .unwrap_or_else(|| toml::Value::String(text.to_string())),
        Err(_) => toml::Value::String(text.to_string()),
    }
}

/// Where a parameter value came from: the file (byte offset) or an override.
enum Origin<'a> {
    File(usize),
    Arg(&'a str),
}

/// Reads and validates a graph file.
pub fn load_graph(
    path: &Path,
    registry: &Registry,
    overrides: &[Override],
) -> Result<Graph, GraphError> {
    let bytes = std::fs::read(path).map_err(|e| GraphError {
        diagnostics: vec![Diagnostic {
            location: Location::WholeFile {
                path: path.to_path_buf(),
            },
            message: format!("cannot read graph file: {e}"),
        }],
    })?;
    let text = String::from_utf8(bytes).map_err(|e| not_utf8(path, &e))?;
    parse_graph(path, &text, registry, overrides)
}

/// A graph file that is not UTF-8 text, with the position of the first bad byte.
fn not_utf8(path: &Path, e: &std::string::FromUtf8Error) -> GraphError {
    let valid = e.utf8_error().valid_up_to();
    // The bytes before it are valid UTF-8, so lines and columns count characters.
    let before = std::str::from_utf8(&e.as_bytes()[..valid]).unwrap_or_default();
    let (line, column) = LineIndex::new(before).position(valid);
    GraphError {
        diagnostics: vec![Diagnostic {
            location: Location::File {
                path: path.to_path_buf(),
                line,
                column,
            },
            message: format!(
                "invalid graph file: not UTF-8 text (byte {valid} is 0x{:02x})",
                e.as_bytes()[valid]
            ),
        }],
    }
}

/// Validates a graph given as text (`path` is used for messages and relative paths).
pub fn parse_graph(
    path: &Path,
    text: &str,
    registry: &Registry,
    overrides: &[Override],
) -> Result<Graph, GraphError> {
    let mut ctx = Ctx::new(path, text);
    let file: FileRepr = match toml::from_str(text) {
        Ok(f) => f,
        Err(e) => {
            let offset = e.span().map(|s| s.start).unwrap_or(0);
            let message = e.message().trim().to_string();
            let line = text
                .get(offset..)
                .and_then(|t| t.lines().next())
                .unwrap_or("");
            ctx.at(
                offset,
                format!("invalid graph file: {message}{}", table_hint(line.trim())),
            );
            return Err(finish(ctx));
        }
    };
    let header = file.graph.as_ref().map(|g| g.get_ref());
    let name = header.and_then(|h| h.name.clone()).unwrap_or_else(|| {
        path.file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default()
    });
    if file.node.is_empty() {
        ctx.diags.push((
            0,
            Diagnostic {
                location: Location::WholeFile {
                    path: path.to_path_buf(),
                },
                message: "graph has no nodes; expected at least one [[node]] table".to_string(),
            },
        ));
        return Err(finish(ctx));
    }
    let base_dir = path.parent().map(Path::to_path_buf).unwrap_or_default();

    // Ids and kinds first: wiring checks need to know every node.
    let mut first_at: HashMap<String, usize> = HashMap::new();
    let mut kinds: HashMap<String, &StageDescriptor> = HashMap::new();
    for n in &file.node {
        let n = n.get_ref();
        let id = n.id.get_ref();
        if !valid_id(id) {
            ctx.at(
                n.id.span().start,
                format!("invalid node id \"{id}\"; expected letters, digits, '_' or '-', starting with a letter"),
            );
        }
        if let Some(first) = first_at.get(id) {
            let (line, _) = ctx.index.position(*first);
            ctx.at(
                n.id.span().start,
                format!("duplicate node id \"{id}\" (first defined at line {line})"),
            );
            continue;
        }
        first_at.insert(id.clone(), n.id.span().start);
        let kind = n.kind.get_ref();
        match registry.get(kind) {
            Some(d) => {
                kinds.insert(id.clone(), d);
            }
            None => {
                let hint = did_you_mean(kind, registry.kinds());
                ctx.at(
                    n.kind.span().start,
                    format!("unknown stage kind \"{kind}\"{hint}; run `smrun stages` to list them"),
                );
            }
        }
    }

    let mut nodes = Vec::new();
    for n in &file.node {
        let n = n.get_ref();
        let id = n.id.get_ref().clone();
        let Some(desc) = kinds.get(&id).copied() else {
            continue;
        };
        if first_at.get(&id) != Some(&n.id.span().start) {
            continue;
        }
        let node_overrides: Vec<&Override> = overrides.iter().filter(|o| o.node == id).collect();
        let params = check_params(
            &mut ctx,
            n.id.span().start,
            &id,
            desc,
            &n.params,
            &node_overrides,
            &base_dir,
        );
        let inputs = check_inputs(&mut ctx, &id, desc, n, &kinds, &first_at);
        nodes.push(Node {
            id,
            kind: desc.kind.to_string(),
            params,
            inputs,
            host: String::new(),
        });
    }
    for o in overrides {
        if !first_at.contains_key(&o.node) {
            let hint = did_you_mean(&o.node, first_at.keys().map(String::as_str));
            ctx.arg(&o.arg, format!("unknown node \"{}\"{hint}", o.node));
        }
    }
    check_cycles(&mut ctx, &file, &kinds, &first_at);
    let (hosts, host_of) = place_nodes(&mut ctx, &file, &first_at);
    for n in &mut nodes {
        n.host = host_of.get(&n.id).cloned().unwrap_or_default();
    }

    let check_target = |ctx: &mut Ctx, t: &Option<Spanned<String>>, what: &str| -> Option<String> {
        let t = t.as_ref()?;
        let ok = t
            .get_ref()
            .split_once('.')
            .and_then(|(node, param)| {
                kinds
                    .get(node)
                    .map(|d| d.params.iter().any(|p| p.name == param))
            })
            .unwrap_or(false);
        if !ok {
            ctx.at(
                t.span().start,
                format!(
                    "graph.{what} must name an existing NODE.PARAM, found \"{}\"",
                    t.get_ref()
                ),
            );
        }
        Some(t.get_ref().clone())
    };
    let mut input_params = Vec::new();
    if let Some(inp) = header.and_then(|h| h.input.as_ref()) {
        for item in inp.get_ref().items() {
            let spanned = Some(Spanned::new(inp.span(), item));
            if let Some(t) = check_target(&mut ctx, &spanned, "input") {
                input_params.push(t);
            }
        }
    }
    let query_param = header.and_then(|h| check_target(&mut ctx, &h.query, "query"));

    if !ctx.diags.is_empty() {
        return Err(finish(ctx));
    }
    Ok(Graph {
        name,
        description: header.and_then(|h| h.description.clone()),
        path: path.to_path_buf(),
        input_params,
        query_param,
        nodes,
        hosts,
    })
}

/// Each node's host, from the wires as written (the first definition of each id).
fn place_nodes(
    ctx: &mut Ctx,
    file: &FileRepr,
    first_at: &HashMap<String, usize>,
) -> (BTreeMap<String, Host>, BTreeMap<String, String>) {
    let first: Vec<&NodeRepr> = file
        .node
        .iter()
        .map(Spanned::get_ref)
        .filter(|n| first_at.get(n.id.get_ref()) == Some(&n.id.span().start))
        .collect();
    let placement: Vec<(&str, Option<&Spanned<String>>)> = first
        .iter()
        .map(|n| (n.id.get_ref().as_str(), n.host.as_ref()))
        .collect();
    let wires: Vec<Wire> = first
        .iter()
        .flat_map(|n| {
            n.inputs.iter().filter_map(|(port, wire)| {
                let (producer, output) = wire.get_ref().split_once('/')?;
                Some(Wire {
                    consumer: n.id.get_ref(),
                    input: port.get_ref(),
                    producer,
                    output,
                    at: wire.span().start,
                })
            })
        })
        .collect();
    check_hosts(ctx, &file.hosts, &placement, &wires)
}

/// "expected one of: a, b", or "it has none" for an empty list.
fn list<'a>(names: impl Iterator<Item = &'a str>) -> String {
    let v: Vec<&str> = names.collect();
    if v.is_empty() {
        "it has none".to_string()
    } else {
        format!("expected one of: {}", v.join(", "))
    }
}

fn check_params(
    ctx: &mut Ctx,
    node_at: usize,
    id: &str,
    desc: &StageDescriptor,
    given: &BTreeMap<Spanned<String>, Spanned<toml::Value>>,
    overrides: &[&Override],
    base_dir: &Path,
) -> serde_json::Value {
    let mut out = serde_json::Map::new();
    let mut values: BTreeMap<&str, (&toml::Value, Origin)> = BTreeMap::new();
    for (k, v) in given {
        values.insert(
            k.get_ref().as_str(),
            (v.get_ref(), Origin::File(v.span().start)),
        );
        if !desc.params.iter().any(|p| p.name == k.get_ref()) {
            let hint = did_you_mean(k.get_ref(), desc.params.iter().map(|p| p.name));
            ctx.at(
                k.span().start,
                format!(
                    "node \"{id}\" ({}) has no parameter \"{}\"{hint}; {}",
                    desc.kind,
                    k.get_ref(),
                    list(desc.params.iter().map(|p| p.name))
                ),
            );
        }
    }
    for o in overrides {
        if !desc.params.iter().any(|p| p.name == o.param) {
            let hint = did_you_mean(&o.param, desc.params.iter().map(|p| p.name));
            ctx.arg(
                &o.arg,
                format!(
                    "node \"{id}\" ({}) has no parameter \"{}\"{hint}; {}",
                    desc.kind,
                    o.param,
                    list(desc.params.iter().map(|p| p.name))
                ),
            );
            continue;
        }
        values.insert(o.param.as_str(), (&o.value, Origin::Arg(&o.arg)));
    }
    for p in desc.params {
        let value = match values.get(p.name) {
            Some((v, origin)) => {
                match convert(v, p.ty, base_dir, matches!(origin, Origin::File(_))) {
                    Ok(j) => {
                        if let Some(why) = j.as_f64().and_then(|x| p.out_of_range(x)) {
                            let msg = format!(
                                "parameter \"{}\" of node \"{id}\" ({}) {why}, found {}",
                                p.name,
                                desc.kind,
                                short(v)
                            );
                            match origin {
                                Origin::File(o) => ctx.at(*o, msg),
                                Origin::Arg(a) => ctx.arg(a, msg),
                            }
                            continue;
                        }
                        j
                    }
                    Err(expected) => {
                        let msg = format!(
                            "parameter \"{}\" of node \"{id}\" expects {expected}, found {} {}",
                            p.name,
                            v.type_str(),
                            short(v)
                        );
                        match origin {
                            Origin::File(o) => ctx.at(*o, msg),
                            Origin::Arg(a) => ctx.arg(a, msg),
                        }
                        continue;
                    }
                }
            }
            None => match p.default {
                Some(lit) => match default_value(p, base_dir) {
                    Ok(j) => j,
                    Err(expected) => {
                        // A descriptor bug, never silently a null parameter.
                        ctx.at(
                            node_at,
                            format!(
                                "stage kind {} declares parameter \"{}\" with default {lit}, which is not {expected}",
                                desc.kind, p.name
                            ),
                        );
                        continue;
                    }
                },
                None => {
                    missing_param(ctx, node_at, id, desc, p.name, p.ty);
                    continue;
                }
            },
        };
        out.insert(p.name.to_string(), value);
    }
    serde_json::Value::Object(out)
}

fn missing_param(
    ctx: &mut Ctx,
    offset: usize,
    id: &str,
    desc: &StageDescriptor,
    name: &str,
    ty: ParamType,
) {
    ctx.at(
        offset,
        format!(
            "node \"{id}\" ({}) is missing required parameter \"{name}\" ({})",
            desc.kind,
            type_name(ty)
        ),
    );
}

fn short(v: &toml::Value) -> String {
    let s = v.to_string();
    if s.len() > 40 {
        format!(
            "{}...",
            &s[..s.char_indices().nth(37).map(|(i, _)| i).unwrap_or(s.len())]
        )
    } else {
        s
    }
}

/// Human name of a parameter type, as `smrun stages` prints it.
pub fn type_name(ty: ParamType) -> String {
    match ty {
        ParamType::Bool => "bool".into(),
        ParamType::Int => "int".into(),
        ParamType::Float => "float".into(),
        ParamType::String => "string".into(),
        ParamType::Path => "path".into(),
        ParamType::Enum(v) => format!(
            "one of {}",
            v.iter()
                .map(|s| format!("\"{s}\""))
                .collect::<Vec<_>>()
                .join(", ")
        ),
        ParamType::IntList => "list of int".into(),
        ParamType::FloatList => "list of float".into(),
        ParamType::StringList => "list of string".into(),
    }
}

fn convert(
    v: &toml::Value,
    ty: ParamType,
    base_dir: &Path,
    relative_to_file: bool,
) -> Result<serde_json::Value, String> {
    use serde_json::Value as J;
    use toml::Value as T;
    let expected = || type_name(ty);
    Ok(match (ty, v) {
        (ParamType::Bool, T::Boolean(b)) => J::Bool(*b),
        (ParamType::Int, T::Integer(i)) => J::from(*i),
        (ParamType::Float, T::Float(f)) => serde_json::Number::from_f64(*f)
            .map(J::Number)
            .ok_or_else(|| "a finite float".to_string())?,
        (ParamType::Float, T::Integer(i)) => J::from(*i as f64),
        (ParamType::String, T::String(s)) => J::String(s.clone()),
        (ParamType::Path, T::String(s)) => {
            let p = Path::new(s);
            let p = if p.is_relative() && relative_to_file && !s.is_empty() {
                base_dir.join(p)
            } else {
                p.to_path_buf()
            };
            J::String(p.to_string_lossy().into_owned())
        }
        (ParamType::Enum(options), T::String(s)) if options.contains(&s.as_str()) => {
            J::String(s.clone())
        }
        (ParamType::IntList, T::Array(a)) => J::Array(
            a.iter()
                .map(|x| x.as_integer().map(J::from).ok_or_else(expected))
                .collect::<Result<_, _>>()?,
        ),
        (ParamType::FloatList, T::Array(a)) => J::Array(
            a.iter()
                .map(|x| match x {
                    T::Float(f) => serde_json::Number::from_f64(*f)
                        .map(J::Number)
                        .ok_or_else(|| "a list of finite floats".to_string()),
                    T::Integer(i) => Ok(J::from(*i as f64)),
                    _ => Err(expected()),
                })
                .collect::<Result<_, _>>()?,
        ),
        (ParamType::StringList, T::Array(a)) => J::Array(
            a.iter()
                .map(|x| {
                    x.as_str()
                        .map(|s| J::String(s.to_string()))
                        .ok_or_else(expected)
                })
                .collect::<Result<_, _>>()?,
        ),
        _ => return Err(expected()),
    })
}

fn check_inputs(
    ctx: &mut Ctx,
    id: &str,
    desc: &StageDescriptor,
    n: &NodeRepr,
    kinds: &HashMap<String, &StageDescriptor>,
    ids: &HashMap<String, usize>,
) -> BTreeMap<String, (String, String)> {
    let mut out = BTreeMap::new();
    for (port, wire) in &n.inputs {
        let Some(decl) = desc.inputs.iter().find(|p| p.name == port.get_ref()) else {
            let hint = did_you_mean(port.get_ref(), desc.inputs.iter().map(|p| p.name));
            ctx.at(
                port.span().start,
                format!(
                    "node \"{id}\" ({}) has no input port \"{}\"{hint}; {}",
                    desc.kind,
                    port.get_ref(),
                    list(desc.inputs.iter().map(|p| p.name))
                ),
            );
            continue;
        };
        let at = wire.span().start;
        let Some((src, src_port)) = wire
            .get_ref()
            .split_once('/')
            .filter(|(a, b)| !a.is_empty() && !b.is_empty())
        else {
            ctx.at(
                at,
                format!(
                    "input \"{}\" of node \"{id}\": expected \"node/port\", found \"{}\"",
                    decl.name,
                    wire.get_ref()
                ),
            );
            continue;
        };
        let Some(src_desc) = kinds.get(src) else {
            if ids.contains_key(src) {
                // The node exists; its unknown kind is reported where it is written.
                continue;
            }
            let hint = did_you_mean(src, kinds.keys().map(String::as_str));
            ctx.at(
                at,
                format!(
                    "input \"{}\" of node \"{id}\" refers to unknown node \"{src}\"{hint}",
                    decl.name
                ),
            );
            continue;
        };
        let Some(out_decl) = src_desc.outputs.iter().find(|p| p.name == src_port) else {
            let hint = did_you_mean(src_port, src_desc.outputs.iter().map(|p| p.name));
            ctx.at(
                at,
                format!(
                    "node \"{src}\" ({}) has no output port \"{src_port}\"{hint}; {}",
                    src_desc.kind,
                    list(src_desc.outputs.iter().map(|p| p.name))
                ),
            );
            continue;
        };
        if out_decl.ty != decl.ty || out_decl.kind != decl.kind {
            let what = |k: PortKind, ty: &str| match k {
                PortKind::Stream => ty.to_string(),
                PortKind::Service => format!("service {ty}"),
            };
            ctx.at(
                at,
                format!(
                    "input \"{}\" of node \"{id}\" expects {} but \"{src}/{src_port}\" produces {}",
                    decl.name,
                    what(decl.kind, decl.ty),
                    what(out_decl.kind, out_decl.ty)
                ),
            );
            continue;
        }
        out.insert(
            decl.name.to_string(),
            (src.to_string(), src_port.to_string()),
        );
    }
    for decl in desc.inputs.iter().filter(|d| d.required) {
        if !n.inputs.keys().any(|k| k.get_ref() == decl.name) {
            ctx.at(
                n.id.span().start,
                format!(
                    "node \"{id}\" ({}): required input \"{}\" ({}) is not connected",
                    desc.kind, decl.name, decl.ty
                ),
            );
        }
    }
    out
}

fn check_cycles(
    ctx: &mut Ctx,
    file: &FileRepr,
    kinds: &HashMap<String, &StageDescriptor>,
    first_at: &HashMap<String, usize>,
) {
    // Edges producer -> consumer over the wires that are otherwise valid (a duplicate
    // node's or an undeclared port's are reported already), leaving out feedback ports.
    let mut edges: BTreeMap<&str, Vec<(&str, usize)>> = BTreeMap::new();
    for n in &file.node {
        let n = n.get_ref();
        let Some(desc) = kinds.get(n.id.get_ref()) else {
            continue;
        };
        if first_at.get(n.id.get_ref()) != Some(&n.id.span().start) {
            continue;
        }
        for (port, wire) in &n.inputs {
            let Some(decl) = desc.inputs.iter().find(|p| p.name == port.get_ref()) else {
                continue;
            };
            if decl.feedback {
                continue;
            }
            if let Some((src, _)) = wire.get_ref().split_once('/') {
                if kinds.contains_key(src) {
                    edges
                        .entry(src)
                        .or_default()
                        .push((n.id.get_ref().as_str(), wire.span().start));
                }
            }
        }
    }
    // Iterative DFS with colours; report the first cycle found.
    let mut state: HashMap<&str, u8> = HashMap::new();
    let starts: Vec<&str> = file
        .node
        .iter()
        .map(|n| n.get_ref().id.get_ref().as_str())
        .collect();
    for &start in &starts {
        if state.get(start).copied().unwrap_or(0) != 0 {
            continue;
        }
        let mut stack: Vec<(&str, usize)> = vec![(start, 0)];
        let mut path: Vec<&str> = vec![start];
        state.insert(start, 1);
        while let Some((node, i)) = stack.pop() {
            let next = edges.get(node).and_then(|v| v.get(i)).copied();
            match next {
                Some((to, at)) => {
                    stack.push((node, i + 1));
                    match state.get(to).copied().unwrap_or(0) {
                        0 => {
                            state.insert(to, 1);
                            stack.push((to, 0));
                            path.push(to);
                        }
                        1 => {
                            let from = path.iter().position(|p| *p == to).unwrap_or(0);
                            let mut cycle: Vec<&str> = path[from..].to_vec();
                            cycle.push(to);
                            ctx.at(
                                at,
                                format!(
                                    "cycle in the graph: {}; only inputs declared as feedback may close a cycle",
                                    cycle.join(" -> ")
                                ),
                            );
                            return;
                        }
                        _ => {}
                    }
                }
                None => {
                    state.insert(node, 2);
                    path.pop();
                }
            }
        }
    }
}
