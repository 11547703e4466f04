//! The SQLite map store (rusqlite, bundled SQLite, WAL mode).
#![allow(unused_variables)]

use std::path::Path;

use topomap_traits::{FeatureSet, Result};

use crate::store::{EdgeRecord, ImageRecord, MapStore, NewImage, NodeId};
use crate::todo_err;

/// A map in an SQLite file (or in memory).
#[derive(Debug)]
pub struct SqliteStore {
    conn: rusqlite::Connection,
}

impl SqliteStore {
    /// Creates a new map file; refuses an existing file (`InvalidParameter`).
    pub fn create(path: &Path) -> Result<SqliteStore> {
        Err(todo_err("SqliteStore::create"))
    }
    /// Opens an existing map for reading and writing (migrating an older schema).
    pub fn open(path: &Path) -> Result<SqliteStore> {
        Err(todo_err("SqliteStore::open"))
    }
    /// Opens an existing map read-only (for queries while a writer adds images).
    pub fn open_read_only(path: &Path) -> Result<SqliteStore> {
        Err(todo_err("SqliteStore::open_read_only"))
    }
    /// Opens the map at `path`, creating it when the file does not exist.
    pub fn open_or_create(path: &Path) -> Result<SqliteStore> {
        Err(todo_err("SqliteStore::open_or_create"))
    }
    /// A map in memory (tests, scratch work).
    pub fn in_memory() -> Result<SqliteStore> {
        Err(todo_err("SqliteStore::in_memory"))
    }
}

impl MapStore for SqliteStore {
    fn backend(&self) -> &str {
        "sqlite"
    }
    fn schema_version(&self) -> Result<u32> {
        Err(todo_err("sqlite"))
    }
    fn add_image(&mut self, image: &NewImage<'_>, links: &[EdgeRecord]) -> Result<NodeId> {
        Err(todo_err("sqlite"))
    }
    fn add_images(&mut self, images: &[NewImage<'_>]) -> Result<Vec<NodeId>> {
        Err(todo_err("sqlite"))
    }
    fn put_edges(&mut self, edges: &[EdgeRecord]) -> Result<()> {
        Err(todo_err("sqlite"))
    }
    fn image_count(&self) -> Result<usize> {
        Err(todo_err("sqlite"))
    }
    fn images(&self) -> Result<Vec<ImageRecord>> {
        Err(todo_err("sqlite"))
    }
    fn image_by_name(&self, name: &str) -> Result<Option<ImageRecord>> {
        Err(todo_err("sqlite"))
    }
    fn features(&self, id: NodeId) -> Result<FeatureSet> {
        Err(todo_err("sqlite"))
    }
    fn edges(&self) -> Result<Vec<EdgeRecord>> {
        Err(todo_err("sqlite"))
    }
    fn set_places(&mut self, name: &str, labels: &[(NodeId, u32)]) -> Result<()> {
        Err(todo_err("sqlite"))
    }
    fn places(&self, name: &str) -> Result<Option<Vec<(NodeId, u32)>>> {
        Err(todo_err("sqlite"))
    }
    fn set_reduction(&mut self, name: &str, kept: &[NodeId]) -> Result<()> {
        Err(todo_err("sqlite"))
    }
    fn reduction(&self, name: &str) -> Result<Option<Vec<NodeId>>> {
        Err(todo_err("sqlite"))
    }
    fn put_blob(&mut self, name: &str, bytes: &[u8]) -> Result<()> {
        Err(todo_err("sqlite"))
    }
    fn blob(&self, name: &str) -> Result<Option<Vec<u8>>> {
        Err(todo_err("sqlite"))
    }
    fn set_meta(&mut self, key: &str, value: &str) -> Result<()> {
        Err(todo_err("sqlite"))
    }
    fn meta(&self, key: &str) -> Result<Option<String>> {
        Err(todo_err("sqlite"))
    }
}
