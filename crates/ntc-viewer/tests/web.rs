//! The web viewer in headless Chromium (WebGPU on SwiftShader), driven over WebDriver: the
//! page renders the demo with stochastic filtering and accumulation, and the picture it hands
//! back is compared with the native headless screenshot of the same view; a bad file shows
//! its error on the page.
//!
//! Needs the built page (`crates/ntc-viewer/web/build.sh`, or `NTC_WEB_DIST=DIR`),
//! `chromium` and `chromedriver` (Debian: `apt-get install chromium chromium-driver`). Without
//! them the tests are reported as ignored, unless `NTC_REQUIRE_WEB=1` (CI) makes that a
//! failure; a browser without WebGPU fails them when `NTC_REQUIRE_GPU=1`.

use std::io::{Read as _, Write as _};
use std::net::{TcpListener, TcpStream};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use libtest_mimic::{Arguments, Failed, Trial};
use ntc_viewer::Shot;
use ntc_viewer::scene::Scene;
use serde_json::{Value, json};

type Test = fn(&Browser) -> Result<(), Failed>;

/// The picture both sides render: the demo, default view (lit, stochastic filtering).
const SIZE: (u32, u32) = (160, 90);
const FRAMES: u32 = 8;

/// Not a `.ntc` file: the page must show why, not panic.
const BAD_FILE: &[u8] = b"NTC?this is not a neural texture";

fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn dist() -> PathBuf {
    std::env::var_os("NTC_WEB_DIST")
        .map_or_else(|| workspace().join("target/web-viewer"), PathBuf::from)
}

/// chromedriver's log, with the browser's.
fn log_path() -> PathBuf {
    std::env::temp_dir().join(format!("ntc-web-test-{}.log", std::process::id()))
}

fn find(names: &[&str]) -> Option<PathBuf> {
    let path = std::env::var_os("PATH")?;
    std::env::split_paths(&path)
        .flat_map(|dir| names.iter().map(move |n| dir.join(n)))
        .find(|p| p.is_file())
}

/// Serves `dist` (and `/bad.ntc`, `/named.ntc`: the demo's bytes) over HTTP on a free local
/// port, one thread per request.
fn serve(dist: PathBuf) -> std::io::Result<u16> {
    let listener = TcpListener::bind("127.0.0.1:0")?;
    let port = listener.local_addr()?.port();
    std::thread::spawn(move || {
        for stream in listener.incoming().flatten() {
            let dist = dist.clone();
            std::thread::spawn(move || {
                let _ = respond(stream, &dist);
            });
        }
    });
    Ok(port)
}

fn respond(mut stream: TcpStream, dist: &Path) -> std::io::Result<()> {
    let mut request = Vec::new();
    let mut buf = [0u8; 4096];
    while !request.windows(4).any(|w| w == b"\r\n\r\n") {
        let n = stream.read(&mut buf)?;
        if n == 0 {
            return Ok(());
        }
        request.extend_from_slice(&buf[..n]);
    }
    let line = String::from_utf8_lossy(&request);
    let target = line.split_whitespace().nth(1).unwrap_or("/");
    let path = target
        .split('?')
        .next()
        .unwrap_or("/")
        .trim_start_matches('/');
    let body = match path {
        "bad.ntc" => Some(BAD_FILE.to_vec()),
        "named.ntc" => Some(ntc_viewer::DEMO_NTC.to_vec()),
        // Only plain file names in the folder.
        p if !p.is_empty() && !p.contains('/') && !p.contains("..") => {
            std::fs::read(dist.join(p)).ok()
        }
        _ => None,
    };
    let kind = match Path::new(path).extension().and_then(|e| e.to_str()) {
        Some("html") => "text/html",
        Some("js") => "text/javascript",
        Some("wasm") => "application/wasm",
        _ => "application/octet-stream",
    };
    let (status, body) = match body {
        Some(b) => ("200 OK", b),
        None => ("404 Not Found", b"not found".to_vec()),
    };
    write!(
        stream,
        "HTTP/1.1 {status}\r\nContent-Type: {kind}\r\nContent-Length: {}\r\nConnection: close\r\n\r\n",
        body.len()
    )?;
    stream.write_all(&body)
}

/// A WebDriver session on chromedriver: the few commands the tests use, over HTTP/1.1.
struct Browser {
    driver: Child,
    port: u16,
    session: String,
    site: u16,
}

