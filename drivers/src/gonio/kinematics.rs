//! Goniophotometer kinematics: sample and detector axis positions <-> incident and exit directions
//! in the sample frame. Pure geometry, no I/O.
//!
//! Frames. Sample frame (Radiance convention, Ward et al. 2021, Appendix A): +z is the inward
//! normal (the front faces indoors); theta from +z, 0..=180 (above 90 is the back side); phi from
//! +x, 90 = up. Lab frame: the lamp is fixed at +z_lab and its beam travels along -z_lab through
//! the sample centre. Directions are unit vectors pointing away from the sample (the incident
//! direction points at the lamp).
//!
//! Axes. The sample tilts by `tilt` about x_lab and rotates by `rotation` about its own normal:
//! sample -> lab is Rx(tilt) * Rz(rotation), so the incident direction in the sample frame has
//! theta_in = tilt and phi_in = 90 - rotation. The detector arm sits at `azimuth` about z_lab and
//! `elevation` above the plane normal to the beam: d_lab = (cos e cos a, cos e sin a, sin e).
//! Elevation -90 looks straight along the unobstructed beam; +90 would put the detector in the
//! beam in front of the lamp, so directions within `lamp_block_deg` of the lamp cannot be measured.

use nalgebra::{Rotation3, UnitVector3, Vector3};

/// Angle between two unit vectors, radians, accurate near 0 and pi.
pub fn angle_between(a: UnitVector3<f64>, b: UnitVector3<f64>) -> f64 {
    a.cross(&b).norm().atan2(a.dot(&b))
}

/// Direction from Radiance angles (degrees).
pub fn from_angles_deg(theta_deg: f64, phi_deg: f64) -> UnitVector3<f64> {
    let (st, ct) = theta_deg.to_radians().sin_cos();
    let (sp, cp) = phi_deg.to_radians().sin_cos();
    // Unit by construction: sin^2 + cos^2.
    UnitVector3::new_unchecked(Vector3::new(st * cp, st * sp, ct))
}

/// Radiance angles (degrees) of a unit vector; phi in [0, 360), 0 at the poles.
pub fn to_angles_deg(v: UnitVector3<f64>) -> (f64, f64) {
    let theta = v.z.clamp(-1.0, 1.0).acos().to_degrees();
    let mut phi = v.y.atan2(v.x).to_degrees();
    if v.x.hypot(v.y) < 1e-12 {
        phi = 0.0;
    }
    if phi < 0.0 {
        phi += 360.0;
    }
    (theta, phi)
}

/// Sample axis positions, degrees.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SamplePose {
    pub tilt_deg: f64,
    pub rotation_deg: f64,
}

impl SamplePose {
    /// Sample frame -> lab frame: Rx(tilt) * Rz(rotation).
    pub fn to_lab(&self) -> Rotation3<f64> {
        Rotation3::from_axis_angle(&Vector3::x_axis(), self.tilt_deg.to_radians())
            * Rotation3::from_axis_angle(&Vector3::z_axis(), self.rotation_deg.to_radians())
    }
}

/// Detector axis positions, degrees.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DetectorPose {
    pub azimuth_deg: f64,
    pub elevation_deg: f64,
}

impl DetectorPose {
    /// Where the detector looks from the sample, in the lab frame: +x_lab raised by the elevation
    /// towards +z_lab, then turned by the azimuth about z_lab, (cos e cos a, cos e sin a, sin e).
    pub fn direction(&self) -> UnitVector3<f64> {
        let turn = Rotation3::from_axis_angle(&Vector3::z_axis(), self.azimuth_deg.to_radians())
            * Rotation3::from_axis_angle(&Vector3::y_axis(), -self.elevation_deg.to_radians());
        turn * Vector3::x_axis()
    }
}

/// The detector straight in the unobstructed beam.
pub const THROUGH_BEAM: DetectorPose = DetectorPose {
    azimuth_deg: 0.0,
    elevation_deg: -90.0,
};

