//! Recording execution runs to MCAP files.
//!
//! A [`Recorder`] writes JSON messages on channels described by JSON schemas — message
//! encoding `json`, schema encoding `jsonschema` — which standard readers (Foxglove, the
//! Python `mcap` package) open without any Strata code. Two families of channels share a
//! file: Strata's own (`strata.JointState`, ..., in [`messages`]) for plots and for the
//! Rerun writer, and Foxglove's well-known schemas ([`foxglove`]: the TF tree, the 3D
//! scene, the log, camera poses), which Foxglove recognises by their names.
//!
//! Chunks are zstd-compressed, on a writer thread of the recorder's own: the control loop
//! only serialises a message into a recycled buffer and queues it, so neither the
//! compression nor the disk is on its critical path. Log times are Unix nanoseconds: the
//! wall-clock time of the run's start ([`Recorder::start_ns`]) plus the run time
//! ([`Recorder::log_time`]).
//!
//! The executor holds an `Option<Recorder>`, so a run that records nothing pays one
//! branch per message. [`messages`] has the executor's channels ready-made, [`scene`] the
//! Foxglove scene of a cell.
//!
//! ```no_run
//! use strata_core::record::{Command, ExecutorChannels, Recorder};
//! let mut rec = Recorder::create("run.mcap".as_ref())?;
//! let ch = ExecutorChannels::register(&mut rec)?;
//! let t = 0.004;
//! rec.write(ch.command, rec.log_time(t), &Command { t, velocity: &[0.1, -0.2] })?;
//! let summary = rec.finish()?;
//! assert_eq!(summary.messages, 1);
//! # Ok::<(), strata_core::Error>(())
//! ```

pub mod foxglove;
pub mod messages;
pub mod scene;

pub use messages::{
    CameraMeasurement, Command, Event, EventLevel, ExecutorChannels, JointState, SegmentEvent,
    SegmentPhase, TaskEntry, TaskError,
};
pub use scene::{SceneChannels, SCENE_RATE};

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::mpsc::{self, Receiver, SyncSender};
use std::thread::JoinHandle;

use crate::{Error, Result};

/// Operations handed to the writer thread at once: one wake-up of that thread per batch,
/// not per message.
const BATCH: usize = 128;
/// Batches queued for the writer thread before [`Recorder::write`] waits for it: some
/// seconds of a 1 kHz run, so that a slow disk or a long compression does not stall the loop.
const QUEUE: usize = 128;
/// zstd level of the chunks.
const ZSTD_LEVEL: u32 = 1;

/// How a [`Recorder`] writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RecordOptions {
    /// Compress chunks with zstd (on the writer thread).
    pub zstd: bool,
    /// Unix time (ns) of the run's start, the origin of [`Recorder::log_time`]; `None`:
    /// the wall-clock time when the recorder is created.
    pub start_ns: Option<u64>,
}

impl Default for RecordOptions {
    fn default() -> Self {
        RecordOptions {
            zstd: true,
            start_ns: None,
        }
    }
}

/// The path `base` numbered for its `run`-th use: `run.mcap`, `run-2.mcap`, `run-3.mcap`,
/// ... (the number before the extension, so the file keeps its type). For recordings of
/// several runs to one name.
pub fn numbered_path(base: &Path, run: usize) -> PathBuf {
    if run <= 1 {
        return base.to_path_buf();
    }
    let stem = base
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let name = match base.extension() {
        Some(ext) => format!("{stem}-{run}.{}", ext.to_string_lossy()),
        None => format!("{stem}-{run}"),
    };
    base.with_file_name(name)
}

/// A channel registered on one [`Recorder`]; valid only with that recorder.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct ChannelId(u16);

/// What a finished recording holds.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RecordSummary {
    /// The file.
    pub path: PathBuf,
    /// Every channel, in the order registered, with its message count.
    pub channels: Vec<ChannelSummary>,
    /// Messages on all channels.
    pub messages: u64,
    /// Earliest and latest log time (ns); `None` when nothing was written.
    pub time_range_ns: Option<(u64, u64)>,
    /// Size of the file (bytes).
    pub bytes: u64,
}

