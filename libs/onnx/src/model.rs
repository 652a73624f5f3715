//! A verified ONNX Runtime session: the file's sha256 is checked against its manifest entry,
//! the session is created once, and its tensors are checked against the entry before any
//! frame is run, so a wrong file fails at load with a message instead of mid-run.

use std::borrow::Cow;
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, OnceLock};

use ort::session::{Session, SessionInputValue};
use ort::value::{TensorElementType, TensorRef, ValueType};

use crate::checksum::sha256_file;
use crate::error::{OnnxError, Result};
use crate::manifest::{DType, Manifest, ModelEntry, TensorSpec};
use crate::runtime::environment;

/// Session options that matter on a small shared CPU. Worker threads never spin-wait
/// (ONNX Runtime's default would keep idle stage processes busy).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct LoadOptions {
    /// Intra-op threads; 0 lets ONNX Runtime choose (one per physical core).
    pub intra_threads: usize,
}

/// Borrowed input data.
#[derive(Debug, Clone, Copy)]
pub enum InputData<'a> {
    F32(&'a [f32]),
    I64(&'a [i64]),
}

/// One named input tensor.
#[derive(Debug, Clone)]
pub struct Input<'a> {
    pub name: &'a str,
    pub shape: Vec<usize>,
    pub data: InputData<'a>,
}

impl<'a> Input<'a> {
    pub fn f32(name: &'a str, shape: Vec<usize>, data: &'a [f32]) -> Input<'a> {
        Input {
            name,
            shape,
            data: InputData::F32(data),
        }
    }

    pub fn i64(name: &'a str, shape: Vec<usize>, data: &'a [i64]) -> Input<'a> {
        Input {
            name,
            shape,
            data: InputData::I64(data),
        }
    }
}

/// Output values, copied out of ONNX Runtime.
#[derive(Debug, Clone, PartialEq)]
pub enum TensorData {
    F32(Vec<f32>),
    I64(Vec<i64>),
}

/// One output tensor.
#[derive(Debug, Clone, PartialEq)]
pub struct Tensor {
    pub shape: Vec<usize>,
    pub data: TensorData,
}

/// All outputs of one run, by name.
#[derive(Debug, Clone, PartialEq)]
pub struct Outputs {
    model: String,
    tensors: Vec<(String, Tensor)>,
}

impl Outputs {
    /// The output with this name.
    pub fn get(&self, name: &str) -> Result<&Tensor> {
        self.tensors
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, t)| t)
            .ok_or_else(|| OnnxError::MissingOutput {
                model: self.model.clone(),
                name: name.to_string(),
            })
    }

    /// A float output, with its expected rank checked.
    pub fn f32(&self, name: &str, rank: usize) -> Result<(&[usize], &[f32])> {
        let tensor = self.get(name)?;
        let fail = |message: String| OnnxError::Output {
            model: self.model.clone(),
            name: name.to_string(),
            message,
        };
        if tensor.shape.len() != rank {
            return Err(fail(format!(
                "rank {} (shape {:?}), expected {rank}",
                tensor.shape.len(),
                tensor.shape
            )));
        }
        match &tensor.data {
            TensorData::F32(v) => Ok((&tensor.shape, v)),
            TensorData::I64(_) => Err(fail(String::from("is int64, expected float32"))),
        }
    }

    /// Names in the model's output order.
    pub fn names(&self) -> impl Iterator<Item = &str> {
        self.tensors.iter().map(|(n, _)| n.as_str())
    }
}

/// A loaded model: its manifest entry plus one ONNX Runtime session, reused for every run.
#[derive(Debug)]
pub struct Model {
    entry: ModelEntry,
    path: PathBuf,
    session: Session,
}

impl Model {
    /// Loads the named model from the project's manifest ([`Manifest::discover`]).
    pub fn load(name: &str) -> Result<Model> {
        let manifest = Manifest::discover()?;
        Model::from_manifest(&manifest, name, &LoadOptions::default())
    }

    /// Loads the named model of a given manifest.
    pub fn from_manifest(manifest: &Manifest, name: &str, options: &LoadOptions) -> Result<Model> {
        let entry = manifest.entry(name)?;
        Model::from_entry(entry, &manifest.dir, options)
    }

