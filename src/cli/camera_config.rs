//! `--config FILE [--camera ID]` for the offline commands (`mask`, `eval`):
//! take a configured camera's parameters, face mapping, model and mask
//! settings from the same respectful.toml `serve` runs, so that what is
//! measured or masked offline is what the proxy does with that camera.

use crate::config::{CameraConfig, Config};
use anyhow::Context;
use clap::Args;
use std::path::PathBuf;

/// The flags; flattened into a subcommand's arguments.
#[derive(Debug, Clone, Args)]
pub struct CameraConfigArgs {
    /// Run with the settings of a camera in this config file
    /// (respectful.toml): its detector and tracker parameters, face mapping
    /// and model; flags given explicitly still win. The file is validated
    /// as for `serve` (its secrets must be set).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Which camera of --config (default: the config's default camera).
    #[arg(long, value_name = "ID", requires = "config")]
    pub camera: Option<String>,
}

impl CameraConfigArgs {
    /// The chosen camera, or `None` without `--config`.
    pub fn load(&self) -> anyhow::Result<Option<CameraConfig>> {
        let Some(path) = &self.config else {
            return Ok(None);
        };
        let mut config = Config::load(path)?;
        let id = self.camera.clone().unwrap_or_else(|| config.server.default_camera.clone());
        let Some(index) = config.cameras.iter().position(|c| c.id == id) else {
            let known: Vec<&str> = config.cameras.iter().map(|c| c.id.as_str()).collect();
            return Err(anyhow::anyhow!("no camera {id:?} in the config; its cameras: {}", known.join(", ")))
                .with_context(|| format!("{}", path.display()));
        };
        Ok(Some(config.cameras.swap_remove(index)))
    }
}
