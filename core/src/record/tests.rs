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
    let names = names();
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
    let names = names();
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
        err.to_string().contains("`/event` already has a channel"),
        "{err}"
    );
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
    let levels = [TaskLevel {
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
