//! The WINDOW XML document of a model's trees.

use super::build::generate_tree_of_rank;
use super::settings::{TreeSettings, TreeStats, rank_for};
use crate::band::SpectralBand;
use crate::component::Component;
use crate::ttree::Rank;

/// A tree document of every component of a model that `settings` keeps (Visible band, and
/// CIE-X / CIE-Z when the model has colour).
pub fn tree_document(
    model: &crate::fit::Model,
    components: &[Component],
    settings: &TreeSettings,
    material: crate::xml::Material,
) -> (crate::xml::BsdfDocument, Vec<TreeStats>) {
    use crate::xml::{BsdfData, BsdfDocument, DataBlock, WavelengthData};
    let mut stats = Vec::new();
    let mut rank = Rank::Three;
    // The rank follows Visible's components (the colour channels share their symmetry).
    for it in model
        .in_band(crate::band::SpectralBand::Visible)
        .filter(|i| components.is_empty() || components.contains(&i.component))
    {
        if rank_for(it) == Rank::Four {
            rank = Rank::Four;
        }
    }
    // Trees are Radiance's: the Visible band, and colour (CIE-X, CIE-Z) when the model has it,
    // one WavelengthData per band as Radiance writes them.
    let mut spectra = Vec::new();
    for band in [
        SpectralBand::Visible,
        SpectralBand::CieX,
        SpectralBand::CieZ,
    ] {
        let mut blocks = Vec::new();
        for it in model
            .in_band(band)
            .filter(|i| components.is_empty() || components.contains(&i.component))
        {
            // One file has one rank: an isotropic component of an anisotropic set is built as
            // rank 4.
            let (t, s) = generate_tree_of_rank(it, rank, settings);
            blocks.push(DataBlock::tree(it.component, t));
            stats.push(s);
        }
        if !blocks.is_empty() || band == SpectralBand::Visible {
            spectra.push(WavelengthData::of_band(band, blocks));
        }
    }
    let doc = BsdfDocument {
        comments: vec![format!(
            "Produced by gonio {} from a fitted model of {}: tensor tree, 2^{} cells per side",
            env!("CARGO_PKG_VERSION"),
            model.sample_name.as_deref().unwrap_or("an unnamed sample"),
            settings.log2_res
        )],
        window_element_type: "System".into(),
        material,
        geometry: None,
        data: BsdfData::TensorTree { rank, spectra },
        extra: vec![],
    };
    (doc, stats)
}