/// Limits of one axis, degrees.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    pub min: f64,
    pub max: f64,
}

impl Limits {
    pub fn contains(&self, v: f64) -> bool {
        (self.min - 1e-9..=self.max + 1e-9).contains(&v)
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct Kinematics {
    pub tilt: Limits,
    pub rotation: Limits,
    pub azimuth: Limits,
    pub elevation: Limits,
    /// Exit directions closer than this to the lamp are shadowed by the detector itself.
    pub lamp_block_deg: f64,
}

impl Default for Kinematics {
    fn default() -> Self {
        Kinematics {
            tilt: Limits {
                min: 0.0,
                max: 180.0,
            },
            rotation: Limits {
                min: -270.0,
                max: 270.0,
            },
            azimuth: Limits {
                min: -180.0,
                max: 180.0,
            },
            elevation: Limits {
                min: -90.0,
                max: 90.0,
            },
            lamp_block_deg: 5.0,
        }
    }
}

/// Why a direction cannot be reached.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Unreachable {
    #[error("{axis} = {value_deg:.3} deg is outside {min}..={max}")]
    Limit {
        axis: &'static str,
        value_deg: f64,
        min: f64,
        max: f64,
    },
    #[error("the exit direction is {angle_deg:.2} deg from the lamp, inside the detector's shadow")]
    LampShadow { angle_deg: f64 },
    #[error("theta_in = {theta_deg} deg is outside 0..=180")]
    Theta { theta_deg: f64 },
}

impl Kinematics {
    /// Sample pose for an incident direction (Radiance angles).
    pub fn sample_pose(
        &self,
        theta_in_deg: f64,
        phi_in_deg: f64,
    ) -> Result<SamplePose, Unreachable> {
        if !(0.0..=180.0).contains(&theta_in_deg) {
            return Err(Unreachable::Theta {
                theta_deg: theta_in_deg,
            });
        }
        let mut rotation = 90.0 - phi_in_deg;
        while rotation > self.rotation.max {
            rotation -= 360.0;
        }
        while rotation < self.rotation.min {
            rotation += 360.0;
        }
        let pose = SamplePose {
            tilt_deg: theta_in_deg,
            rotation_deg: rotation,
        };
        self.check("sample tilt", pose.tilt_deg, self.tilt)?;
        self.check("sample rotation", pose.rotation_deg, self.rotation)?;
        Ok(pose)
    }

    fn check(&self, axis: &'static str, v: f64, l: Limits) -> Result<(), Unreachable> {
        if l.contains(v) {
            Ok(())
        } else {
            Err(Unreachable::Limit {
                axis,
                value_deg: v,
                min: l.min,
                max: l.max,
            })
        }
    }

    pub fn sample_to_lab(pose: SamplePose, v: UnitVector3<f64>) -> UnitVector3<f64> {
        pose.to_lab() * v
    }

    pub fn lab_to_sample(pose: SamplePose, v: UnitVector3<f64>) -> UnitVector3<f64> {
        pose.to_lab().inverse() * v
    }

    /// The incident direction (towards the lamp) in the sample frame.
    pub fn incident(pose: SamplePose) -> UnitVector3<f64> {
        Self::lab_to_sample(pose, Vector3::z_axis())
    }

    pub fn detector_lab(det: DetectorPose) -> UnitVector3<f64> {
        det.direction()
    }

    /// The exit direction (sample frame) the detector sees.
    pub fn exit(pose: SamplePose, det: DetectorPose) -> UnitVector3<f64> {
        Self::lab_to_sample(pose, det.direction())
    }

