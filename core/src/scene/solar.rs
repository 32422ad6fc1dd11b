//! The sun's position for a site and a time: NOAA's solar calculator algorithm (NOAA Global
//! Monitoring Laboratory, "General Solar Position Calculations" and its spreadsheet), which
//! follows Jean Meeus, *Astronomical Algorithms* (2nd ed., 1998), chapters 7 (Julian day),
//! 25 (solar coordinates, low accuracy) and 28 (equation of time, formula 28.3).
//!
//! Accuracy: about 0.01 deg in position for 1800-2100 against the full theory (it ignores
//! Delta T, parallax and nutation in longitude beyond the one term), plus the standard-atmosphere
//! refraction model of the NOAA calculator. That is far below a BSDF's angular resolution.
//!
//! Time is UT (the caller converts local standard time with the site's UTC offset).

use nalgebra::Vector3;

/// A calendar date and time of day in UT.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UtcTime {
    pub year: i32,
    /// 1..=12.
    pub month: u32,
    /// 1..=31.
    pub day: u32,
    /// Hours of the day, fractional (0.0..24.0).
    pub hour: f64,
}

/// Where the sun stands, seen from a site.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SunPosition {
    /// Clockwise from north: 90 = east, 180 = south.
    pub azimuth_deg: f64,
    /// Above the horizon, refraction included.
    pub altitude_deg: f64,
    /// Declination of the sun, degrees.
    pub declination_deg: f64,
    /// Apparent solar time minus mean solar time, minutes.
    pub equation_of_time_min: f64,
}

/// Julian day of a Gregorian calendar date and UT hour (Meeus, formula 7.1).
pub fn julian_day(t: &UtcTime) -> f64 {
    let (mut y, mut m) = (t.year as f64, t.month as f64);
    if m <= 2.0 {
        y -= 1.0;
        m += 12.0;
    }
    let a = (y / 100.0).floor();
    let b = 2.0 - a + (a / 4.0).floor();
    (365.25 * (y + 4716.0)).floor() + (30.6001 * (m + 1.0)).floor() + t.day as f64 + b - 1524.5
        + t.hour / 24.0
}

/// Day of the week of a date: 0 = Monday .. 6 = Sunday (Meeus, chapter 7: JD + 1.5 mod 7 is
/// 0 on a Sunday).
pub fn weekday_monday0(year: i32, month: u32, day: u32) -> u32 {
    let jd0 = julian_day(&UtcTime {
        year,
        month,
        day,
        hour: 0.0,
    });
    let sunday0 = ((jd0 + 1.5).floor() as i64).rem_euclid(7) as u32;
    (sunday0 + 6) % 7
}

/// Days in a month of the Gregorian calendar.
pub fn days_in_month(year: i32, month: u32) -> u32 {
    match month {
        1 | 3 | 5 | 7 | 8 | 10 | 12 => 31,
        4 | 6 | 9 | 11 => 30,
        _ => {
            let leap = (year % 4 == 0 && year % 100 != 0) || year % 400 == 0;
            if leap { 29 } else { 28 }
        }
    }
}

/// The sun's geocentric apparent coordinates at a Julian day: (declination, equation of time in
/// minutes, apparent right ascension), all angles in degrees.
fn sun_coordinates(jd: f64) -> (f64, f64, f64) {
    let t = (jd - 2_451_545.0) / 36_525.0;
    let l0 = (280.46646 + t * (36_000.769_83 + t * 0.000_303_2)).rem_euclid(360.0);
    let m = 357.52911 + t * (35_999.050_29 - 0.000_153_7 * t);
    let e = 0.016_708_634 - t * (0.000_042_037 + 0.000_000_126_7 * t);
    let mr = m.to_radians();
    let c = mr.sin() * (1.914_602 - t * (0.004_817 + 0.000_014 * t))
        + (2.0 * mr).sin() * (0.019_993 - 0.000_101 * t)
        + (3.0 * mr).sin() * 0.000_289;
    let true_long = l0 + c;
    let omega = (125.04 - 1934.136 * t).to_radians();
    let lambda = (true_long - 0.005_69 - 0.004_78 * omega.sin()).to_radians();
    let eps0 =
        23.0 + (26.0 + (21.448 - t * (46.815 + t * (0.000_59 - t * 0.001_813))) / 60.0) / 60.0;
    let eps = (eps0 + 0.002_56 * omega.cos()).to_radians();
    let decl = (eps.sin() * lambda.sin()).asin();
    let ra = (eps.cos() * lambda.sin())
        .atan2(lambda.cos())
        .to_degrees()
        .rem_euclid(360.0);
    let y = (eps / 2.0).tan().powi(2);
    let l0r = l0.to_radians();
    let eot_rad = y * (2.0 * l0r).sin() - 2.0 * e * mr.sin()
        + 4.0 * e * y * mr.sin() * (2.0 * l0r).cos()
        - 0.5 * y * y * (4.0 * l0r).sin()
        - 1.25 * e * e * (2.0 * mr).sin();
    (decl.to_degrees(), 4.0 * eot_rad.to_degrees(), ra)
}

/// Refraction lift of a true elevation (degrees), the NOAA calculator's standard atmosphere.
pub fn refraction_deg(elevation_deg: f64) -> f64 {
    let e = elevation_deg;
    let arcsec = if e > 85.0 {
        0.0
    } else if e > 5.0 {
        let t = e.to_radians().tan();
        58.1 / t - 0.07 / t.powi(3) + 0.000_086 / t.powi(5)
    } else if e > -0.575 {
        1735.0 + e * (-518.2 + e * (103.4 + e * (-12.79 + e * 0.711)))
    } else {
        -20.774 / e.to_radians().tan()
    };
    arcsec / 3600.0
}