/// One channel of a [`RecordSummary`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ChannelSummary {
    /// The channel's topic.
    pub topic: String,
    /// Messages written on it.
    pub messages: u64,
}

struct Channel {
    topic: String,
    mcap_id: u16,
    schema_id: u16,
    sequence: u32,
}

/// What the writer thread is asked to do.
enum Op {
    Schema {
        id: u16,
        name: String,
        encoding: &'static str,
        data: Vec<u8>,
    },
    Channel {
        id: u16,
        schema_id: u16,
        topic: String,
    },
    Message {
        header: mcap::records::MessageHeader,
        data: Vec<u8>,
    },
    Attachment {
        log_time: u64,
        name: String,
        media_type: String,
        data: Vec<u8>,
    },
    Metadata {
        name: String,
        entries: BTreeMap<String, String>,
    },
}

/// What the writer thread hands back when it is done.
struct Written {
    stats: mcap::records::Statistics,
    bytes: u64,
}

/// An MCAP file being written. Finish it with [`Recorder::finish`]; a recorder dropped
/// unfinished (a run that failed half-way) still finishes its file, but any error in
/// doing so is lost.
pub struct Recorder {
    path: PathBuf,
    start_ns: u64,
    // The run time that `start_ns` is: the first run's start (a backend's clock need not
    // start at 0).
    origin: Option<f64>,
    // Scene registrations so far: each names its executed-path pieces apart.
    scenes: usize,
    channels: Vec<Channel>,
    // (name, encoding, data) → schema id, so that channels sharing a schema share its record.
    schemas: BTreeMap<(String, &'static str, Vec<u8>), u16>,
    queue: Option<SyncSender<Vec<Op>>>,
    // Operations not yet handed over.
    batch: Vec<Op>,
    // Buffers and batches the writer thread is done with, reused so that steady-state
    // recording does not allocate.
    spare: Receiver<Vec<u8>>,
    spare_batches: Receiver<Vec<Op>>,
    worker: Option<JoinHandle<std::result::Result<Written, String>>>,
}

impl std::fmt::Debug for Recorder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Recorder")
            .field("path", &self.path)
            .field("start_ns", &self.start_ns)
            .field(
                "topics",
                &self.channels.iter().map(|c| &c.topic).collect::<Vec<_>>(),
            )
            .finish_non_exhaustive()
    }
}

/// Nanoseconds for a time in seconds. Negative and NaN times give 0.
pub fn seconds_to_ns(t: f64) -> u64 {
    // `as` saturates, which is the clamping wanted here.
    (t * 1e9).round() as u64
}

/// The wall-clock time now, in Unix nanoseconds (0 on a clock set before 1970).
pub fn unix_now_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX))
}

impl Recorder {
    /// Creates (or truncates) the file at `path` and writes the MCAP header: zstd chunks,
    /// log times from now.
    pub fn create(path: &Path) -> Result<Recorder> {
        Recorder::with_options(path, &RecordOptions::default())
    }

    /// [`Recorder::create`] with `options`.
    pub fn with_options(path: &Path, options: &RecordOptions) -> Result<Recorder> {
        let fail = |what: &str, reason: String| Error::Record {
            path: path.to_path_buf(),
            message: format!("{what}: {reason}"),
        };
        let file = crate::fs::create_replacing(path)
            .map_err(|e| fail("cannot create recording", e.to_string()))?;
        let compression = options.zstd.then_some(mcap::Compression::Zstd);
        // One compressing thread, the writer's own: zstd's workers would compete with the
        // control loop for the cores.
        let writer = mcap::WriteOptions::new()
            .compression(compression)
            .compression_threads(0)
            .compression_level(ZSTD_LEVEL)
            .profile("")
            .library(concat!("strata/", env!("CARGO_PKG_VERSION")))
            .create(BufWriter::new(file))
            .map_err(|e| fail("cannot start recording", mcap_reason(e)))?;
        let (queue, ops) = mpsc::sync_channel(QUEUE);
        // Bounded, so that handing a buffer back allocates nothing; one that finds the
        // channel full is freed.
        let (give_back, spare) = mpsc::sync_channel(BATCH * QUEUE);
        let (give_back_batch, spare_batches) = mpsc::sync_channel(QUEUE);
        let worker = std::thread::Builder::new()
            .name("strata-record".into())
            .spawn(move || write_ops(writer, ops, give_back, give_back_batch))
            .map_err(|e| fail("cannot start the recording thread", e.to_string()))?;
        Ok(Recorder {
            path: path.to_path_buf(),
            start_ns: options.start_ns.unwrap_or_else(unix_now_ns),
            origin: None,
            scenes: 0,
            channels: Vec::new(),
            schemas: BTreeMap::new(),
            queue: Some(queue),
            batch: Vec::with_capacity(BATCH),
            spare,
            spare_batches,
            worker: Some(worker),
        })
    }

