//! What a stage is to the graph: a named, versioned pure function from input bytes and parameters
//! to output bytes. The graph does every read and write around it; a stage never sees a path.

use std::any::Any;
use std::sync::Arc;

use anyhow::{Result, anyhow};
use serde::Serialize;
use serde::de::DeserializeOwned;

/// A conversion. Implement this (with a [`crate::graph::kind::Kind`] that says how manifest
/// entries become nodes of it) in one module, and register the kind in
/// [`crate::graph::stages::builtin`].
pub trait Stage: Send + Sync + 'static {
    /// Stage name: part of every node key, shown in messages and `--explain`.
    const NAME: &'static str;
    /// Output-format version. Bump it in the same change that alters the bytes this stage writes
    /// for the same inputs and parameters: every node of the stage then rebuilds (and `--explain`
    /// says "stage NAME format 3 -> 4"). The crate version is deliberately not part of keys.
    const FORMAT_VERSION: u32;
    /// Memory-heavy stages run at most `--heavy-jobs` at a time.
    const HEAVY: bool = false;
    /// Everything the stage needs besides input bytes. Serialised canonically (serde_json, struct
    /// fields in declaration order; use `BTreeMap`, never `HashMap`) into the node key.
    type Params: Serialize + DeserializeOwned + Send + Sync + 'static;

    /// Converts. `inputs` holds the bytes of every input the node reads, in declared order;
    /// `reads` gives access to further source files the stage discovers it needs (depfile-style;
    /// they become dependencies of the node). Returns one file per declared output, in order.
    fn run(params: &Self::Params, inputs: &StageInputs<'_>, reads: &mut dyn ExtraReads) -> Result<StageOutput>;
}

/// The bytes handed to a stage.
#[derive(Debug)]
pub struct StageInputs<'a> {
    files: Vec<Option<&'a [u8]>>,
}

impl<'a> StageInputs<'a> {
    pub fn new(files: Vec<Option<&'a [u8]>>) -> Self {
        Self { files }
    }

    /// The bytes of input `index` (declared order). An input declared as key-only has none.
    pub fn bytes(&self, index: usize) -> Result<&'a [u8]> {
        self.files
            .get(index)
            .copied()
            .flatten()
            .ok_or_else(|| anyhow!("stage bug: input {index} was not declared as read"))
    }

    pub fn len(&self) -> usize {
        self.files.len()
    }

    pub fn is_empty(&self) -> bool {
        self.files.is_empty()
    }
}

/// Source files a stage reads beyond its declared inputs, through the graph (which checks the path,
/// hashes the bytes and records them so that a change to them rebuilds the node).
pub trait ExtraReads {
    /// Reads `path`, relative to the folder of the manifest that declared the asset.
    fn read_source(&mut self, path: &str) -> Result<Vec<u8>>;
}

/// What a stage returns.
#[derive(Debug, Default)]
pub struct StageOutput {
    /// One file per declared output, in order.
    pub files: Vec<Vec<u8>>,
    /// Things the user should know that are not errors (shown after the node, and in JSON events).
    pub warnings: Vec<String>,
}

impl StageOutput {
    pub fn files(files: Vec<Vec<u8>>) -> Self {
        Self { files, warnings: Vec::new() }
    }
}

type RunFn = fn(&(dyn Any + Send + Sync), &StageInputs<'_>, &mut dyn ExtraReads) -> Result<StageOutput>;
type ParseFn = fn(&str) -> Result<Params>;

/// Type-erased parameters of one node.
pub type Params = Arc<dyn Any + Send + Sync>;

/// A stage as the graph holds it: its constants and its function, without its types.
#[derive(Debug)]
pub struct StageInfo {
    pub name: &'static str,
    pub format_version: u32,
    pub heavy: bool,
    run: RunFn,
    parse_params: ParseFn,
}

impl StageInfo {
    /// The erased form of `S`; declare it as a `static` in the stage's module.
    pub const fn of<S: Stage>() -> Self {
        Self {
            name: S::NAME,
            format_version: S::FORMAT_VERSION,
            heavy: S::HEAVY,
            run: run_erased::<S>,
            parse_params: parse_params::<S>,
        }
    }

    /// Runs the stage on parameters made for it.
    pub fn run(&self, params: &Params, inputs: &StageInputs<'_>, reads: &mut dyn ExtraReads) -> Result<StageOutput> {
        (self.run)(params.as_ref(), inputs, reads)
    }

    /// Rebuilds typed parameters from their canonical JSON (the graph cache stores nodes this way).
    pub fn parse_params(&self, json: &str) -> Result<Params> {
        (self.parse_params)(json)
    }
}

/// Wraps typed parameters and their canonical JSON.
pub fn erase_params<P: Serialize + Send + Sync + 'static>(params: P) -> Result<(Params, String)> {
    let json = serde_json::to_string(&params)?;
    Ok((Arc::new(params), json))
}

fn run_erased<S: Stage>(
    params: &(dyn Any + Send + Sync),
    inputs: &StageInputs<'_>,
    reads: &mut dyn ExtraReads,
) -> Result<StageOutput> {
    let params = params
        .downcast_ref::<S::Params>()
        .ok_or_else(|| anyhow!("stage bug: {} was given parameters of another stage", S::NAME))?;
    S::run(params, inputs, reads)
}

fn parse_params<S: Stage>(json: &str) -> Result<Params> {
    let params: S::Params = serde_json::from_str(json)?;
    Ok(Arc::new(params))
}
