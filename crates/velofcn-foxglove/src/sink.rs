//! The channels of a frame, and their two sinks: an MCAP file and the WebSocket server.

use std::fs::{File, OpenOptions};
use std::io::BufWriter;
use std::net::SocketAddr;
use std::path::Path;
use std::sync::Arc;

use foxglove::messages::{FrameTransforms, PointCloud, SceneUpdate};
use foxglove::{
    Channel, Context, McapCompression, McapWriteOptions, McapWriterHandle, PartialMetadata,
    RawChannel, Schema, WebSocketServer, WebSocketServerHandle,
};

use crate::encode::{ClockMap, FrameEncoder, FrameView, Latency};
use crate::{
    FoxgloveError, LATENCY_SCHEMA, TOPIC_DETECTIONS, TOPIC_LATENCY, TOPIC_POINTS, TOPIC_TRACKS,
    TOPIC_TRANSFORMS,
};

/// The five channels of a frame on one Foxglove context (see the crate's table), and the encoder that fills
/// them.
pub struct Channels {
    transforms: Channel<FrameTransforms>,
    points: Channel<PointCloud>,
    detections: Channel<SceneUpdate>,
    tracks: Channel<SceneUpdate>,
    latency: Arc<RawChannel>,
    encoder: FrameEncoder,
    json: Vec<u8>,
}

impl Channels {
    /// Creates the channels on `ctx`.
    pub fn new(ctx: &Arc<Context>) -> Result<Self, FoxgloveError> {
        let latency = ctx
            .channel_builder(TOPIC_LATENCY)
            .message_encoding("json")
            .schema(Schema::new(
                LATENCY_SCHEMA,
                "jsonschema",
                Latency::SCHEMA.as_bytes(),
            ))
            .build_raw()
            .map_err(|source| FoxgloveError::Sdk {
                what: format!("cannot create the channel {TOPIC_LATENCY}"),
                source,
            })?;
        Ok(Self {
            transforms: ctx.channel_builder(TOPIC_TRANSFORMS).build(),
            points: ctx.channel_builder(TOPIC_POINTS).build(),
            detections: ctx.channel_builder(TOPIC_DETECTIONS).build(),
            tracks: ctx.channel_builder(TOPIC_TRACKS).build(),
            latency,
            encoder: FrameEncoder::new(),
            json: Vec::with_capacity(1024),
        })
    }

    /// Whether any sink (the MCAP file, a WebSocket client subscribed) takes any channel.
    pub fn has_sinks(&self) -> bool {
        self.transforms.has_sinks()
            || self.points.has_sinks()
            || self.detections.has_sinks()
            || self.tracks.has_sinks()
            || self.latency.has_sinks()
    }

    /// Logs `frame` on every channel that has a sink, in the order of [`crate::TOPICS`], each message stamped
    /// (message timestamp and log time) with the frame's time on the Unix clock (`clock`). Messages of channels
    /// without a sink are not even built.
    pub fn log(&mut self, frame: &FrameView<'_>, clock: &ClockMap) {
        let t = clock.frame_time_ns(frame.header);
        let meta = PartialMetadata::with_log_time(t);
        if self.transforms.has_sinks() {
            self.transforms
                .log_with_meta(&self.encoder.transforms(t), meta);
        }
        if self.points.has_sinks() {
            let cloud = self.encoder.point_cloud(&frame.points, t);
            self.points.log_with_meta(&cloud, meta);
        }
        if self.detections.has_sinks() {
            self.detections
                .log_with_meta(&self.encoder.detection_scene(frame, t), meta);
        }
        if self.tracks.has_sinks() {
            self.tracks
                .log_with_meta(&self.encoder.track_scene(frame, t), meta);
        }
        if self.latency.has_sinks() {
            self.json.clear();
            // Serializing plain numbers into a Vec cannot fail.
            if serde_json::to_writer(&mut self.json, &Latency::of(frame)).is_ok() {
                self.latency.log_with_meta(&self.json, meta);
            }
        }
    }
}

/// Checks that `path` can take a new recording, without creating it: its folder exists and is a folder, and
/// `path` is not a directory, nor (unless `overwrite`) an existing file. The error names the path and says
/// which.
pub fn check_output_path(path: &Path, overwrite: bool) -> Result<(), FoxgloveError> {
    let err = |reason: String| FoxgloveError::OutputPath {
        path: path.display().to_string(),
        reason,
    };
    if path.as_os_str().is_empty() {
        return Err(err("empty output path".into()));
    }
    let parent = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    match std::fs::metadata(parent) {
        Err(_) => return Err(err(format!("folder {} does not exist", parent.display()))),
        Ok(m) if !m.is_dir() => {
            return Err(err(format!("{} is not a folder", parent.display())));
        }
        Ok(_) => {}
    }
    match std::fs::metadata(path) {
        Ok(m) if m.is_dir() => Err(err("is a directory, not a file".into())),
        Ok(_) if !overwrite => Err(err("already exists (--force overwrites it)".into())),
        _ => Ok(()),
    }
}

