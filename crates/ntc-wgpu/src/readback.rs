//! Reading GPU buffers back without blocking an executor: `map_async` completes a small
//! one-shot future that the caller awaits.

use std::future::Future;
use std::pin::Pin;
use std::sync::{Arc, Mutex};
use std::task::{Context, Poll, Waker};

use crate::error::{Error, Result};

/// The result of `map_async`, filled in by its callback.
#[derive(Default)]
struct Slot {
    result: Option<Result<(), wgpu::BufferAsyncError>>,
    waker: Option<Waker>,
}

/// Completes when the buffer's mapping callback has run.
struct Mapped(Arc<Mutex<Slot>>);

impl Future for Mapped {
    type Output = Result<(), wgpu::BufferAsyncError>;

    fn poll(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<Self::Output> {
        let mut slot = self.0.lock().unwrap_or_else(|e| e.into_inner());
        match slot.result.take() {
            Some(r) => Poll::Ready(r),
            None => {
                slot.waker = Some(cx.waker().clone());
                Poll::Pending
            }
        }
    }
}

/// Maps a `MAP_READ` buffer whose copies are submitted and returns its bytes.
///
/// On native wgpu this waits for the device in `Device::poll`; on WebGPU the poll returns at
/// once and the future completes when the browser has mapped the buffer. Native callers
/// without an executor use `pollster::block_on(read_buffer(..))`.
///
/// # Errors
/// [`Error::Gpu`] if mapping or waiting fails (device lost).
pub async fn read_buffer(device: &wgpu::Device, buffer: &wgpu::Buffer) -> Result<Vec<u8>> {
    let slot = Arc::new(Mutex::new(Slot::default()));
    let callback_slot = slot.clone();
    buffer.map_async(wgpu::MapMode::Read, .., move |r| {
        let mut s = callback_slot.lock().unwrap_or_else(|e| e.into_inner());
        s.result = Some(r);
        if let Some(w) = s.waker.take() {
            w.wake();
        }
    });
    let gpu = |message: String| Error::Gpu {
        context: "reading back a buffer",
        message,
    };
    device
        .poll(wgpu::PollType::wait_indefinitely())
        .map_err(|e| gpu(e.to_string()))?;
    Mapped(slot).await.map_err(|e| gpu(e.to_string()))?;
    let bytes = buffer
        .get_mapped_range(..)
        .map_err(|e| gpu(e.to_string()))?
        .to_vec();
    buffer.unmap();
    Ok(bytes)
}
