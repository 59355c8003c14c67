//! What an env can show of its state: a top-down scene of simple shapes and each agent's
//! reward terms. Recorders turn it into Foxglove `SceneUpdate` messages; an env that has
//! nothing to show returns `None` from [`crate::MultiAgentEnv::scene`]. The serde form (shapes
//! externally tagged: `{"Sphere": {"radius": 0.1}}`) is what Python scene hooks return.

use serde::{Deserialize, Serialize};

/// The geometry of one scene object, in world units (metres for driving envs).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Shape {
    /// A sphere (a disc seen from above).
    Sphere {
        /// Radius.
        radius: f64,
    },
    /// A box centred on the object's position: `length` along its heading, `width` across.
    Box {
        /// Along the heading.
        length: f64,
        /// Across the heading.
        width: f64,
        /// Vertical extent.
        height: f64,
    },
    /// A polyline through `points` (relative to the object's position), e.g. a lane edge.
    Line {
        /// Vertices.
        points: Vec<[f64; 3]>,
        /// Line width.
        thickness: f64,
        /// Join the last vertex back to the first.
        closed: bool,
    },
}

/// One object of the scene.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SceneObject {
    /// Stable identifier across steps (the same object keeps its id, so it moves).
    pub id: String,
    /// Geometry.
    pub shape: Shape,
    /// Centre, world frame.
    pub position: [f64; 3],
    /// Heading about the vertical axis, radians (0 = +x).
    pub yaw: f64,
    /// Red, green, blue, alpha in [0, 1].
    pub color: [f64; 4],
    /// Text drawn above the object, if any.
    #[serde(default)]
    pub label: Option<String>,
}

/// A snapshot of the env after a step (or reset).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Scene {
    /// Simulated seconds since the episode started.
    pub time_s: f64,
    /// The objects.
    pub objects: Vec<SceneObject>,
    /// Per possible agent, the named terms its last reward was the sum of (empty when the env
    /// does not break its reward down).
    #[serde(default)]
    pub reward_terms: Vec<Vec<(String, f64)>>,
}
