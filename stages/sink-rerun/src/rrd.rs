//! Reading a saved recording back, to check what a run logged: `rerun rrd verify` through
//! the CLI of the matching version (the footer check only exists there), and the SDK's own
//! decoder for the contents (entity paths, instance counts per component), which avoids
//! parsing the CLI's table printout.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

use rerun::{ChunkStore, ChunkStoreConfig, StoreKind};

use crate::error::SinkError;

/// Where tools/fetch-rerun.sh puts the viewer/CLI, relative to the repository root.
pub const CACHED_CLI: &str = ".cache/rerun/rerun";

/// The fetched CLI under `repo_root`, when it is there.
pub fn cached_cli(repo_root: &Path) -> Option<PathBuf> {
    let path = repo_root.join(CACHED_CLI);
    path.is_file().then_some(path)
}

/// Runs `rerun rrd verify FILE` (which also checks the footer); the CLI's output on failure.
pub fn verify_with_cli(cli: &Path, rrd: &Path) -> Result<(), SinkError> {
    let out = Command::new(cli)
        .args(["rrd", "verify"])
        .arg(rrd)
        .output()
        .map_err(|e| SinkError::Rerun(format!("cannot run {}: {e}", cli.display())))?;
    if out.status.success() {
        Ok(())
    } else {
        Err(SinkError::Rerun(format!(
            "rerun rrd verify {} failed ({}): {}{}",
            rrd.display(),
            out.status,
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        )))
    }
}

/// One entity of a recording.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct EntitySummary {
    /// Rows logged (static and temporal).
    pub rows: usize,
    /// Per component (`"Points3D:positions"`, ...): instance count of each row, in row order.
    pub instances: BTreeMap<String, Vec<usize>>,
    /// Timelines the entity's rows are indexed on.
    pub timelines: Vec<String>,
}

impl EntitySummary {
    /// Instance count of the component in its latest row.
    pub fn latest(&self, component: &str) -> Option<usize> {
        self.instances
            .get(component)
            .and_then(|v| v.last().copied())
    }

    /// Whether any row carries the component.
    pub fn has(&self, component: &str) -> bool {
        self.instances.contains_key(component)
    }
}

/// The data (not blueprint) entities of a recording, by path (`"/world/boxes"`, ...).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct RrdSummary {
    /// Entities by path with a leading `/`.
    pub entities: BTreeMap<String, EntitySummary>,
    /// Whether a blueprint store was saved with the recording.
    pub has_blueprint: bool,
}

impl RrdSummary {
    /// The entity at `path` (with or without the leading `/`).
    pub fn entity(&self, path: &str) -> Option<&EntitySummary> {
        let key = if path.starts_with('/') {
            path.to_owned()
        } else {
            format!("/{path}")
        };
        self.entities.get(&key)
    }

    /// Entities strictly below `prefix` (children at any depth).
    pub fn children<'a>(
        &'a self,
        prefix: &str,
    ) -> impl Iterator<Item = (&'a String, &'a EntitySummary)> + 'a {
        let p = format!("/{}/", prefix.trim_matches('/'));
        self.entities.iter().filter(move |(k, _)| k.starts_with(&p))
    }
}

/// Decodes an `.rrd` with the SDK and summarises its recording store(s).
pub fn read_summary(rrd: &Path) -> Result<RrdSummary, SinkError> {
    let mut file = std::fs::File::open(rrd)
        .map_err(|e| SinkError::Rerun(format!("cannot open {}: {e}", rrd.display())))?;
    let stores = ChunkStore::from_rrd_reader(&ChunkStoreConfig::ALL_DISABLED, &mut file)
        .map_err(|e| SinkError::Rerun(format!("cannot decode {}: {e:#}", rrd.display())))?;
    let mut summary = RrdSummary::default();
    for (id, store) in &stores {
        if id.kind() == StoreKind::Blueprint {
            summary.has_blueprint = true;
            continue;
        }
        // (row id, instances) per component, sorted by row id across chunks.
        let mut rows: BTreeMap<String, BTreeMap<String, Vec<(rerun::log::RowId, usize)>>> =
            BTreeMap::new();
        for chunk in store.iter_physical_chunks() {
            let path = chunk.entity_path().to_string();
            let entity = summary.entities.entry(path.clone()).or_default();
            entity.rows += chunk.num_rows();
            for timeline in chunk.timelines().keys() {
                let name = timeline.to_string();
                if !entity.timelines.contains(&name) {
                    entity.timelines.push(name);
                }
            }
            let per_component = rows.entry(path).or_default();
            for component in chunk.components_identifiers() {
                let row_ids = chunk.component_row_ids(component);
                let spans = chunk.iter_component_offsets(component);
                per_component
                    .entry(component.to_string())
                    .or_default()
                    .extend(row_ids.zip(spans.map(|s| s.len)));
            }
        }
        for (path, components) in rows {
            let entity = summary.entities.entry(path).or_default();
            for (component, mut counts) in components {
                counts.sort_by_key(|(row, _)| *row);
                entity
                    .instances
                    .insert(component, counts.into_iter().map(|(_, n)| n).collect());
            }
            entity.timelines.sort();
        }
    }
    Ok(summary)
}
