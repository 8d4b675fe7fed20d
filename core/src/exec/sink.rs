//! A run's recording as a [`Sink`]: the executor's own channels (joint state, command,
//! task errors, segments, camera measurements, events) and Foxglove's view of the run (the
//! TF tree, the scene, the log, the sightings).

use super::executor::{Sink, TickRecord};
use super::RunStatus;
use crate::cell::Cell;
use crate::graph::Graph;
use crate::plan::Plan;
use crate::record::foxglove::LogLevel;
use crate::record::{
    CameraMeasurement, Command, Event, EventLevel, ExecutorChannels, JointState, Recorder,
    SceneChannels, SegmentEvent, SegmentPhase, TaskEntry, TaskError,
};
use crate::vision::{Sensors, Sighting};
use nalgebra::DVector;

/// Writes a run to a [`Recorder`].
pub struct RecordSink<'r, 'c> {
    recorder: &'r mut Recorder,
    channels: ExecutorChannels,
    scene: SceneChannels<'c>,
    cell: &'c Cell,
    camera_names: Vec<String>,
    names: Vec<String>,
    v_names: Vec<String>,
    dt: f64,
    /// The configuration of the last tick recorded: velocities are differences.
    prev_q: Option<DVector<f64>>,
    velocity: Vec<f64>,
}

impl<'r, 'c> RecordSink<'r, 'c> {
    /// Registers the channels of a run of `plan` on `recorder`, with a control period `dt`,
    /// starting at run time `start` (the backend's clock).
    #[allow(clippy::too_many_arguments)] // what a recording of a run shows
    pub fn new(
        recorder: &'r mut Recorder,
        cell: &'c Cell,
        graph: &'c Graph,
        plan: &Plan,
        sensors: &Sensors,
        dt: f64,
        start: f64,
    ) -> crate::Result<RecordSink<'r, 'c>> {
        recorder.set_origin(start);
        let channels = ExecutorChannels::register(recorder)?;
        let scene = SceneChannels::register(recorder, cell, graph, plan, sensors, start)?;
        let model = &cell.model;
        Ok(RecordSink {
            recorder,
            channels,
            scene,
            cell,
            camera_names: sensors.cameras.iter().map(|c| c.name.clone()).collect(),
            names: model.q_names().to_vec(),
            v_names: model.v_names(),
            dt,
            prev_q: None,
            velocity: vec![0.0; model.nv()],
        })
    }

    fn ns(&self, t: f64) -> u64 {
        self.recorder.log_time(t)
    }

    fn segment_event(
        &mut self,
        t: f64,
        index: usize,
        edge: &str,
        event: SegmentPhase,
        reason: &str,
    ) -> crate::Result<()> {
        let at = self.ns(t);
        self.recorder.write(
            self.channels.segment,
            at,
            &SegmentEvent {
                t,
                index,
                edge,
                event,
                reason,
            },
        )
    }
}

impl Sink for RecordSink<'_, '_> {
    fn segment_start(&mut self, t: f64, index: usize, edge: &str) -> crate::Result<()> {
        self.segment_event(t, index, edge, SegmentPhase::Start, "")?;
        let text = format!("segment {index} start: {edge}");
        self.scene
            .log(self.recorder, t, LogLevel::Info, "segment", &text)
    }

    fn event(&mut self, t: f64, level: EventLevel, text: &str) -> crate::Result<()> {
        let at = self.ns(t);
        self.recorder
            .write(self.channels.event, at, &Event { t, level, text })?;
        let level = match level {
            EventLevel::Info => LogLevel::Info,
            EventLevel::Warn => LogLevel::Warning,
            EventLevel::Error => LogLevel::Error,
        };
        self.scene.log(self.recorder, t, level, "gripper", text)
    }

    fn sightings(&mut self, sightings: &[Sighting]) -> crate::Result<()> {
        for s in sightings {
            // A body's pose in the camera frame (tag_a = tag_b: its first tag, one body).
            let tr = s.pose.translation.vector;
            let qt = s.pose.rotation.coords;
            let camera = self.camera_names.get(s.camera).map_or("", |c| c.as_str());
            let at = self.recorder.log_time(s.available);
            self.recorder.write(
                self.channels.camera,
                at,
                &CameraMeasurement {
                    t: s.time,
                    camera,
                    tag_a: s.tag,
                    tag_b: s.tag,
                    position: [tr.x, tr.y, tr.z],
                    quaternion: [qt.x, qt.y, qt.z, qt.w],
                    residual_px: s.rms,
                },
            )?;
        }
        self.scene.sightings(self.recorder, sightings)
    }

    fn tick(&mut self, tick: &TickRecord<'_>) -> crate::Result<()> {
        let t = tick.t;
        let at = self.ns(t);
        match &self.prev_q {
            Some(p) => {
                let d = self.cell.space.difference(p, tick.q);
                for (v, x) in self.velocity.iter_mut().zip(d.iter()) {
                    *v = x / self.dt;
                }
            }
            None => self.velocity.fill(0.0),
        }
        self.recorder.write(
            self.channels.joint_state,
            at,
            &JointState {
                t,
                names: &self.names,
                position: tick.q.as_slice(),
                velocity_names: &self.v_names,
                velocity: &self.velocity,
            },
        )?;
        if self.scene.due(t) {
            self.scene.tick(self.recorder, t, tick.q)?;
        }
        self.recorder.write(
            self.channels.command,
            at,
            &Command {
                t,
                velocity: tick.velocity.as_slice(),
            },
        )?;
        let levels: Vec<TaskEntry<'_>> = tick
            .tasks
            .iter()
            .map(|r| TaskEntry {
                level: r.priority,
                task: &r.name,
                error: &r.error,
                norm: r.norm,
            })
            .collect();
        self.recorder.write(
            self.channels.task_error,
            at,
            &TaskError {
                t,
                segment: tick.segment,
                edge: tick.edge,
                levels: &levels,
            },
        )?;
        match &mut self.prev_q {
            Some(p) => p.copy_from(tick.q),
            None => self.prev_q = Some(tick.q.clone()),
        }
        Ok(())
    }

    fn segment_end(
        &mut self,
        t: f64,
        index: usize,
        edge: &str,
        status: &RunStatus,
        ended_by: &str,
    ) -> crate::Result<()> {
        let at = self.ns(t);
        let aborted = !matches!(status, RunStatus::Completed);
        let why = match status {
            RunStatus::Completed => None,
            RunStatus::Aborted { reason, .. } => Some(format!("aborted: {reason}")),
            RunStatus::HandedBack { reason, .. } => {
                Some(format!("handed back for replanning: {reason}"))
            }
        };
        if let Some(text) = &why {
            self.recorder.write(
                self.channels.event,
                at,
                &Event {
                    t,
                    level: EventLevel::Error,
                    text,
                },
            )?;
        }
        self.scene.flush_paths(self.recorder, t)?;
        if let Some(text) = &why {
            self.scene
                .log(self.recorder, t, LogLevel::Error, "run", text)?;
        }
        let (word, level, phase) = if aborted {
            ("abort", LogLevel::Error, SegmentPhase::Abort)
        } else {
            ("end", LogLevel::Info, SegmentPhase::End)
        };
        let text = format!("segment {index} {word}: {edge} ({ended_by})");
        self.scene.log(self.recorder, t, level, "segment", &text)?;
        self.segment_event(t, index, edge, phase, ended_by)
    }
}