fn http(port: u16, method: &str, path: &str, body: Option<&Value>) -> Result<Value, String> {
    let mut stream = TcpStream::connect(("127.0.0.1", port)).map_err(|e| e.to_string())?;
    let body = body.map(Value::to_string).unwrap_or_default();
    write!(
        stream,
        "{method} {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nContent-Type: application/json\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{body}",
        body.len()
    )
    .map_err(|e| e.to_string())?;
    // chromedriver keeps the connection open: read the header, then Content-Length bytes.
    let mut response = Vec::new();
    let mut buf = [0u8; 65536];
    let split = loop {
        if let Some(p) = response.windows(4).position(|w| w == b"\r\n\r\n") {
            break p;
        }
        let n = stream.read(&mut buf).map_err(|e| e.to_string())?;
        if n == 0 {
            return Err("the connection closed before the HTTP header".into());
        }
        response.extend_from_slice(&buf[..n]);
    };
    let head = String::from_utf8_lossy(&response[..split]).to_lowercase();
    let length = head
        .lines()
        .find_map(|l| l.strip_prefix("content-length:"))
        .and_then(|v| v.trim().parse::<usize>().ok());
    let mut payload = response[split + 4..].to_vec();
    match length {
        Some(n) => {
            while payload.len() < n {
                let k = stream.read(&mut buf).map_err(|e| e.to_string())?;
                if k == 0 {
                    return Err("the connection closed inside the body".into());
                }
                payload.extend_from_slice(&buf[..k]);
            }
        }
        None => {
            stream
                .read_to_end(&mut payload)
                .map_err(|e| e.to_string())?;
            if head.contains("transfer-encoding: chunked") {
                payload = dechunk(&payload)?;
            }
        }
    }
    let v: Value = serde_json::from_slice(&payload).map_err(|e| format!("{e}: {head}"))?;
    match v["value"].get("error") {
        Some(e) => Err(format!("{e}: {}", v["value"]["message"])),
        None => Ok(v["value"].clone()),
    }
}

fn dechunk(mut b: &[u8]) -> Result<Vec<u8>, String> {
    let mut out = Vec::new();
    loop {
        let end = b.windows(2).position(|w| w == b"\r\n").ok_or("bad chunk")?;
        let size = usize::from_str_radix(String::from_utf8_lossy(&b[..end]).trim(), 16)
            .map_err(|e| e.to_string())?;
        if size == 0 {
            return Ok(out);
        }
        out.extend_from_slice(b.get(end + 2..end + 2 + size).ok_or("short chunk")?);
        b = &b[end + 4 + size..];
    }
}

impl Browser {
    fn start(chromium: &Path, chromedriver: &Path, dist: PathBuf) -> Result<Self, String> {
        let port = TcpListener::bind("127.0.0.1:0")
            .and_then(|l| l.local_addr())
            .map_err(|e| e.to_string())?
            .port();
        let driver = Command::new(chromedriver)
            .arg(format!("--port={port}"))
            // The browser's own log (GPU process errors) lands beside chromedriver's.
            .arg("--enable-chrome-logs")
            .arg(format!("--log-path={}", log_path().display()))
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .map_err(|e| format!("starting {}: {e}", chromedriver.display()))?;
        let mut browser = Browser {
            driver,
            port,
            session: String::new(),
            site: serve(dist).map_err(|e| e.to_string())?,
        };
        let start = Instant::now();
        while http(port, "GET", "/status", None).is_err() {
            if start.elapsed() > Duration::from_secs(30) {
                return Err("chromedriver did not answer in 30 s".into());
            }
            std::thread::sleep(Duration::from_millis(100));
        }
        // WebGPU on SwiftShader, headless (the flags the README gives).
        let args = [
            "--headless=new",
            "--no-sandbox",
            "--disable-gpu-sandbox",
            "--enable-unsafe-webgpu",
            "--enable-features=Vulkan",
            "--use-vulkan=swiftshader",
            "--use-webgpu-adapter=swiftshader",
            // The canvas's swap chain needs ANGLE on SwiftShader too: without it the GPU
            // process cannot create the canvas's shared image and the device is lost.
            "--use-angle=swiftshader",
            "--enable-unsafe-swiftshader",
            "--enable-logging=stderr",
            "--window-size=1280,800",
        ];
        let caps = json!({"capabilities": {"alwaysMatch": {
            "goog:chromeOptions": {"binary": chromium, "args": args},
            "goog:loggingPrefs": {"browser": "ALL"}
        }}});
        let session = http(port, "POST", "/session", Some(&caps))?;
        browser.session = session["sessionId"]
            .as_str()
            .ok_or("no session id")?
            .to_string();
        Ok(browser)
    }

