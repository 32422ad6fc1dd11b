//! What several subcommands read the same way: a model file, one of its components, the
//! Material fields a file made from it may be given on the command line, and where the service
//! is with the token to call it by.

use anyhow::{Context, anyhow};
use clap::Args;
use gonio_core::component::Component;
use gonio_core::fit::{Interpolant, Model, read_model};
use gonio_core::xml::{Material, Thermal};
use gonio_workers::bsdf::{MaterialOverrides, model_material};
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
    /// A PEM file of CA certificates to trust beside the public web's: the lab's own CA, or
    /// the service's self-signed certificate (https servers only).
    #[arg(long, env = "GONIO_CA_CERT", global = true)]
    pub ca_cert: Option<std::path::PathBuf>,
}

impl ServiceArgs {
    pub fn client(&self) -> anyhow::Result<gonio_client::Client> {
        match &self.ca_cert {
            None => Ok(gonio_client::Client::new(&self.server, &self.token)),
            Some(path) => {
                let pem = std::fs::read(path)
                    .map_err(|e| anyhow::anyhow!("--ca-cert {}: {e}", path.display()))?;
                gonio_client::Client::with_ca(&self.server, &self.token, &pem)
                    .map_err(|e| anyhow::anyhow!("--ca-cert {}: {e}", path.display()))
            }
        }
    }
}

/// Material fields for the file's header; what is not given comes from the scans' headers (the
/// same names as header keys: `#thickness_mm 1`, `#tir 0.1`, ...). A WINDOW file needs them all.
#[derive(Debug, Clone, Args)]
pub struct MaterialArgs {
    /// The product's name (the scans' `#sample_name` otherwise).
    #[arg(long)]
    pub name: Option<String>,
    #[arg(long)]
    pub manufacturer: Option<String>,
    /// One of the LBNL schema's device types; a fabric is "Woven shade".
    #[arg(long)]
    pub device_type: Option<String>,
    #[arg(long)]
    pub thickness_mm: Option<f64>,
    /// Thermal conductivity of the material, W/(m K).
    #[arg(long)]
    pub conductivity: Option<f64>,
    /// Hemispherical emissivity of WINDOW's front (exterior) side.
    #[arg(long)]
    pub emissivity_front: Option<f64>,
    /// Hemispherical emissivity of WINDOW's back (interior) side.
    #[arg(long)]
    pub emissivity_back: Option<f64>,
    /// Infrared transmittance (one value serves both sides).
    #[arg(long)]
    pub tir: Option<f64>,
    /// The open fraction air passes through.
    #[arg(long)]
    pub permeability: Option<f64>,
    /// The open fraction of the area (WINDOW's fallback for the permeability).
    #[arg(long)]
    pub openness: Option<f64>,
}

impl MaterialArgs {
    pub fn material(&self, model: &Model) -> Material {
        model_material(
            model,
            &MaterialOverrides {
                name: self.name.clone(),
                manufacturer: self.manufacturer.clone(),
                device_type: self.device_type.clone(),
                thickness_mm: self.thickness_mm,
                thermal: Thermal {
                    conductivity_w_per_mk: self.conductivity,
                    emissivity_front: self.emissivity_front,
                    emissivity_back: self.emissivity_back,
                    tir: self.tir,
                    effective_openness: self.openness,
                    permeability_factor: self.permeability,
                },
            },
        )
    }
}