    /// Loads a model from an entry whose `file` is relative to `dir`: sha256 check, session
    /// creation, signature check.
    pub fn from_entry(entry: &ModelEntry, dir: &Path, options: &LoadOptions) -> Result<Model> {
        let path = dir.join(&entry.file);
        if !path.is_file() {
            return Err(OnnxError::ModelMissing { path });
        }
        let actual = sha256_file(&path)?;
        Model::commit(entry, path, &actual, options, |builder, path| {
            builder.commit_from_file(path)
        })
    }

    /// Loads a model from bytes in memory (e.g. a graph built with [`crate::writer`]); the
    /// entry's sha256 is checked against the bytes and its `file` is only used in messages.
    pub fn from_bytes(entry: &ModelEntry, bytes: &[u8], options: &LoadOptions) -> Result<Model> {
        let actual = crate::checksum::sha256_bytes(bytes);
        let path = PathBuf::from(format!("<memory:{}>", entry.file));
        Model::commit(entry, path, &actual, options, |builder, _| {
            builder.commit_from_memory(bytes)
        })
    }

    fn commit(
        entry: &ModelEntry,
        path: PathBuf,
        actual_sha256: &str,
        options: &LoadOptions,
        commit: impl FnOnce(&mut ort::session::builder::SessionBuilder, &Path) -> ort::Result<Session>,
    ) -> Result<Model> {
        if !actual_sha256.eq_ignore_ascii_case(entry.sha256.trim()) {
            return Err(OnnxError::ChecksumMismatch {
                path,
                expected: entry.sha256.clone(),
                actual: actual_sha256.to_string(),
            });
        }
        let env = environment()?;
        let session_error = |message: String| OnnxError::Session {
            path: path.clone(),
            message,
        };
        // No busy-waiting worker threads: a pipeline runs many model stages as separate
        // processes on few cores, and spinning pools would steal each other's CPU.
        let mut builder = Session::builder(env)
            .map_err(|e| session_error(e.to_string()))?
            .with_intra_op_spinning(false)
            .map_err(|e| session_error(e.to_string()))?
            .with_inter_op_spinning(false)
            .map_err(|e| session_error(e.to_string()))?;
        if options.intra_threads > 0 {
            builder = builder
                .with_intra_threads(options.intra_threads)
                .map_err(|e| session_error(e.to_string()))?;
        }
        let session = commit(&mut builder, &path).map_err(|e| session_error(e.to_string()))?;
        check_signature(entry, &session)?;
        Ok(Model {
            entry: entry.clone(),
            path,
            session,
        })
    }

    pub fn entry(&self) -> &ModelEntry {
        &self.entry
    }

    /// How frames become this model's input, from its manifest entry (image models need it).
    pub fn preprocessing(&self) -> Result<crate::Preprocessing> {
        self.entry
            .preprocessing
            .clone()
            .ok_or_else(|| OnnxError::NoPreprocessing {
                model: self.entry.name.clone(),
            })
    }

    /// The batch dimension of the model's first input when the model fixes it (`None`:
    /// dynamic).
    pub fn fixed_batch(&self) -> Option<usize> {
        self.entry
            .inputs
            .first()
            .and_then(|t| t.shape.first())
            .and_then(|&d| usize::try_from(d).ok())
            .filter(|&d| d > 0)
    }

    /// Names of the model's first input and first output, as its manifest entry declares.
    pub fn io_names(&self) -> Result<(String, String)> {
        match (self.entry.inputs.first(), self.entry.outputs.first()) {
            (Some(i), Some(o)) => Ok((i.name.clone(), o.name.clone())),
            _ => Err(OnnxError::Signature {
                model: self.entry.name.clone(),
                message: String::from("its manifest entry declares no input or no output"),
            }),
        }
    }

    /// Splits `count` frames into this model's calls: chunks of `batch_size`, cut to the
    /// model's fixed batch dimension when it has one.
    pub fn batches(&self, count: usize, batch_size: usize) -> Vec<std::ops::Range<usize>> {
        batches(count, batch_size, self.fixed_batch())
    }

