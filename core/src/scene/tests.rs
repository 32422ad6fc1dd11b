use super::solar::{SunPosition, UtcTime, sun_position};
use super::*;
use crate::fit::symmetry::Symmetry;
use crate::geom::wrap_phi_deg;

const EXAMPLE: &str = include_str!("../../../docs/scenes/south-office.toml");

fn sun(altitude_deg: f64, azimuth_deg: f64) -> SunPosition {
    SunPosition {
        azimuth_deg,
        altitude_deg,
        declination_deg: 0.0,
        equation_of_time_min: 0.0,
    }
}

const SOUTH_WALL: Facade = Facade {
    azimuth_deg: 180.0,
    tilt_deg: 90.0,
};
const ROOF: Facade = Facade {
    azimuth_deg: 180.0,
    tilt_deg: 0.0,
};

#[test]
fn the_noon_sun_on_a_south_wall_stands_up_in_the_sample_frame() {
    for lat in [0.0, 20.0, 37.87, 52.5] {
        // At the equinox the noon sun stands 90 - L above the southern horizon: on a vertical
        // facade that is 90 - L from the outward normal (theta = 90 + L, straight up, phi 90);
        // on a horizontal skylight it is L from the normal.
        let s = sun(90.0 - lat, 180.0);
        let d = SOUTH_WALL.sun_direction(&s).unwrap();
        assert_eq!(d.side(), Some(Side::Back));
        assert!((180.0 - d.theta_deg() - (90.0 - lat)).abs() < 1e-9, "{lat}");
        if lat < 90.0 {
            assert!((d.phi_deg() - 90.0).abs() < 1e-9);
        }
        let r = ROOF.sun_direction(&s).unwrap();
        assert!((180.0 - r.theta_deg() - lat).abs() < 1e-9, "{lat}");
    }
}

#[test]
fn the_frame_has_x_to_the_right_seen_from_the_room() {
    // Looking out of a south window, the east (morning) sun is on the left: x < 0, phi > 90.
    let morning = SOUTH_WALL.sun_direction(&sun(20.0, 120.0)).unwrap();
    assert!(morning.x() < 0.0 && morning.y() > 0.0);
    assert!(morning.phi_deg() > 90.0 && morning.phi_deg() < 180.0);
    // Out of an east window the south-east sun is on the right.
    let east = Facade {
        azimuth_deg: 90.0,
        tilt_deg: 90.0,
    };
    let d = east.sun_direction(&sun(10.0, 120.0)).unwrap();
    assert!(d.x() > 0.0);
    // Straight out of the east window, 10 deg up: 10 deg from the normal, phi 90.
    let d = east.sun_direction(&sun(10.0, 90.0)).unwrap();
    assert!((180.0 - d.theta_deg() - 10.0).abs() < 1e-9);
    assert!((d.phi_deg() - 90.0).abs() < 1e-9);
    // The sun behind the facade does not light it.
    assert!(SOUTH_WALL.sun_direction(&sun(30.0, 0.0)).is_none());
    // The axes are orthonormal and right-handed for any orientation.
    for (a, t) in [(0.0, 0.0), (33.0, 45.0), (200.0, 90.0), (300.0, 135.0)] {
        let [x, y, z] = Facade {
            azimuth_deg: a,
            tilt_deg: t,
        }
        .axes_enu();
        for (u, v) in [(x, y), (y, z), (z, x)] {
            assert!(u.dot(&v).abs() < 1e-12);
        }
        assert!((x.cross(&y).dot(&z) - 1.0).abs() < 1e-12, "x cross y = z");
    }
}

#[test]
fn the_equinox_noon_sun_from_the_algorithm_stands_at_90_minus_the_latitude() {
    // 2025 March 20 (equinox 09:01 UT), at longitude 0: solar noon is 12 h UT minus the
    // equation of time.
    for lat in [0.0f64, 37.87, 52.5] {
        let noon = sun_position(
            lat,
            0.0,
            &UtcTime {
                year: 2025,
                month: 3,
                day: 20,
                hour: 12.0,
            },
        );
        let p = sun_position(
            lat,
            0.0,
            &UtcTime {
                year: 2025,
                month: 3,
                day: 20,
                hour: 12.0 - noon.equation_of_time_min / 60.0,
            },
        );
        // Declination within 0.2 deg of zero that day; refraction adds under 0.03 deg here.
        assert!(p.declination_deg.abs() < 0.2, "{}", p.declination_deg);
        assert!(
            (p.altitude_deg - (90.0 - lat)).abs() < 0.25,
            "{lat}: {}",
            p.altitude_deg
        );
        if lat > 1.0 {
            assert!((p.azimuth_deg - 180.0).abs() < 0.2, "{}", p.azimuth_deg);
            let d = SOUTH_WALL.sun_direction(&p).unwrap();
            assert!((180.0 - d.theta_deg() - (90.0 - lat)).abs() < 0.25);
        }
    }
}

