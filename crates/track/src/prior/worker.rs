//! A pair prior served by a long-lived subprocess (`--prior worker:COMMAND`),
//! asked for exactly the pairs the tracker needs, when it needs them: the
//! way to run a network (DUSt3R, MASt3R, ...) online, on the tracker's own
//! crops, which offline precomputation cannot know ahead when masks are
//! propagated.
//!
//! # Protocol `gsgtrack-prior/1`
//!
//! The command runs under `sh -c`; its stdout carries the protocol only
//! (logs go to stderr, which the tracker forwards, prefixed `worker:`).
//! Every message is one JSON line followed by `.npy` arrays (version 1.0
//! format, C order, little-endian), back to back.
//!
//! 1. The worker starts by writing `{"protocol": "gsgtrack-prior/1",
//!    "name": "..."}`.
//! 2. Per pair, the tracker writes `{"pair": [U, V], "views": [VIEW_U,
//!    VIEW_V]}`, each view `{"frame": I, "width": W, "height": H, "K":
//!    [fx, 0, cx, 0, fy, cy, 0, 0, 1], "crop": [x0, y0, scale]}` (the crop's
//!    top-left corner in the full image and its image-pixels-per-crop-pixel
//!    scale, `docs/ARCHITECTURE.md` step 1), then four arrays: `rgb_u`
//!    (`H x W x 3` uint8), `mask_u` (`H x W` bool), `rgb_v`, `mask_v`.
//!    `U == V` asks for the single-image prediction.
//! 3. The worker answers `{"pair": [U, V], "ok": true}` and four arrays:
//!    `pts_u`, `pts_v` (`H x W x 3`, float32 or float64: both views' points
//!    in view U's camera frame, up to scale) and `conf_u`, `conf_v`
//!    (`H x W`, confidences >= 1), or `{"pair": [U, V], "ok": false,
//!    "error": "..."}` and no arrays.
//! 4. The tracker closes the worker's stdin when it is done; the worker
//!    exits. One still running a second later is killed.
//!
//! The command runs through `sh -c` in its own process group (on Unix),
//! and a worker that must be stopped is stopped as a group, so a program
//! that the shell started does not outlive the run. The group also means
//! that a terminal's Ctrl-C reaches the tracker, not the worker; the
//! worker sees its stdin close when the tracker exits.
//!
//! A worker that exits, answers late (`timeout`), answers another pair or
//! sends malformed data fails the run with an error naming the pair and
//! the worker's last stderr lines; the run's last checkpoint stays, so
//! `--resume` goes on once the worker is fixed. `scripts/replay_worker.py`
//! is a minimal worker (it answers from recorded replies, see
//! [`encode_reply`]); `scripts/dust3r_worker.py` serves the official
//! DUSt3R.

use std::collections::VecDeque;
use std::io::{BufRead, BufReader, Read, Write};
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::mpsc::{Receiver, RecvTimeoutError, channel};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use super::file::{NpyArray, parse_npy};
use super::{PairPrediction, PairPrior};
use crate::TrackError;
use crate::frame::View;

/// The protocol's name and version, as the worker's greeting states it.
pub const WORKER_PROTOCOL: &str = "gsgtrack-prior/1";

/// The largest array a worker may send (elements): a 4096 x 4096 x 3
/// pointmap. Larger shapes are refused before anything is allocated.
const MAX_ELEMENTS: usize = 4096 * 4096 * 3;

/// How many of the worker's stderr lines an error quotes.
const STDERR_TAIL: usize = 12;