    pub fn name(&self) -> &str {
        &self.entry.name
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The session's own input tensors (`-1` = dynamic), for diagnostics.
    pub fn session_inputs(&self) -> Vec<(String, Vec<i64>)> {
        self.session
            .inputs()
            .iter()
            .map(|o| (o.name().to_string(), shape_of(o.dtype())))
            .collect()
    }

    /// The session's own output tensors (`-1` = dynamic), for diagnostics.
    pub fn session_outputs(&self) -> Vec<(String, Vec<i64>)> {
        self.session
            .outputs()
            .iter()
            .map(|o| (o.name().to_string(), shape_of(o.dtype())))
            .collect()
    }

    /// Runs the model once. Every float32/int64 output is copied out.
    pub fn run(&mut self, inputs: &[Input<'_>]) -> Result<Outputs> {
        let model = self.entry.name.clone();
        let values = session_inputs(&model, inputs)?;
        let outputs = self.session.run(values).map_err(|e| OnnxError::Run {
            model: model.clone(),
            message: e.to_string(),
        })?;
        let mut tensors = Vec::with_capacity(outputs.len());
        for (name, value) in outputs.iter() {
            let output_error = |message: String| OnnxError::Output {
                model: model.clone(),
                name: name.to_string(),
                message,
            };
            let data = match value.dtype().tensor_type() {
                Some(TensorElementType::Float32) => {
                    let (shape, data) = value
                        .try_extract_tensor::<f32>()
                        .map_err(|e| output_error(e.to_string()))?;
                    (dims(shape), TensorData::F32(data.to_vec()))
                }
                Some(TensorElementType::Int64) => {
                    let (shape, data) = value
                        .try_extract_tensor::<i64>()
                        .map_err(|e| output_error(e.to_string()))?;
                    (dims(shape), TensorData::I64(data.to_vec()))
                }
                _ => continue,
            };
            tensors.push((
                name.to_string(),
                Tensor {
                    shape: data.0,
                    data: data.1,
                },
            ));
        }
        Ok(Outputs { model, tensors })
    }

    /// Runs the model once and hands the float32 output `name` (shape, values) to `read`
    /// where ONNX Runtime left it: for outputs too large to copy on every call (the
    /// matcher's 4096 x 4096 similarity matrix is 64 MiB).
    pub fn run_f32_with<R>(
        &mut self,
        inputs: &[Input<'_>],
        name: &str,
        read: impl FnOnce(&[usize], &[f32]) -> R,
    ) -> Result<R> {
        let model = self.entry.name.clone();
        let values = session_inputs(&model, inputs)?;
        let outputs = self.session.run(values).map_err(|e| OnnxError::Run {
            model: model.clone(),
            message: e.to_string(),
        })?;
        let value = outputs.get(name).ok_or_else(|| OnnxError::MissingOutput {
            model: model.clone(),
            name: name.to_string(),
        })?;
        let (shape, data) = value
            .try_extract_tensor::<f32>()
            .map_err(|e| OnnxError::Output {
                model: model.clone(),
                name: name.to_string(),
                message: e.to_string(),
            })?;
        Ok(read(&dims(shape), data))
    }
}

/// The session's view of `inputs`, borrowed (no copy), each checked against its shape.
fn session_inputs<'i>(
    model: &str,
    inputs: &'i [Input<'_>],
) -> Result<Vec<(Cow<'i, str>, SessionInputValue<'i>)>> {
    let input_error = |message: String| OnnxError::Input {
        model: model.to_string(),
        message,
    };
    let mut values = Vec::with_capacity(inputs.len());
    for input in inputs {
        let expected: usize = input.shape.iter().product();
        let value: SessionInputValue<'_> = match input.data {
            InputData::F32(data) => {
                check_len(input.name, expected, data.len()).map_err(&input_error)?;
                TensorRef::from_array_view((input.shape.clone(), data))
                    .map_err(|e| input_error(e.to_string()))?
                    .into()
            }
            InputData::I64(data) => {
                check_len(input.name, expected, data.len()).map_err(&input_error)?;
                TensorRef::from_array_view((input.shape.clone(), data))
                    .map_err(|e| input_error(e.to_string()))?
                    .into()
            }
        };
        values.push((Cow::Borrowed(input.name), value));
    }
    Ok(values)
}