#[test]
fn the_example_profile_gives_a_year_of_sun_in_front_of_the_facade() {
    let s = Scene::from_toml_str(EXAMPLE).unwrap();
    assert_eq!(s.name, "Berkeley office, south facade");
    assert_eq!(
        s.components,
        vec![Component::ExteriorToInterior, Component::ExteriorReflection]
    );
    assert_eq!(s.bands, vec!["visible"]);
    assert!(s.uses(Component::ExteriorToInterior) && !s.uses(Component::InteriorReflection));
    // 261 weekdays in 2025, 21 half-hour steps a day; the sun is on a south wall for most
    // of them, never for all (early mornings and late afternoons in summer).
    assert!(
        s.sample_count > 3000 && s.sample_count < 261 * 21,
        "{}",
        s.sample_count
    );
    let back = s.incident_directions(Component::ExteriorToInterior);
    assert!(back.len() > 200 && back.len() < s.sample_count);
    assert!(
        s.incident_directions(Component::InteriorToExterior)
            .is_empty()
    );
    for d in &back {
        assert!(d.z() < 0.0, "on the exterior side");
        assert!(d.y() > 0.0, "the sun is above the horizon");
    }
    // At 37.87 N the noon sun stands between 28.7 and 75.6 deg high: the smallest angle from
    // the wall's normal is the winter-solstice noon altitude.
    let min_from_normal = back
        .iter()
        .map(|d| 180.0 - d.theta_deg())
        .fold(f64::INFINITY, f64::min);
    assert!((min_from_normal - 28.7).abs() < 1.5, "{min_from_normal}");
    // Every direction reaches itself; the view out of the room (front) and the ground are
    // never reached.
    let c = Component::ExteriorToInterior;
    assert!(back.iter().all(|d| s.reaches(c, d, 0.0)));
    assert!(!s.reaches(c, &Direction::FRONT_NORMAL, 0.0));
    let ground = Direction::from_angles_deg(120.0, 270.0).unwrap();
    assert!(!s.reaches(c, &ground, 0.0));
    assert!(s.reaches(c, &ground, std::f64::consts::PI));
    assert!(!s.reaches(Component::InteriorReflection, &back[0], 0.0));
}

#[test]
fn reaches_agrees_with_a_scan_of_every_direction() {
    let s = Scene::from_toml_str(EXAMPLE).unwrap();
    let c = Component::ExteriorReflection;
    let all = s.incident_directions(c);
    let mut hits = 0;
    for i in 0..=36 {
        for j in 0..72 {
            let d = Direction::from_angles_deg(90.0 + 2.5 * i as f64, 5.0 * j as f64).unwrap();
            for extra_deg in [0.0, 3.0] {
                let r = (s.margin_deg + extra_deg).to_radians();
                let brute = all.iter().any(|x| x.dot(&d) >= r.cos());
                assert_eq!(s.reaches(c, &d, extra_deg.to_radians()), brute, "{i} {j}");
                hits += brute as usize;
            }
        }
    }
    assert!(hits > 100 && hits < 2 * 37 * 72);
}

#[test]
fn an_explicit_list_sorts_directions_by_side() {
    let s = Scene::from_toml_str(
        "name = \"two views\"\n\
         margin_deg = 2\n\
         [[direction]]\n\
         theta_deg = 135\nphi_deg = 90\n\
         [[direction]]\n\
         theta_deg = 30\nphi_deg = 0\n",
    )
    .unwrap();
    assert_eq!(s.source, SceneSource::Directions);
    assert_eq!(s.components.len(), 4, "both sides are lit");
    let b = s.incident_directions(Component::ExteriorToInterior);
    let f = s.incident_directions(Component::InteriorReflection);
    assert_eq!((b.len(), f.len()), (1, 1));
    assert!((b[0].theta_deg() - 135.0).abs() < 1e-9);
    let near = Direction::from_angles_deg(31.5, 0.0).unwrap();
    assert!(s.reaches(Component::InteriorToExterior, &near, 0.0));
    assert!(!s.reaches(Component::ExteriorToInterior, &near, 0.0));
    assert_eq!(s.sunlit_hours(), None);
}

