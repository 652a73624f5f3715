//! Stages that exercise the runtime itself (integration tests, fault handling, memory
//! figures). They are hosted by the `sm-test-stages` binary; none of them is part of the
//! SpatialMind pipeline.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};
use sm_graph::{NodeConfig, ParamDecl, ParamType, PortDecl, StageDescriptor};
use sm_messages::{Frame, PixelFormat};

use crate::stage::{entry, PortOptions, Stage, StageContext, StageEntry};

/// Name of the binary hosting the test stages.
pub const TEST_BINARY: &str = "sm-test-stages";

const FRAME: &str = "Frame";

/// Descriptors of every test stage kind.
pub const TEST_DESCRIPTORS: &[StageDescriptor] = &[
    StageDescriptor {
        kind: "test.source",
        binary: TEST_BINARY,
        doc: "Publishes N frames of WxH RGB with a known per-frame pattern (test only)",
        inputs: &[],
        outputs: &[PortDecl::output("frames", FRAME, "RGB8 frames, pattern of test_stages::pattern")],
        params: &[
            ParamDecl::new("frames", ParamType::Int, Some("200"), "number of frames"),
            ParamDecl::new("width", ParamType::Int, Some("640"), "frame width in pixels"),
            ParamDecl::new("height", ParamType::Int, Some("480"), "frame height in pixels"),
            ParamDecl::new("store", ParamType::Bool, Some("false"), "publish as a frame store (consumers may hold all frames)"),
            ParamDecl::new("window", ParamType::Int, Some("0"), "store = true: a bounded store whose readers keep this many frames and fetch the others again (0 = unbounded)"),
        ],
    },
    StageDescriptor {
        kind: "test.passthrough",
        binary: TEST_BINARY,
        doc: "Republishes every message it receives (test only)",
        inputs: &[PortDecl::input("in", FRAME, "messages to forward")],
        outputs: &[PortDecl::output("out", FRAME, "the same messages")],
        params: &[],
    },
    StageDescriptor {
        kind: "test.checksum_sink",
        binary: TEST_BINARY,
        doc: "Verifies every frame's pattern, checksum and order; writes OUT/<id>.result.json (test only)",
        inputs: &[PortDecl::input("in", FRAME, "frames from test.source")],
        outputs: &[],
        params: &[ParamDecl::new("expect", ParamType::Int, Some("200"), "number of frames that must arrive")],
    },
    StageDescriptor {
        kind: "test.crash",
        binary: TEST_BINARY,
        doc: "Forwards messages, then crashes after N of them (test only)",
        inputs: &[PortDecl::optional("in", FRAME, "messages to count and forward")],
        outputs: &[PortDecl::output("out", FRAME, "forwarded messages")],
        params: &[
            ParamDecl::new("after", ParamType::Int, Some("0"), "crash after this many received messages"),
            ParamDecl::new("mode", ParamType::Enum(&["exit", "abort", "segv"]), Some("\"exit\""), "how to crash"),
            ParamDecl::new("code", ParamType::Int, Some("3"), "exit code for mode = exit"),
        ],
    },
    StageDescriptor {
        kind: "test.store_reader",
        binary: TEST_BINARY,
        doc: "Holds every frame of a frame store, reads them in random order and checks them (test only)",
        inputs: &[PortDecl::input("frames", FRAME, "frame store of test.source with store = true")],
        outputs: &[],
        params: &[ParamDecl::new("expect", ParamType::Int, Some("200"), "number of frames that must arrive")],
    },
    StageDescriptor {
        kind: "test.held_reader",
        binary: TEST_BINARY,
        doc: "Keeps a frame store in a Held, then reads every frame back in random order, fetching what the window let go, and checks each against its pixels as first received (test only)",
        inputs: &[PortDecl::input("frames", FRAME, "frame store of test.source with store = true")],
        outputs: &[],
        params: &[ParamDecl::new("expect", ParamType::Int, Some("200"), "number of frames that must arrive")],
    },
    StageDescriptor {
        kind: "test.score_server",
        binary: TEST_BINARY,
        doc: "Answers 'checksum of frame i' requests (test only)",
        inputs: &[],
        outputs: &[PortDecl::server("score", "Bytes", "request {index}, response {index, checksum} + frame pixels")],
        params: &[
            ParamDecl::new("width", ParamType::Int, Some("64"), "frame width"),
            ParamDecl::new("height", ParamType::Int, Some("48"), "frame height"),
        ],
    },
    StageDescriptor {
        kind: "test.score_client",
        binary: TEST_BINARY,
        doc: "Calls test.score_server for N indices and checks every answer (test only)",
        inputs: &[PortDecl::client("score", "Bytes", true, "the server to call")],
        outputs: &[],
        params: &[
            ParamDecl::new("calls", ParamType::Int, Some("50"), "number of requests"),
            ParamDecl::new(
                "delay_ms",
                ParamType::Int,
                Some("0"),
                "connected but idle this long before the first call",
            ),
        ],
    },
];

