//! The four scattering components, and their names in the two worlds that disagree on "front".
//!
//! gonio follows Radiance: the front (+Z) faces indoors. WINDOW calls the exterior side "front".
//! So WINDOW's "Transmission Front" (light arriving from outdoors) is Radiance's `tb`. The
//! mapping below is the one both Radiance loaders apply (`src/common/bsdf_m.c`, `bsdf_t.c`);
//! checkBSDF prints the same four as "Interior Refl", "Exterior Refl", "Int->Ext Trans",
//! "Ext->Int Trans".

use crate::geom::Side;
use serde::{Deserialize, Serialize};
use std::fmt;

/// Transmission or reflection, with the side the light arrives from (gonio/Radiance sides).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum Component {
    /// Light from the interior side reflected back into it: Radiance `rf`, WINDOW "Reflection Back".
    InteriorReflection,
    /// Light from the exterior reflected back outdoors: Radiance `rb`, WINDOW "Reflection Front".
    ExteriorReflection,
    /// Light from the interior transmitted outdoors: Radiance `tf`, WINDOW "Transmission Back".
    InteriorToExterior,
    /// Light from the exterior transmitted indoors: Radiance `tb`, WINDOW "Transmission Front".
    ExteriorToInterior,
}

impl Component {
    pub const ALL: [Component; 4] = [
        Component::InteriorReflection,
        Component::ExteriorReflection,
        Component::InteriorToExterior,
        Component::ExteriorToInterior,
    ];

    /// The component of light arriving on `incident` and leaving on `exit`.
    pub fn from_sides(incident: Side, exit: Side) -> Component {
        match (incident, exit) {
            (Side::Front, Side::Front) => Component::InteriorReflection,
            (Side::Back, Side::Back) => Component::ExteriorReflection,
            (Side::Front, Side::Back) => Component::InteriorToExterior,
            (Side::Back, Side::Front) => Component::ExteriorToInterior,
        }
    }

    /// The side the light arrives from.
    pub fn incident_side(self) -> Side {
        match self {
            Component::InteriorReflection | Component::InteriorToExterior => Side::Front,
            Component::ExteriorReflection | Component::ExteriorToInterior => Side::Back,
        }
    }

    /// The side the scattered light leaves on.
    pub fn exit_side(self) -> Side {
        match self {
            Component::InteriorReflection | Component::ExteriorToInterior => Side::Front,
            Component::ExteriorReflection | Component::InteriorToExterior => Side::Back,
        }
    }

    pub fn is_transmission(self) -> bool {
        self.incident_side() != self.exit_side()
    }

    /// The component that carries the same light paths reversed (reciprocity partner):
    /// itself for reflection, the other transmission for transmission.
    pub fn reciprocal(self) -> Component {
        Component::from_sides(self.exit_side(), self.incident_side())
    }

    /// The same kind of component lit from the other side: `rf` <-> `rb`, `tf` <-> `tb`.
    pub fn opposite_side(self) -> Component {
        Component::from_sides(self.incident_side().opposite(), self.exit_side().opposite())
    }

    /// Radiance's short name: `rf`, `rb`, `tf`, `tb`.
    pub fn radiance_name(self) -> &'static str {
        match self {
            Component::InteriorReflection => "rf",
            Component::ExteriorReflection => "rb",
            Component::InteriorToExterior => "tf",
            Component::ExteriorToInterior => "tb",
        }
    }

    pub fn from_radiance_name(name: &str) -> Option<Component> {
        Component::ALL
            .into_iter()
            .find(|c| c.radiance_name() == name)
    }

    /// WINDOW's `WavelengthDataDirection` text.
    pub fn window_name(self) -> &'static str {
        match self {
            Component::InteriorReflection => "Reflection Back",
            Component::ExteriorReflection => "Reflection Front",
            Component::InteriorToExterior => "Transmission Back",
            Component::ExteriorToInterior => "Transmission Front",
        }
    }

    /// Parses a `WavelengthDataDirection`, tolerating case and surrounding or doubled spaces.
    pub fn from_window_name(name: &str) -> Option<Component> {
        let norm: Vec<String> = name
            .split_whitespace()
            .map(|w| w.to_ascii_lowercase())
            .collect();
        Component::ALL.into_iter().find(|c| {
            let want: Vec<String> = c
                .window_name()
                .split(' ')
                .map(|w| w.to_ascii_lowercase())
                .collect();
            want == norm
        })
    }

    /// The label checkBSDF prints for this component.
    pub fn checkbsdf_label(self) -> &'static str {
        match self {
            Component::InteriorReflection => "Interior Refl",
            Component::ExteriorReflection => "Exterior Refl",
            Component::InteriorToExterior => "Int->Ext Trans",
            Component::ExteriorToInterior => "Ext->Int Trans",
        }
    }
}

impl fmt::Display for Component {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} ({})", self.checkbsdf_label(), self.radiance_name())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn window_and_radiance_call_opposite_sides_front() {
        let pairs = [
            ("Transmission Front", "tb"),
            ("Transmission Back", "tf"),
            ("Reflection Front", "rb"),
            ("Reflection Back", "rf"),
        ];
        for (window, radiance) in pairs {
            let c = Component::from_window_name(window).unwrap();
            assert_eq!(c.radiance_name(), radiance, "{window}");
            assert_eq!(Component::from_radiance_name(radiance), Some(c));
            assert_eq!(c.window_name(), window);
        }
    }

    #[test]
    fn sides_decide_the_component() {
        assert_eq!(
            Component::from_sides(Side::Front, Side::Back).radiance_name(),
            "tf"
        );
        assert_eq!(
            Component::from_sides(Side::Back, Side::Front).radiance_name(),
            "tb"
        );
        assert_eq!(
            Component::from_sides(Side::Front, Side::Front).radiance_name(),
            "rf"
        );
        assert_eq!(
            Component::from_sides(Side::Back, Side::Back).radiance_name(),
            "rb"
        );
        for c in Component::ALL {
            assert_eq!(Component::from_sides(c.incident_side(), c.exit_side()), c);
            assert_eq!(c.reciprocal().reciprocal(), c);
        }
        assert_eq!(
            Component::InteriorToExterior.reciprocal(),
            Component::ExteriorToInterior
        );
        assert_eq!(
            Component::InteriorReflection.reciprocal(),
            Component::InteriorReflection
        );
    }

    #[test]
    fn window_names_are_read_leniently() {
        assert_eq!(
            Component::from_window_name("  transmission   FRONT "),
            Some(Component::ExteriorToInterior)
        );
        assert_eq!(Component::from_window_name("Absorbed Front"), None);
    }
}
