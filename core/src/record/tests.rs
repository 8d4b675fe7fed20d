use super::*;
use serde_json::{json, Value};
use std::collections::HashMap;

/// A folder of its own under the system's temporary folder, removed when dropped.
struct TempDir(PathBuf);

impl TempDir {
    fn new(name: &str) -> Self {
        let dir = std::env::temp_dir().join(format!(
            "strata-record-{name}-{}-{:?}",
            std::process::id(),
            std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .unwrap()
                .as_nanos()
        ));
        std::fs::create_dir_all(&dir).unwrap();
        TempDir(dir)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

const STATE: usize = 600;
const COMMAND: usize = 300;
const EVENT: usize = 100;

fn names() -> Vec<String> {
    vec!["j1".into(), "j2".into(), "j3".into()]
}

fn v_names() -> Vec<String> {
    vec!["v1".into(), "v2".into(), "v3".into()]
}

/// Message `i` of `/joint_state`: values that only survive exact float round trips.
fn state(i: usize) -> (Vec<f64>, Vec<f64>) {
    let x = i as f64;
    (
        vec![x * 0.1, x.sin(), 1.0 / 3.0 + x],
        vec![-x * 1e-300, x.exp().recip(), 0.1 + 0.2],
    )
}

/// Writes 1000 messages on three channels, interleaved, one per millisecond.
fn write_run(path: &Path) -> RecordSummary {
    let mut rec = Recorder::create(path).unwrap();
    let js = rec
        .channel(
            JointState::TOPIC,
            JointState::SCHEMA_NAME,
            &JointState::schema(),
        )
        .unwrap();
    let cmd = rec
        .channel(Command::TOPIC, Command::SCHEMA_NAME, &Command::schema())
        .unwrap();
    let ev = rec
        .channel(Event::TOPIC, Event::SCHEMA_NAME, &Event::schema())
        .unwrap();
    let (names, v_names) = (names(), v_names());
    let (mut n_state, mut n_cmd, mut n_ev) = (0, 0, 0);
    for i in 0..STATE + COMMAND + EVENT {
        let log = 1_000_000_000 + i as u64 * 1_000_000;
        let t = i as f64 * 1e-3;
        // 6 : 3 : 1 per ten messages.
        match i % 10 {
            0 => {
                let text = format!("event {n_ev}");
                let level = [EventLevel::Info, EventLevel::Warn, EventLevel::Error][n_ev % 3];
                rec.write(
                    ev,
                    log,
                    &Event {
                        t,
                        level,
                        text: &text,
                    },
                )
                .unwrap();
                n_ev += 1;
            }
            1..=3 => {
                let v = [n_cmd as f64, -(n_cmd as f64) / 7.0];
                // Preformatted JSON goes through untouched.
                let json = serde_json::to_vec(&Command { t, velocity: &v }).unwrap();
                rec.write_raw(cmd, log, &json).unwrap();
                n_cmd += 1;
            }
            _ => {
                let (position, velocity) = state(n_state);
                let msg = JointState {
                    t,
                    names: &names,
                    position: &position,
                    velocity_names: &v_names,
                    velocity: &velocity,
                };
                rec.write(js, log, &msg).unwrap();
                n_state += 1;
            }
        }
    }
    assert_eq!((n_state, n_cmd, n_ev), (STATE, COMMAND, EVENT));
    rec.finish().unwrap()
}

#[test]
fn a_recording_reads_back_with_the_mcap_reader() {
    let dir = TempDir::new("readback");
    let path = dir.0.join("run.mcap");
    write_run(&path);
    let bytes = std::fs::read(&path).unwrap();
    assert!(bytes.starts_with(mcap::MAGIC), "no magic at the start");
    assert!(bytes.ends_with(mcap::MAGIC), "no magic at the end");

    let mut counts: HashMap<String, usize> = HashMap::new();
    let mut last_log = 0;
    let (names, v_names) = (names(), v_names());
    for message in mcap::MessageStream::new(&bytes).unwrap() {
        let message = message.unwrap();
        let channel = &message.channel;
        assert_eq!(channel.message_encoding, "json");
        let schema = channel.schema.as_ref().expect("every channel has a schema");
        assert_eq!(schema.encoding, "jsonschema");
        let schema_json: Value = serde_json::from_slice(&schema.data).unwrap();
        assert_eq!(schema_json["type"], "object");
        assert!(message.log_time >= last_log, "log times out of order");
        last_log = message.log_time;

        let n = counts.entry(channel.topic.clone()).or_default();
        assert_eq!(message.sequence as usize, *n);
        let got: Value = serde_json::from_slice(&message.data).unwrap();
        let i = (message.log_time - 1_000_000_000) / 1_000_000;
        let t = i as f64 * 1e-3;
        match channel.topic.as_str() {
            "/joint_state" => {
                assert_eq!(schema.name, JointState::SCHEMA_NAME);
                assert_eq!(schema_json, JointState::schema());
                let (position, velocity) = state(*n);
                let want = JointState {
                    t,
                    names: &names,
                    position: &position,
                    velocity_names: &v_names,
                    velocity: &velocity,
                };
                assert_eq!(got, serde_json::to_value(want).unwrap());
                // Numbers exact, not merely close.
                let p1 = got["position"][1].as_f64().unwrap();
                assert_eq!(p1.to_bits(), (*n as f64).sin().to_bits());
                assert_eq!(got["velocity"][2].as_f64(), Some(0.1 + 0.2));
            }
            "/command" => {
                let v = [*n as f64, -(*n as f64) / 7.0];
                assert_eq!(got, json!({ "t": t, "velocity": v }));
                // write_raw stores the bytes it was given.
                let sent = serde_json::to_vec(&Command { t, velocity: &v }).unwrap();
                assert_eq!(&message.data[..], &sent[..]);
            }
            "/event" => {
                let level = ["info", "warn", "error"][*n % 3];
                assert_eq!(
                    got,
                    json!({ "t": t, "level": level, "text": format!("event {n}") })
                );
            }
            other => panic!("unexpected topic {other}"),
        }
        *n += 1;
    }
    assert_eq!(counts["/joint_state"], STATE);
    assert_eq!(counts["/command"], COMMAND);
    assert_eq!(counts["/event"], EVENT);

    // The file's own summary section agrees.
    let summary = mcap::Summary::read(&bytes)
        .unwrap()
        .expect("a summary section");
    let stats = summary.stats.unwrap();
    assert_eq!(stats.message_count, 1000);
    assert_eq!(stats.channel_count, 3);
    let mut topics: Vec<_> = summary.channels.values().map(|c| c.topic.clone()).collect();
    topics.sort();
    assert_eq!(topics, ["/command", "/event", "/joint_state"]);
}

#[test]
fn the_summary_counts_messages_and_spans_the_log_times() {
    let dir = TempDir::new("summary");
    let path = dir.0.join("run.mcap");
    let summary = write_run(&path);
    assert_eq!(summary.path, path);
    assert_eq!(summary.messages, 1000);
    let per_channel: Vec<(&str, u64)> = summary
        .channels
        .iter()
        .map(|c| (c.topic.as_str(), c.messages))
        .collect();
    assert_eq!(
        per_channel,
        [
            ("/joint_state", STATE as u64),
            ("/command", COMMAND as u64),
            ("/event", EVENT as u64)
        ]
    );
    assert_eq!(
        summary.time_range_ns,
        Some((1_000_000_000, 1_000_000_000 + 999 * 1_000_000))
    );
    assert_eq!(summary.bytes, std::fs::metadata(&path).unwrap().len());
}

#[test]
fn an_empty_recording_is_a_valid_file() {
    let dir = TempDir::new("empty");
    let path = dir.0.join("empty.mcap");
    let mut rec = Recorder::create(&path).unwrap();
    ExecutorChannels::register(&mut rec).unwrap();
    let summary = rec.finish().unwrap();
    assert_eq!(summary.messages, 0);
    assert_eq!(summary.time_range_ns, None);
    assert_eq!(summary.channels.len(), 6);
    let bytes = std::fs::read(&path).unwrap();
    assert!(bytes.starts_with(mcap::MAGIC) && bytes.ends_with(mcap::MAGIC));
    assert_eq!(mcap::MessageStream::new(&bytes).unwrap().count(), 0);
}

#[test]
fn a_recorder_dropped_unfinished_leaves_a_complete_file() {
    let dir = TempDir::new("dropped");
    let path = dir.0.join("aborted.mcap");
    {
        let mut rec = Recorder::create(&path).unwrap();
        let ch = ExecutorChannels::register(&mut rec).unwrap();
        let msg = Event {
            t: 0.5,
            level: EventLevel::Error,
            text: "run aborted",
        };
        rec.write(ch.event, seconds_to_ns(0.5), &msg).unwrap();
    }
    let bytes = std::fs::read(&path).unwrap();
    assert!(bytes.ends_with(mcap::MAGIC));
    let messages: Vec<_> = mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| m.unwrap())
        .collect();
    assert_eq!(messages.len(), 1);
    assert_eq!(messages[0].log_time, 500_000_000);
}

#[test]
fn creating_in_a_missing_folder_names_the_file() {
    let dir = TempDir::new("missing");
    let path = dir.0.join("no-such-folder").join("run.mcap");
    let err = Recorder::create(&path).unwrap_err();
    let text = err.to_string();
    assert!(text.contains(&*path.to_string_lossy()), "{text}");
    assert!(text.contains("cannot create recording"), "{text}");
    assert!(matches!(err, Error::Record { path: p, .. } if p == path));
}

#[test]
fn channel_misuse_is_an_error_not_a_panic() {
    let dir = TempDir::new("misuse");
    let path = dir.0.join("run.mcap");
    let mut rec = Recorder::create(&path).unwrap();
    let ch = ExecutorChannels::register(&mut rec).unwrap();
    let err = rec
        .channel("/event", "other", &json!({ "type": "object" }))
        .unwrap_err();
    assert!(
        err.to_string()
            .contains("`/event` already has a channel, of another schema"),
        "{err}"
    );
    // The same topic and schema again: the same channel (a run replanned records on).
    let again = ExecutorChannels::register(&mut rec).unwrap();
    assert_eq!(again.event, ch.event);
    assert_eq!(again.joint_state, ch.joint_state);
    let err = rec.write_raw(ChannelId(99), 0, b"{}").unwrap_err();
    assert!(err.to_string().contains("no channel 99"), "{err}");
    rec.write(
        ch.event,
        0,
        &json!({ "t": 0.0, "level": "info", "text": "" }),
    )
    .unwrap();
    assert_eq!(rec.finish().unwrap().messages, 1);
}

/// Every ready-made message serialises to exactly the fields its schema requires, with
/// the JSON types the schema gives.
#[test]
fn messages_match_their_schemas() {
    fn check(message: Value, schema: &Value, what: &str) {
        let properties = schema["properties"].as_object().unwrap();
        let mut required: Vec<&str> = schema["required"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_str().unwrap())
            .collect();
        required.sort();
        let fields = message.as_object().unwrap();
        let mut keys: Vec<&str> = fields.keys().map(String::as_str).collect();
        keys.sort();
        assert_eq!(keys, required, "{what}");
        for (key, value) in fields {
            let prop = &properties[key];
            let ty = prop["type"].as_str().unwrap();
            let ok = match ty {
                "number" => value.is_f64(),
                "integer" => value.is_u64(),
                "string" => {
                    value.is_string()
                        && prop
                            .get("enum")
                            .is_none_or(|e| e.as_array().unwrap().contains(value))
                }
                "array" => {
                    let items = value.as_array().unwrap();
                    for item in items {
                        if prop["items"]["type"] == "object" {
                            check(item.clone(), &prop["items"], &format!("{what}.{key}"));
                        }
                    }
                    prop.get("minItems")
                        .is_none_or(|n| n.as_u64() == Some(items.len() as u64))
                }
                _ => false,
            };
            assert!(ok, "{what}.{key}: {value} is not a {ty} of {prop}");
        }
    }
    let names = names();
    let (p, v) = state(3);
    let levels = [TaskEntry {
        level: 0,
        task: "pose of hand",
        error: &[0.1, 0.2],
        norm: 0.05f64.sqrt(),
    }];
    let cases = [
        (
            serde_json::to_value(JointState {
                t: 1.5,
                names: &names,
                position: &p,
                velocity_names: &v_names(),
                velocity: &v,
            }),
            JointState::schema(),
            JointState::TOPIC,
        ),
        (
            serde_json::to_value(Command {
                t: 1.5,
                velocity: &v,
            }),
            Command::schema(),
            Command::TOPIC,
        ),
        (
            serde_json::to_value(TaskError {
                t: 1.5,
                segment: 2,
                edge: "transfer",
                levels: &levels,
            }),
            TaskError::schema(),
            TaskError::TOPIC,
        ),
        (
            serde_json::to_value(SegmentEvent {
                t: 1.5,
                index: 2,
                edge: "transfer",
                event: SegmentPhase::Abort,
                reason: "deviation over 5 mm",
            }),
            SegmentEvent::schema(),
            SegmentEvent::TOPIC,
        ),
        (
            serde_json::to_value(CameraMeasurement {
                t: 1.5,
                camera: "overhead",
                tag_a: 0,
                tag_b: 7,
                position: [0.1, 0.2, 0.3],
                quaternion: [0.0, 0.0, 0.0, 1.0],
                residual_px: 0.4,
            }),
            CameraMeasurement::schema(),
            CameraMeasurement::TOPIC,
        ),
        (
            serde_json::to_value(Event {
                t: 1.5,
                level: EventLevel::Warn,
                text: "slow tick",
            }),
            Event::schema(),
            Event::TOPIC,
        ),
    ];
    for (message, schema, topic) in cases {
        assert_eq!(schema["type"], "object", "{topic}");
        check(message.unwrap(), &schema, topic);
    }
    assert_eq!(
        serde_json::to_value(SegmentPhase::Start).unwrap(),
        json!("start")
    );
}

#[test]
fn seconds_become_nanoseconds() {
    assert_eq!(seconds_to_ns(0.0), 0);
    assert_eq!(seconds_to_ns(1.5), 1_500_000_000);
    assert_eq!(seconds_to_ns(0.001), 1_000_000);
    assert_eq!(seconds_to_ns(-1.0), 0);
    assert_eq!(seconds_to_ns(f64::NAN), 0);
}

#[test]
fn chunks_are_zstd_unless_asked_otherwise() {
    let dir = TempDir::new("zstd");
    let (packed, plain) = (dir.0.join("packed.mcap"), dir.0.join("plain.mcap"));
    write_run(&packed);
    let mut rec = Recorder::with_options(
        &plain,
        &RecordOptions {
            zstd: false,
            start_ns: None,
        },
    )
    .unwrap();
    let ch = rec
        .channel(Command::TOPIC, Command::SCHEMA_NAME, &Command::schema())
        .unwrap();
    for i in 0..1000 {
        let v = [i as f64, 0.5];
        rec.write(
            ch,
            i,
            &Command {
                t: 0.0,
                velocity: &v,
            },
        )
        .unwrap();
    }
    rec.finish().unwrap();
    let compression = |path: &Path| {
        let bytes = std::fs::read(path).unwrap();
        let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
        assert!(!summary.chunk_indexes.is_empty());
        let kinds: std::collections::BTreeSet<String> = summary
            .chunk_indexes
            .iter()
            .map(|c| c.compression.clone())
            .collect();
        let (stored, raw): (u64, u64) = summary
            .chunk_indexes
            .iter()
            .map(|c| (c.compressed_size, c.uncompressed_size))
            .fold((0, 0), |(a, b), (c, d)| (a + c, b + d));
        (kinds.into_iter().collect::<Vec<_>>(), stored, raw)
    };
    let (kinds, stored, raw) = compression(&packed);
    assert_eq!(kinds, ["zstd"]);
    // 1000 messages of repetitive JSON: zstd takes them to well under a third.
    assert!(stored * 3 < raw, "{stored} of {raw} bytes");
    let (kinds, stored, raw) = compression(&plain);
    assert_eq!(kinds, [""]);
    assert_eq!(stored, raw);
}

#[test]
fn log_times_are_unix_nanoseconds_from_the_start() {
    let dir = TempDir::new("time");
    let before = unix_now_ns();
    let rec = Recorder::create(&dir.0.join("now.mcap")).unwrap();
    let after = unix_now_ns();
    assert!(before <= rec.start_ns() && rec.start_ns() <= after);
    // 2020-01-01 in Unix seconds: a file's times are not near 1970.
    assert!(rec.start_ns() > 1_577_836_800 * 1_000_000_000);
    drop(rec);
    let start = 1_700_000_000_123_456_789;
    let mut rec = Recorder::with_options(
        &dir.0.join("fixed.mcap"),
        &RecordOptions {
            zstd: true,
            start_ns: Some(start),
        },
    )
    .unwrap();
    assert_eq!(rec.log_time(0.0), start);
    assert_eq!(rec.log_time(0.25), start + 250_000_000);
    assert_eq!(rec.log_time(-1.0), start);
    let ch = ExecutorChannels::register(&mut rec).unwrap();
    let t = 1.5;
    rec.write(
        ch.event,
        rec.log_time(t),
        &Event {
            t,
            level: EventLevel::Info,
            text: "x",
        },
    )
    .unwrap();
    let summary = rec.finish().unwrap();
    assert_eq!(
        summary.time_range_ns,
        Some((start + 1_500_000_000, start + 1_500_000_000))
    );
    assert_eq!(
        foxglove::Time::from_ns(start + 1_500_000_000),
        foxglove::Time {
            sec: 1_700_000_001,
            nsec: 623_456_789
        }
    );
}

#[test]
fn numbered_paths_keep_the_extension() {
    let p = |s: &str, n| numbered_path(Path::new(s), n);
    assert_eq!(p("out/run.mcap", 1), PathBuf::from("out/run.mcap"));
    assert_eq!(p("out/run.mcap", 2), PathBuf::from("out/run-2.mcap"));
    assert_eq!(p("run.rrd", 12), PathBuf::from("run-12.rrd"));
    assert_eq!(p("a.b/run", 3), PathBuf::from("a.b/run-3"));
    assert_eq!(p("x.tar.mcap", 2), PathBuf::from("x.tar-2.mcap"));
}

#[test]
fn attachments_and_metadata_read_back() {
    let dir = TempDir::new("attach");
    let path = dir.0.join("run.mcap");
    let mut rec = Recorder::create(&path).unwrap();
    let urdf = b"<robot name=\"r\"/>".to_vec();
    rec.attach("r.urdf", "application/xml", urdf.clone())
        .unwrap();
    let mut meta = BTreeMap::new();
    meta.insert("r/urdf".to_string(), "/x/r.urdf".to_string());
    rec.metadata("strata", meta.clone()).unwrap();
    let start = rec.start_ns();
    rec.finish().unwrap();
    let bytes = std::fs::read(&path).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    assert_eq!(summary.attachment_indexes.len(), 1);
    let a = mcap::read::attachment(&bytes, &summary.attachment_indexes[0]).unwrap();
    assert_eq!(
        (a.name.as_str(), a.media_type.as_str(), a.log_time),
        ("r.urdf", "application/xml", start)
    );
    assert_eq!(&a.data[..], &urdf[..]);
    assert_eq!(summary.metadata_indexes.len(), 1);
    let m = mcap::read::metadata(&bytes, &summary.metadata_indexes[0]).unwrap();
    assert_eq!((m.name.as_str(), &m.metadata), ("strata", &meta));
}

/// The fields of Foxglove's published schemas (foxglove-sdk `schemas/jsonschema/*.json`,
/// the same as the `foxglove` crate 0.30.3's generated types), by title.
fn published_fields(title: &str) -> Option<&'static [&'static str]> {
    Some(match title {
        "foxglove.FrameTransforms" => &["transforms"],
        "foxglove.FrameTransform" => &[
            "timestamp",
            "parent_frame_id",
            "child_frame_id",
            "translation",
            "rotation",
        ],
        "foxglove.Log" => &["timestamp", "level", "message", "name", "file", "line"],
        "foxglove.PoseInFrame" => &["timestamp", "frame_id", "pose"],
        "foxglove.PosesInFrame" => &["timestamp", "frame_id", "poses"],
        "foxglove.SceneUpdate" => &["deletions", "entities"],
        "foxglove.SceneEntityDeletion" => &["timestamp", "type", "id"],
        "foxglove.SceneEntity" => &[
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
        ],
        "foxglove.KeyValuePair" => &["key", "value"],
        "foxglove.ArrowPrimitive" => &[
            "pose",
            "shaft_length",
            "shaft_diameter",
            "head_length",
            "head_diameter",
            "color",
        ],
        "foxglove.CubePrimitive" | "foxglove.SpherePrimitive" => &["pose", "size", "color"],
        "foxglove.CylinderPrimitive" => &["pose", "size", "bottom_scale", "top_scale", "color"],
        "foxglove.LinePrimitive" => &[
            "type",
            "pose",
            "thickness",
            "scale_invariant",
            "points",
            "color",
            "colors",
            "indices",
        ],
        "foxglove.TriangleListPrimitive" => &["pose", "points", "color", "colors", "indices"],
        "foxglove.TextPrimitive" => &[
            "pose",
            "billboard",
            "font_size",
            "scale_invariant",
            "color",
            "text",
        ],
        "foxglove.ModelPrimitive" => &[
            "pose",
            "scale",
            "color",
            "override_color",
            "url",
            "media_type",
            "data",
        ],
        "foxglove.Pose" => &["position", "orientation"],
        "foxglove.Vector3" | "foxglove.Point3" => &["x", "y", "z"],
        "foxglove.Quaternion" => &["x", "y", "z", "w"],
        "foxglove.Color" => &["r", "g", "b", "a"],
        "time" | "duration" => &["sec", "nsec"],
        _ => return None,
    })
}

