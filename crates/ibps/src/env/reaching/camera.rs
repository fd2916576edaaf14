//! The camera and the target's LEDs: what the learner robot sees (`S_lum`) and the abstract
//! state it reads from it.

use serde::{Deserialize, Serialize};

use super::{NO_TARGET, Pose, ReachingRobot};

/// The camera and the target's LEDs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Camera {
    /// Image width in pixels.
    pub width: usize,
    /// Image height in pixels.
    pub height: usize,
    /// Horizontal field of view (degrees).
    pub fov_deg: f64,
    /// Camera height above the floor (m).
    pub height_m: f64,
    /// Camera position ahead of the robot's centre (m).
    pub offset: f64,
    /// Number of LEDs on the target's ring.
    pub n_leds: usize,
    /// Radius of the LED ring (m).
    pub led_radius: f64,
    /// Height of the LEDs (m).
    pub led_height: f64,
    /// Rows of `max(y_i)` where the distance bins 1..4 begin.
    pub distance_rows: [usize; 4],
    /// Columns of `(min x + max x) / 2` where the centre and right bins begin.
    pub orientation_cols: [f64; 2],
}

impl Default for Camera {
    fn default() -> Self {
        Camera {
            width: 52,
            height: 39,
            fov_deg: 56.0,
            height_m: 0.055,
            offset: 0.035,
            n_leds: 16,
            led_radius: 0.035,
            led_height: 0.015,
            distance_rows: [23, 25, 27, 30],
            orientation_cols: [20.0, 32.0],
        }
    }
}

impl Camera {
    /// Focal length in pixels.
    pub fn focal(&self) -> f64 {
        (self.width as f64 / 2.0) / (self.fov_deg.to_radians() / 2.0).tan()
    }
}

impl ReachingRobot {
    /// The pixels `(column, row)` of the target's visible LEDs in the camera image at `pose`
    /// (`S_lum`), without duplicates, in ring order.
    pub fn led_pixels(&self, pose: &Pose) -> Vec<(usize, usize)> {
        let c = &self.camera;
        let (f, cx, cy) = (c.focal(), c.width as f64 / 2.0, c.height as f64 / 2.0);
        let (sin, cos) = pose.heading.sin_cos();
        let cam = (pose.x + c.offset * cos, pose.y + c.offset * sin);
        let mut out: Vec<(usize, usize)> = Vec::new();
        for k in 0..c.n_leds {
            let a = std::f64::consts::TAU * k as f64 / c.n_leds as f64;
            let (n_x, n_y) = (a.cos(), a.sin());
            let led = (c.led_radius * n_x, c.led_radius * n_y);
            let rel = (led.0 - cam.0, led.1 - cam.1);
            // an LED on the far side of the ring faces away from the camera
            if n_x * rel.0 + n_y * rel.1 >= 0.0 {
                continue;
            }
            let depth = rel.0 * cos + rel.1 * sin;
            if depth <= 0.01 {
                continue;
            }
            let lateral = rel.0 * sin - rel.1 * cos;
            let x = cx + f * lateral / depth;
            let y = cy + f * (c.height_m - c.led_height) / depth;
            if x >= 0.0 && y >= 0.0 && x < c.width as f64 && y < c.height as f64 {
                let p = (x as usize, y as usize);
                if !out.contains(&p) {
                    out.push(p);
                }
            }
        }
        out
    }

    /// The abstract state of a set of LED pixels.
    pub fn state_of_pixels(&self, pixels: &[(usize, usize)]) -> usize {
        let Some(max_y) = pixels.iter().map(|p| p.1).max() else {
            return NO_TARGET;
        };
        let min_x = pixels.iter().map(|p| p.0).min().expect("non-empty");
        let max_x = pixels.iter().map(|p| p.0).max().expect("non-empty");
        let centre = (min_x + max_x) as f64 / 2.0;
        let c = &self.camera;
        let distance = c.distance_rows.iter().filter(|&&r| max_y >= r).count();
        let orientation = c.orientation_cols.iter().filter(|&&x| centre >= x).count();
        3 * distance + orientation
    }

    /// The abstract state at `pose`.
    pub fn state(&self, pose: &Pose) -> usize {
        self.state_of_pixels(&self.led_pixels(pose))
    }
}
