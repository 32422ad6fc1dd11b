//! Scene profiles: which incident directions, components and bands a scene will ask a BSDF
//! for, so a generator can leave out (or keep coarse) what the scene never samples and the lab
//! can measure only what it needs.
//!
//! A profile is a TOML file. Either a site, a facade and hours of use, from which the sun's
//! incident directions over a year follow (`solar`, NOAA's algorithm after Meeus), or an
//! explicit list of incident directions in the sample frame:
//!
//! ```toml
//! name = "Office, south facade"
//! components = ["tb", "rb"]      # Radiance names; default: those the scene's light reaches
//! bands = ["visible"]            # default ["visible"]
//! margin_deg = 5.0               # default 5
//!
//! [site]
//! latitude_deg = 37.87           # north positive
//! longitude_deg = -122.27        # east positive
//! utc_offset_h = -8              # local standard time (no daylight saving)
//!
//! [facade]
//! azimuth_deg = 180              # outward normal, clockwise from north
//! tilt_deg = 90                  # from horizontal: 90 vertical, 0 a skylight
//!
//! [hours]
//! first_hour = 8.0               # local standard time, inclusive
//! last_hour = 18.0
//! days = ["mon", "tue", "wed", "thu", "fri"]   # or "all" (the default)
//! step_minutes = 30              # default 30
//! year = 2025                    # default 2025
//! ```
//!
//! or, instead of `[site]`, `[facade]` and `[hours]`:
//!
//! ```toml
//! [[direction]]
//! theta_deg = 135                # sample frame: above 90 lights the back (exterior) side
//! phi_deg = 90
//! ```
//!
//! The sample frame (`geom`; Radiance `doc/notes/BSDFdirections.txt`; Ward et al. 2021,
//! Appendix A): +Z is the normal into the room (Radiance's front), +Y is "up" in the sample
//! plane (the up-slope direction; the zenith for a vertical facade), +X = Y x Z is to the right
//! as seen from the room looking out (west for a south facade). The sun lights the exterior,
//! so its incident directions lie on the back side (z < 0): theta > 90, and phi in 0..180 for
//! a vertical facade, since the sun is above the horizon.

mod plan;
pub mod solar;

pub use plan::{PlanProposal, PlanSettings, ProposeError, propose_plan};

use crate::component::Component;
use crate::geom::{Direction, Side};
use nalgebra::Vector3;
use serde::Deserialize;
use std::collections::HashMap;
use std::ops::Range;
use std::path::Path;
use toml::Spanned;

/// Scene directions closer than this are kept once (a year at a 30-minute step gives a few
/// thousand sun directions; the BSDF does not change over half a degree).
pub const DEDUPLICATION_DEG: f64 = 0.5;