#[test]
fn errors_name_the_line_and_what_was_expected() {
    let bad_lat = EXAMPLE.replace("latitude_deg = 37.87", "latitude_deg = 137.87");
    let e = Scene::from_toml_str(&bad_lat).unwrap_err();
    let line = EXAMPLE
        .lines()
        .position(|l| l.starts_with("latitude_deg"))
        .unwrap()
        + 1;
    assert_eq!(e.line, line);
    assert!(e.to_string().starts_with(&format!(
        "<scene>:{line}: latitude_deg = 137.87: expected -90..=90"
    )));

    let e = Scene::from_toml_str(&EXAMPLE.replace("\"rb\"", "\"rx\"")).unwrap_err();
    assert_eq!(e.kind, SceneErrorKind::UnknownComponent("rx".into()));
    assert_eq!(e.line, 5);

    let e =
        Scene::from_toml_str(&EXAMPLE.replace("\"fri\"", "\"friday\", \"someday\"")).unwrap_err();
    assert_eq!(e.kind, SceneErrorKind::UnknownDay("someday".into()));

    let e = Scene::from_toml_str(&EXAMPLE.replace("[hours]", "[hour]")).unwrap_err();
    assert!(matches!(e.kind, SceneErrorKind::Toml(_)), "{e}");

    let no_hours: String = EXAMPLE
        .lines()
        .take_while(|l| !l.starts_with("[hours]"))
        .collect::<Vec<_>>()
        .join("\n");
    let e = Scene::from_toml_str(&no_hours).unwrap_err();
    assert_eq!(e.kind, SceneErrorKind::Incomplete { missing: "hours" });

    let both = format!("{EXAMPLE}\n[[direction]]\ntheta_deg = 120\nphi_deg = 0\n");
    assert_eq!(
        Scene::from_toml_str(&both).unwrap_err().kind,
        SceneErrorKind::BothSources
    );

    let e = Scene::from_toml_str("name = \"x\"\nmargin_deg = = 3\n").unwrap_err();
    assert_eq!(e.line, 2, "{e}");

    let e = Scene::from_toml_str("name = \"x\"\n[[direction]]\ntheta_deg = 90\nphi_deg = 0\n")
        .unwrap_err();
    assert_eq!((e.line, e.kind), (3, SceneErrorKind::Grazing));

    let e = Scene::load(Path::new("no/such/scene.toml")).unwrap_err();
    assert!(
        e.to_string().starts_with("no/such/scene.toml: cannot read"),
        "{e}"
    );

    // At 80 N the sun stands due south around noon: a north wall used only then never sees it.
    let never = EXAMPLE
        .replace("latitude_deg = 37.87", "latitude_deg = 80")
        .replace("azimuth_deg = 180", "azimuth_deg = 0")
        .replace("first_hour = 8.0", "first_hour = 11.5")
        .replace("last_hour = 18.0", "last_hour = 12.5");
    assert_eq!(
        Scene::from_toml_str(&never).unwrap_err().kind,
        SceneErrorKind::NeverSunlit
    );
}

fn standard_grid_on_the_back() -> Vec<(f64, f64)> {
    // The simulators' 41-direction plan, on the exterior side.
    let mut v = vec![(180.0, 0.0)];
    for t in 1..6 {
        for p in 0..8 {
            v.push((180.0 - 15.0 * t as f64, 45.0 * p as f64));
        }
    }
    v.sort_by(|a, b| a.partial_cmp(b).unwrap());
    v
}

