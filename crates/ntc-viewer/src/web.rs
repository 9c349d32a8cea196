//! The viewer in a web page (`wasm32`, WebGPU): the page (`crates/ntc-viewer/web/index.html`)
//! has a canvas `#ntc-canvas` and a status line `#ntc-status`; the app runs in the canvas.
//!
//! The page's URL chooses what it opens and how:
//! - `?file=URL`: a `.ntc` to fetch (default: the built-in demo); drop a file on the page to
//!   open another;
//! - `&size=WxH`: render at this size (scaled to the panel) instead of the panel's;
//! - `&capture=N`: stop after `N` accumulated frames and hand the picture to the page as
//!   `window.ntcCapture` (`{width, height, rgba, frameMs}`, sRGB-encoded RGBA8): the browser test
//!   compares it with the native `--screenshot` of the same view.
//!
//! `#ntc-status` reads `starting`, `loading`, `ready: NAME`, `captured` or `error: ...` (a panic
//! shows as `panic: ...`), so that a test or a script can wait for the page.

use anyhow::{Context as _, Result, anyhow};
use ntc_wgpu::format::bc::BcProfile;
use wasm_bindgen::JsCast as _;

use crate::app::{Options, Source, ViewerApp};
use crate::page::{js_error, set_status};
use crate::scene::Scene;

/// Starts the app in the page's canvas.
pub fn start() {
    let previous = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        set_status(&format!("panic: {info}"));
        previous(info);
    }));
    set_status("starting");
    wasm_bindgen_futures::spawn_local(async {
        if let Err(e) = run().await {
            set_status(&format!("error: {e:#}"));
        }
    });
}

async fn run() -> Result<()> {
    let window = web_sys::window().context("no window")?;
    let document = window.document().context("no document")?;
    let canvas = document
        .get_element_by_id("ntc-canvas")
        .context("the page has no #ntc-canvas")?
        .dyn_into::<web_sys::HtmlCanvasElement>()
        .map_err(|_| anyhow!("#ntc-canvas is not a canvas"))?;
    let search = window.location().search().map_err(js_error)?;
    let params = web_sys::UrlSearchParams::new_with_str(&search).map_err(js_error)?;
    let size = match params.get("size") {
        Some(s) => Some(parse_size(&s).with_context(|| format!("size={s}"))?),
        None => None,
    };
    let capture_after = match params.get("capture") {
        Some(n) => Some(
            n.parse::<u32>()
                .ok()
                .filter(|n| (1..=4096).contains(n))
                .with_context(|| format!("capture={n}: expected a frame count 1..=4096"))?,
        ),
        None => None,
    };
    // `?bc=high`: transcode at load too, for the "transcoded BC" filter (where the browser
    // exposes texture-compression-bc).
    let bc = match params.get("bc") {
        Some(p) => Some(p.parse::<BcProfile>().map_err(|e| anyhow!("bc={p}: {e}"))?),
        None => None,
    };
    let options = Options {
        source: params.get("file").map_or(Source::Demo, Source::Url),
        reference: None,
        scene: Scene::default(),
        size,
        capture_after,
        bc,
    };
    let web_options = eframe::WebOptions {
        wgpu_options: crate::app::wgpu_configuration(),
        ..Default::default()
    };
    eframe::WebRunner::new()
        .start(
            canvas,
            web_options,
            Box::new(move |cc| Ok(Box::new(ViewerApp::new(cc, options)?))),
        )
        .await
        .map_err(js_error)
}

fn parse_size(s: &str) -> Result<(u32, u32)> {
    let (w, h) = s.split_once('x').context("expected WxH")?;
    let (w, h): (u32, u32) = (w.parse()?, h.parse()?);
    anyhow::ensure!(
        (1..=8192).contains(&w) && (1..=8192).contains(&h),
        "each side must be 1..=8192"
    );
    Ok((w, h))
}
