//! The messages of a run gathered, put in log-time order and written as one MCAP file.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use mcap::records::MessageHeader;
use serde::Serialize;
use serde_json::Value;

use crate::ExportError;

/// One channel of the file, and how many messages it holds.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ChannelCount {
    /// Its topic: the service, and the robot where a service is every robot's.
    pub topic: String,
    /// Its schema's name.
    pub schema: String,
    /// Messages on it.
    pub messages: u64,
}

/// What an export wrote.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ExportSummary {
    /// The file.
    pub path: PathBuf,
    /// Its size.
    pub bytes: u64,
    /// Every channel, by topic.
    pub channels: Vec<ChannelCount>,
    /// Every message.
    pub messages: u64,
    /// Records that could not be read, and why (left out).
    pub skipped: Vec<String>,
}

/// A channel's topic and schema.
struct Channel {
    topic: String,
    schema: String,
    messages: u64,
}

/// Messages gathered before they are written in order.
#[derive(Default)]
pub(crate) struct Batch {
    channels: Vec<Channel>,
    by_topic: BTreeMap<String, usize>,
    schemas: BTreeMap<String, Value>,
    /// `(log time, order pushed, channel, JSON)`.
    messages: Vec<(u64, usize, usize, Vec<u8>)>,
}

impl Batch {
    /// Adds a message on `topic`, whose schema is `schema()` (named by its title).
    pub(crate) fn push(&mut self, topic: &str, schema: fn() -> Value, at: u64, json: String) {
        if let Some(&c) = self.by_topic.get(topic) {
            return self.add_to(c, at, json);
        }
        let s = schema();
        let name = s["title"].as_str().unwrap_or("unnamed").to_string();
        self.add(topic, name, || s, at, json);
    }

    /// Adds a message on `topic` whose schema is called `name`, made only once.
    pub(crate) fn push_named(
        &mut self,
        topic: &str,
        name: &str,
        schema: fn() -> Value,
        at: u64,
        json: String,
    ) {
        self.add(topic, name.to_string(), schema, at, json);
    }

    fn add(
        &mut self,
        topic: &str,
        name: String,
        schema: impl FnOnce() -> Value,
        at: u64,
        json: String,
    ) {
        let channel = match self.by_topic.get(topic) {
            Some(&c) => c,
            None => {
                self.schemas.entry(name.clone()).or_insert_with(schema);
                self.channels.push(Channel {
                    topic: topic.to_string(),
                    schema: name,
                    messages: 0,
                });
                self.by_topic
                    .insert(topic.to_string(), self.channels.len() - 1);
                self.channels.len() - 1
            }
        };
        self.add_to(channel, at, json);
    }

    fn add_to(&mut self, channel: usize, at: u64, json: String) {
        self.channels[channel].messages += 1;
        let order = self.messages.len();
        self.messages.push((at, order, channel, json.into_bytes()));
    }

    /// Writes every message, in log-time order, to `path`.
    pub(crate) fn write(mut self, path: &Path) -> Result<ExportSummary, ExportError> {
        let mcap_err = |e: mcap::McapError| ExportError::Mcap {
            path: path.to_path_buf(),
            detail: e.to_string(),
        };
        let io_err = |source| ExportError::Io {
            path: path.to_path_buf(),
            source,
        };
        let file = File::create(path).map_err(io_err)?;
        let options = mcap::WriteOptions::new().profile("").library("cirba-swarm");
        let mut out = options.create(BufWriter::new(file)).map_err(mcap_err)?;
        let mut schema_ids = BTreeMap::new();
        for (name, schema) in &self.schemas {
            let id = out
                .add_schema(name, "jsonschema", schema.to_string().as_bytes())
                .map_err(mcap_err)?;
            schema_ids.insert(name.clone(), id);
        }
        let mut ids = Vec::new();
        for c in &self.channels {
            let schema = schema_ids.get(&c.schema).copied().unwrap_or(0);
            let id = out
                .add_channel(schema, &c.topic, "json", &BTreeMap::new())
                .map_err(mcap_err)?;
            ids.push(id);
        }
        self.messages.sort_by_key(|&(at, order, _, _)| (at, order));
        let mut sequence = vec![0u32; ids.len()];
        for (at, _, channel, data) in &self.messages {
            sequence[*channel] = sequence[*channel].wrapping_add(1);
            let header = MessageHeader {
                channel_id: ids[*channel],
                sequence: sequence[*channel],
                log_time: *at,
                publish_time: *at,
            };
            out.write_to_known_channel(&header, data)
                .map_err(mcap_err)?;
        }
        out.finish().map_err(mcap_err)?;
        drop(out);
        let bytes = std::fs::metadata(path).map_err(io_err)?.len();
        let mut channels: Vec<ChannelCount> = self
            .channels
            .into_iter()
            .map(|c| ChannelCount {
                topic: c.topic,
                schema: c.schema,
                messages: c.messages,
            })
            .collect();
        channels.sort_by(|a, b| a.topic.cmp(&b.topic));
        Ok(ExportSummary {
            path: path.to_path_buf(),
            bytes,
            messages: self.messages.len() as u64,
            channels,
            skipped: Vec::new(),
        })
    }
}