/// Every object in `schema` (recursively) with the published fields of its title, and
/// every enumeration with Foxglove's constants; returns the titles seen.
fn check_published(schema: &Value, path: &str, seen: &mut Vec<String>) {
    if let Some(cases) = schema.get("oneOf") {
        let title = schema["title"].as_str().unwrap();
        let want: &[&str] = match title {
            "foxglove.LogLevel" => &["UNKNOWN", "DEBUG", "INFO", "WARNING", "ERROR", "FATAL"],
            "foxglove.LineType" => &["LINE_STRIP", "LINE_LOOP", "LINE_LIST"],
            "foxglove.SceneEntityDeletionType" => &["MATCHING_ID", "ALL"],
            other => panic!("{path}: unknown enumeration {other}"),
        };
        let got: Vec<(String, u64)> = cases
            .as_array()
            .unwrap()
            .iter()
            .map(|c| {
                (
                    c["title"].as_str().unwrap().to_string(),
                    c["const"].as_u64().unwrap(),
                )
            })
            .collect();
        let want: Vec<(String, u64)> = want
            .iter()
            .enumerate()
            .map(|(i, n)| (n.to_string(), i as u64))
            .collect();
        assert_eq!(got, want, "{path}");
        seen.push(title.to_string());
        return;
    }
    match schema["type"].as_str() {
        Some("object") => {
            let title = schema["title"]
                .as_str()
                .unwrap_or_else(|| panic!("{path}: no title"));
            let want = published_fields(title).unwrap_or_else(|| panic!("{path}: {title}?"));
            let mut want: Vec<&str> = want.to_vec();
            want.sort();
            let props = schema["properties"].as_object().unwrap();
            let mut got: Vec<&str> = props.keys().map(String::as_str).collect();
            got.sort();
            assert_eq!(got, want, "{path}: {title}");
            seen.push(title.to_string());
            for (k, v) in props {
                check_published(v, &format!("{path}.{k}"), seen);
            }
        }
        Some("array") => check_published(&schema["items"], &format!("{path}[]"), seen),
        Some("number" | "integer" | "string" | "boolean") => {}
        other => panic!("{path}: type {other:?}"),
    }
}

