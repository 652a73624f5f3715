//! The set of stage kinds a `smrun` build knows.

use crate::descriptor::StageDescriptor;

/// Stage kinds by name. Built by `smrun` from every stage crate's `DESCRIPTORS`.
#[derive(Debug, Clone, Default)]
pub struct Registry {
    stages: Vec<StageDescriptor>,
}

impl Registry {
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds stage kinds; a later kind with the same name replaces an earlier one.
    pub fn extend(&mut self, descriptors: &[StageDescriptor]) -> &mut Self {
        for d in descriptors {
            self.stages.retain(|s| s.kind != d.kind);
            self.stages.push(*d);
        }
        self.stages.sort_by_key(|s| s.kind);
        self
    }

    pub fn get(&self, kind: &str) -> Option<&StageDescriptor> {
        self.stages.iter().find(|s| s.kind == kind)
    }

    pub fn kinds(&self) -> impl Iterator<Item = &str> {
        self.stages.iter().map(|s| s.kind)
    }

    pub fn stages(&self) -> &[StageDescriptor] {
        &self.stages
    }
}
