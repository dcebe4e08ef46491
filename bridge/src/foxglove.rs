//! Foxglove's well-known schemas, as JSON, for the recordings: the scene
//! (`foxglove.SceneUpdate`: the tube's edges, the planned and the actual
//! path as line strips, the obstacle as a cube) and the car's pose (`foxglove.FrameTransform`,
//! `world` -> `car`), so that a recording opens in Foxglove's 3D panel with
//! no set-up. Every field Foxglove's schemas require is written; those we
//! never fill are typed [`Unused`] and always empty. The JSON Schemas
//! declared with them are generated from these types (`crate::schema`), so
//! they describe exactly what is written.

use cis_core::wire::{ObstacleTrack, PlanMsg, StateMsg, TubeMsg};
use schemars::JsonSchema;
use serde::Serialize;

/// The fixed frame of every entity: the road's coordinates, metres.
pub const WORLD_FRAME: &str = "world";
/// The car's frame (its CG, x forward), child of the world frame.
pub const CAR_FRAME: &str = "car";

/// The element type of a list we always leave empty (arrows, spheres,
/// texts...): required by Foxglove's schemas, never filled here.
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

/// `foxglove.CubePrimitive`: a box centred on `pose`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, JsonSchema)]
pub struct CubePrimitive {
    pub pose: Pose,
    /// Edge lengths along the pose's axes, m.
    pub size: Vector3,
    pub color: Color,
}

