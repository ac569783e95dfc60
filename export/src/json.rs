//! Every swarm message as JSON, and its JSON Schema, from one list of its fields: what a
//! viewer decodes is what the schema says. Arrays carry only the entries in use.

use ipc_types::messages::{
    ActuationFrame, ContributionEntry, GroupBroadcast, Heartbeat, NeighbourEntry, Note, RelayFrame,
    RoundReport, SensorFrame, WorldStatus,
};
use std::fmt::Write as _;

use serde_json::{Map, Value, json};

/// A value with a JSON form and a schema for it.
pub trait Json {
    /// Appends the value as JSON to `out`.
    fn write_json(&self, out: &mut String);
    /// The JSON Schema of every value of the type.
    fn schema() -> Value;

    /// The value as JSON text.
    fn to_json(&self) -> String {
        let mut out = String::with_capacity(256);
        self.write_json(&mut out);
        out
    }
}

macro_rules! json_integer {
    ($($t:ty),*) => {$(
        impl Json for $t {
            fn write_json(&self, out: &mut String) {
                let _ = write!(out, "{self}");
            }
            fn schema() -> Value {
                json!({ "type": "integer" })
            }
        }
    )*};
}

json_integer!(u8, u16, u32, u64, i32);

impl Json for f64 {
    fn write_json(&self, out: &mut String) {
        // JSON has no NaN or infinity: a forged value is written as null
        if self.is_finite() {
            let _ = write!(out, "{self:?}");
        } else {
            out.push_str("null");
        }
    }
    fn schema() -> Value {
        json!({ "type": ["number", "null"] })
    }
}

/// The schema of a field, its type told by an accessor.
fn field_schema<S, T: Json>(_field: fn(&S) -> &T) -> Value {
    T::schema()
}

/// The schema of a list field whose entries are `T`.
fn list_schema<S, T: Json>(_field: fn(&S) -> &[T]) -> Value {
    json!({ "type": "array", "items": T::schema() })
}

/// Appends `"name":` to an object being written, with the comma before it if needed.
fn key(out: &mut String, first: &mut bool, name: &str) {
    if !std::mem::take(first) {
        out.push(',');
    }
    out.push('"');
    out.push_str(name);
    out.push_str("\":");
}

/// A message's JSON and schema, from its scalar fields and its lists (`name: count field`).
macro_rules! json_message {
    ($t:ty, $title:literal, [$($f:ident),* $(,)?], [$($list:ident: $count:ident),* $(,)?]) => {
        impl Json for $t {
            fn write_json(&self, out: &mut String) {
                let mut first = true;
                out.push('{');
                $( key(out, &mut first, stringify!($f)); self.$f.write_json(out); )*
                $(
                    key(out, &mut first, stringify!($list));
                    let used = usize::from(self.$count).min(self.$list.len());
                    out.push('[');
                    for (i, item) in self.$list[..used].iter().enumerate() {
                        if i > 0 {
                            out.push(',');
                        }
                        item.write_json(out);
                    }
                    out.push(']');
                )*
                let _ = first;
                out.push('}');
            }
            fn schema() -> Value {
                let mut props = Map::new();
                $( props.insert(stringify!($f).into(), field_schema(|m: &$t| &m.$f)); )*
                $( props.insert(stringify!($list).into(), list_schema(|m: &$t| &m.$list[..])); )*
                let required: Vec<Value> = props.keys().cloned().map(Value::String).collect();
                json!({
                    "title": $title,
                    "type": "object",
                    "properties": Value::Object(props),
                    "required": required,
                })
            }
        }
    };
}

