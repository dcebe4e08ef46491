//! Foxglove's well-known schemas, as JSON, for the recordings: the scene
//! (`foxglove.SceneUpdate`: the tube's edges, the planned and the actual
//! path as line strips) and the car's pose (`foxglove.FrameTransform`,
//! `world` -> `car`), so that a recording opens in Foxglove's 3D panel with
//! no set-up. Every field Foxglove's schemas require is written; those we
//! never fill are typed [`Unused`] and always empty. The JSON Schemas
//! declared with them are generated from these types (`crate::schema`), so
//! they describe exactly what is written.

use cis_core::wire::{PlanMsg, StateMsg, TubeMsg};
use schemars::JsonSchema;
use serde::Serialize;

/// The fixed frame of every entity: the road's coordinates, metres.
pub const WORLD_FRAME: &str = "world";
/// The car's frame (its CG, x forward), child of the world frame.
pub const CAR_FRAME: &str = "car";

/// The element type of a list we always leave empty (arrows, cubes,
/// deletions...): required by Foxglove's schemas, never filled here.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, JsonSchema)]
pub struct Unused {}

/// Foxglove's `time`: seconds and nanoseconds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, JsonSchema)]
pub struct Time {
    pub sec: u64,
    pub nsec: u32,
}

impl Time {
    pub fn from_ns(ns: u64) -> Self {
        Self {
            sec: ns / 1_000_000_000,
            nsec: (ns % 1_000_000_000) as u32,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, JsonSchema)]
pub struct Vector3 {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, JsonSchema)]
pub struct Quaternion {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub w: f64,
}