/// The sun seen from latitude and longitude (degrees, north and east positive) at a UT time.
pub fn sun_position(latitude_deg: f64, longitude_deg: f64, t: &UtcTime) -> SunPosition {
    let jd = julian_day(t);
    let (decl_deg, eot_min, _) = sun_coordinates(jd);
    // True solar time in minutes, then the hour angle (0 at solar noon, positive afternoon).
    let tst_min = (t.hour * 60.0 + eot_min + 4.0 * longitude_deg).rem_euclid(1440.0);
    let hour_angle = (tst_min / 4.0 - 180.0).to_radians();
    let lat = latitude_deg.to_radians();
    let decl = decl_deg.to_radians();
    let cos_zenith =
        (lat.sin() * decl.sin() + lat.cos() * decl.cos() * hour_angle.cos()).clamp(-1.0, 1.0);
    let zenith = cos_zenith.acos();
    // Azimuth from the east and north components of the sun vector, clockwise from north.
    let east = -decl.cos() * hour_angle.sin();
    let north = decl.sin() * lat.cos() - decl.cos() * lat.sin() * hour_angle.cos();
    let azimuth_deg = if east == 0.0 && north == 0.0 {
        0.0
    } else {
        east.atan2(north).to_degrees().rem_euclid(360.0)
    };
    let elevation = 90.0 - zenith.to_degrees();
    SunPosition {
        azimuth_deg,
        altitude_deg: elevation + refraction_deg(elevation),
        declination_deg: decl_deg,
        equation_of_time_min: eot_min,
    }
}

/// The unit vector towards the sun in east-north-up coordinates.
pub fn sun_vector_enu(p: &SunPosition) -> Vector3<f64> {
    let (sa, ca) = p.altitude_deg.to_radians().sin_cos();
    let (sz, cz) = p.azimuth_deg.to_radians().sin_cos();
    Vector3::new(ca * sz, ca * cz, sa)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn julian_day_matches_meeus_examples() {
        // Meeus, example 7.a: 1957 October 4.81 = JD 2436116.31.
        let jd = julian_day(&UtcTime {
            year: 1957,
            month: 10,
            day: 4,
            hour: 0.81 * 24.0,
        });
        assert!((jd - 2_436_116.31).abs() < 1e-6, "{jd}");
        // The J2000.0 epoch: 2000 January 1.5 = JD 2451545.0.
        let j2000 = julian_day(&UtcTime {
            year: 2000,
            month: 1,
            day: 1,
            hour: 12.0,
        });
        assert_eq!(j2000, 2_451_545.0);
        // Meeus, example 7.e: 1954 June 30 was a Wednesday.
        assert_eq!(weekday_monday0(1954, 6, 30), 2);
        // 2026 December 14 is a Monday.
        assert_eq!(weekday_monday0(2026, 12, 14), 0);
    }

    #[test]
    fn solar_coordinates_match_meeus_example_25a() {
        // 1992 October 13.0 TD (JD 2448908.5): apparent declination -7.78507 deg, apparent
        // right ascension 198.38083 deg (Meeus, example 25.a); equation of time by formula
        // 28.3 +13.71 min (example 28.b).
        let (decl, eot, ra) = sun_coordinates(2_448_908.5);
        assert!((decl - -7.78507).abs() < 2e-3, "declination {decl}");
        assert!((ra - 198.38083).abs() < 2e-3, "right ascension {ra}");
        assert!((eot - 13.71).abs() < 0.05, "equation of time {eot}");
    }

    #[test]
    fn position_matches_the_spa_worked_example() {
        // Reda & Andreas, "Solar Position Algorithm for Solar Radiation Applications" (NREL
        // TP-560-34302, 2004), Table A5.1: 2003 October 17, 12:30:30 local time at UTC-7,
        // 39.742476 N, 105.1786 W. Topocentric zenith 50.11162 deg (refraction for 820 mbar,
        // 11 C), azimuth 194.34024 deg, equation of time 14.641503 min. The NOAA model's
        // standard atmosphere and missing parallax account for under 0.01 deg of the difference.
        let p = sun_position(
            39.742476,
            -105.1786,
            &UtcTime {
                year: 2003,
                month: 10,
                day: 17,
                hour: 12.0 + 30.0 / 60.0 + 30.0 / 3600.0 + 7.0,
            },
        );
        assert!(
            (90.0 - p.altitude_deg - 50.11162).abs() < 0.02,
            "zenith {}",
            90.0 - p.altitude_deg
        );
        assert!(
            (p.azimuth_deg - 194.34024).abs() < 0.02,
            "azimuth {}",
            p.azimuth_deg
        );
        assert!(
            (p.equation_of_time_min - 14.641503).abs() < 0.02,
            "equation of time {}",
            p.equation_of_time_min
        );
    }

    #[test]
    fn refraction_lifts_the_horizon_by_about_half_a_degree() {
        // Standard refraction at the horizon is about 34 arcminutes.
        assert!((refraction_deg(0.0) - 0.482).abs() < 0.01);
        assert_eq!(refraction_deg(89.0), 0.0);
    }

    #[test]
    fn the_vector_points_south_and_up_at_a_northern_noon() {
        let v = sun_vector_enu(&SunPosition {
            azimuth_deg: 180.0,
            altitude_deg: 30.0,
            declination_deg: 0.0,
            equation_of_time_min: 0.0,
        });
        assert!(v[0].abs() < 1e-12 && (v[1] + 0.75f64.sqrt()).abs() < 1e-12);
        assert!((v[2] - 0.5).abs() < 1e-12);
    }
}
