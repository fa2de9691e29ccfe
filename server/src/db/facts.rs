//! What each GPU is, beside how fast it is: the `machine.gpu` facts of its newest run that had
//! any, kept in `gpu_facts` by triggers on `runs` (migrations `sqlite/0008_gpu_facts.sql`,
//! `postgres/0007_gpu_facts.sql`, which say what a delete or a regroup does), read here one row
//! per GPU with the GPU's first-seen date.

use super::Store;
use crate::with_pool;
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use utoipa::ToSchema;

/// A GPU's facts: those of its newest run that reported any, with that run's driver. Field
/// names are those of the run's `machine.gpu`; `null` where the run did not say (never guessed).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct StoredGpuFacts {
    /// PCI vendor id (e.g. 4318 = 0x10de).
    pub pci_vendor_id: Option<i64>,
    /// PCI device id.
    pub pci_device_id: Option<i64>,
    pub pci_revision: Option<i64>,
    /// Dedicated video memory, MiB.
    pub vram_mb: Option<i64>,
    /// Highest core clock, MHz.
    pub max_core_clock_mhz: Option<i64>,
    /// Highest core-profile OpenGL version the driver created a context for, e.g. `4.6`.
    pub max_gl_version: Option<String>,
    /// GLSL version of that context, e.g. `4.60`.
    pub max_glsl_version: Option<String>,
    /// Driver version (as parsed from `GL_VERSION`) of the run that reported these facts.
    pub driver_version: Option<String>,
    /// When the run that reported them arrived (RFC 3339).
    pub reported_at: String,
    /// Vendor name of `pci_vendor_id` in the server's PCI ID database (`pci.ids`), when it has
    /// one.
    pub pci_vendor_name: Option<String>,
    /// Device name of `pci_vendor_id`:`pci_device_id` in the PCI ID database, when it has one.
    pub pci_device_name: Option<String>,
}

/// A GPU's first-seen date and its facts, `None` when no run of it reported any.
#[derive(Debug, Clone, PartialEq)]
pub struct GpuFactsEntry {
    pub first_seen: String,
    pub facts: Option<StoredGpuFacts>,
}

#[derive(sqlx::FromRow)]
struct Row {
    gpu_id: i64,
    first_seen: String,
    run_seq: Option<i64>,
    driver_version: Option<String>,
    reported_at: Option<String>,
    pci_vendor_id: Option<i64>,
    pci_device_id: Option<i64>,
    pci_revision: Option<i64>,
    vram_mb: Option<i64>,
    max_core_clock_mhz: Option<i64>,
    max_gl_version: Option<String>,
    max_glsl_version: Option<String>,
}

const COLUMNS: &str = "g.id AS gpu_id, g.first_seen, f.run_seq, f.driver_version, f.reported_at,
    f.pci_vendor_id, f.pci_device_id, f.pci_revision, f.vram_mb, f.max_core_clock_mhz,
    f.max_gl_version, f.max_glsl_version";

impl Row {
    fn into_entry(self, names: &crate::pci_ids::PciIds) -> (i64, GpuFactsEntry) {
        let facts = self.run_seq.map(|_| {
            let vendor = self.pci_vendor_id.and_then(|v| u16::try_from(v).ok());
            let device = self.pci_device_id.and_then(|d| u16::try_from(d).ok());
            StoredGpuFacts {
                pci_vendor_name: vendor.and_then(|v| names.vendor(v)).map(str::to_owned),
                pci_device_name: vendor
                    .zip(device)
                    .and_then(|(v, d)| names.device(v, d))
                    .map(str::to_owned),
                pci_vendor_id: self.pci_vendor_id,
                pci_device_id: self.pci_device_id,
                pci_revision: self.pci_revision,
                vram_mb: self.vram_mb,
                max_core_clock_mhz: self.max_core_clock_mhz,
                max_gl_version: self.max_gl_version,
                max_glsl_version: self.max_glsl_version,
                driver_version: self.driver_version,
                reported_at: self.reported_at.unwrap_or_default(),
            }
        });
        (
            self.gpu_id,
            GpuFactsEntry {
                first_seen: self.first_seen,
                facts,
            },
        )
    }
}

/// The facts and first-seen dates of the given GPUs (ids without a GPU row are left out),
/// with names from the server's PCI ID database ([`crate::pci_ids::current`]).
pub async fn facts_of_gpus(
    db: &Store,
    gpu_ids: &[i64],
) -> sqlx::Result<HashMap<i64, GpuFactsEntry>> {
    if gpu_ids.is_empty() {
        return Ok(HashMap::new());
    }
    let ids = serde_json::to_string(gpu_ids).unwrap_or_else(|_| "[]".to_owned());
    let sql = format!(
        "SELECT {COLUMNS} FROM gpus g LEFT JOIN gpu_facts f ON f.gpu_id = g.id
         WHERE g.id {}",
        db.in_ids("$1")
    );
    let rows: Vec<Row> = with_pool!(db, pool => sqlx::query_as(&sql)
        .bind(ids)
        .fetch_all(pool)
        .await)?;
    let names = crate::pci_ids::current();
    Ok(rows.into_iter().map(|r| r.into_entry(&names)).collect())
}

/// One GPU's facts (see [`facts_of_gpus`]).
pub async fn facts_of_gpu(db: &Store, gpu_id: i64) -> sqlx::Result<Option<GpuFactsEntry>> {
    Ok(facts_of_gpus(db, &[gpu_id]).await?.remove(&gpu_id))
}

/// The run that supplied each GPU's facts (seq), for tests and repairs: `(gpu_id, run_seq)`.
pub async fn sources(db: &Store) -> sqlx::Result<Vec<(i64, i64)>> {
    with_pool!(db, pool => sqlx::query_as("SELECT gpu_id, run_seq FROM gpu_facts ORDER BY gpu_id")
        .fetch_all(pool)
        .await)
}