impl Quaternion {
    /// A rotation about z (the yaw), rad.
    pub fn yaw(psi_rad: f64) -> Self {
        let half = 0.5 * psi_rad;
        Self {
            x: 0.0,
            y: 0.0,
            z: half.sin(),
            w: half.cos(),
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, JsonSchema)]
pub struct Pose {
    pub position: Vector3,
    pub orientation: Quaternion,
}

const IDENTITY: Pose = Pose {
    position: Vector3 {
        x: 0.0,
        y: 0.0,
        z: 0.0,
    },
    orientation: Quaternion {
        x: 0.0,
        y: 0.0,
        z: 0.0,
        w: 1.0,
    },
};

/// Red, green, blue, alpha, each in [0, 1].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, JsonSchema)]
pub struct Color {
    pub r: f64,
    pub g: f64,
    pub b: f64,
    pub a: f64,
}

/// `foxglove.LinePrimitive`; `type` 0 is a line strip.
#[derive(Debug, Clone, PartialEq, Serialize, JsonSchema)]
pub struct LinePrimitive {
    #[serde(rename = "type")]
    pub kind: u8,
    pub pose: Pose,
    /// Line width, pixels (scale invariant).
    pub thickness: f64,
    pub scale_invariant: bool,
    pub points: Vec<Vector3>,
    pub color: Color,
    /// Per-point colours (empty: `color` for all) and indices (empty: in order).
    pub colors: Vec<Color>,
    pub indices: Vec<u32>,
}

/// `foxglove.SceneEntity`: what one topic shows under one id.
#[derive(Debug, Clone, PartialEq, Serialize, JsonSchema)]
pub struct SceneEntity {
    pub timestamp: Time,
    pub frame_id: String,
    pub id: String,
    /// Zero: shown until replaced.
    pub lifetime: Time,
    pub frame_locked: bool,
    pub metadata: Vec<Unused>,
    pub arrows: Vec<Unused>,
    pub cubes: Vec<Unused>,
    pub spheres: Vec<Unused>,
    pub cylinders: Vec<Unused>,
    pub lines: Vec<LinePrimitive>,
    pub triangles: Vec<Unused>,
    pub texts: Vec<Unused>,
    pub models: Vec<Unused>,
}

/// `foxglove.SceneUpdate`.
#[derive(Debug, Clone, PartialEq, Serialize, JsonSchema)]
pub struct SceneUpdate {
    pub deletions: Vec<Unused>,
    pub entities: Vec<SceneEntity>,
}

/// `foxglove.FrameTransform`.
#[derive(Debug, Clone, PartialEq, Serialize, JsonSchema)]
pub struct FrameTransform {
    pub timestamp: Time,
    pub parent_frame_id: String,
    pub child_frame_id: String,
    pub translation: Vector3,
    pub rotation: Quaternion,
}

fn line(points: impl IntoIterator<Item = (f64, f64)>, color: Color) -> LinePrimitive {
    LinePrimitive {
        kind: 0,
        pose: IDENTITY,
        thickness: 2.0,
        scale_invariant: true,
        points: points
            .into_iter()
            .map(|(x, y)| Vector3 { x, y, z: 0.0 })
            .collect(),
        color,
        colors: Vec::new(),
        indices: Vec::new(),
    }
}

fn entity(id: &str, stamp_ns: u64, lines: Vec<LinePrimitive>) -> SceneUpdate {
    SceneUpdate {
        deletions: Vec::new(),
        entities: vec![SceneEntity {
            timestamp: Time::from_ns(stamp_ns),
            frame_id: WORLD_FRAME.into(),
            id: id.into(),
            lifetime: Time { sec: 0, nsec: 0 },
            frame_locked: false,
            metadata: Vec::new(),
            arrows: Vec::new(),
            cubes: Vec::new(),
            spheres: Vec::new(),
            cylinders: Vec::new(),
            lines,
            triangles: Vec::new(),
            texts: Vec::new(),
            models: Vec::new(),
        }],
    }
}

const EDGE: Color = Color {
    r: 0.9,
    g: 0.9,
    b: 0.9,
    a: 1.0,
};
const PLANNED: Color = Color {
    r: 0.2,
    g: 0.6,
    b: 1.0,
    a: 1.0,
};
const ACTUAL: Color = Color {
    r: 1.0,
    g: 0.5,
    b: 0.1,
    a: 1.0,
};

/// The tube's left and right edges (entity `tube`).
pub fn tube_scene(tube: &TubeMsg) -> SceneUpdate {
    let edge = |points: &[[f64; 2]]| line(points.iter().map(|p| (p[0], p[1])), EDGE);
    entity(
        "tube",
        tube.header.stamp_ns,
        vec![edge(&tube.tube.left), edge(&tube.tube.right)],
    )
}

/// The plan's predicted CG path (entity `planned`).
pub fn plan_scene(plan: &PlanMsg) -> SceneUpdate {
    let points = plan.states.iter().map(|s| (s[0], s[1]));
    entity("planned", plan.header.stamp_ns, vec![line(points, PLANNED)])
}

/// The path driven so far (entity `actual`), from the states received.
pub fn actual_scene(path: &[(f64, f64)], stamp_ns: u64) -> SceneUpdate {
    entity("actual", stamp_ns, vec![line(path.iter().copied(), ACTUAL)])
}

/// The car's pose from a state.
pub fn car_transform(state: &StateMsg) -> FrameTransform {
    FrameTransform {
        timestamp: Time::from_ns(state.header.stamp_ns),
        parent_frame_id: WORLD_FRAME.into(),
        child_frame_id: CAR_FRAME.into(),
        translation: Vector3 {
            x: state.state[0],
            y: state.state[1],
            z: 0.0,
        },
        rotation: Quaternion::yaw(state.state[2]),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn yaw_quaternion_is_unit_and_turns_about_z() {
        let q = Quaternion::yaw(std::f64::consts::FRAC_PI_2);
        assert!((q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w - 1.0).abs() < 1e-12);
        assert!((q.z - q.w).abs() < 1e-12 && q.z > 0.0);
        assert_eq!(Time::from_ns(3_000_000_007), Time { sec: 3, nsec: 7 });
    }

    #[test]
    fn every_field_foxglove_requires_is_written() {
        let scene = serde_json::to_value(actual_scene(&[(0.0, 0.0), (1.0, 0.5)], 7)).unwrap();
        let keys = |v: &serde_json::Value| {
            let mut k: Vec<String> = v.as_object().unwrap().keys().cloned().collect();
            k.sort();
            k
        };
        assert_eq!(keys(&scene), ["deletions", "entities"]);
        let mut entity = vec![
            "timestamp",
            "frame_id",
            "id",
            "lifetime",
            "frame_locked",
            "metadata",
            "arrows",
            "cubes",
            "spheres",
            "cylinders",
            "lines",
            "triangles",
            "texts",
            "models",
        ];
        entity.sort();
        assert_eq!(keys(&scene["entities"][0]), entity);
        let mut line = vec![
            "type",
            "pose",
            "thickness",
            "scale_invariant",
            "points",
            "color",
            "colors",
            "indices",
        ];
        line.sort();
        assert_eq!(keys(&scene["entities"][0]["lines"][0]), line);
        assert_eq!(scene["entities"][0]["lines"][0]["points"][1]["y"], 0.5);
    }
}