    /// The file being written.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Unix time (ns) of the run's start: the log time of its first run time.
    pub fn start_ns(&self) -> u64 {
        self.start_ns
    }

    /// Take run time `t` as the recording's start, unless one was taken: the first run's
    /// start on its backend's clock (0 on the simulator, the robot's time on a robot).
    pub fn set_origin(&mut self, t: f64) {
        if self.origin.is_none() && t.is_finite() {
            self.origin = Some(t);
        }
    }

    /// The log time (Unix ns) of run time `t` (s).
    pub fn log_time(&self, t: f64) -> u64 {
        self.start_ns
            .saturating_add(seconds_to_ns(t - self.origin.unwrap_or(0.0)))
    }

    /// How many scenes were registered before this one (see [`scene::SceneChannels`]).
    pub(crate) fn next_scene(&mut self) -> usize {
        self.scenes += 1;
        self.scenes - 1
    }

    /// Whether a channel on `topic` is registered.
    pub fn has_channel(&self, topic: &str) -> bool {
        self.channels.iter().any(|c| c.topic == topic)
    }

    /// Registers a channel on `topic` whose messages are JSON described by `json_schema`,
    /// a JSON Schema named `schema_name`. Registering a topic again with the same schema
    /// gives its channel (a run planned again after a hand-back records on in the same
    /// file); with another schema, it fails.
    pub fn channel(
        &mut self,
        topic: &str,
        schema_name: &str,
        json_schema: &serde_json::Value,
    ) -> Result<ChannelId> {
        let schema = serde_json::to_vec(json_schema)
            .map_err(|e| self.error(format!("schema `{schema_name}`: {e}")))?;
        let key = (schema_name.to_string(), "jsonschema", schema);
        if let Some(c) = self.channels.iter().find(|c| c.topic == topic) {
            return match self.schemas.get(&key) {
                Some(&sid) if sid == c.schema_id => Ok(ChannelId(c.mcap_id)),
                _ => Err(self.error(format!(
                    "topic `{topic}` already has a channel, of another schema"
                ))),
            };
        }
        let id = u16::try_from(self.channels.len())
            .map_err(|_| self.error("too many channels".to_string()))?;
        let schema_id = match self.schemas.get(&key) {
            Some(&id) => id,
            None => {
                // Schema id 0 means "no schema" in MCAP.
                let sid = u16::try_from(self.schemas.len() + 1)
                    .map_err(|_| self.error("too many schemas".to_string()))?;
                self.send(Op::Schema {
                    id: sid,
                    name: key.0.clone(),
                    encoding: key.1,
                    data: key.2.clone(),
                })?;
                self.schemas.insert(key, sid);
                sid
            }
        };
        self.send(Op::Channel {
            id,
            schema_id,
            topic: topic.to_string(),
        })?;
        self.channels.push(Channel {
            topic: topic.to_string(),
            mcap_id: id,
            schema_id,
            sequence: 0,
        });
        Ok(ChannelId(id))
    }