/// `foxglove.SceneEntityDeletion`; `type` 0 deletes the entity `id`
/// (1 would delete every entity).
#[derive(Debug, Clone, PartialEq, Serialize, JsonSchema)]
pub struct SceneEntityDeletion {
    pub timestamp: Time,
    #[serde(rename = "type")]
    pub kind: u8,
    pub id: String,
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
    pub cubes: Vec<CubePrimitive>,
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
    pub deletions: Vec<SceneEntityDeletion>,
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

/// An entity in the world frame, shown until replaced, with only `lines`.
fn scene_entity(id: &str, stamp_ns: u64, lines: Vec<LinePrimitive>) -> SceneEntity {
    SceneEntity {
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
    }
}

fn entity(id: &str, stamp_ns: u64, lines: Vec<LinePrimitive>) -> SceneUpdate {
    SceneUpdate {
        deletions: Vec::new(),
        entities: vec![scene_entity(id, stamp_ns, lines)],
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

const OBSTACLE: Color = Color {
    r: 0.9,
    g: 0.15,
    b: 0.15,
    a: 0.8,
};

/// The obstacle cube's height, m: drawn only (perception tracks none).
pub const OBSTACLE_HEIGHT_M: f64 = 1.5;

/// The id of the obstacle's entity.
pub const OBSTACLE_ENTITY: &str = "obstacle";

/// The obstacle's footprint as a cube standing on the road: the track
/// gives its rear's middle, the cube's pose is its centre.
pub fn obstacle_cube(track: &ObstacleTrack) -> CubePrimitive {
    let half_m = 0.5 * track.assumed_length_m;
    let (sin, cos) = track.heading_rad.sin_cos();
    // Along the heading to the middle, then across to the centre (+ left).
    let across_m = track.assumed_offset_m;
    CubePrimitive {
        pose: Pose {
            position: Vector3 {
                x: track.x_m + half_m * cos - across_m * sin,
                y: track.y_m + half_m * sin + across_m * cos,
                z: 0.5 * OBSTACLE_HEIGHT_M,
            },
            orientation: Quaternion::yaw(track.heading_rad),
        },
        size: Vector3 {
            x: track.assumed_length_m,
            y: track.assumed_width_m,
            z: OBSTACLE_HEIGHT_M,
        },
        color: OBSTACLE,
    }
}

/// The tube's left and right edges (entity `tube`) and the obstacle's cube
/// (entity `obstacle`). A tube without an obstacle deletes the entity, so
/// that a cube from an earlier run or tube is not left standing.
pub fn tube_scene(tube: &TubeMsg) -> SceneUpdate {
    let stamp_ns = tube.header.stamp_ns;
    let edge = |points: &[[f64; 2]]| line(points.iter().map(|p| (p[0], p[1])), EDGE);
    let mut scene = entity(
        "tube",
        stamp_ns,
        vec![edge(&tube.tube.left), edge(&tube.tube.right)],
    );
    match &tube.obstacle {
        Some(track) => {
            let mut obstacle = scene_entity(OBSTACLE_ENTITY, stamp_ns, Vec::new());
            obstacle.cubes.push(obstacle_cube(track));
            scene.entities.push(obstacle);
        }
        None => scene.deletions.push(SceneEntityDeletion {
            timestamp: Time::from_ns(stamp_ns),
            kind: 0,
            id: OBSTACLE_ENTITY.into(),
        }),
    }
    scene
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
    use cis_core::road::{generate, RoadSpec, OBSTACLE_LENGTH_M};
    use cis_core::wire::{Header, WIRE_VERSION};

    /// A tube message of the seed road, the obstacle 55 m ahead of the car.
    fn seed_tube(obstacle: bool) -> TubeMsg {
        let spec = RoadSpec::default();
        let scenario = generate(&spec, &cis_core::VehicleParams::default()).unwrap();
        TubeMsg {
            header: Header {
                version: WIRE_VERSION,
                sequence: 1,
                publisher_id: 2,
                stamp_ns: 3_000_000_007,
            },
            tube: scenario.tube,
            obstacle_present: obstacle,
            cycle: 0,
            candidates: Vec::new(),
            obstacle: obstacle.then(|| ObstacleTrack::on_host_lane(&spec, 55.0, 0.0, 0.0)),
        }
    }

    #[test]
    fn the_obstacle_cube_sits_at_the_tracked_pose_with_its_size() {
        let tube = seed_tube(true);
        let track = tube.obstacle.unwrap();
        let scene = tube_scene(&tube);
        assert!(scene.deletions.is_empty());
        let ids: Vec<&str> = scene.entities.iter().map(|e| e.id.as_str()).collect();
        assert_eq!(ids, ["tube", "obstacle"]);
        let entity = &scene.entities[1];
        assert_eq!(entity.frame_id, WORLD_FRAME);
        assert_eq!(entity.timestamp, Time::from_ns(3_000_000_007));
        assert_eq!(entity.cubes.len(), 1);
        let cube = entity.cubes[0];
        // Half its length back along its heading is the tracked rear.
        let p = cube.pose.position;
        let half_m = 0.5 * cube.size.x;
        let rear = [
            p.x - half_m * track.heading_rad.cos(),
            p.y - half_m * track.heading_rad.sin(),
        ];
        assert!(
            (rear[0] - track.x_m).abs() < 1e-9 && (rear[1] - track.y_m).abs() < 1e-9,
            "{cube:?} vs {track:?}"
        );
        assert_eq!(cube.pose.orientation, Quaternion::yaw(track.heading_rad));
        assert_eq!(
            cube.size,
            Vector3 {
                x: OBSTACLE_LENGTH_M,
                y: 3.7,
                z: OBSTACLE_HEIGHT_M
            }
        );
        assert_eq!(p.z, 0.5 * OBSTACLE_HEIGHT_M, "it stands on the road");
        // Its centre is on the host lane's centre, half its length beyond
        // the obstacle's arc position (to the chord's sagitta on the curve).
        let centre = RoadSpec::default().point(55.0 + 0.5 * OBSTACLE_LENGTH_M, 0.0);
        assert!(
            (p.x - centre[0]).hypot(p.y - centre[1]) < 0.01,
            "{p:?} vs {centre:?}"
        );
    }

    #[test]
    fn a_tube_without_an_obstacle_deletes_the_cube() {
        let scene = tube_scene(&seed_tube(false));
        let ids: Vec<&str> = scene.entities.iter().map(|e| e.id.as_str()).collect();
        assert_eq!(ids, ["tube"]);
        assert_eq!(
            scene.deletions,
            [SceneEntityDeletion {
                timestamp: Time::from_ns(3_000_000_007),
                kind: 0,
                id: "obstacle".into(),
            }]
        );
    }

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
        // The obstacle's cube, and the deletion when there is none.
        let with = serde_json::to_value(tube_scene(&seed_tube(true))).unwrap();
        let obstacle = &with["entities"][1];
        assert_eq!(keys(obstacle), entity);
        assert_eq!(keys(&obstacle["cubes"][0]), ["color", "pose", "size"]);
        assert_eq!(keys(&obstacle["cubes"][0]["size"]), ["x", "y", "z"]);
        assert_eq!(
            keys(&obstacle["cubes"][0]["pose"]),
            ["orientation", "position"]
        );
        assert_eq!(keys(&obstacle["cubes"][0]["color"]), ["a", "b", "g", "r"]);
        let without = serde_json::to_value(tube_scene(&seed_tube(false))).unwrap();
        assert_eq!(keys(&without["deletions"][0]), ["id", "timestamp", "type"]);
        assert_eq!(without["deletions"][0]["type"], 0);
    }
}