/// An MCAP recording of frames: a Foxglove context with its own [`Channels`] and an MCAP writer (zstd chunks)
/// as its only sink.
pub struct Recorder {
    channels: Channels,
    handle: Option<McapWriterHandle<BufWriter<File>>>,
    frames: u64,
    _ctx: Arc<Context>,
}

impl Recorder {
    /// Creates `path` (after [`check_output_path`]; `overwrite` replaces an existing file) and starts the MCAP
    /// file: header and channels are written before any frame.
    pub fn create(path: &Path, overwrite: bool) -> Result<Self, FoxgloveError> {
        check_output_path(path, overwrite)?;
        let mut open = OpenOptions::new();
        open.write(true);
        if overwrite {
            open.create(true).truncate(true);
        } else {
            open.create_new(true);
        }
        let file = open.open(path).map_err(|source| FoxgloveError::Create {
            path: path.display().to_string(),
            source,
        })?;
        let ctx = Context::new();
        let options = McapWriteOptions::default().compression(Some(McapCompression::Zstd));
        let handle = ctx
            .mcap_writer_with_options(options)
            .create(BufWriter::new(file))
            .map_err(|source| FoxgloveError::Sdk {
                what: format!("{}: cannot start the MCAP writer", path.display()),
                source,
            })?;
        let channels = Channels::new(&ctx)?;
        Ok(Self {
            channels,
            handle: Some(handle),
            frames: 0,
            _ctx: ctx,
        })
    }

    /// Writes one frame.
    pub fn write(&mut self, frame: &FrameView<'_>, clock: &ClockMap) {
        self.channels.log(frame, clock);
        self.frames += 1;
    }

    /// Frames written so far.
    pub fn frames(&self) -> u64 {
        self.frames
    }

    /// Finishes the file (chunk, summary and footer) and closes it; returns the frames written.
    pub fn finish(mut self) -> Result<u64, FoxgloveError> {
        if let Some(h) = self.handle.take() {
            h.close().map_err(|source| FoxgloveError::Sdk {
                what: "cannot finish the MCAP file".into(),
                source,
            })?;
        }
        Ok(self.frames)
    }
}

/// The live view: the Foxglove SDK's WebSocket server (subprotocols `foxglove.sdk.v1` and `v1.1`) on a
/// context of its own, with the same [`Channels`] as a recording. Clients subscribe to the channels they
/// want; frames nobody subscribed to are not encoded.
pub struct LiveView {
    channels: Channels,
    server: Option<WebSocketServerHandle>,
    addr: SocketAddr,
    _ctx: Arc<Context>,
}

impl LiveView {
    /// Starts the server on `addr` (port 0: any free port, see [`LiveView::addr`]). It runs on the SDK's own
    /// tokio runtime; this call blocks only until the socket is bound.
    pub fn start(addr: SocketAddr) -> Result<Self, FoxgloveError> {
        let ctx = Context::new();
        let channels = Channels::new(&ctx)?;
        let server = WebSocketServer::new()
            .name("velofcn")
            .bind(addr.ip().to_string(), addr.port())
            .context(&ctx)
            .start_blocking()
            .map_err(|source| FoxgloveError::Serve { addr, source })?;
        let addr = SocketAddr::new(addr.ip(), server.port());
        Ok(Self {
            channels,
            server: Some(server),
            addr,
            _ctx: ctx,
        })
    }

    /// The address served (with the port bound).
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// The `ws://` URL to open in Foxglove.
    pub fn url(&self) -> String {
        format!("ws://{}", self.addr)
    }

    /// Clients connected now.
    pub fn clients(&self) -> usize {
        self.server.as_ref().map_or(0, |s| s.client_count())
    }

    /// Sends one frame to the clients subscribed.
    pub fn send(&mut self, frame: &FrameView<'_>, clock: &ClockMap) {
        self.channels.log(frame, clock);
    }

    /// Stops the server and waits for its clients to be closed.
    pub fn stop(mut self) {
        if let Some(s) = self.server.take() {
            s.stop().wait_blocking();
        }
    }
}
