//! [`Later`]: a value an async call delivers, at once on native and on a later frame on the
//! web, so that the app awaits the GPU and the network the same way on both.

use std::cell::RefCell;
use std::rc::Rc;

use eframe::egui;

/// A value an async call delivers: at once on native (the call blocks), on a later frame on
/// the web (the call is spawned on the page's event loop, which repaints when it is done).
pub(super) struct Later<T>(Rc<RefCell<Option<T>>>);

impl<T: 'static> Later<T> {
    pub(super) fn spawn(future: impl Future<Output = T> + 'static, ctx: &egui::Context) -> Self {
        let slot = Rc::new(RefCell::new(None));
        #[cfg(not(target_arch = "wasm32"))]
        {
            let _ = ctx;
            *slot.borrow_mut() = Some(pollster::block_on(future));
        }
        #[cfg(target_arch = "wasm32")]
        {
            let (slot, ctx) = (slot.clone(), ctx.clone());
            wasm_bindgen_futures::spawn_local(async move {
                let value = future.await;
                *slot.borrow_mut() = Some(value);
                ctx.request_repaint();
            });
        }
        Later(slot)
    }

    pub(super) fn take(&self) -> Option<T> {
        self.0.borrow_mut().take()
    }
}