    fn open(&self, query: &str) -> Result<(), String> {
        let url = format!("http://127.0.0.1:{}/index.html{query}", self.site);
        let path = format!("/session/{}/url", self.session);
        http(self.port, "POST", &path, Some(&json!({ "url": url }))).map(|_| ())
    }

    fn script(&self, script: &str) -> Result<Value, String> {
        let path = format!("/session/{}/execute/sync", self.session);
        http(
            self.port,
            "POST",
            &path,
            Some(&json!({"script": script, "args": []})),
        )
    }

    /// The page's console since the last call (for failures).
    fn console(&self) -> String {
        let path = format!("/session/{}/se/log", self.session);
        match http(self.port, "POST", &path, Some(&json!({"type": "browser"}))) {
            Ok(Value::Array(entries)) => entries
                .iter()
                .map(|e| format!("{}: {}\n", e["level"], e["message"]))
                .collect(),
            other => format!("(no console log: {other:?})"),
        }
    }

    /// Waits until the page's status starts with `done` or is an error; returns it.
    fn wait_status(&self, done: &str, timeout: Duration) -> Result<String, String> {
        let start = Instant::now();
        loop {
            let s = self.script("return document.getElementById('ntc-status').textContent")?;
            let s = s.as_str().unwrap_or_default().to_string();
            if s.starts_with(done) || s.starts_with("error") || s.starts_with("panic") {
                return Ok(s);
            }
            if start.elapsed() > timeout {
                return Err(format!("the page still says {s:?} after {timeout:?}"));
            }
            std::thread::sleep(Duration::from_millis(200));
        }
    }
}

impl Drop for Browser {
    fn drop(&mut self) {
        if !self.session.is_empty() {
            let _ = http(
                self.port,
                "DELETE",
                &format!("/session/{}", self.session),
                None,
            );
        }
        let _ = self.driver.kill();
        let _ = self.driver.wait();
    }
}

/// The page's error when WebGPU is missing, as a failure (`NTC_REQUIRE_GPU=1`) or a skip
/// that says so.
fn no_webgpu(status: &str) -> Result<(), Failed> {
    if std::env::var("NTC_REQUIRE_GPU").is_ok_and(|v| v == "1") {
        return Err(
            format!("WebGPU is unavailable in the browser (NTC_REQUIRE_GPU=1): {status}").into(),
        );
    }
    eprintln!("SKIPPED: WebGPU is unavailable in the browser: {status}");
    Ok(())
}

fn is_webgpu_missing(status: &str) -> bool {
    status.contains("WebGPU") || status.contains("adapter")
}

/// The demo rendered in the page (f32 weights: SwiftShader has no shader-f16) against the
/// native screenshot at f32 (lavapipe), same size, frames and seeds.
fn page_renders_the_demo_like_the_native_viewer(b: &Browser) -> Result<(), Failed> {
    let start = Instant::now();
    b.open(&format!("?size={}x{}&capture={FRAMES}", SIZE.0, SIZE.1))?;
    let status = b.wait_status("captured", Duration::from_secs(300))?;
    let page_s = start.elapsed().as_secs_f64();
    if status != "captured" && is_webgpu_missing(&status) {
        return no_webgpu(&status);
    }
    assert_eq!(
        status,
        "captured",
        "the page did not render; its console:\n{}\n(the browser's log: {})",
        b.console(),
        log_path().display()
    );
    let hex = b.script(
        "const c = window.ntcCapture; \
         return [c.width, c.height, Array.from(c.rgba, (v) => v.toString(16).padStart(2, '0')).join('')];",
    )?;
    let (w, h) = (hex[0].as_u64().unwrap_or(0), hex[1].as_u64().unwrap_or(0));
    assert_eq!((w, h), (u64::from(SIZE.0), u64::from(SIZE.1)));
    let hex = hex[2].as_str().ok_or("no pixels")?.as_bytes();
    let page: Vec<u8> = hex
        .chunks_exact(2)
        .map(|c| u8::from_str_radix(std::str::from_utf8(c).unwrap_or("zz"), 16))
        .collect::<Result<_, _>>()?;
    let (native, adapter) = ntc_viewer::screenshot(&Shot {
        material: None,
        reference: None,
        scene: Scene::default(),
        size: SIZE,
        frames: FRAMES,
        precision: Some(ntc_wgpu::Precision::F32),
        bc: None,
    })?;
    let native = native.into_raw();
    assert_eq!(page.len(), native.len());
    let diffs: Vec<u8> = page
        .iter()
        .zip(&native)
        .map(|(a, b)| a.abs_diff(*b))
        .collect();
    let mean = diffs.iter().map(|&d| f64::from(d)).sum::<f64>() / diffs.len() as f64;
    let mut sorted = diffs.clone();
    sorted.sort_unstable();
    let p99 = sorted[sorted.len() * 99 / 100];
    let far = diffs.iter().filter(|&&d| d > 16).count() as f64 / diffs.len() as f64;
    let luma = page.iter().map(|&v| f64::from(v)).sum::<f64>() / page.len() as f64;
    eprintln!(
        "page (SwiftShader) vs native ({adapter}) at {}x{}, {FRAMES} frames, f32: mean |difference| \
         {mean:.3} steps, 99th percentile {p99}, max {}, {:.3}% of values > 16 steps apart; \
         page mean value {luma:.1}; page load to capture {page_s:.1} s",
        SIZE.0,
        SIZE.1,
        sorted[sorted.len() - 1],
        far * 100.0
    );
    assert!(luma > 20.0, "the page's picture is nearly black ({luma})");
    // Two CPU rasterizers, one WGSL program: they differ in the last bits of transcendental
    // functions and in rounding, and a few pixels on the quad's silhouette fall on the other
    // side of its edge; not in what is drawn.
    assert!(mean < 0.5, "mean difference {mean} 8-bit steps");
    assert!(p99 <= 3, "99th percentile difference {p99} steps");
    assert!(
        far < 0.005,
        "{}% of values are > 16 steps apart",
        far * 100.0
    );
    Ok(())
}

