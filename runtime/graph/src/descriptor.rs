//! Static descriptions of stage kinds: their ports and parameters.
//!
//! Every stage crate exports `pub const DESCRIPTORS: &[StageDescriptor]` so that `smrun` can
//! validate a graph (port names, port types, parameter names and types) without starting a
//! single process. The stage binary deserialises the validated parameters into its own typed
//! struct (`serde`, `deny_unknown_fields`); a per-stage test keeps the two in step.

/// How a port moves data.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PortKind {
    /// Publish/subscribe: an output feeds any number of inputs.
    Stream,
    /// Request/response: the server declares it under `outputs`, clients under `inputs`.
    Service,
}

/// One input or output port of a stage kind.
#[derive(Debug, Clone, Copy)]
pub struct PortDecl {
    pub name: &'static str,
    /// Message type name (`sm_messages::PortType::name`, or a service type name).
    pub ty: &'static str,
    pub kind: PortKind,
    /// Inputs only: the graph is invalid when this input is not wired.
    pub required: bool,
    /// Inputs only: a wire into this port may close a cycle (feedback edge).
    pub feedback: bool,
    pub doc: &'static str,
}

impl PortDecl {
    /// A required stream input.
    pub const fn input(name: &'static str, ty: &'static str, doc: &'static str) -> Self {
        PortDecl {
            name,
            ty,
            kind: PortKind::Stream,
            required: true,
            feedback: false,
            doc,
        }
    }
    /// An optional stream input.
    pub const fn optional(name: &'static str, ty: &'static str, doc: &'static str) -> Self {
        PortDecl {
            name,
            ty,
            kind: PortKind::Stream,
            required: false,
            feedback: false,
            doc,
        }
    }
    /// A stream output.
    pub const fn output(name: &'static str, ty: &'static str, doc: &'static str) -> Self {
        PortDecl {
            name,
            ty,
            kind: PortKind::Stream,
            required: false,
            feedback: false,
            doc,
        }
    }
    /// A service this stage serves (declare under `outputs`).
    pub const fn server(name: &'static str, ty: &'static str, doc: &'static str) -> Self {
        PortDecl {
            name,
            ty,
            kind: PortKind::Service,
            required: false,
            feedback: false,
            doc,
        }
    }
    /// A service this stage calls (declare under `inputs`).
    pub const fn client(
        name: &'static str,
        ty: &'static str,
        required: bool,
        doc: &'static str,
    ) -> Self {
        PortDecl {
            name,
            ty,
            kind: PortKind::Service,
            required,
            feedback: false,
            doc,
        }
    }
    /// Marks an input as a feedback edge that may close a cycle.
    pub const fn feedback(mut self) -> Self {
        self.feedback = true;
        self
    }
}

/// The type of a stage parameter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ParamType {
    Bool,
    Int,
    Float,
    String,
    /// A filesystem path (a string; relative paths resolve against the graph file's folder).
    Path,
    /// One of the listed strings.
    Enum(&'static [&'static str]),
    IntList,
    FloatList,
    StringList,
}

/// One parameter of a stage kind.
#[derive(Debug, Clone, Copy)]
pub struct ParamDecl {
    pub name: &'static str,
    pub ty: ParamType,
    /// Default as a TOML literal (`"3"`, `"1.5"`, `"\"bev+text\""`); `None` = required.
    pub default: Option<&'static str>,
    pub doc: &'static str,
    /// Inclusive bounds of a numeric parameter (`int`, `float`), checked by `smrun check`
    /// and before any process starts; `None` = unbounded on that side.
    pub min: Option<f64>,
    pub max: Option<f64>,
}

impl ParamDecl {
    pub const fn new(
        name: &'static str,
        ty: ParamType,
        default: Option<&'static str>,
        doc: &'static str,
    ) -> Self {
        ParamDecl {
            name,
            ty,
            default,
            doc,
            min: None,
            max: None,
        }
    }

    /// The value must be at least `min`.
    pub const fn min(mut self, min: f64) -> Self {
        self.min = Some(min);
        self
    }

    /// The value must be at most `max`.
    pub const fn max(mut self, max: f64) -> Self {
        self.max = Some(max);
        self
    }

    /// The value must lie in `[min, max]`.
    pub const fn range(mut self, min: f64, max: f64) -> Self {
        self.min = Some(min);
        self.max = Some(max);
        self
    }

    /// Why `value` is out of this parameter's range (`None`: in range, or not bounded).
    pub fn out_of_range(&self, value: f64) -> Option<String> {
        let fmt = |v: f64| match self.ty {
            ParamType::Int => format!("{}", v as i64),
            _ => format!("{v}"),
        };
        match (self.min, self.max) {
            (Some(lo), Some(hi)) if !(lo..=hi).contains(&value) => {
                Some(format!("must lie in [{}, {}]", fmt(lo), fmt(hi)))
            }
            (Some(lo), None) if value < lo => Some(format!("must be >= {}", fmt(lo))),
            (None, Some(hi)) if value > hi => Some(format!("must be <= {}", fmt(hi))),
            _ => None,
        }
    }

    /// The range as `smrun stages` prints it (`""` when unbounded).
    pub fn range_text(&self) -> String {
        let fmt = |v: f64| match self.ty {
            ParamType::Int => format!("{}", v as i64),
            _ => format!("{v}"),
        };
        match (self.min, self.max) {
            (Some(lo), Some(hi)) => format!(", in [{}, {}]", fmt(lo), fmt(hi)),
            (Some(lo), None) => format!(", >= {}", fmt(lo)),
            (None, Some(hi)) => format!(", <= {}", fmt(hi)),
            (None, None) => String::new(),
        }
    }
}

/// Everything `smrun` knows about a stage kind before it starts it.
#[derive(Debug, Clone, Copy)]
pub struct StageDescriptor {
    /// `family.variant`, e.g. `sampler.iterative`.
    pub kind: &'static str,
    /// Name of the executable that runs this kind (several kinds may share one binary).
    pub binary: &'static str,
    /// One line for `smrun stages`.
    pub doc: &'static str,
    pub inputs: &'static [PortDecl],
    pub outputs: &'static [PortDecl],
    pub params: &'static [ParamDecl],
}