#[test]
fn a_south_scene_needs_fewer_incidences_than_the_41_plan_and_covers_every_sun_direction() {
    let s = Scene::from_toml_str(EXAMPLE).unwrap();
    let settings = PlanSettings {
        theta_step_deg: Some(15.0),
        ..PlanSettings::default()
    };
    let p = propose_plan(&s, Side::Back, &settings, &[]).unwrap();
    let mut full = p.full_incident_deg.clone();
    full.sort_by(|a, b| a.partial_cmp(b).unwrap());
    let grid = standard_grid_on_the_back();
    assert_eq!(full.len(), 41);
    for (a, b) in full.iter().zip(&grid) {
        assert!(
            (a.0 - b.0).abs() < 1e-9 && (a.1 - b.1).abs() < 1e-9,
            "{a:?} {b:?}"
        );
    }
    assert!(p.incident_deg.len() < 41, "{}", p.incident_deg.len());
    // No sun below the horizon: azimuths 225..315 (the lower half of the facade) are never
    // needed away from the normal.
    assert!(
        p.incident_deg
            .iter()
            .all(|(t, ph)| *t == 180.0 || !(200.0..340.0).contains(ph))
    );
    // Every sun direction within 75 deg of the normal lies in a grid cell whose four corners
    // are all measured.
    let has = |t: f64, ph: f64| {
        p.incident_deg.iter().any(|(a, b)| {
            (a - t).abs() < 1e-9 && (t == 180.0 || (b - wrap_phi_deg(ph)).abs() < 1e-9)
        })
    };
    let mut inside = 0;
    for d in s.incident_directions(Component::ExteriorToInterior) {
        let tn = 180.0 - d.theta_deg();
        if tn > 75.0 {
            continue;
        }
        inside += 1;
        let (t0, t1) = ((tn / 15.0).floor() * 15.0, (tn / 15.0).ceil() * 15.0);
        let (p0, p1) = (
            (d.phi_deg() / 45.0).floor() * 45.0,
            (d.phi_deg() / 45.0).ceil() * 45.0,
        );
        for t in [t0, t1] {
            for ph in [p0, p1] {
                assert!(
                    has(180.0 - t, ph),
                    "corner ({t}, {ph}) of {:?}",
                    d.to_angles_deg()
                );
            }
        }
    }
    assert!(inside > 100);
    assert!(p.beyond_max_theta > 0, "low sun skims the wall");
    assert!(
        p.max_distance_deg < 0.5 * (15.0f64.hypot(45.0)),
        "{}",
        p.max_distance_deg
    );
    assert_eq!(p.estimated_error, None);
}

#[test]
fn an_isotropic_sample_needs_rings_only() {
    let s = Scene::from_toml_str(EXAMPLE).unwrap();
    let settings = PlanSettings {
        symmetry: Symmetry::Isotropic,
        theta_step_deg: Some(15.0),
        ..PlanSettings::default()
    };
    let p = propose_plan(&s, Side::Back, &settings, &[]).unwrap();
    assert_eq!(p.full_incident_deg.len(), 6, "the isotropic 6 plan");
    assert!(p.incident_deg.iter().all(|(_, ph)| *ph == 0.0));
    // The noon sun never comes closer than 28 deg to the normal: the normal is not needed.
    assert_eq!(p.incident_deg.len(), 5, "{:?}", p.incident_deg);
    assert!(p.incident_deg.iter().all(|(t, _)| *t < 180.0));
    assert!(p.max_distance_deg <= 7.5 + 1e-9);
    assert!(matches!(
        propose_plan(&s, Side::Front, &settings, &[]),
        Err(ProposeError::NoDirections(Side::Front))
    ));
    assert_eq!(
        propose_plan(&s, Side::Back, &PlanSettings::default(), &[]),
        Err(ProposeError::NoSpacing)
    );
    let nan = PlanSettings {
        max_error: f64::NAN,
        ..settings.clone()
    };
    assert!(matches!(
        propose_plan(&s, Side::Back, &nan, &[]),
        Err(ProposeError::BadMaxError(_))
    ));
}

#[test]
fn symmetric_samples_fold_the_scene_first() {
    let s = Scene::from_toml_str(EXAMPLE).unwrap();
    let plan = |symmetry| {
        propose_plan(
            &s,
            Side::Back,
            &PlanSettings {
                symmetry,
                theta_step_deg: Some(15.0),
                phi_step_deg: Some(30.0),
                ..PlanSettings::default()
            },
            &[],
        )
        .unwrap()
    };
    let aniso = plan(Symmetry::Anisotropic);
    let quad = plan(Symmetry::Quadrilateral);
    let bilateral = plan(Symmetry::BilateralX);
    assert_eq!(
        quad.full_incident_deg.len(),
        21,
        "the quadrilateral 21 plan"
    );
    assert!(quad.incident_deg.len() <= 21);
    assert!(quad.incident_deg.iter().all(|(_, p)| *p <= 90.0));
    assert!(bilateral.incident_deg.len() <= aniso.incident_deg.len());
    assert!(quad.incident_deg.len() < aniso.incident_deg.len());
}