#[test]
fn foxglove_schemas_have_the_published_fields() {
    let schemas = [
        foxglove::FrameTransforms::schema(),
        foxglove::Log::schema(),
        foxglove::PoseInFrame::schema(),
        foxglove::PosesInFrame::schema(),
        foxglove::SceneUpdate::schema(),
    ];
    let names = [
        foxglove::FrameTransforms::SCHEMA_NAME,
        foxglove::Log::SCHEMA_NAME,
        foxglove::PoseInFrame::SCHEMA_NAME,
        foxglove::PosesInFrame::SCHEMA_NAME,
        foxglove::SceneUpdate::SCHEMA_NAME,
    ];
    let mut seen = Vec::new();
    for (schema, name) in schemas.iter().zip(names) {
        assert_eq!(schema["title"], name);
        check_published(schema, name, &mut seen);
    }
    seen.sort();
    seen.dedup();
    // Every type the five messages reach.
    assert_eq!(seen.len(), 27, "{seen:?}");
}

/// `value` against the JSON schema `schema`: types, every property present and no other,
/// enumerations among their constants, integer ranges.
fn validate(value: &Value, schema: &Value, path: &str) {
    if let Some(cases) = schema.get("oneOf") {
        let ok = cases
            .as_array()
            .unwrap()
            .iter()
            .any(|c| &c["const"] == value);
        assert!(ok, "{path}: {value} not among {cases}");
        return;
    }
    match schema["type"].as_str().unwrap() {
        "object" => {
            let fields = value
                .as_object()
                .unwrap_or_else(|| panic!("{path}: {value}"));
            let props = schema["properties"].as_object().unwrap();
            let mut got: Vec<&String> = fields.keys().collect();
            let mut want: Vec<&String> = props.keys().collect();
            got.sort();
            want.sort();
            assert_eq!(got, want, "{path}");
            for (k, v) in fields {
                validate(v, &props[k], &format!("{path}.{k}"));
            }
        }
        "array" => {
            for (i, item) in value.as_array().unwrap().iter().enumerate() {
                validate(item, &schema["items"], &format!("{path}[{i}]"));
            }
        }
        "number" => assert!(value.is_number(), "{path}: {value}"),
        "integer" => {
            let n = value.as_i64().unwrap_or_else(|| panic!("{path}: {value}"));
            if let Some(min) = schema.get("minimum") {
                assert!(n >= min.as_i64().unwrap(), "{path}: {n}");
            }
            if let Some(max) = schema.get("maximum") {
                assert!(n <= max.as_i64().unwrap(), "{path}: {n}");
            }
        }
        "string" => assert!(value.is_string(), "{path}: {value}"),
        "boolean" => assert!(value.is_boolean(), "{path}: {value}"),
        other => panic!("{path}: {other}"),
    }
}