    /// Writes `message` as JSON on `channel` at `log_time_ns`.
    ///
    /// Non-finite floats come out as `null` (JSON has no NaN), which a reader shows as a
    /// gap rather than a number.
    pub fn write(
        &mut self,
        channel: ChannelId,
        log_time_ns: u64,
        message: &impl serde::Serialize,
    ) -> Result<()> {
        let mut buffer = self.buffer();
        if let Err(e) = serde_json::to_writer(&mut buffer, message) {
            return Err(self.error(format!("cannot serialise a message: {e}")));
        }
        self.queue_message(channel, log_time_ns, buffer)
    }

    /// Writes `json`, one already serialised JSON value, on `channel` at `log_time_ns`.
    pub fn write_raw(&mut self, channel: ChannelId, log_time_ns: u64, json: &[u8]) -> Result<()> {
        // Readers reject a malformed message only when someone opens the file, long after
        // the run; debug builds catch it at the source instead.
        debug_assert!(
            serde_json::from_slice::<serde::de::IgnoredAny>(json).is_ok(),
            "write_raw: not JSON: {}",
            String::from_utf8_lossy(json)
        );
        let mut buffer = self.buffer();
        buffer.extend_from_slice(json);
        self.queue_message(channel, log_time_ns, buffer)
    }

    /// Attaches a file's bytes (a URDF, ...) to the recording as `name`.
    pub fn attach(&mut self, name: &str, media_type: &str, data: Vec<u8>) -> Result<()> {
        let log_time = self.start_ns;
        self.send(Op::Attachment {
            log_time,
            name: name.to_string(),
            media_type: media_type.to_string(),
            data,
        })
    }

    /// Writes a metadata record `name` of key-value pairs.
    pub fn metadata(&mut self, name: &str, entries: BTreeMap<String, String>) -> Result<()> {
        self.send(Op::Metadata {
            name: name.to_string(),
            entries,
        })
    }

    /// Waits for the writer thread to write everything queued, the summary section and the
    /// footer, and says what the file holds.
    pub fn finish(mut self) -> Result<RecordSummary> {
        let written = self.stop()?;
        let channels = std::mem::take(&mut self.channels)
            .into_iter()
            .map(|c| ChannelSummary {
                messages: written
                    .stats
                    .channel_message_counts
                    .get(&c.mcap_id)
                    .copied()
                    .unwrap_or(0),
                topic: c.topic,
            })
            .collect();
        let stats = &written.stats;
        Ok(RecordSummary {
            path: self.path.clone(),
            channels,
            messages: stats.message_count,
            time_range_ns: (stats.message_count > 0)
                .then_some((stats.message_start_time, stats.message_end_time)),
            bytes: written.bytes,
        })
    }

    /// A cleared buffer: one the writer thread is done with, or a new one.
    fn buffer(&mut self) -> Vec<u8> {
        match self.spare.try_recv() {
            Ok(mut b) => {
                b.clear();
                b
            }
            Err(_) => Vec::with_capacity(1024),
        }
    }

    fn queue_message(&mut self, channel: ChannelId, log_time_ns: u64, data: Vec<u8>) -> Result<()> {
        let Some(state) = self.channels.get_mut(usize::from(channel.0)) else {
            return Err(self.error(format!("no channel {} on this recorder", channel.0)));
        };
        let header = mcap::records::MessageHeader {
            channel_id: state.mcap_id,
            sequence: state.sequence,
            log_time: log_time_ns,
            publish_time: log_time_ns,
        };
        state.sequence = state.sequence.wrapping_add(1);
        self.send(Op::Message { header, data })
    }

    fn send(&mut self, op: Op) -> Result<()> {
        if self.queue.is_none() {
            return Err(self.error("the recording is already finished".to_string()));
        }
        self.batch.push(op);
        if self.batch.len() < BATCH {
            return Ok(());
        }
        self.hand_over()
    }