/// One `.npy` array's bytes (format 1.0).
pub fn npy_bytes(descr: &str, shape: &[usize], data: &[u8]) -> Vec<u8> {
    let dims: Vec<String> = shape.iter().map(|d| d.to_string()).collect();
    let shape = if dims.len() == 1 {
        format!("({},)", dims[0])
    } else {
        format!("({})", dims.join(", "))
    };
    let mut header = format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': {shape}, }}");
    // Magic (6) + version (2) + length (2) + header + '\n', a multiple of 64.
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut out = Vec::with_capacity(10 + header.len() + data.len());
    out.extend_from_slice(b"\x93NUMPY\x01\x00");
    out.extend_from_slice(&(header.len() as u16).to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    out.extend_from_slice(data);
    out
}

fn f32_npy(shape: &[usize], values: impl Iterator<Item = f32>) -> Vec<u8> {
    let data: Vec<u8> = values.flat_map(f32::to_le_bytes).collect();
    npy_bytes("<f4", shape, &data)
}

/// A reply message in the protocol's wire form for `prediction` of the
/// pair `(u, v)` (views `h x w` each): the JSON line and the four float32
/// arrays. Recorded replies make a worker that repeats a prior exactly
/// (`scripts/replay_worker.py`, the protocol test).
pub fn encode_reply(
    pair: (usize, usize),
    size_u: (usize, usize),
    size_v: (usize, usize),
    prediction: &PairPrediction,
) -> Vec<u8> {
    let mut out = format!("{{\"pair\": [{}, {}], \"ok\": true}}\n", pair.0, pair.1).into_bytes();
    let ((wu, hu), (wv, hv)) = (size_u, size_v);
    out.extend(f32_npy(
        &[hu, wu, 3],
        prediction.points_u.iter().flatten().copied(),
    ));
    out.extend(f32_npy(
        &[hv, wv, 3],
        prediction.points_v.iter().flatten().copied(),
    ));
    out.extend(f32_npy(&[hu, wu], prediction.confidence_u.iter().copied()));
    out.extend(f32_npy(&[hv, wv], prediction.confidence_v.iter().copied()));
    out
}

/// Reads one `.npy` array from a stream: the header first, so a shape past
/// [`MAX_ELEMENTS`] is refused before its data is read.
fn read_npy(r: &mut impl Read, what: &str) -> Result<NpyArray, String> {
    let mut head = [0u8; 10];
    r.read_exact(&mut head)
        .map_err(|e| format!("{what}: cannot read an .npy header ({e})"))?;
    if &head[..6] != b"\x93NUMPY" {
        return Err(format!("{what}: not an .npy array"));
    }
    let (mut bytes, header_len) = match head[6] {
        1 => (
            head.to_vec(),
            usize::from(u16::from_le_bytes([head[8], head[9]])),
        ),
        2 | 3 => {
            let mut more = [0u8; 2];
            r.read_exact(&mut more)
                .map_err(|e| format!("{what}: {e}"))?;
            let n = u32::from_le_bytes([head[8], head[9], more[0], more[1]]) as usize;
            let mut b = head.to_vec();
            b.extend(more);
            (b, n)
        }
        v => return Err(format!("{what}: unsupported .npy version {v}")),
    };
    if header_len > 1 << 16 {
        return Err(format!("{what}: an .npy header of {header_len} bytes"));
    }
    let mut header = vec![0u8; header_len];
    r.read_exact(&mut header)
        .map_err(|e| format!("{what}: {e}"))?;
    let text = String::from_utf8_lossy(&header).into_owned();
    bytes.extend(header);
    // The data size, from the header's dtype and shape (parse_npy checks
    // the rest once the bytes are in).
    let item = if text.contains("'<f4'") {
        4
    } else if text.contains("'<f8'") {
        8
    } else if text.contains("'|u1'") || text.contains("'|b1'") {
        1
    } else {
        return Err(format!(
            "{what}: dtype in '{}' (expected <f4, <f8, |u1 or |b1)",
            text.trim()
        ));
    };
    let shape: Vec<usize> = text
        .split("'shape':")
        .nth(1)
        .and_then(|s| s.split('(').nth(1))
        .and_then(|s| s.split(')').next())
        .map(|s| {
            s.split(',')
                .map(str::trim)
                .filter(|d| !d.is_empty())
                .map(|d| d.parse().unwrap_or(usize::MAX))
                .collect()
        })
        .ok_or_else(|| format!("{what}: no shape in the .npy header"))?;
    let n = shape
        .iter()
        .try_fold(1usize, |a, &d| a.checked_mul(d))
        .filter(|&n| n <= MAX_ELEMENTS)
        .ok_or_else(|| format!("{what}: shape {shape:?} is too large"))?;
    let mut data = vec![0u8; n * item];
    r.read_exact(&mut data)
        .map_err(|e| format!("{what}: {} bytes of data expected ({e})", n * item))?;
    bytes.extend(data);
    parse_npy(&bytes, what)
}

/// What the reader thread passes on: a JSON line and the arrays after it.
type Message = Result<(serde_json::Value, Vec<NpyArray>), String>;

/// The reader thread: the greeting, then replies (four arrays after an
/// `ok: true` line), until the stream ends or breaks.
fn read_messages(out: impl Read, tx: std::sync::mpsc::Sender<Message>) {
    let mut r = BufReader::new(out);
    let mut first = true;
    loop {
        let msg = read_message(&mut r, first);
        first = false;
        let stop = msg.is_err();
        if tx.send(msg).is_err() || stop {
            return;
        }
    }
}

/// One message from the worker's output: a JSON line, and after a reply
/// with `ok: true` (not the greeting) its four arrays.
fn read_message(r: &mut impl BufRead, greeting: bool) -> Message {
    let mut line = String::new();
    match r.read_line(&mut line) {
        Ok(0) => Err("the worker closed its output (exited?)".to_string()),
        Err(e) => Err(format!("cannot read the worker's output: {e}")),
        Ok(_) => match serde_json::from_str::<serde_json::Value>(line.trim()) {
            Err(_) => Err(format!(
                "expected a JSON line, the worker wrote '{}' (its stdout must carry the protocol only; log to stderr)",
                line.trim().chars().take(200).collect::<String>()
            )),
            Ok(v) if !greeting && v["ok"] == serde_json::Value::Bool(true) => {
                let names = ["pts_u", "pts_v", "conf_u", "conf_v"];
                names
                    .iter()
                    .map(|n| read_npy(r, n))
                    .collect::<Result<Vec<_>, _>>()
                    .map(|a| (v, a))
            }
            Ok(v) => Ok((v, Vec::new())),
        },
    }
}

/// Decodes one reply message from its bytes, as the tracker reads it from
/// a worker's output (the JSON line and, after `ok: true`, the four
/// arrays): the entry point of the fuzz target `worker_reply`.
pub fn decode_reply(bytes: &[u8]) -> Result<(serde_json::Value, Vec<NpyArray>), String> {
    read_message(&mut std::io::Cursor::new(bytes), false)
}

/// A [`PairPrior`] served by a subprocess speaking `gsgtrack-prior/1` (see
/// the module docs).
pub struct WorkerPrior {
    command: String,
    name: String,
    child: Child,
    stdin: Option<ChildStdin>,
    replies: Receiver<Message>,
    stderr: Arc<Mutex<VecDeque<String>>>,
    timeout: Duration,
    /// Set once the worker failed: later calls repeat it.
    failed: Option<String>,
}

impl WorkerPrior {
    /// Starts `command` (through `sh -c`) and waits up to `timeout` for its
    /// greeting.
    pub fn spawn(command: &str, timeout: Duration) -> Result<Self, TrackError> {
        let mut cmd = Command::new("sh");
        cmd.arg("-c")
            .arg(command)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped());
        // Its own process group, so that stopping the worker also stops
        // the programs that `sh -c` started (see `stop`).
        #[cfg(unix)]
        std::os::unix::process::CommandExt::process_group(&mut cmd, 0);
        let mut child = cmd
            .spawn()
            .map_err(|e| TrackError::Prior(format!("cannot start the worker `{command}`: {e}")))?;
        let (Some(stdin), Some(stdout), Some(stderr)) =
            (child.stdin.take(), child.stdout.take(), child.stderr.take())
        else {
            return Err(TrackError::Prior("the worker's pipes are missing".into()));
        };
        let tail = Arc::new(Mutex::new(VecDeque::new()));
        let keep = Arc::clone(&tail);
        std::thread::spawn(move || {
            for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                eprintln!("worker: {line}");
                if let Ok(mut t) = keep.lock() {
                    if t.len() == STDERR_TAIL {
                        t.pop_front();
                    }
                    t.push_back(line);
                }
            }
        });
        let (tx, rx) = channel();
        std::thread::spawn(move || read_messages(stdout, tx));
        let mut w = Self {
            command: command.to_string(),
            name: String::new(),
            child,
            stdin: Some(stdin),
            replies: rx,
            stderr: tail,
            timeout,
            failed: None,
        };
        let greeting = w.receive("its greeting")?.0;
        if greeting["protocol"] != WORKER_PROTOCOL {
            return Err(w.fail(
                "its greeting",
                format!("expected {{\"protocol\": \"{WORKER_PROTOCOL}\", ...}}, got {greeting}"),
            ));
        }
        w.name = greeting["name"].as_str().unwrap_or("unnamed").to_string();
        Ok(w)
    }

    /// The next message, or the failure (timeout, exit, malformed) as an
    /// error naming `what` was awaited.
    fn receive(&mut self, what: &str) -> Result<(serde_json::Value, Vec<NpyArray>), TrackError> {
        match self.replies.recv_timeout(self.timeout) {
            Ok(Ok(m)) => Ok(m),
            Ok(Err(e)) => Err(self.fail(what, e)),
            Err(RecvTimeoutError::Timeout) => {
                self.stop();
                Err(self.fail(
                    what,
                    format!(
                        "no answer within {:.0} s (the worker was stopped)",
                        self.timeout.as_secs_f64()
                    ),
                ))
            }
            Err(RecvTimeoutError::Disconnected) => {
                Err(self.fail(what, "the worker's output reader stopped".into()))
            }
        }
    }

    /// Kills the worker: on Unix its whole process group (`sh` and what it
    /// started; killing `sh` alone would leave a hung program behind),
    /// elsewhere the shell.
    fn stop(&mut self) {
        #[cfg(unix)]
        {
            // std has no killpg; the POSIX `kill` utility signals a group
            // given as a negative id.
            let _ = Command::new("kill")
                .args(["-KILL", "--", &format!("-{}", self.child.id())])
                .stdin(Stdio::null())
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .status();
        }
        let _ = self.child.kill();
    }

    /// Records the failure (later calls repeat it) and builds its error,
    /// with the worker's exit status and last stderr lines.
    fn fail(&mut self, what: &str, message: String) -> TrackError {
        // Give an exiting worker a moment, so its status and last words
        // are in.
        std::thread::sleep(Duration::from_millis(50));
        let status = match self.child.try_wait() {
            Ok(Some(s)) => format!("; it exited with {s}"),
            _ => String::new(),
        };
        let tail: Vec<String> = self
            .stderr
            .lock()
            .map(|t| t.iter().cloned().collect())
            .unwrap_or_default();
        let tail = if tail.is_empty() {
            String::new()
        } else {
            format!("; its last stderr lines:\n  {}", tail.join("\n  "))
        };
        let m = format!("worker `{}`, {what}: {message}{status}{tail}", self.command);
        self.failed = Some(m.clone());
        TrackError::Prior(m)
    }

    fn request(u: &View, v: &View) -> Vec<u8> {
        let view = |x: &View| {
            let k = &x.intrinsics;
            serde_json::json!({
                "frame": x.frame,
                "width": x.width(),
                "height": x.height(),
                "K": [k.fx, 0.0, k.cx, 0.0, k.fy, k.cy, 0.0, 0.0, 1.0],
                "crop": [x.crop.x0, x.crop.y0, x.crop.scale],
            })
        };
        let head = serde_json::json!({"pair": [u.frame, v.frame], "views": [view(u), view(v)]});
        let mut out = format!("{head}\n").into_bytes();
        for x in [u, v] {
            let (w, h) = (x.width(), x.height());
            let rgb: Vec<u8> = x
                .rgb
                .iter()
                .map(|c| (c.clamp(0.0, 1.0) * 255.0).round() as u8)
                .collect();
            out.extend(npy_bytes("|u1", &[h, w, 3], &rgb));
            let mask: Vec<u8> = x.mask.iter().map(|&m| u8::from(m)).collect();
            out.extend(npy_bytes("|b1", &[h, w], &mask));
        }
        out
    }
}