/// The frame time in the page (SwiftShader) against the native viewer (lavapipe) on the same
/// machine, at 640x360 with stochastic filtering: a measurement, run with `--ignored`.
fn frame_time_against_native(b: &Browser) -> Result<(), Failed> {
    const FRAMES: u32 = 33;
    let size = (640, 360);
    b.open(&format!("?size={}x{}&capture={FRAMES}", size.0, size.1))?;
    let status = b.wait_status("captured", Duration::from_secs(600))?;
    if is_webgpu_missing(&status) {
        return no_webgpu(&status);
    }
    assert_eq!(status, "captured");
    let page_ms = b
        .script("return window.ntcCapture.frameMs")?
        .as_f64()
        .ok_or("no frameMs")?;
    let native = |frames| {
        let start = Instant::now();
        ntc_viewer::screenshot(&Shot {
            material: None,
            reference: None,
            scene: Scene::default(),
            size,
            frames,
            precision: Some(ntc_wgpu::Precision::F32),
            bc: None,
        })
        .map(|_| start.elapsed().as_secs_f64())
    };
    let one = native(1)?;
    let all = native(FRAMES)?;
    let native_ms = (all - one) * 1e3 / f64::from(FRAMES - 1);
    eprintln!(
        "frame time at {}x{}, f32, stochastic: page (SwiftShader) {page_ms:.1} ms, native \
         (lavapipe, waiting on each frame) {native_ms:.1} ms: ratio {:.2}",
        size.0,
        size.1,
        page_ms / native_ms
    );
    assert!(page_ms > 0.0 && native_ms > 0.0);
    Ok(())
}

/// A material named in the URL is fetched and opened.
fn url_names_the_file(b: &Browser) -> Result<(), Failed> {
    // (A small picture: SwiftShader renders every frame while the page loads.)
    b.open("?file=named.ntc&size=64x36")?;
    let status = b.wait_status("ready", Duration::from_secs(300))?;
    if is_webgpu_missing(&status) {
        return no_webgpu(&status);
    }
    // The status names what was opened: the fetched file, not the demo.
    assert!(
        status.starts_with("ready: ") && status.ends_with("named.ntc"),
        "{status}; console:\n{}",
        b.console()
    );
    Ok(())
}

