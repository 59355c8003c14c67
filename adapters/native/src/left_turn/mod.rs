//! The paper's first benchmark, an unprotected left turn at an intersection (DeepDrive-Zero's
//! `intersection_2_agents`, MACRPO paper section 5.1), ported natively from
//! deepdrive/deepdrive-zero's physics, map, observation and reward.
//!
//! Car 0 comes from the south and turns left across the path of car 1, which comes from the
//! north and drives straight south. Both cars act **simultaneously** every 0.1 s (the original
//! steps the cars in alternating turns, so one car always sees the other one action late).
//!
//! Conventions of this port: world x east, y north, metres; a heading is measured from +x,
//! counter-clockwise, radians. Each action is held for `ticks_per_action` physics ticks of
//! `tick_s`, and the applied controls ramp linearly over those ticks from the previous action's
//! targets to the new ones. Per tick (bicycle model with DeepDrive-Zero's frictions):
//! slip `b = atan(La / (La + Lb) * tan(steer))`; yaw change `w += dt * v / Lb * sin(b)`;
//! `v += dt * accel`; then `w *= 0.95`, `v *= 0.999`, `v *= 0.96^brake`; the heading advances
//! by `w` and the position by `v * dt` along `heading + b`.

mod car;
mod config;
mod env;
mod geometry;
mod scene;

pub use car::{CAR_LENGTH, CAR_WIDTH, Car, LA, LB};
pub use config::{LeftTurnActions, LeftTurnConfig, LeftTurnRewards};
pub use env::{
    ACTION_WIDTH, ARRIVAL_M, COMFORTABLE_ACTIONS, LeftTurn, OBSERVATION_WIDTH, Outcome, TOGETHER_S, comfortable_targets,
};
pub use geometry::{BOX, CENTRE_LINE, LANE_WIDTH, LaneStrip, Route, rectangles_collide, segments_intersect, wrap};