impl PairPrior for WorkerPrior {
    fn name(&self) -> String {
        format!("worker:{} ({})", self.command, self.name)
    }

    fn infer(&mut self, u: &View, v: &View) -> Result<PairPrediction, TrackError> {
        if let Some(m) = &self.failed {
            return Err(TrackError::Prior(m.clone()));
        }
        let what = format!("pair ({}, {})", u.frame, v.frame);
        let sent = self
            .stdin
            .as_mut()
            .map(|s| s.write_all(&Self::request(u, v)).and_then(|()| s.flush()));
        if let Some(Err(e)) = sent {
            return Err(self.fail(&what, format!("cannot write the request: {e}")));
        }
        let (head, arrays) = self.receive(&what)?;
        if head["pair"] != serde_json::json!([u.frame, v.frame]) {
            return Err(self.fail(&what, format!("the reply is for another pair: {head}")));
        }
        if head["ok"] != serde_json::Value::Bool(true) {
            let e = head["error"]
                .as_str()
                .unwrap_or("no reason given")
                .to_string();
            return Err(self.fail(&what, format!("the worker could not predict it: {e}")));
        }
        let shapes = [
            vec![u.height(), u.width(), 3],
            vec![v.height(), v.width(), 3],
            vec![u.height(), u.width()],
            vec![v.height(), v.width()],
        ];
        let names = ["pts_u", "pts_v", "conf_u", "conf_v"];
        for ((a, want), name) in arrays.iter().zip(&shapes).zip(names) {
            if &a.shape != want {
                return Err(self.fail(
                    &what,
                    format!("'{name}' has shape {:?}, expected {want:?}", a.shape),
                ));
            }
        }
        let points = |a: &NpyArray| -> Vec<[f32; 3]> {
            a.data
                .chunks_exact(3)
                .map(|c| [c[0] as f32, c[1] as f32, c[2] as f32])
                .collect()
        };
        let conf = |a: &NpyArray| -> Vec<f32> { a.data.iter().map(|&c| c as f32).collect() };
        Ok(PairPrediction {
            points_u: points(&arrays[0]),
            points_v: points(&arrays[1]),
            confidence_u: conf(&arrays[2]),
            confidence_v: conf(&arrays[3]),
        })
    }
}

