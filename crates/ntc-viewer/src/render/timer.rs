//! GPU time of the frame pass, from timestamp queries when the device has them, read back
//! without ever blocking a frame.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use ntc_wgpu::wgpu;

/// Where the timer's one readback is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum State {
    /// Free: the next frame pass may write timestamps.
    Idle,
    /// Timestamps recorded into a command buffer not yet known to be submitted.
    Recorded,
    /// Submitted; the readback buffer is being mapped.
    Mapping,
}

/// Timestamps around the frame pass and their readback.
#[derive(Debug)]
pub(super) struct GpuTimer {
    queries: wgpu::QuerySet,
    resolve: wgpu::Buffer,
    readback: wgpu::Buffer,
    state: State,
    mapped: Arc<AtomicBool>,
    period_ns: f32,
    last_ms: Option<f32>,
}

impl GpuTimer {
    /// A timer, or `None` without `TIMESTAMP_QUERY`.
    pub(super) fn new(device: &wgpu::Device, queue: &wgpu::Queue) -> Option<Self> {
        if !device.features().contains(wgpu::Features::TIMESTAMP_QUERY) {
            return None;
        }
        let buffer = |usage| {
            device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("viewer timestamps"),
                size: 16,
                usage,
                mapped_at_creation: false,
            })
        };
        Some(GpuTimer {
            queries: device.create_query_set(&wgpu::QuerySetDescriptor {
                label: Some("viewer frame time"),
                ty: wgpu::QueryType::Timestamp,
                count: 2,
            }),
            resolve: buffer(wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC),
            readback: buffer(wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST),
            state: State::Idle,
            mapped: Default::default(),
            period_ns: queue.get_timestamp_period(),
            last_ms: None,
        })
    }

    /// The last measured frame pass in milliseconds.
    pub(super) fn last_ms(&self) -> Option<f32> {
        self.last_ms
    }

    /// Picks up a finished readback without blocking.
    pub(super) fn collect(&mut self, device: &wgpu::Device) {
        if self.state != State::Mapping {
            return;
        }
        let _ = device.poll(wgpu::PollType::Poll);
        if !self.mapped.swap(false, Ordering::AcqRel) {
            return;
        }
        if let Ok(view) = self.readback.get_mapped_range(..) {
            let t: [u64; 2] = bytemuck::pod_read_unaligned(&view[..16]);
            self.last_ms = Some(t[1].saturating_sub(t[0]) as f32 * self.period_ns * 1e-6);
        }
        self.readback.unmap();
        self.state = State::Idle;
    }

    /// The frame pass's timestamp writes, if the timer is free to measure this frame.
    pub(super) fn pass_writes(&self) -> Option<wgpu::RenderPassTimestampWrites<'_>> {
        (self.state == State::Idle).then_some(wgpu::RenderPassTimestampWrites {
            query_set: &self.queries,
            beginning_of_pass_write_index: Some(0),
            end_of_pass_write_index: Some(1),
        })
    }

    /// After a pass that used [`GpuTimer::pass_writes`]: records the copy to the readback.
    pub(super) fn resolve(&mut self, encoder: &mut wgpu::CommandEncoder) {
        if self.state == State::Idle {
            encoder.resolve_query_set(&self.queries, 0..2, &self.resolve, 0);
            encoder.copy_buffer_to_buffer(&self.resolve, 0, &self.readback, 0, 16);
            self.state = State::Recorded;
        }
    }

    /// After the command buffer was submitted: starts mapping the readback.
    pub(super) fn after_submit(&mut self) {
        if self.state == State::Recorded {
            let mapped = self.mapped.clone();
            self.readback.map_async(wgpu::MapMode::Read, .., move |r| {
                if r.is_ok() {
                    mapped.store(true, Ordering::Release);
                }
            });
            self.state = State::Mapping;
        }
    }
}
