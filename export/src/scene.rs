//! The swarm as a Foxglove scene (`foxglove.SceneUpdate`, JSON): the arena, its obstacles,
//! lights and home, each robot as an arrow (the lead's red), and the formation's slots behind
//! the lead. Foxglove's 3D panel draws it without configuration.

use formation::slot_offset;
use serde_json::{Value, json};
use swarm_config::{Obstacle, SwarmConfig};
use world_engine::recording::TickRecord;

use crate::json::object_schema;

/// The schema's name: Foxglove knows the message by it.
pub const SCENE_SCHEMA: &str = "foxglove.SceneUpdate";
/// The scene's frame of reference.
const FRAME: &str = "arena";
/// The lists of primitives an entity holds, each written even when empty.
const PRIMITIVES: [&str; 9] = [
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
/// Role code of a pivot in an actuation (ipc-types' `Role::Pivot`).
const PIVOT_ROLE: u8 = ipc_types::messages::Role::Pivot as u8;

fn time(ns: u64) -> Value {
    json!({ "sec": ns / 1_000_000_000, "nsec": ns % 1_000_000_000 })
}

fn pose(x: f64, y: f64, z: f64, yaw: f64) -> Value {
    json!({
        "position": { "x": x, "y": y, "z": z },
        "orientation": { "x": 0.0, "y": 0.0, "z": (yaw / 2.0).sin(), "w": (yaw / 2.0).cos() },
    })
}

fn color(r: f64, g: f64, b: f64, a: f64) -> Value {
    json!({ "r": r, "g": g, "b": b, "a": a })
}

fn entity(id: &str, at_ns: u64) -> serde_json::Map<String, Value> {
    let mut e = serde_json::Map::new();
    e.insert("timestamp".into(), time(at_ns));
    e.insert("frame_id".into(), json!(FRAME));
    e.insert("id".into(), json!(id));
    e.insert("lifetime".into(), time(0));
    e.insert("frame_locked".into(), json!(false));
    for list in PRIMITIVES {
        e.insert(list.into(), json!([]));
    }
    e
}

/// The arena: its walls, obstacles, lights and home, unchanging.
fn arena(config: &SwarmConfig, at_ns: u64) -> Value {
    let mut e = entity("arena", at_ns);
    let (w, h) = (config.arena.width, config.arena.height);
    let corners: Vec<Value> = [(0.0, 0.0), (w, 0.0), (w, h), (0.0, h), (0.0, 0.0)]
        .iter()
        .map(|(x, y)| json!({ "x": x, "y": y, "z": 0.0 }))
        .collect();
    e["lines"] = json!([{
        "type": 0, "pose": pose(0.0, 0.0, 0.0, 0.0), "thickness": 0.1, "scale_invariant": false,
        "points": corners, "color": color(0.6, 0.6, 0.6, 1.0), "colors": [], "indices": [],
    }]);
    let mut cubes = Vec::new();
    let mut cylinders = vec![json!({
        "pose": pose(config.home.x, config.home.y, 0.01, 0.0),
        "size": { "x": 2.0 * config.home.radius, "y": 2.0 * config.home.radius, "z": 0.02 },
        "bottom_scale": 1.0, "top_scale": 1.0, "color": color(0.2, 0.4, 1.0, 0.5),
    })];
    for o in &config.obstacles {
        match *o {
            Obstacle::Circle { x, y, radius } => cylinders.push(json!({
                "pose": pose(x, y, 0.25, 0.0),
                "size": { "x": 2.0 * radius, "y": 2.0 * radius, "z": 0.5 },
                "bottom_scale": 1.0, "top_scale": 1.0, "color": color(0.4, 0.3, 0.2, 1.0),
            })),
            Obstacle::Box {
                x,
                y,
                width,
                height,
            } => cubes.push(json!({
                "pose": pose(x, y, 0.25, 0.0),
                "size": { "x": width, "y": height, "z": 0.5 },
                "color": color(0.4, 0.3, 0.2, 1.0),
            })),
        }
    }
    e["cubes"] = Value::Array(cubes);
    e["cylinders"] = Value::Array(cylinders);
    e["spheres"] = config
        .lights
        .iter()
        .map(|l| {
            json!({
                "pose": pose(l.x, l.y, 0.5, 0.0), "size": { "x": 0.6, "y": 0.6, "z": 0.6 },
                "color": color(1.0, 0.9, 0.1, 1.0),
            })
        })
        .collect();
    Value::Object(e)
}

/// The robots of one tick, the lead's red, each labelled, and the slots behind the lead.
fn robots(config: &SwarmConfig, tick: &TickRecord, at_ns: u64) -> Value {
    let mut e = entity("robots", at_ns);
    let lead = tick
        .actuations
        .iter()
        .find(|a| a.role == PIVOT_ROLE)
        .map(|a| a.robot);
    let mut arrows = Vec::new();
    let mut texts = Vec::new();
    for f in &tick.frames {
        let leads = Some(f.robot) == lead;
        let c = if leads {
            color(0.9, 0.1, 0.1, 1.0)
        } else {
            color(0.1, 0.7, 0.3, 1.0)
        };
        arrows.push(json!({
            "pose": pose(f.x, f.y, 0.1, f.theta), "shaft_length": 0.6, "shaft_diameter": 0.15,
            "head_length": 0.3, "head_diameter": 0.35, "color": c,
        }));
        let label = if leads {
            format!("robot {} (lead)", f.robot)
        } else {
            format!("robot {}", f.robot)
        };
        texts.push(json!({
            "pose": pose(f.x, f.y, 0.8, 0.0), "billboard": true, "font_size": 14.0,
            "scale_invariant": true, "color": color(1.0, 1.0, 1.0, 1.0), "text": label,
        }));
    }
    e["arrows"] = Value::Array(arrows);
    e["texts"] = Value::Array(texts);
    if let Some(l) = lead.and_then(|id| tick.frames.iter().find(|f| f.robot == id)) {
        let followers = tick.frames.len().saturating_sub(1);
        let (s, c) = l.theta.sin_cos();
        e["spheres"] = (0..followers)
            .map(|i| {
                let o = slot_offset(i, config.formation.spacing);
                let (x, y) = (l.x + c * o.x - s * o.y, l.y + s * o.x + c * o.y);
                json!({
                    "pose": pose(x, y, 0.05, 0.0), "size": { "x": 0.25, "y": 0.25, "z": 0.25 },
                    "color": color(0.8, 0.8, 0.8, 0.6),
                })
            })
            .collect();
    }
    Value::Object(e)
}

/// The scene at one tick: the arena and the robots.
pub fn scene_update(config: &SwarmConfig, tick: &TickRecord, at_ns: u64) -> Value {
    json!({ "deletions": [], "entities": [arena(config, at_ns), robots(config, tick, at_ns)] })
}

/// The JSON Schema of the scene updates written, in the shape of Foxglove's own.
pub fn scene_schema() -> Value {
    let time = object_schema("time", &[("sec", "integer"), ("nsec", "integer")]);
    let primitive = json!({ "type": "array", "items": { "type": "object" } });
    let mut entity = object_schema(
        "foxglove.SceneEntity",
        &[
            ("frame_id", "string"),
            ("id", "string"),
            ("frame_locked", "boolean"),
        ],
    );
    entity["properties"]["timestamp"] = time.clone();
    entity["properties"]["lifetime"] = time;
    for list in PRIMITIVES {
        entity["properties"][list] = primitive.clone();
    }
    json!({
        "title": SCENE_SCHEMA,
        "type": "object",
        "properties": {
            "deletions": primitive,
            "entities": { "type": "array", "items": entity },
        },
        "required": ["deletions", "entities"],
    })
}
