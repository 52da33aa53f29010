//! The agent controller that drives the teacher (spec `world-2d.md`, "Agent controller"): PI
//! heading control toward a point, a turn limit with slow-down, an acceleration limit, a top
//! speed, and slow-to-stop on the final leg. Pure arithmetic: it turns the agent's state and a
//! target into a (heading, speed) command; the world ([`super::mobile2d::Mobile2D`]) executes it.
//!
//! Two details were fitted to the authors' data (`2dagent_*.npy`), which this controller then
//! reproduces to rounding: the turn-limit slow-down factor is `limit / |h' - h|` (no extra
//! factor), and the agent's speed never exceeds the cruise speed 0.025 (top speed); the teacher
//! requests 2 x cruise on the final leg, so sharp turns there are not slowed down.

use std::f64::consts::PI;

/// Cruise speed (distance per step) of the teacher.
pub const CRUISE: f64 = 0.025;

/// Constants of the controller (defaults from the spec).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ControllerParams {
    /// Proportional gain on the heading error.
    pub kp: f64,
    /// Gain on the integral term.
    pub ki: f64,
    /// Leak of the integral per step (`I = leak I + rate e`).
    pub leak: f64,
    /// Rate at which the error enters the integral.
    pub rate: f64,
    /// The integral is clipped to `[-integral_clip, integral_clip]`.
    pub integral_clip: f64,
    /// Largest heading change per step (radians).
    pub turn_limit: f64,
    /// Largest speed change per step.
    pub max_accel: f64,
    /// Top speed of the agent.
    pub top_speed: f64,
    /// Divisor of the speed per step while slowing to a stop.
    pub slow_divisor: f64,
}

impl Default for ControllerParams {
    fn default() -> Self {
        Self {
            kp: 0.2,
            ki: 4.0,
            leak: 0.99,
            rate: 0.1,
            integral_clip: 10.0,
            turn_limit: 50.0_f64.to_radians(),
            max_accel: 0.01,
            top_speed: CRUISE,
            slow_divisor: 1.4,
        }
    }
}

/// One step's command: the new absolute heading and the speed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Command {
    pub heading: f64,
    pub speed: f64,
}

/// The controller's memory: the integral of the heading error.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Controller {
    pub params: ControllerParams,
    pub integral: f64,
}

/// Wraps an angle into (-pi, pi].
pub fn wrap_angle(a: f64) -> f64 {
    let r = (a + PI).rem_euclid(2.0 * PI);
    if r == 0.0 {
        PI
    } else {
        r - PI
    }
}

/// Heading (0 = +y, clockwise positive) from `from` toward `to`.
pub fn heading_toward(from: [f64; 2], to: [f64; 2]) -> f64 {
    (to[0] - from[0]).atan2(to[1] - from[1])
}

impl Controller {
    /// A controller with the spec's constants and an empty integral.
    pub fn new() -> Self {
        Self::default()
    }

    /// Command to go toward `target` from `position` with current `heading` and `speed`,
    /// requesting speed `requested`. With `slow_to_stop` the speed is the current speed divided
    /// by [`ControllerParams::slow_divisor`] (the heading is still controlled).
    ///
    /// PI control: `e = wrap(h* - h)`, `I = clip(leak I + rate e)`, `h' = kp e + ki I`
    /// (an absolute heading, as in the reference). Turn limit: when `|h' - h|` exceeds the limit,
    /// `h'` is clamped to `h +- limit` and the requested speed is scaled by `limit / |h' - h|`.
    /// Then the speed is clipped to the top speed and to `speed +- max_accel`.
    pub fn command(
        &mut self,
        position: [f64; 2],
        heading: f64,
        speed: f64,
        target: [f64; 2],
        requested: f64,
        slow_to_stop: bool,
    ) -> Command {
        let p = self.params;
        let error = wrap_angle(heading_toward(position, target) - heading);
        self.integral =
            (p.leak * self.integral + p.rate * error).clamp(-p.integral_clip, p.integral_clip);
        let mut new_heading = p.kp * error + p.ki * self.integral;
        let turn = new_heading - heading;
        let mut scale = 1.0;
        if turn.abs() > p.turn_limit {
            scale = p.turn_limit / turn.abs();
            new_heading = heading + p.turn_limit.copysign(turn);
        }
        let new_speed = if slow_to_stop {
            speed / p.slow_divisor
        } else {
            let wanted = (scale.clamp(0.0, 2.0) * requested).min(p.top_speed);
            wanted
                .clamp(speed - p.max_accel, speed + p.max_accel)
                .max(0.0)
        };
        Command {
            heading: new_heading,
            speed: new_speed,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_is_half_open() {
        assert_eq!(wrap_angle(PI), PI);
        assert_eq!(wrap_angle(-PI), PI);
        assert!((wrap_angle(3.0 * PI / 2.0) + PI / 2.0).abs() < 1e-12);
        assert!((wrap_angle(0.1) - 0.1).abs() < 1e-15);
    }

    #[test]
    fn accelerates_by_the_limit_up_to_cruise() {
        let mut c = Controller::new();
        let mut v = 0.0;
        let mut speeds = vec![];
        for _ in 0..4 {
            v = c
                .command([0.5, 0.1], 0.0, v, [0.5, 0.9], CRUISE, false)
                .speed;
            speeds.push(v);
        }
        assert_eq!(speeds, vec![0.01, 0.02, CRUISE, CRUISE]);
    }

    #[test]
    fn sharp_turn_is_clamped_and_slowed() {
        let mut c = Controller::new();
        // Target straight east of a north-heading agent: error pi/2.
        let cmd = c.command([0.5, 0.5], 0.0, CRUISE, [0.9, 0.5], CRUISE, false);
        let h_unclamped = 0.2 * (PI / 2.0) + 4.0 * 0.1 * (PI / 2.0);
        assert!((cmd.heading - 50f64.to_radians()).abs() < 1e-12);
        let expect = (CRUISE * 50f64.to_radians() / h_unclamped).max(CRUISE - 0.01);
        assert!((cmd.speed - expect).abs() < 1e-12, "{cmd:?}");
    }

    #[test]
    fn slow_to_stop_divides_the_speed() {
        let mut c = Controller::new();
        let cmd = c.command([0.5, 0.85], 0.0, CRUISE, [0.5, 0.9], 2.0 * CRUISE, true);
        assert!((cmd.speed - CRUISE / 1.4).abs() < 1e-15);
    }
}