/// One model per name per process, created on first use and shared afterwards (stages and
/// tests that ask for the same model twice get the same session).
pub fn shared(name: &str) -> Result<Arc<Mutex<Model>>> {
    static MODELS: OnceLock<Mutex<HashMap<String, Arc<Mutex<Model>>>>> = OnceLock::new();
    let registry = MODELS.get_or_init(|| Mutex::new(HashMap::new()));
    let mut map = registry
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner());
    if let Some(model) = map.get(name) {
        return Ok(Arc::clone(model));
    }
    let model = Arc::new(Mutex::new(Model::load(name)?));
    map.insert(name.to_string(), Arc::clone(&model));
    Ok(model)
}

/// Chunks of `batch_size` (at least 1) over `count` items, cut to `fixed` when given.
pub fn batches(
    count: usize,
    batch_size: usize,
    fixed: Option<usize>,
) -> Vec<std::ops::Range<usize>> {
    let size = fixed.map_or(batch_size.max(1), |f| f.min(batch_size.max(1)));
    (0..count)
        .step_by(size)
        .map(|start| start..(start + size).min(count))
        .collect()
}

fn check_len(name: &str, expected: usize, actual: usize) -> std::result::Result<(), String> {
    if expected == actual {
        Ok(())
    } else {
        Err(format!(
            "input `{name}` has {actual} values, its shape needs {expected}"
        ))
    }
}

fn dims(shape: &ort::value::Shape) -> Vec<usize> {
    shape.iter().map(|&d| d.max(0) as usize).collect()
}

fn shape_of(dtype: &ValueType) -> Vec<i64> {
    dtype.tensor_shape().map(|s| s.to_vec()).unwrap_or_default()
}

fn dtype_name(dtype: &ValueType) -> String {
    match dtype.tensor_type() {
        Some(t) => format!("{t:?}"),
        None => String::from("non-tensor"),
    }
}

fn dtype_matches(spec: DType, dtype: &ValueType) -> bool {
    matches!(
        (spec, dtype.tensor_type()),
        (DType::Float32, Some(TensorElementType::Float32))
            | (DType::Int64, Some(TensorElementType::Int64))
    )
}

fn shapes_compatible(spec: &[i64], actual: &[i64]) -> bool {
    spec.len() == actual.len()
        && spec
            .iter()
            .zip(actual)
            .all(|(&s, &a)| s < 0 || a < 0 || s == a)
}

/// Every declared tensor exists with a compatible type and shape, and the model needs no
/// input the entry does not declare.
fn check_signature(entry: &ModelEntry, session: &Session) -> Result<()> {
    let fail = |message: String| OnnxError::Signature {
        model: entry.name.clone(),
        message,
    };
    let check = |kind: &str, spec: &TensorSpec, outlets: &[ort::value::Outlet]| -> Result<()> {
        let Some(outlet) = outlets.iter().find(|o| o.name() == spec.name) else {
            let names: Vec<&str> = outlets.iter().map(|o| o.name()).collect();
            return Err(fail(format!(
                "no {kind} `{}` (the file has {names:?})",
                spec.name
            )));
        };
        let actual = shape_of(outlet.dtype());
        if !dtype_matches(spec.dtype, outlet.dtype()) || !shapes_compatible(&spec.shape, &actual) {
            return Err(fail(format!(
                "{kind} `{}` is {} {actual:?}, expected {:?} {:?}",
                spec.name,
                dtype_name(outlet.dtype()),
                spec.dtype,
                spec.shape
            )));
        }
        Ok(())
    };
    for spec in &entry.inputs {
        check("input", spec, session.inputs())?;
    }
    for spec in &entry.outputs {
        check("output", spec, session.outputs())?;
    }
    if let Some(extra) = session
        .inputs()
        .iter()
        .find(|o| entry.input(o.name()).is_none())
    {
        return Err(fail(format!(
            "the file needs input `{}`, which the entry does not declare",
            extra.name()
        )));
    }
    Ok(())
}