/// The entries `sm-test-stages` hosts.
pub fn test_entries() -> Vec<StageEntry> {
    vec![
        entry::<TestSource>("test.source"),
        entry::<Passthrough>("test.passthrough"),
        entry::<ChecksumSink>("test.checksum_sink"),
        entry::<Crash>("test.crash"),
        entry::<StoreReader>("test.store_reader"),
        entry::<HeldReader>("test.held_reader"),
        entry::<ScoreServer>("test.score_server"),
        entry::<ScoreClient>("test.score_client"),
    ]
}

/// The 8 bytes at word position `w` of frame `index`: cheap, different for every frame
/// and position.
pub fn pattern_word(index: u64, w: usize) -> u64 {
    let x =
        (w as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ index.wrapping_mul(0x85EB_CA6B_C2B2_AE35);
    x ^ (x >> 29)
}

/// Fills `buf` with frame `index`'s pattern.
pub fn fill_pattern(index: u64, buf: &mut [u8]) {
    let mut words = buf.chunks_exact_mut(8);
    let mut w = 0;
    for chunk in &mut words {
        chunk.copy_from_slice(&pattern_word(index, w).to_le_bytes());
        w += 1;
    }
    let tail = pattern_word(index, w).to_le_bytes();
    let rem = words.into_remainder();
    let k = rem.len();
    rem.copy_from_slice(&tail[..k]);
}

/// A 64-bit checksum over whole words (fast enough for debug builds).
pub fn checksum(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xCBF2_9CE4_8422_2325 ^ bytes.len() as u64;
    let mut words = bytes.chunks_exact(8);
    for w in &mut words {
        let mut a = [0u8; 8];
        a.copy_from_slice(w);
        h = (h.rotate_left(5) ^ u64::from_le_bytes(a)).wrapping_mul(0x100_0000_01B3);
    }
    for &b in words.remainder() {
        h = (h.rotate_left(5) ^ b as u64).wrapping_mul(0x100_0000_01B3);
    }
    h
}

/// The meta of a test frame: a normal [`Frame`] plus the checksum of its pixels.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TestFrame {
    #[serde(flatten)]
    pub frame: Frame,
    pub checksum: u64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SourceParams {
    #[serde(default = "d200")]
    pub frames: u64,
    #[serde(default = "d640")]
    pub width: u32,
    #[serde(default = "d480")]
    pub height: u32,
    #[serde(default)]
    pub store: bool,
    #[serde(default)]
    pub window: u64,
}

fn d200() -> u64 {
    200
}
fn d640() -> u32 {
    640
}
fn d480() -> u32 {
    480
}

/// `test.source`.
#[derive(Debug)]
pub struct TestSource {
    p: SourceParams,
}

impl TestSource {
    fn frame_bytes(&self) -> usize {
        self.p.width as usize * self.p.height as usize * 3
    }
}

impl Stage for TestSource {
    type Params = SourceParams;

    fn new(p: SourceParams, _config: &NodeConfig) -> anyhow::Result<Self> {
        Ok(TestSource { p })
    }

    fn port_options(&self) -> PortOptions {
        let bytes = self.frame_bytes() + 512;
        if self.p.store && self.p.window > 0 {
            PortOptions::default().frame_store_window("frames", self.p.window as usize, bytes)
        } else if self.p.store {
            PortOptions::default().frame_store("frames", self.p.frames as usize, bytes)
        } else {
            PortOptions::default().output(
                "frames",
                crate::OutputOptions {
                    initial_max_len: bytes,
                    ..Default::default()
                },
            )
        }
    }

    fn run(&mut self, ctx: &mut StageContext) -> anyhow::Result<()> {
        let n = self.frame_bytes();
        let mut pixels = vec![0u8; n];
        let make = |index: u64, pixels: &mut Vec<u8>| {
            fill_pattern(index, pixels);
            TestFrame {
                frame: Frame {
                    index,
                    timestamp_ns: index * 33_333_333,
                    width: self.p.width,
                    height: self.p.height,
                    format: PixelFormat::Rgb8,
                    total: Some(self.p.frames),
                },
                checksum: checksum(pixels),
            }
        };
        if self.p.store {
            let mut store = ctx.frame_store_writer("frames")?;
            let mut again = |index: u64| -> Result<
                Option<crate::frame_store::Refetched>,
                crate::TransportError,
            > {
                if index >= self.p.frames {
                    return Ok(None);
                }
                let mut pixels = vec![0u8; n];
                let meta = make(index, &mut pixels);
                crate::frame_store::Refetched::new(&meta, pixels).map(Some)
            };
            for index in 0..self.p.frames {
                let meta = make(index, &mut pixels);
                store.publish(index, &meta, n, |buf| buf.copy_from_slice(&pixels))?;
                store.serve(&mut again)?;
            }
            tracing::info!(
                frames = store.published(),
                shm_bytes = store.shm_bytes(),
                "frame store published"
            );
            crate::frame_store::finish_serving(&mut [&mut store], &mut |_, i| again(i))?;
            tracing::info!(fetched = store.fetched(), "frame store done");
        } else {
            let mut out = ctx.output("frames")?;
            for index in 0..self.p.frames {
                let meta = make(index, &mut pixels);
                out.send_with_blob(&meta, n, |buf| buf.copy_from_slice(&pixels))?;
            }
        }
        Ok(())
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NoParams {}

/// `test.passthrough`.
#[derive(Debug)]
pub struct Passthrough;

impl Stage for Passthrough {
    type Params = NoParams;

    fn new(_: NoParams, _config: &NodeConfig) -> anyhow::Result<Self> {
        Ok(Passthrough)
    }

    fn port_options(&self) -> PortOptions {
        PortOptions::default().output(
            "out",
            crate::OutputOptions {
                initial_max_len: 1 << 20,
                ..Default::default()
            },
        )
    }

    fn run(&mut self, ctx: &mut StageContext) -> anyhow::Result<()> {
        let mut input = ctx.input("in")?;
        let mut out = ctx.output("out")?;
        while let Some(m) = input.recv()? {
            let meta: serde_json::Value = m.meta()?;
            out.send_with_blob(&meta, m.blob().len(), |buf| buf.copy_from_slice(m.blob()))?;
        }
        Ok(())
    }
}

/// What the checking sinks write to `OUT/<id>.result.json`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct SinkResult {
    pub received: u64,
    pub expected: u64,
    pub ok: bool,
    pub errors: Vec<String>,
    /// Shared memory of the run's prefix while every frame was held (store readers).
    pub shm_apparent_bytes: Option<u64>,
    pub shm_resident_bytes: Option<u64>,
    /// Most frames a bounded store's reader held at once, and how many it fetched again.
    #[serde(default)]
    pub peak_held: Option<u64>,
    #[serde(default)]
    pub fetched: Option<u64>,
}

/// Writes `result` (ok when it has no error) and fails the stage on the first error.
fn finish_result(ctx: &StageContext, mut result: SinkResult) -> anyhow::Result<()> {
    result.ok = result.errors.is_empty();
    let path = write_result(ctx, &result)?;
    anyhow::ensure!(
        result.ok,
        "{} error(s), first: {} (see {})",
        result.errors.len(),
        result.errors[0],
        path.display()
    );
    Ok(())
}

/// The `k`-th of `n` frame indices in a fixed scrambled order (random access in tests).
fn scrambled(k: u64, n: u64) -> u64 {
    (k * 7919 + 13) % n.max(1)
}

fn write_result(ctx: &StageContext, result: &SinkResult) -> anyhow::Result<PathBuf> {
    let path = ctx.out_dir().join(format!("{}.result.json", ctx.id()));
    std::fs::create_dir_all(ctx.out_dir())?;
    std::fs::write(&path, serde_json::to_vec_pretty(result)?)?;
    Ok(path)
}

/// Checks one received test frame; `expected_pixels` is scratch space.
fn check_frame(
    meta: &TestFrame,
    blob: &[u8],
    expected_index: Option<u64>,
    scratch: &mut Vec<u8>,
) -> Vec<String> {
    let mut errors = Vec::new();
    let f = &meta.frame;
    if let Some(e) = expected_index {
        if f.index != e {
            errors.push(format!(
                "frame {} arrived where frame {e} was expected",
                f.index
            ));
        }
    }
    let n = f.width as usize * f.height as usize * 3;
    if blob.len() != n {
        errors.push(format!(
            "frame {}: {} pixel bytes, expected {n}",
            f.index,
            blob.len()
        ));
        return errors;
    }
    if checksum(blob) != meta.checksum {
        errors.push(format!("frame {}: checksum mismatch", f.index));
    }
    scratch.resize(n, 0);
    fill_pattern(f.index, scratch);
    if scratch.as_slice() != blob {
        errors.push(format!("frame {}: pixels differ from the pattern", f.index));
    }
    errors
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SinkParams {
    #[serde(default = "d200")]
    pub expect: u64,
}

/// `test.checksum_sink`.
#[derive(Debug)]
pub struct ChecksumSink {
    p: SinkParams,
}

impl Stage for ChecksumSink {
    type Params = SinkParams;

    fn new(p: SinkParams, _config: &NodeConfig) -> anyhow::Result<Self> {
        Ok(ChecksumSink { p })
    }

    fn run(&mut self, ctx: &mut StageContext) -> anyhow::Result<()> {
        let mut input = ctx.input("in")?;
        let mut result = SinkResult {
            expected: self.p.expect,
            ..Default::default()
        };
        let mut scratch = Vec::new();
        while let Some(m) = input.recv()? {
            let meta: TestFrame = m.meta()?;
            let errors = check_frame(&meta, m.blob(), Some(result.received), &mut scratch);
            result.errors.extend(errors);
            result.received += 1;
        }
        if result.received != self.p.expect {
            result.errors.push(format!(
                "received {} frames, expected {}",
                result.received, self.p.expect
            ));
        }
        finish_result(ctx, result)
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CrashParams {
    #[serde(default)]
    pub after: u64,
    #[serde(default = "exit_mode")]
    pub mode: CrashMode,
    #[serde(default = "d3")]
    pub code: i32,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CrashMode {
    Exit,
    Abort,
    Segv,
}

fn exit_mode() -> CrashMode {
    CrashMode::Exit
}
fn d3() -> i32 {
    3
}

/// `test.crash`.
#[derive(Debug)]
pub struct Crash {
    p: CrashParams,
}

impl Crash {
    fn crash(&self) -> ! {
        tracing::error!("test.crash: crashing now ({:?})", self.p.mode);
        match self.p.mode {
            CrashMode::Exit => std::process::exit(self.p.code),
            CrashMode::Abort => std::process::abort(),
            CrashMode::Segv => {
                // SAFETY: restoring the default action (the Rust runtime installs its own
                // SIGSEGV handler) and raising the signal is what this test stage is for.
                unsafe {
                    libc::signal(libc::SIGSEGV, libc::SIG_DFL);
                    libc::raise(libc::SIGSEGV);
                }
                std::process::abort()
            }
        }
    }
}

impl Stage for Crash {
    type Params = CrashParams;

    fn new(p: CrashParams, _config: &NodeConfig) -> anyhow::Result<Self> {
        Ok(Crash { p })
    }

    fn run(&mut self, ctx: &mut StageContext) -> anyhow::Result<()> {
        if self.p.after == 0 {
            self.crash();
        }
        let mut out = ctx.output("out")?;
        let Some(mut input) = ctx.optional_input("in")? else {
            self.crash()
        };
        let mut count = 0;
        while let Some(m) = input.recv()? {
            let meta: serde_json::Value = m.meta()?;
            out.send_with_blob(&meta, m.blob().len(), |buf| buf.copy_from_slice(m.blob()))?;
            count += 1;
            if count >= self.p.after {
                self.crash();
            }
        }
        anyhow::bail!(
            "input ended after {count} messages, before the crash at {}",
            self.p.after
        )
    }
}

/// `test.held_reader`.
#[derive(Debug)]
pub struct HeldReader {
    p: SinkParams,
}

impl Stage for HeldReader {
    type Params = SinkParams;

    fn new(p: SinkParams, _config: &NodeConfig) -> anyhow::Result<Self> {
        Ok(HeldReader { p })
    }

    fn run(&mut self, ctx: &mut StageContext) -> anyhow::Result<()> {
        let mut held = ctx.held("frames");
        let mut events = ctx.events(&["frames"])?;
        let mut result = SinkResult {
            expected: self.p.expect,
            ..Default::default()
        };
        let mut most = 0;
        // Each frame's pixels as first received, to compare what comes back with.
        let mut first = std::collections::BTreeMap::new();
        while let Some(event) = events.recv()? {
            if let crate::Event::Input { message, .. } = event {
                first.insert(message.key(), checksum(message.blob()));
                held.insert(message);
                most = most.max(held.count());
            }
        }
        drop(events);
        result.received = held.seen() as u64;
        let (apparent, resident) = crate::iox::shm_usage(&ctx.config().iceoryx_prefix);
        result.shm_apparent_bytes = Some(apparent);
        result.shm_resident_bytes = Some(resident);
        let n = self.p.expect;
        let mut scratch = Vec::new();
        for k in 0..n {
            let index = scrambled(k, n);
            match held.fetch(index)? {
                Some(m) => {
                    if m.key() != index || first.get(&index) != Some(&checksum(m.blob())) {
                        result.errors.push(format!(
                            "frame {index} came back as key {} with other pixels",
                            m.key()
                        ));
                    }
                    // A test.source frame also carries its pattern's checksum.
                    if let Ok(meta) = m.meta::<TestFrame>() {
                        result
                            .errors
                            .extend(check_frame(&meta, m.blob(), None, &mut scratch));
                    }
                }
                None => result
                    .errors
                    .push(format!("frame {index} cannot be fetched")),
            }
            most = most.max(held.count());
        }
        result.peak_held = Some(most as u64);
        result.fetched = Some(held.fetched());
        if result.received != n {
            result
                .errors
                .push(format!("saw {} frames, expected {n}", result.received));
        }
        finish_result(ctx, result)
    }
}

/// `test.store_reader`.
#[derive(Debug)]
pub struct StoreReader {
    p: SinkParams,
}

impl Stage for StoreReader {
    type Params = SinkParams;

    fn new(p: SinkParams, _config: &NodeConfig) -> anyhow::Result<Self> {
        Ok(StoreReader { p })
    }

    fn run(&mut self, ctx: &mut StageContext) -> anyhow::Result<()> {
        let mut store = ctx.frame_store_reader("frames")?;
        let mut result = SinkResult {
            expected: self.p.expect,
            ..Default::default()
        };
        let held = store.fill()?;
        result.received = held as u64;
        let (apparent, resident) = crate::iox::shm_usage(&ctx.config().iceoryx_prefix);
        result.shm_apparent_bytes = Some(apparent);
        result.shm_resident_bytes = Some(resident);
        // Random access: a fixed permutation of the indices, every frame checked in place.
        let n = self.p.expect;
        let mut scratch = Vec::new();
        for k in 0..n {
            let index = scrambled(k, n);
            match store.get(index)? {
                Some(m) => {
                    let meta: TestFrame = m.meta()?;
                    if meta.frame.index != index {
                        result.errors.push(format!(
                            "store returned frame {} for index {index}",
                            meta.frame.index
                        ));
                    }
                    result
                        .errors
                        .extend(check_frame(&meta, m.blob(), None, &mut scratch));
                }
                None => result
                    .errors
                    .push(format!("frame {index} missing from the store")),
            }
        }
        if result.received != n {
            result
                .errors
                .push(format!("held {} frames, expected {n}", result.received));
        }
        finish_result(ctx, result)
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScoreServerParams {
    #[serde(default = "d64")]
    pub width: u32,
    #[serde(default = "d48")]
    pub height: u32,
}

fn d64() -> u32 {
    64
}
fn d48() -> u32 {
    48
}

/// Request of the score test service.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct ScoreRequest {
    pub index: u64,
}

/// Response of the score test service; the frame's pixels follow as the blob.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct ScoreResponse {
    pub index: u64,
    pub checksum: u64,
}

/// `test.score_server`.
#[derive(Debug)]
pub struct ScoreServer {
    p: ScoreServerParams,
}

impl Stage for ScoreServer {
    type Params = ScoreServerParams;

    fn new(p: ScoreServerParams, _config: &NodeConfig) -> anyhow::Result<Self> {
        Ok(ScoreServer { p })
    }

    fn run(&mut self, ctx: &mut StageContext) -> anyhow::Result<()> {
        let mut server = ctx.server("score")?;
        let n = self.p.width as usize * self.p.height as usize * 3;
        let mut pixels = vec![0u8; n];
        while let Some(request) = server.recv()? {
            let ScoreRequest { index } = request.meta()?;
            fill_pattern(index, &mut pixels);
            let response = ScoreResponse {
                index,
                checksum: checksum(&pixels),
            };
            request.respond_with_blob(&response, n, |buf| buf.copy_from_slice(&pixels))?;
        }
        Ok(())
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScoreClientParams {
    #[serde(default = "d50")]
    pub calls: u64,
    /// Connected but idle this long before the first call.
    #[serde(default)]
    pub delay_ms: u64,
}

fn d50() -> u64 {
    50
}

/// `test.score_client`.
#[derive(Debug)]
pub struct ScoreClient {
    p: ScoreClientParams,
}

impl Stage for ScoreClient {
    type Params = ScoreClientParams;

    fn new(p: ScoreClientParams, _config: &NodeConfig) -> anyhow::Result<Self> {
        Ok(ScoreClient { p })
    }

    fn run(&mut self, ctx: &mut StageContext) -> anyhow::Result<()> {
        let mut client = ctx.client("score")?;
        // Idle as a stage waiting on its inputs is: a stop request ends the wait.
        let until = std::time::Instant::now() + std::time::Duration::from_millis(self.p.delay_ms);
        while std::time::Instant::now() < until {
            if ctx.should_stop() {
                return Err(crate::TransportError::Stopped.into());
            }
            std::thread::sleep(std::time::Duration::from_millis(10));
        }
        let mut result = SinkResult {
            expected: self.p.calls,
            ..Default::default()
        };
        for k in 0..self.p.calls {
            let index = (k * 37) % 1000;
            let response = client.call(&ScoreRequest { index })?;
            let meta: ScoreResponse = response.meta()?;
            if meta.index != index || checksum(response.blob()) != meta.checksum {
                result
                    .errors
                    .push(format!("bad answer for index {index}: {meta:?}"));
            }
            let mut expected = vec![0u8; response.blob().len()];
            fill_pattern(index, &mut expected);
            if expected.as_slice() != response.blob() {
                result
                    .errors
                    .push(format!("pixels of index {index} differ"));
            }
            result.received += 1;
        }
        finish_result(ctx, result)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pattern_differs_between_frames_and_checksum_sees_it() {
        let mut a = vec![0u8; 999];
        let mut b = vec![0u8; 999];
        fill_pattern(1, &mut a);
        fill_pattern(2, &mut b);
        assert_ne!(a, b);
        assert_ne!(checksum(&a), checksum(&b));
        let before = checksum(&a);
        a[500] ^= 1;
        assert_ne!(before, checksum(&a));
    }

    #[test]
    fn descriptors_match_entries() {
        let kinds: Vec<&str> = test_entries().iter().map(|e| e.kind).collect();
        let described: Vec<&str> = TEST_DESCRIPTORS.iter().map(|d| d.kind).collect();
        assert_eq!(kinds, described);
        assert!(TEST_DESCRIPTORS.iter().all(|d| d.binary == TEST_BINARY));
    }

    #[test]
    fn declared_defaults_decode() {
        // Every declared default must be accepted by the typed params struct.
        for d in TEST_DESCRIPTORS {
            let mut obj = serde_json::Map::new();
            for p in d.params {
                let lit = p.default.unwrap_or("0");
                let v: toml::Value = toml::from_str(&format!("v = {lit}"))
                    .map(|t: toml::Table| t["v"].clone())
                    .unwrap();
                obj.insert(p.name.to_string(), serde_json::to_value(v).unwrap());
            }
            let v = serde_json::Value::Object(obj);
            let ok = match d.kind {
                "test.source" => crate::decode_params::<SourceParams>("n", d.kind, &v).is_ok(),
                "test.passthrough" => crate::decode_params::<NoParams>("n", d.kind, &v).is_ok(),
                "test.checksum_sink" | "test.store_reader" | "test.held_reader" => {
                    crate::decode_params::<SinkParams>("n", d.kind, &v).is_ok()
                }
                "test.crash" => crate::decode_params::<CrashParams>("n", d.kind, &v).is_ok(),
                "test.score_server" => {
                    crate::decode_params::<ScoreServerParams>("n", d.kind, &v).is_ok()
                }
                "test.score_client" => {
                    crate::decode_params::<ScoreClientParams>("n", d.kind, &v).is_ok()
                }
                other => panic!("undescribed kind {other}"),
            };
            assert!(ok, "defaults of {} do not decode", d.kind);
        }
    }
}