/// A `.ntc` dropped on the page (a drop event carrying a file, as the browser makes one) is
/// read and opened.
fn dropped_file_opens(b: &Browser) -> Result<(), Failed> {
    b.open("?size=64x36")?;
    let status = b.wait_status("ready", Duration::from_secs(300))?;
    if is_webgpu_missing(&status) {
        return no_webgpu(&status);
    }
    // The drop is made and dispatched in the page; its result says whether the page took it
    // (a handled drop is cancelled).
    let path = format!("/session/{}/execute/async", b.session);
    let taken = http(
        b.port,
        "POST",
        &path,
        Some(
            &json!({"args": [], "script": "const done = arguments[arguments.length - 1]; \
           fetch('named.ntc').then((r) => r.arrayBuffer()).then((bytes) => { \
             const dt = new DataTransfer(); \
             dt.items.add(new File([bytes], 'dropped.ntc')); \
             const canvas = document.getElementById('ntc-canvas'); \
             const results = ['dragenter', 'dragover', 'drop'].map((type) => canvas.dispatchEvent( \
               new DragEvent(type, {dataTransfer: dt, bubbles: true, cancelable: true}))); \
             done({files: dt.files.length, results}); \
           }).catch((e) => done({error: String(e)}));"}),
        ),
    )?;
    eprintln!("drop dispatched: {taken}");
    assert_eq!(taken["files"], 1, "{taken}");
    assert_eq!(
        taken["results"][2], false,
        "the page did not take the drop: {taken}"
    );
    let status = b.wait_status("ready: dropped.ntc", Duration::from_secs(300))?;
    assert_eq!(status, "ready: dropped.ntc", "console:\n{}", b.console());
    Ok(())
}

/// A file that is not a material: its error on the page, no panic.
fn bad_file_shows_its_error(b: &Browser) -> Result<(), Failed> {
    b.open("?file=bad.ntc")?;
    let status = b.wait_status("ready", Duration::from_secs(300))?;
    if is_webgpu_missing(&status) {
        return no_webgpu(&status);
    }
    eprintln!("bad file: the page says {status:?}");
    assert!(status.starts_with("error: cannot open bad.ntc"), "{status}");
    let not_found = {
        b.open("?file=missing.ntc")?;
        b.wait_status("ready", Duration::from_secs(300))?
    };
    assert!(not_found.contains("HTTP 404"), "{not_found}");
    Ok(())
}

fn main() {
    let args = Arguments::from_args();
    let tests: [(&str, Test, bool); 5] = [
        (
            "page_renders_the_demo_like_the_native_viewer",
            page_renders_the_demo_like_the_native_viewer,
            false,
        ),
        ("url_names_the_file", url_names_the_file, false),
        ("dropped_file_opens", dropped_file_opens, false),
        ("bad_file_shows_its_error", bad_file_shows_its_error, false),
        // A measurement, not a check: `--ignored`.
        ("frame_time_against_native", frame_time_against_native, true),
    ];
    let required = std::env::var("NTC_REQUIRE_WEB").is_ok_and(|v| v == "1");
    let dist = dist();
    let chromium = find(&["chromium", "chromium-browser", "google-chrome"]);
    let chromedriver = find(&["chromedriver"]);
    let missing = if !dist.join("index.html").is_file() {
        Some(format!(
            "no web viewer in {} (build it with crates/ntc-viewer/web/build.sh)",
            dist.display()
        ))
    } else if chromium.is_none() || chromedriver.is_none() {
        Some("no chromium and chromedriver on PATH".to_string())
    } else {
        None
    };
    let browser = match (&missing, chromium, chromedriver) {
        (None, Some(c), Some(d)) => Some(Browser::start(&c, &d, dist.clone())),
        _ => None,
    };
    let problem = match (&missing, &browser) {
        (Some(m), _) => Some(m.clone()),
        (None, Some(Err(e))) => Some(format!("the browser did not start: {e}")),
        _ => None,
    };
    if let Some(p) = &problem {
        eprintln!(
            "{p}: web tests {}",
            if required {
                "fail (NTC_REQUIRE_WEB=1)"
            } else {
                "are skipped (ignored)"
            }
        );
    }
    let browser = browser.and_then(Result::ok).map(std::sync::Arc::new);
    let trials = tests
        .into_iter()
        .map(|(name, f, ignored)| match (&browser, &problem) {
            // One browser session for the tests, which run one after the other.
            (Some(b), None) => {
                let b = b.clone();
                Trial::test(name, move || f(&b)).with_ignored_flag(ignored)
            }
            (_, p) => {
                let msg = p.clone().unwrap_or_default();
                let t = Trial::test(name, move || Err(msg.clone().into()));
                if required {
                    t
                } else {
                    t.with_ignored_flag(true)
                }
            }
        })
        .collect();
    let mut args = args;
    args.test_threads = Some(1);
    let conclusion = libtest_mimic::run(&args, trials);
    // Ends the session and stops chromedriver before exiting.
    drop(browser);
    conclusion.exit();
}