    /// Hands the batch to the writer thread.
    fn hand_over(&mut self) -> Result<()> {
        if self.batch.is_empty() {
            return Ok(());
        }
        let next = match self.spare_batches.try_recv() {
            Ok(b) => b,
            Err(_) => Vec::with_capacity(BATCH),
        };
        let batch = std::mem::replace(&mut self.batch, next);
        let sent = match &self.queue {
            Some(q) => q.send(batch).is_ok(),
            None => false,
        };
        if sent {
            return Ok(());
        }
        // The writer thread stopped: its error says why.
        Err(match self.stop() {
            Err(e) => e,
            Ok(_) => self.error("the recording is already finished".to_string()),
        })
    }

    /// Closes the queue and waits for the writer thread.
    fn stop(&mut self) -> Result<Written> {
        if let Some(q) = &self.queue {
            // A writer thread that stopped says why when joined.
            let _ = q.send(std::mem::take(&mut self.batch));
        }
        self.queue = None;
        let Some(worker) = self.worker.take() else {
            return Err(self.error("the recording is already finished".to_string()));
        };
        match worker.join() {
            Ok(Ok(w)) => Ok(w),
            Ok(Err(reason)) => Err(self.error(reason)),
            Err(_) => Err(self.error("the recording thread panicked".to_string())),
        }
    }

    fn error(&self, message: String) -> Error {
        Error::Record {
            path: self.path.clone(),
            message,
        }
    }
}

impl Drop for Recorder {
    fn drop(&mut self) {
        if self.worker.is_some() {
            let _ = self.stop();
        }
    }
}

/// The writer thread: every queued operation in order, then the summary and the footer
/// once the recorder closes the queue.
fn write_ops(
    mut writer: mcap::Writer<BufWriter<File>>,
    batches: Receiver<Vec<Op>>,
    give_back: SyncSender<Vec<u8>>,
    give_back_batch: SyncSender<Vec<Op>>,
) -> std::result::Result<Written, String> {
    let fail = |e: mcap::McapError| format!("cannot write recording: {}", mcap_reason(e));
    let no_metadata = BTreeMap::new();
    for mut batch in batches {
        for op in batch.drain(..) {
            write_op(&mut writer, op, &give_back, &no_metadata).map_err(fail)?;
        }
        // The recorder may be gone (dropped): then the batch just goes.
        let _ = give_back_batch.try_send(batch);
    }
    let finish = |reason: String| format!("cannot finish recording: {reason}");
    let summary = writer.finish().map_err(|e| finish(mcap_reason(e)))?;
    let file = writer
        .into_inner()
        .into_inner()
        .map_err(|e| finish(e.error().to_string()))?;
    let bytes = file.metadata().map_err(|e| finish(e.to_string()))?.len();
    Ok(Written {
        stats: summary.stats.unwrap_or_default(),
        bytes,
    })
}

/// One operation of the writer thread.
fn write_op(
    writer: &mut mcap::Writer<BufWriter<File>>,
    op: Op,
    give_back: &SyncSender<Vec<u8>>,
    no_metadata: &BTreeMap<String, String>,
) -> std::result::Result<(), mcap::McapError> {
    match op {
        Op::Schema {
            id,
            name,
            encoding,
            data,
        } => {
            writer.add_schema_with_id(id, &name, encoding, &data)?;
        }
        Op::Channel {
            id,
            schema_id,
            topic,
        } => {
            writer.add_channel_with_id(id, schema_id, &topic, "json", no_metadata)?;
        }
        Op::Message { header, data } => {
            writer.write_to_known_channel(&header, &data)?;
            // The recorder may be gone (dropped): then the buffer just goes.
            let _ = give_back.try_send(data);
        }
        Op::Attachment {
            log_time,
            name,
            media_type,
            data,
        } => writer.attach(&mcap::Attachment {
            log_time,
            create_time: log_time,
            name,
            media_type,
            data: data.into(),
        })?,
        Op::Metadata { name, entries } => writer.write_metadata(&mcap::records::Metadata {
            name,
            metadata: entries,
        })?,
    }
    Ok(())
}

/// The reason behind an MCAP error; its I/O variant's own message omits the OS's reason.
fn mcap_reason(e: mcap::McapError) -> String {
    match e {
        mcap::McapError::Io(io) => io.to_string(),
        other => other.to_string(),
    }
}

#[cfg(test)]
mod tests;
