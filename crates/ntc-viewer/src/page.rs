//! What the app asks of its web page: fetching a file, the status line `#ntc-status`, and
//! handing a captured picture over as `window.ntcCapture` (see `crate::web` for the page's
//! side of the contract).

use anyhow::{Context as _, Result, anyhow};
use wasm_bindgen::JsCast as _;
use wasm_bindgen::prelude::*;

/// A JavaScript error as an error of ours, with its message where it has one.
pub(crate) fn js_error(e: JsValue) -> anyhow::Error {
    anyhow!(
        "{}",
        e.as_string()
            .or_else(|| js_sys::JSON::stringify(&e).ok().map(String::from))
            .unwrap_or_else(|| format!("{e:?}"))
    )
}

/// Fetches `url`'s bytes.
pub(crate) async fn fetch(url: String) -> Result<Vec<u8>> {
    let window = web_sys::window().context("no window")?;
    let response: web_sys::Response =
        wasm_bindgen_futures::JsFuture::from(window.fetch_with_str(&url))
            .await
            .map_err(js_error)
            .with_context(|| format!("fetching {url}"))?
            .dyn_into()
            .map_err(|_| anyhow!("fetching {url}: not a response"))?;
    anyhow::ensure!(
        response.ok(),
        "fetching {url}: HTTP {} {}",
        response.status(),
        response.status_text()
    );
    let buffer = wasm_bindgen_futures::JsFuture::from(response.array_buffer().map_err(js_error)?)
        .await
        .map_err(js_error)
        .with_context(|| format!("reading {url}"))?;
    Ok(js_sys::Uint8Array::new(&buffer).to_vec())
}

/// Writes `status` into the page's `#ntc-status` element (and the console).
pub(crate) fn set_status(status: &str) {
    web_sys::console::log_1(&JsValue::from_str(&format!("ntc-viewer: {status}")));
    if let Some(e) = web_sys::window()
        .and_then(|w| w.document())
        .and_then(|d| d.get_element_by_id("ntc-status"))
    {
        e.set_text_content(Some(status));
    }
}

/// Hands a captured picture to the page as `window.ntcCapture`, with the mean time per frame
/// from the first frame to the last (`frameMs`, the page's clock: frames are paced by the
/// browser's animation frames).
pub(crate) fn set_capture(width: u32, height: u32, rgba: &[u8], frame_ms: f64) {
    let Some(window) = web_sys::window() else {
        return;
    };
    let capture = js_sys::Object::new();
    let set = |k: &str, v: &JsValue| js_sys::Reflect::set(&capture, &JsValue::from_str(k), v);
    let ok = set("width", &JsValue::from(width)).is_ok()
        && set("height", &JsValue::from(height)).is_ok()
        && set("rgba", &js_sys::Uint8Array::from(rgba).into()).is_ok()
        && set("frameMs", &JsValue::from(frame_ms)).is_ok()
        && js_sys::Reflect::set(&window, &JsValue::from_str("ntcCapture"), &capture).is_ok();
    set_status(if ok {
        "captured"
    } else {
        "error: cannot hand the capture to the page"
    });
}