json_message!(
    NeighbourEntry,
    "cirba.NeighbourEntry",
    [robot_id, dx, dy, theta],
    []
);
json_message!(
    SensorFrame,
    "cirba.SensorFrame",
    [
        protocol, robot_id, neighbour_count, bump, fed_by_light, call, outcome_call,
        outcome_fed, tick, sim_time, x, y, theta, omega, light_left, light_right, energy,
        sent_ns,
    ],
    [neighbours: neighbour_count]
);
json_message!(
    ActuationFrame,
    "cirba.ActuationFrame",
    [
        protocol,
        robot_id,
        activity,
        role,
        hungry,
        has_p_sl,
        has_p_rsp,
        group_respond,
        answering_call,
        place_ix,
        place_iy,
        place_visits,
        learned,
        group_call,
        tick,
        epoch,
        round,
        torque,
        speed,
        kp,
        kd,
        own_kp,
        own_kd,
        p_exp_light,
        p_exp_call,
        p_sl,
        p_rsp,
        group_p_rsp,
        sent_ns,
    ],
    []
);
json_message!(
    Heartbeat,
    "cirba.Heartbeat",
    [
        protocol,
        robot_id,
        status,
        pid,
        dropped,
        seq,
        incarnation,
        epoch,
        tick,
        light,
        learned_seq,
        memory_digest,
        sent_ns,
    ],
    []
);
json_message!(
    ContributionEntry,
    "cirba.ContributionEntry",
    [
        robot_id,
        hungry,
        kp,
        kd,
        mood,
        p_exp_call_dl,
        light,
        slot_error,
        stamp_ns
    ],
    []
);
json_message!(
    RelayFrame,
    "cirba.RelayFrame",
    [protocol, from, to, count, epoch, round, tick],
    [contributions: count]
);
json_message!(
    GroupBroadcast,
    "cirba.GroupBroadcast",
    [
        protocol, pivot, lead, roster_len, count, succession_len, kind, decision, call,
        decided_call, epoch, next_epoch, round, tick, kp_g, kd_g, p_rsp, lead_x, lead_y,
        lead_theta, lead_speed, lead_omega, worst_slot_error, sent_ns,
    ],
    [roster: roster_len, succession: succession_len, contributions: count]
);
json_message!(
    RoundReport,
    "cirba.RoundReport",
    [
        protocol,
        robot_id,
        hops,
        position,
        members,
        role,
        epoch,
        round,
        tick,
        first_ns,
        broadcast_ns,
        received_ns,
        sent_ns,
        frame_ns,
    ],
    []
);

json_message!(
    WorldStatus,
    "cirba.WorldStatus",
    [
        protocol,
        robots_present,
        running,
        tick,
        sim_time,
        duration,
        sent_ns,
        late_ticks,
        answered_ticks,
        sense_to_act_p50_ns,
        sense_to_act_p99_ns
    ],
    []
);

impl Json for Note {
    fn write_json(&self, out: &mut String) {
        let text = Value::String(self.text()).to_string();
        let _ = write!(
            out,
            "{{\"protocol\":{},\"at_ns\":{},\"text\":{text}}}",
            self.protocol, self.at_ns
        );
    }
    fn schema() -> Value {
        object_schema(
            "cirba.Note",
            &[
                ("protocol", "integer"),
                ("at_ns", "integer"),
                ("text", "string"),
            ],
        )
    }
}

/// A schema of an object of the given `(name, JSON type)` fields, all required.
pub fn object_schema(title: &str, fields: &[(&str, &str)]) -> Value {
    let props: Map<String, Value> = fields
        .iter()
        .map(|(n, t)| ((*n).to_string(), json!({ "type": t })))
        .collect();
    let required: Vec<&str> = fields.iter().map(|(n, _)| *n).collect();
    json!({ "title": title, "type": "object", "properties": props, "required": required })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_message_and_its_schema_name_the_same_fields_and_lists_hold_what_is_used() {
        let mut frame = RelayFrame {
            count: 2,
            ..RelayFrame::default()
        };
        frame.contributions[1].kp = 3.5;
        frame.contributions[5].kp = 9.0;
        let value: Value = serde_json::from_str(&frame.to_json()).expect("valid JSON");
        let schema = RelayFrame::schema();
        let mut fields: Vec<&String> = value.as_object().expect("an object").keys().collect();
        let mut props: Vec<&String> = schema["properties"]
            .as_object()
            .expect("props")
            .keys()
            .collect();
        fields.sort();
        props.sort();
        assert_eq!(fields, props);
        let used = value["contributions"].as_array().expect("a list");
        assert_eq!(used.len(), 2, "the entries in use, not the slots");
        assert_eq!(used[1]["kp"], json!(3.5));
        assert_eq!(
            schema["properties"]["contributions"]["items"]["properties"]["kp"]["type"],
            json!(["number", "null"])
        );
        // a count beyond the slots (a forged frame) is cut to the slots
        frame.count = 999;
        frame.contributions[0].kd = f64::NAN;
        let forged: Value = serde_json::from_str(&frame.to_json()).expect("valid JSON");
        assert_eq!(
            forged["contributions"].as_array().map(Vec::len),
            Some(ipc_types::ROBOT_SLOTS)
        );
        assert_eq!(
            forged["contributions"][0]["kd"],
            Value::Null,
            "NaN is no JSON number"
        );
    }
}