#[test]
fn foxglove_messages_validate_against_their_schemas() {
    use foxglove::*;
    use nalgebra::{Isometry3, Translation3, UnitQuaternion};
    let stamp = Time::from_ns(1_700_000_000_999_999_999);
    assert_eq!((stamp.sec, stamp.nsec), (1_700_000_000, 999_999_999));
    let iso = Isometry3::from_parts(
        Translation3::new(0.1, -0.2, 0.3),
        UnitQuaternion::from_euler_angles(0.3, -0.2, 0.1),
    );
    let tf = [FrameTransform::new(stamp, "world", "ur5/base_link", &iso)];
    let v = serde_json::to_value(FrameTransforms { transforms: &tf }).unwrap();
    validate(&v, &FrameTransforms::schema(), "tf");
    let q = iso.rotation.coords;
    assert_eq!(v["transforms"][0]["rotation"]["w"].as_f64(), Some(q.w));
    assert_eq!(v["transforms"][0]["translation"]["y"].as_f64(), Some(-0.2));
    assert_eq!(v["transforms"][0]["timestamp"]["nsec"], 999_999_999);

    let log = Log {
        timestamp: stamp,
        level: LogLevel::Warning,
        message: "m",
        name: "segment",
        file: "",
        line: 0,
    };
    let v = serde_json::to_value(log).unwrap();
    validate(&v, &Log::schema(), "log");
    assert_eq!(v["level"], 3);

    let pose = Pose::from(&iso);
    let v = serde_json::to_value(PoseInFrame {
        timestamp: stamp,
        frame_id: "camera/head",
        pose,
    })
    .unwrap();
    validate(&v, &PoseInFrame::schema(), "pose");
    let v = serde_json::to_value(PosesInFrame {
        timestamp: stamp,
        frame_id: "camera/head",
        poses: &[pose, pose],
    })
    .unwrap();
    validate(&v, &PosesInFrame::schema(), "poses");

    let c = Color {
        r: 1.0,
        g: 0.5,
        b: 0.0,
        a: 1.0,
    };
    let size = Vector3 {
        x: 0.1,
        y: 0.2,
        z: 0.3,
    };
    let mut e = SceneEntity::new(stamp, "ur5/base_link", "ur5/base_link", true);
    e.metadata.push(KeyValuePair {
        key: "kind".into(),
        value: "robot".into(),
    });
    e.cubes.push(CubePrimitive {
        pose,
        size,
        color: c,
    });
    e.spheres.push(SpherePrimitive {
        pose,
        size,
        color: c,
    });
    e.cylinders.push(CylinderPrimitive {
        pose,
        size,
        bottom_scale: 1.0,
        top_scale: 1.0,
        color: c,
    });
    e.lines.push(LinePrimitive {
        kind: 0,
        pose,
        thickness: 0.01,
        scale_invariant: false,
        points: vec![size, size],
        color: c,
        colors: vec![],
        indices: vec![],
    });
    e.triangles.push(TriangleListPrimitive {
        pose,
        points: vec![size, size, size],
        color: c,
        colors: vec![c, c, c],
        indices: vec![0, 1, 2],
    });
    let v = serde_json::to_value(SceneUpdate {
        deletions: Empty,
        entities: &[e],
    })
    .unwrap();
    validate(&v, &SceneUpdate::schema(), "scene");
    assert_eq!(v["entities"][0]["lifetime"], json!({ "sec": 0, "nsec": 0 }));
    assert_eq!(v["entities"][0]["models"], json!([]));
}
