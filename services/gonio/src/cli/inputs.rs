//! What several subcommands read the same way: a model file, one of its components, the
//! Material fields a file made from it may be given on the command line, and where the service
//! is with the token to call it by.

use anyhow::{Context, anyhow};
use clap::Args;
use gonio_core::component::Component;
use gonio_core::fit::{Interpolant, Model, read_model};
use gonio_core::xml::Material;
use gonio_workers::bsdf::model_material;
use std::path::Path;

/// Reads a `.gmod` file, naming it in every error.
pub fn load_model(path: &Path) -> anyhow::Result<Model> {
    let f =
        std::fs::File::open(path).with_context(|| format!("{}: cannot open", path.display()))?;
    read_model(&mut std::io::BufReader::new(f)).with_context(|| format!("{}", path.display()))
}

/// The model's interpolant of component `c`, or an error naming the file and the component.
pub fn component_of<'m>(
    model: &'m Model,
    path: &Path,
    c: Component,
) -> anyhow::Result<&'m Interpolant> {
    model.interpolant(c).ok_or_else(|| {
        anyhow!(
            "{}: the model has no {} component",
            path.display(),
            c.radiance_name()
        )
    })
}

/// The service's address and a bearer token, for the subcommands that call it.
#[derive(Debug, Clone, Args)]
pub struct ServiceArgs {
    /// The service's address.
    #[arg(
        long,
        env = "GONIO_SERVER",
        default_value = "http://127.0.0.1:8570",
        global = true
    )]
    pub server: String,
    /// A bearer token (`gonio token create`).
    #[arg(
        long,
        env = "GONIO_TOKEN",
        default_value = "",
        hide_env_values = true,
        global = true
    )]
    pub token: String,
}

impl ServiceArgs {
    pub fn client(&self) -> gonio_client::Client {
        gonio_client::Client::new(&self.server, &self.token)
    }
}

/// Material fields for the file's header; what is not given comes from the scans' headers.
#[derive(Debug, Clone, Args)]
pub struct MaterialArgs {
    #[arg(long)]
    pub manufacturer: Option<String>,
    #[arg(long)]
    pub device_type: Option<String>,
    #[arg(long)]
    pub thickness_mm: Option<f64>,
}

impl MaterialArgs {
    pub fn material(&self, model: &Model) -> Material {
        model_material(
            model,
            self.manufacturer.clone(),
            self.device_type.clone(),
            self.thickness_mm,
        )
    }
}
