//! The scene a recording shows: the routes, the cars and the intersection box.

use super::{BOX, CAR_LENGTH, CAR_WIDTH, LeftTurn};
use macrpo_env::{Scene, SceneObject, Shape};

impl LeftTurn {
    /// The scene of a recording's frame: each car's route and, while it takes part or once its
    /// episode has ended, its box with its speed; the intersection box; the last step's reward
    /// terms.
    pub(super) fn scene_description(&self) -> Option<Scene> {
        let mut objects = Vec::new();
        let colours = [[0.2, 0.7, 0.3, 1.0], [0.95, 0.55, 0.15, 1.0]];
        for (i, car) in self.cars.iter().enumerate() {
            let pts: Vec<[f64; 3]> = car.route.points.iter().map(|p| [p[0], p[1], 0.0]).collect();
            let mut faded = colours[i];
            faded[3] = 0.5;
            objects.push(SceneObject {
                id: format!("route_{i}"),
                shape: Shape::Line { points: pts, thickness: 0.2, closed: false },
                position: [0.0; 3],
                yaw: 0.0,
                color: faded,
                label: None,
            });
            if car.active || car.outcome.is_some() {
                objects.push(SceneObject {
                    id: format!("car_{i}"),
                    shape: Shape::Box { length: CAR_LENGTH, width: CAR_WIDTH, height: 1.5 },
                    position: [car.pos[0], car.pos[1], 0.75],
                    yaw: car.heading,
                    color: colours[i],
                    label: Some(format!("{} {:.1} m/s", self.spec.agents[i], car.speed)),
                });
            }
        }
        let b = BOX;
        objects.push(SceneObject {
            id: "intersection".into(),
            shape: Shape::Line {
                points: vec![[b[0], b[0], 0.0], [b[1], b[0], 0.0], [b[1], b[1], 0.0], [b[0], b[1], 0.0]],
                thickness: 0.1,
                closed: true,
            },
            position: [0.0; 3],
            yaw: 0.0,
            color: [0.7, 0.7, 0.7, 1.0],
            label: None,
        });
        Some(Scene { time_s: self.time_s(), objects, reward_terms: self.last_terms.to_vec() })
    }
}