/// Serves `prior` over the protocol, as a worker does: the greeting (with
/// `name`), then one reply per request read from `input`, until it ends.
/// A request the prior cannot answer gets `ok: false` with the reason
/// (the tracker then stops, naming the pair); a malformed request ends
/// the loop with an error. `gsgtrack serve-prior` serves the simulated
/// prior this way, so the real-data path (video, propagated masks, a
/// worker) runs end to end on synthetic sequences. Images arrive as 8-bit
/// RGB, so a prior that reads the colours sees them quantised.
pub fn serve(
    prior: &mut dyn PairPrior,
    name: &str,
    input: impl Read,
    mut output: impl Write,
) -> Result<usize, TrackError> {
    let io = |e: std::io::Error| TrackError::Prior(format!("serve: {e}"));
    let greeting = serde_json::json!({"protocol": WORKER_PROTOCOL, "name": name});
    writeln!(output, "{greeting}").map_err(io)?;
    output.flush().map_err(io)?;
    let mut r = BufReader::new(input);
    let mut served = 0;
    loop {
        let mut line = String::new();
        if r.read_line(&mut line).map_err(io)? == 0 {
            return Ok(served);
        }
        let bad = |m: String| TrackError::Prior(format!("serve: request {}: {m}", served + 1));
        let head: serde_json::Value =
            serde_json::from_str(line.trim()).map_err(|e| bad(format!("not JSON ({e})")))?;
        let mut views = Vec::with_capacity(2);
        for (k, tag) in ["u", "v"].iter().enumerate() {
            views.push(request_view(&head["views"][k], tag, &mut r).map_err(&bad)?);
        }
        let (u, v) = (&views[0], &views[1]);
        let reply = match prior.infer(u, v) {
            Ok(p) => encode_reply(
                (u.frame, v.frame),
                (u.width(), u.height()),
                (v.width(), v.height()),
                &p,
            ),
            Err(e) => {
                let msg = serde_json::json!({"pair": [u.frame, v.frame], "ok": false, "error": e.to_string()});
                format!("{msg}\n").into_bytes()
            }
        };
        output.write_all(&reply).map_err(io)?;
        output.flush().map_err(io)?;
        served += 1;
    }
}