    /// Detector pose that looks along `exit` (sample frame) with the sample at `pose`.
    pub fn detector_pose(
        &self,
        pose: SamplePose,
        exit: UnitVector3<f64>,
    ) -> Result<DetectorPose, Unreachable> {
        let d = Self::sample_to_lab(pose, exit);
        let to_lamp = angle_between(d, Vector3::z_axis()).to_degrees();
        if to_lamp < self.lamp_block_deg {
            return Err(Unreachable::LampShadow { angle_deg: to_lamp });
        }
        let elevation = d.z.clamp(-1.0, 1.0).asin().to_degrees();
        let azimuth = if d.x.hypot(d.y) < 1e-12 {
            0.0
        } else {
            d.y.atan2(d.x).to_degrees()
        };
        let det = DetectorPose {
            azimuth_deg: azimuth,
            elevation_deg: elevation,
        };
        self.check("detector azimuth", det.azimuth_deg, self.azimuth)?;
        self.check("detector elevation", det.elevation_deg, self.elevation)?;
        Ok(det)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: UnitVector3<f64>, b: UnitVector3<f64>) -> bool {
        (a.into_inner() - b.into_inner()).amax() < 1e-9
    }

    #[test]
    fn incident_angles_come_back_from_the_pose() {
        let k = Kinematics::default();
        for (t, p) in [
            (0.0, 0.0),
            (30.0, 0.0),
            (45.0, 90.0),
            (60.0, 215.0),
            (120.0, 300.0),
            (180.0, 0.0),
        ] {
            let pose = k.sample_pose(t, p).unwrap();
            let i = Kinematics::incident(pose);
            assert!(close(i, from_angles_deg(t, p)), "{t} {p}: {i:?}");
        }
    }

    #[test]
    fn the_unobstructed_beam_is_the_through_direction() {
        let k = Kinematics::default();
        let pose = k.sample_pose(40.0, 90.0).unwrap();
        let o = Kinematics::exit(pose, THROUGH_BEAM);
        let i = Kinematics::incident(pose);
        assert!(close(o, -i));
        let (theta_out, phi_out) = to_angles_deg(o);
        assert!(
            (theta_out - 140.0).abs() < 1e-9 && (phi_out - 270.0).abs() < 1e-9,
            "{theta_out} {phi_out}"
        );
    }

    #[test]
    fn detector_poses_round_trip_and_the_lamp_shadow_is_refused() {
        let k = Kinematics::default();
        let pose = k.sample_pose(25.0, 30.0).unwrap();
        for (t, p) in [
            (10.0, 0.0),
            (80.0, 100.0),
            (100.0, 200.0),
            (170.0, 350.0),
            (135.0, 45.0),
        ] {
            let o = from_angles_deg(t, p);
            let det = k.detector_pose(pose, o).unwrap();
            assert!(close(Kinematics::exit(pose, det), o), "{t} {p}");
        }
        let at_lamp = Kinematics::incident(pose);
        assert!(matches!(
            k.detector_pose(pose, at_lamp),
            Err(Unreachable::LampShadow { .. })
        ));
        assert!(matches!(
            k.sample_pose(190.0, 0.0),
            Err(Unreachable::Theta { .. })
        ));
    }

    #[test]
    fn the_detector_looks_along_its_azimuth_and_elevation() {
        for (a, e) in [(0.0, 0.0), (30.0, 20.0), (-120.0, -45.0), (180.0, 89.0)] {
            let d = DetectorPose {
                azimuth_deg: a,
                elevation_deg: e,
            }
            .direction();
            let (a, e) = (f64::to_radians(a), f64::to_radians(e));
            let want = Vector3::new(e.cos() * a.cos(), e.cos() * a.sin(), e.sin());
            assert!((d.into_inner() - want).amax() < 1e-12, "{d:?} vs {want:?}");
        }
    }

    #[test]
    fn angles_round_trip() {
        for (t, p) in [(0.0, 0.0), (90.0, 90.0), (135.0, 359.0), (180.0, 0.0)] {
            let (t2, p2) = to_angles_deg(from_angles_deg(t, p));
            assert!(
                (t - t2).abs() < 1e-9 && ((p - p2).abs() < 1e-9 || t == 0.0 || t == 180.0),
                "{t} {p} -> {t2} {p2}"
            );
        }
    }
}
