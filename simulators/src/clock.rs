//! Simulated time: the simulators run on a clock that can go faster than the wall clock, so tests
//! keep the devices' real timing rules (500 ms measurement cadence, move durations) and still
//! finish quickly. Sim time = wall time since start x `speed`.

use std::time::{Duration, Instant};

#[derive(Debug, Clone, Copy)]
pub struct SimClock {
    start: Instant,
    speed: f64,
}

impl SimClock {
    /// `speed` 1.0 is real time; 100.0 makes a 500 ms measurement take 5 ms.
    pub fn new(speed: f64) -> Self {
        SimClock {
            start: Instant::now(),
            speed: if speed.is_finite() && speed > 0.0 {
                speed
            } else {
                1.0
            },
        }
    }

    pub fn speed(&self) -> f64 {
        self.speed
    }

    /// Sim time since the clock started.
    pub fn now(&self) -> Duration {
        self.start.elapsed().mul_f64(self.speed)
    }

    /// Wall time that a sim duration takes.
    pub fn to_wall(&self, sim: Duration) -> Duration {
        sim.div_f64(self.speed)
    }
}