/// A bad scene file: where and what was expected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{path}:{}{kind}", if *line > 0 { format!("{line}: ") } else { " ".to_string() })]
pub struct SceneError {
    pub path: String,
    /// 1-based; 0 for a problem of the whole file.
    pub line: usize,
    pub kind: SceneErrorKind,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SceneErrorKind {
    #[error("cannot read the file: {0}")]
    Io(String),
    #[error("{0}")]
    Toml(String),
    #[error("{field} = {value}: expected {expected}")]
    OutOfRange {
        field: &'static str,
        value: f64,
        expected: &'static str,
    },
    #[error("unknown component {0:?}: expected one of rf, rb, tf, tb")]
    UnknownComponent(String),
    #[error("unknown day {0:?}: expected mon, tue, wed, thu, fri, sat, sun, or days = \"all\"")]
    UnknownDay(String),
    #[error("{field}: expected at least one entry")]
    Empty { field: &'static str },
    #[error(
        "no incident directions: give [site], [facade] and [hours] (the sun over a year), or a [[direction]] list"
    )]
    NoSource,
    #[error("[{missing}] is missing: a site scene needs [site], [facade] and [hours]")]
    Incomplete { missing: &'static str },
    #[error("a [[direction]] list beside [site], [facade] or [hours]: give one of the two")]
    BothSources,
    #[error("first_hour = {first} is after last_hour = {last}")]
    HoursReversed { first: f64, last: f64 },
    #[error("theta_deg = 90 lies in the sample plane: an incident direction needs a side")]
    Grazing,
    #[error("the sun never stands in front of the facade during the hours of use")]
    NeverSunlit,
}

/// Where a scene's directions come from.
#[derive(Debug, Clone, PartialEq)]
pub enum SceneSource {
    /// The sun over a year.
    Site {
        site: Site,
        facade: Facade,
        hours: Hours,
    },
    /// Directions given one by one.
    Directions,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Site {
    pub latitude_deg: f64,
    pub longitude_deg: f64,
    /// Local standard time minus UT, hours.
    pub utc_offset_h: f64,
}

/// A facade's orientation, and from it the sample frame (see the module doc).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Facade {
    /// Outward normal, clockwise from north (180 = south).
    pub azimuth_deg: f64,
    /// From horizontal: 90 vertical, 0 a horizontal skylight facing up.
    pub tilt_deg: f64,
}

impl Facade {
    /// The sample axes X, Y, Z in east-north-up coordinates.
    pub fn axes_enu(&self) -> [Vector3<f64>; 3] {
        let (sa, ca) = self.azimuth_deg.to_radians().sin_cos();
        let (st, ct) = self.tilt_deg.to_radians().sin_cos();
        let outward = Vector3::new(st * sa, st * ca, ct);
        let z = -outward;
        // Up-slope in the sample plane.
        let y = Vector3::new(-ct * sa, -ct * ca, st);
        [y.cross(&z), y, z]
    }

    /// The incident direction (towards the sun) in the sample frame, if the sun lies in front of
    /// the facade (on its exterior side). The horizon is the caller's business.
    pub fn sun_direction(&self, sun: &solar::SunPosition) -> Option<Direction> {
        self.incident_direction(solar::sun_vector_enu(sun))
    }

    fn incident_direction(&self, s: Vector3<f64>) -> Option<Direction> {
        let [x, y, z] = self.axes_enu();
        let d = Direction::from_xyz(x.dot(&s), y.dot(&s), z.dot(&s))?;
        (d.z() < 0.0).then_some(d)
    }
}

/// When the scene is in use.
#[derive(Debug, Clone, PartialEq)]
pub struct Hours {
    /// Local standard time, hours, both inclusive.
    pub first_hour: f64,
    pub last_hour: f64,
    /// 0 = Monday .. 6 = Sunday.
    pub days: Vec<u32>,
    pub step_minutes: f64,
    pub year: i32,
}

/// One side's scene directions, sorted by theta so a cone query looks at a band only.
#[derive(Debug, Clone, PartialEq, Default)]
struct DirectionSet {
    dirs: Vec<Direction>,
    theta_rad: Vec<f64>,
    /// Samples (sun positions) folded into each direction by deduplication.
    weights: Vec<usize>,
}

impl DirectionSet {
    fn new(mut v: Vec<(Direction, usize)>) -> DirectionSet {
        v.sort_by(|a, b| a.0.z().total_cmp(&b.0.z()).reverse());
        DirectionSet {
            theta_rad: v
                .iter()
                .map(|(d, _)| d.z().clamp(-1.0, 1.0).acos())
                .collect(),
            weights: v.iter().map(|p| p.1).collect(),
            dirs: v.into_iter().map(|p| p.0).collect(),
        }
    }