/// One view of a request: its JSON description and its two arrays.
fn request_view(j: &serde_json::Value, tag: &str, r: &mut impl Read) -> Result<View, String> {
    let num = |key: &str| {
        j[key]
            .as_f64()
            .ok_or_else(|| format!("view {tag} has no '{key}'"))
    };
    let arr = |key: &str, n: usize| -> Result<Vec<f64>, String> {
        let a: Vec<f64> = j[key]
            .as_array()
            .map(|a| a.iter().filter_map(serde_json::Value::as_f64).collect())
            .unwrap_or_default();
        if a.len() == n {
            Ok(a)
        } else {
            Err(format!("view {tag}: '{key}' needs {n} numbers"))
        }
    };
    let (w, h) = (num("width")? as usize, num("height")? as usize);
    let (kk, crop) = (arr("K", 9)?, arr("crop", 3)?);
    let rgb = read_npy(r, &format!("rgb_{tag}"))?;
    let mask = read_npy(r, &format!("mask_{tag}"))?;
    if rgb.shape != [h, w, 3] || mask.shape != [h, w] {
        return Err(format!(
            "view {tag}: rgb {:?} and mask {:?} for a {w} x {h} view",
            rgb.shape, mask.shape
        ));
    }
    Ok(View {
        frame: num("frame")? as usize,
        crop: crate::crop::Crop {
            x0: crop[0],
            y0: crop[1],
            scale: crop[2],
            width: w,
            height: h,
        },
        intrinsics: gsgtrack_structure::Pinhole::new(kk[0], kk[4], kk[2], kk[5]),
        rgb: rgb.data.iter().map(|&c| c as f32 / 255.0).collect(),
        mask: mask.data.iter().map(|&m| m != 0.0).collect(),
        occluder: None,
    })
}

impl Drop for WorkerPrior {
    fn drop(&mut self) {
        // Closing stdin asks the worker to exit; one that does not is
        // stopped after a grace period.
        drop(self.stdin.take());
        for _ in 0..50 {
            if matches!(self.child.try_wait(), Ok(Some(_))) {
                return;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        self.stop();
        let _ = self.child.wait();
    }
}