    fn within(&self, d: &Direction, r_rad: f64) -> bool {
        if self.dirs.is_empty() || !r_rad.is_finite() || r_rad < 0.0 {
            return false;
        }
        if r_rad >= std::f64::consts::PI {
            return true;
        }
        let t = d.z().clamp(-1.0, 1.0).acos();
        let lo = self.theta_rad.partition_point(|x| *x < t - r_rad);
        let hi = self.theta_rad.partition_point(|x| *x <= t + r_rad);
        let cos_r = r_rad.cos();
        self.dirs[lo..hi].iter().any(|s| s.dot(d) >= cos_r)
    }
}

/// Keeps one direction per cell of about `DEDUPLICATION_DEG`, counting what it absorbed.
fn deduplicate(dirs: impl IntoIterator<Item = Direction>) -> Vec<(Direction, usize)> {
    let q = DEDUPLICATION_DEG.to_radians();
    let mut index: HashMap<[i64; 3], usize> = HashMap::new();
    let mut out: Vec<(Direction, usize)> = Vec::new();
    for d in dirs {
        let key = d.xyz().map(|c| (c / q).round() as i64);
        match index.get(&key) {
            Some(&i) => out[i].1 += 1,
            None => {
                index.insert(key, out.len());
                out.push((d, 1));
            }
        }
    }
    out
}

/// A scene profile with its incident directions.
#[derive(Debug, Clone, PartialEq)]
pub struct Scene {
    pub name: String,
    pub components: Vec<Component>,
    /// Band names as written, lower case (`visible`, `solar`, ...).
    pub bands: Vec<String>,
    pub margin_deg: f64,
    pub source: SceneSource,
    /// Sun positions (or given directions) before deduplication.
    pub sample_count: usize,
    front: DirectionSet,
    back: DirectionSet,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawScene {
    name: Spanned<String>,
    components: Option<Spanned<Vec<Spanned<String>>>>,
    bands: Option<Spanned<Vec<Spanned<String>>>>,
    margin_deg: Option<Spanned<f64>>,
    site: Option<Spanned<RawSite>>,
    facade: Option<Spanned<RawFacade>>,
    hours: Option<Spanned<RawHours>>,
    direction: Option<Spanned<Vec<Spanned<RawDirection>>>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSite {
    latitude_deg: Spanned<f64>,
    longitude_deg: Spanned<f64>,
    utc_offset_h: Spanned<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFacade {
    azimuth_deg: Spanned<f64>,
    tilt_deg: Spanned<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(untagged)]
enum RawDays {
    All(String),
    List(Vec<String>),
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawHours {
    first_hour: Spanned<f64>,
    last_hour: Spanned<f64>,
    days: Option<Spanned<RawDays>>,
    step_minutes: Option<Spanned<f64>>,
    year: Option<Spanned<i32>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawDirection {
    theta_deg: Spanned<f64>,
    phi_deg: Spanned<f64>,
}

const DAY_NAMES: [&str; 7] = ["mon", "tue", "wed", "thu", "fri", "sat", "sun"];

/// Turns byte offsets into 1-based lines for errors.
struct Located<'a> {
    text: &'a str,
    path: &'a str,
}

impl Located<'_> {
    fn line_of(&self, span: Range<usize>) -> usize {
        let end = span.start.min(self.text.len());
        self.text.as_bytes()[..end]
            .iter()
            .filter(|b| **b == b'\n')
            .count()
            + 1
    }
    fn err(&self, span: Range<usize>, kind: SceneErrorKind) -> SceneError {
        SceneError {
            path: self.path.to_string(),
            line: self.line_of(span),
            kind,
        }
    }
    fn whole(&self, kind: SceneErrorKind) -> SceneError {
        SceneError {
            path: self.path.to_string(),
            line: 0,
            kind,
        }
    }
    fn check(
        &self,
        v: &Spanned<f64>,
        field: &'static str,
        ok: impl Fn(f64) -> bool,
        expected: &'static str,
    ) -> Result<f64, SceneError> {
        let x = *v.get_ref();
        if x.is_finite() && ok(x) {
            Ok(x)
        } else {
            Err(self.err(
                v.span(),
                SceneErrorKind::OutOfRange {
                    field,
                    value: x,
                    expected,
                },
            ))
        }
    }
}

impl Scene {
    /// Parses a profile. Errors name the line (the file is called `<scene>`; `load` names it).
    pub fn from_toml_str(text: &str) -> Result<Scene, SceneError> {
        Scene::parse(text, "<scene>")
    }

    /// Reads and parses a profile file.
    pub fn load(path: &Path) -> Result<Scene, SceneError> {
        let shown = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| SceneError {
            path: shown.clone(),
            line: 0,
            kind: SceneErrorKind::Io(e.to_string()),
        })?;
        Scene::parse(&text, &shown)
    }

    fn parse(text: &str, path: &str) -> Result<Scene, SceneError> {
        let at = Located { text, path };
        let raw: RawScene = toml::from_str(text).map_err(|e| {
            let kind = SceneErrorKind::Toml(e.message().trim().to_string());
            match e.span() {
                Some(s) => at.err(s, kind),
                None => at.whole(kind),
            }
        })?;
        let margin_deg = match &raw.margin_deg {
            Some(m) => at.check(m, "margin_deg", |x| (0.0..=90.0).contains(&x), "0..=90")?,
            None => 5.0,
        };
        let bands = match &raw.bands {
            None => vec!["visible".to_string()],
            Some(b) if b.get_ref().is_empty() => {
                return Err(at.err(b.span(), SceneErrorKind::Empty { field: "bands" }));
            }
            Some(b) => b
                .get_ref()
                .iter()
                .map(|s| s.get_ref().trim().to_ascii_lowercase())
                .collect(),
        };
        let (source, samples) = match (&raw.site, &raw.direction) {
            (_, Some(d)) if raw.site.is_some() || raw.facade.is_some() || raw.hours.is_some() => {
                return Err(at.err(d.span(), SceneErrorKind::BothSources));
            }
            (None, None) if raw.facade.is_none() && raw.hours.is_none() => {
                return Err(at.whole(SceneErrorKind::NoSource));
            }
            (_, Some(list)) => {
                if list.get_ref().is_empty() {
                    return Err(at.err(list.span(), SceneErrorKind::Empty { field: "direction" }));
                }
                let mut v = Vec::new();
                for d in list.get_ref() {
                    let d = d.get_ref();
                    let theta = at.check(
                        &d.theta_deg,
                        "theta_deg",
                        |x| (0.0..=180.0).contains(&x),
                        "0..=180",
                    )?;
                    let phi = at.check(&d.phi_deg, "phi_deg", |_| true, "a finite number")?;
                    if theta == 90.0 {
                        return Err(at.err(d.theta_deg.span(), SceneErrorKind::Grazing));
                    }
                    v.push(Direction::from_angles_deg(theta, phi).expect("checked angles"));
                }
                (SceneSource::Directions, v)
            }
            (site, None) => {
                let site = site
                    .as_ref()
                    .ok_or_else(|| at.whole(SceneErrorKind::Incomplete { missing: "site" }))?;
                let facade = raw
                    .facade
                    .as_ref()
                    .ok_or_else(|| at.whole(SceneErrorKind::Incomplete { missing: "facade" }))?;
                let hours = raw
                    .hours
                    .as_ref()
                    .ok_or_else(|| at.whole(SceneErrorKind::Incomplete { missing: "hours" }))?;
                let site = parse_site(&at, site.get_ref())?;
                let facade = parse_facade(&at, facade.get_ref())?;
                let hours = parse_hours(&at, hours)?;
                let v = sun_directions(&site, &facade, &hours);
                if v.is_empty() {
                    return Err(at.whole(SceneErrorKind::NeverSunlit));
                }
                (
                    SceneSource::Site {
                        site,
                        facade,
                        hours,
                    },
                    v,
                )
            }
        };
        let sample_count = samples.len();
        let (front, back): (Vec<Direction>, Vec<Direction>) =
            samples.into_iter().partition(|d| d.z() > 0.0);
        let front = DirectionSet::new(deduplicate(front));
        let back = DirectionSet::new(deduplicate(back));
        let components = match &raw.components {
            None => Component::ALL
                .into_iter()
                .filter(|c| match c.incident_side() {
                    Side::Front => !front.dirs.is_empty(),
                    Side::Back => !back.dirs.is_empty(),
                })
                .collect(),
            Some(list) => {
                if list.get_ref().is_empty() {
                    return Err(at.err(
                        list.span(),
                        SceneErrorKind::Empty {
                            field: "components",
                        },
                    ));
                }
                let mut v = Vec::new();
                for s in list.get_ref() {
                    let name = s.get_ref().as_str();
                    let c = Component::from_radiance_name(name).ok_or_else(|| {
                        at.err(s.span(), SceneErrorKind::UnknownComponent(name.to_string()))
                    })?;
                    if !v.contains(&c) {
                        v.push(c);
                    }
                }
                v
            }
        };
        Ok(Scene {
            name: raw.name.into_inner(),
            components,
            bands,
            margin_deg,
            source,
            sample_count,
            front,
            back,
        })
    }

    /// Whether the scene uses a component.
    pub fn uses(&self, c: Component) -> bool {
        self.components.contains(&c)
    }

    fn set(&self, side: Side) -> &DirectionSet {
        match side {
            Side::Front => &self.front,
            Side::Back => &self.back,
        }
    }

    /// The scene's incident directions on `c`'s incident side (deduplicated to about
    /// `DEDUPLICATION_DEG`), whether or not the scene lists `c`; empty when the scene never
    /// lights that side.
    pub fn incident_directions(&self, c: Component) -> Vec<Direction> {
        self.set(c.incident_side()).dirs.clone()
    }

    /// The same directions with the number of samples (sun positions) each stands for.
    pub fn weighted_directions(&self, side: Side) -> Vec<(Direction, usize)> {
        let s = self.set(side);
        s.dirs
            .iter()
            .copied()
            .zip(s.weights.iter().copied())
            .collect()
    }

    /// Whether a scene direction on `c`'s incident side lies within `margin_deg + extra_rad`
    /// of `d`. About log(n) plus the directions in a theta band of that width: fit for a call
    /// per tree cell.
    pub fn reaches(&self, c: Component, d: &Direction, extra_rad: f64) -> bool {
        self.set(c.incident_side())
            .within(d, self.margin_deg.to_radians() + extra_rad)
    }

    /// Hours of use with the sun on the facade over the year (site scenes).
    pub fn sunlit_hours(&self) -> Option<f64> {
        match &self.source {
            SceneSource::Site { hours, .. } => {
                Some(self.sample_count as f64 * hours.step_minutes / 60.0)
            }
            SceneSource::Directions => None,
        }
    }
}

fn parse_site(at: &Located, s: &RawSite) -> Result<Site, SceneError> {
    Ok(Site {
        latitude_deg: at.check(
            &s.latitude_deg,
            "latitude_deg",
            |x| (-90.0..=90.0).contains(&x),
            "-90..=90 (north positive)",
        )?,
        longitude_deg: at.check(
            &s.longitude_deg,
            "longitude_deg",
            |x| (-180.0..=180.0).contains(&x),
            "-180..=180 (east positive)",
        )?,
        utc_offset_h: at.check(
            &s.utc_offset_h,
            "utc_offset_h",
            |x| (-14.0..=14.0).contains(&x),
            "-14..=14 hours",
        )?,
    })
}

fn parse_facade(at: &Located, f: &RawFacade) -> Result<Facade, SceneError> {
    Ok(Facade {
        azimuth_deg: at.check(
            &f.azimuth_deg,
            "azimuth_deg",
            |x| (0.0..=360.0).contains(&x),
            "0..=360 clockwise from north",
        )?,
        tilt_deg: at.check(
            &f.tilt_deg,
            "tilt_deg",
            |x| (0.0..=180.0).contains(&x),
            "0..=180 (90 = vertical)",
        )?,
    })
}

fn parse_hours(at: &Located, h: &Spanned<RawHours>) -> Result<Hours, SceneError> {
    let r = h.get_ref();
    let in_day = |x: f64| (0.0..=24.0).contains(&x);
    let first = at.check(&r.first_hour, "first_hour", in_day, "0..=24")?;
    let last = at.check(&r.last_hour, "last_hour", in_day, "0..=24")?;
    if first > last {
        return Err(at.err(
            r.last_hour.span(),
            SceneErrorKind::HoursReversed { first, last },
        ));
    }
    let step_minutes = match &r.step_minutes {
        Some(s) => at.check(
            s,
            "step_minutes",
            |x| (1.0..=24.0 * 60.0).contains(&x),
            "1..=1440 minutes",
        )?,
        None => 30.0,
    };
    let days = match &r.days {
        None => (0..7).collect(),
        Some(d) => match d.get_ref() {
            RawDays::All(s) if s.eq_ignore_ascii_case("all") => (0..7).collect(),
            RawDays::All(s) => {
                return Err(at.err(d.span(), SceneErrorKind::UnknownDay(s.clone())));
            }
            RawDays::List(v) if v.is_empty() => {
                return Err(at.err(d.span(), SceneErrorKind::Empty { field: "days" }));
            }
            RawDays::List(v) => {
                let mut days = Vec::new();
                for s in v {
                    let key = s.to_ascii_lowercase();
                    let i = DAY_NAMES
                        .iter()
                        .position(|n| key.starts_with(n))
                        .ok_or_else(|| at.err(d.span(), SceneErrorKind::UnknownDay(s.clone())))?;
                    if !days.contains(&(i as u32)) {
                        days.push(i as u32);
                    }
                }
                days.sort();
                days
            }
        },
    };
    let year = match &r.year {
        Some(y) if (1800..=2100).contains(y.get_ref()) => *y.get_ref(),
        Some(y) => {
            return Err(at.err(
                y.span(),
                SceneErrorKind::OutOfRange {
                    field: "year",
                    value: *y.get_ref() as f64,
                    expected: "1800..=2100 (the solar algorithm's range)",
                },
            ));
        }
        None => 2025,
    };
    Ok(Hours {
        first_hour: first,
        last_hour: last,
        days,
        step_minutes,
        year,
    })
}

/// The sun's incident directions over the year of `hours`: every step of the hours of use on
/// the days of use, kept when the sun is above the horizon (refraction included) and in front
/// of the facade.
pub fn sun_directions(site: &Site, facade: &Facade, hours: &Hours) -> Vec<Direction> {
    let mut out = Vec::new();
    let step_h = hours.step_minutes / 60.0;
    let steps = ((hours.last_hour - hours.first_hour) / step_h + 1e-9).floor() as usize;
    for month in 1..=12 {
        for day in 1..=solar::days_in_month(hours.year, month) {
            if !hours
                .days
                .contains(&solar::weekday_monday0(hours.year, month, day))
            {
                continue;
            }
            for k in 0..=steps {
                let local = hours.first_hour + k as f64 * step_h;
                let p = solar::sun_position(
                    site.latitude_deg,
                    site.longitude_deg,
                    &solar::UtcTime {
                        year: hours.year,
                        month,
                        day,
                        // The day may wrap in UT; the Julian day takes hours outside 0..24.
                        hour: local - site.utc_offset_h,
                    },
                );
                if p.altitude_deg <= 0.0 {
                    continue;
                }
                if let Some(d) = facade.sun_direction(&p) {
                    out.push(d);
                }
            }
        }
    }
    out
}

#[cfg(test)]
mod tests;
