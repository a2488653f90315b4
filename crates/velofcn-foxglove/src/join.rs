//! Joins the point map, detections and tracks topics by sequence number.

use velofcn_msgs::{Detections, FrameHeader, LayoutError, Tracks, point_map};

use crate::FrameView;

/// One frame being assembled.
#[derive(Debug)]
struct Slot {
    /// Sequence number held, if any.
    seq: Option<u64>,
    /// Insertion order of the slot's first part (the oldest is evicted first).
    order: u64,
    points_header: Option<FrameHeader>,
    points: Vec<f32>,
    detections: Option<FrameHeader>,
    detections_payload: Box<Detections>,
    tracks: Option<FrameHeader>,
    tracks_payload: Box<Tracks>,
}

impl Slot {
    fn new() -> Self {
        Self {
            seq: None,
            order: 0,
            points_header: None,
            points: Vec::new(),
            detections: None,
            detections_payload: Box::default(),
            tracks: None,
            tracks_payload: Box::default(),
        }
    }

    fn clear(&mut self) {
        self.seq = None;
        self.points_header = None;
        self.detections = None;
        self.tracks = None;
    }

    fn complete(&self) -> bool {
        self.points_header.is_some() && self.detections.is_some() && self.tracks.is_some()
    }
}

/// Joins the three topics of a frame by sequence number, in a fixed number of slots: each part is copied into
/// the slot of its sequence number (the point map into a buffer kept between frames, so nothing is allocated
/// once every slot has held a map), and a push that completes a frame returns its slot. A frame whose parts
/// do not all arrive is evicted when a new sequence number needs its slot, oldest first, and counted.
#[derive(Debug)]
pub struct FrameJoiner {
    slots: Vec<Slot>,
    order: u64,
    incomplete: u64,
    joined: u64,
}

impl FrameJoiner {
    /// A joiner that holds up to `depth` (at least 1) frames in assembly.
    pub fn new(depth: usize) -> Self {
        Self {
            slots: (0..depth.max(1)).map(|_| Slot::new()).collect(),
            order: 0,
            incomplete: 0,
            joined: 0,
        }
    }

    /// Frames evicted before all their parts arrived.
    pub fn incomplete(&self) -> u64 {
        self.incomplete
    }

    /// Frames completed.
    pub fn joined(&self) -> u64 {
        self.joined
    }

    fn slot(&mut self, seq: u64) -> usize {
        if let Some(i) = self.slots.iter().position(|s| s.seq == Some(seq)) {
            return i;
        }
        let i = match self.slots.iter().position(|s| s.seq.is_none()) {
            Some(i) => i,
            None => {
                let (i, _) = self
                    .slots
                    .iter()
                    .enumerate()
                    .min_by_key(|(_, s)| s.order)
                    .expect("at least one slot");
                self.incomplete += 1;
                i
            }
        };
        self.order += 1;
        let s = &mut self.slots[i];
        s.clear();
        s.seq = Some(seq);
        s.order = self.order;
        i
    }

    fn done(&mut self, i: usize) -> Option<usize> {
        self.slots[i].complete().then(|| {
            self.joined += 1;
            i
        })
    }

    /// Copies a point map in; the slot when its frame is complete.
    pub fn push_points(&mut self, header: &FrameHeader, data: &[f32]) -> Option<usize> {
        let i = self.slot(header.seq);
        let s = &mut self.slots[i];
        s.points.clear();
        s.points.extend_from_slice(data);
        s.points_header = Some(*header);
        self.done(i)
    }

    /// Copies detections in; the slot when its frame is complete.
    pub fn push_detections(&mut self, header: &FrameHeader, d: &Detections) -> Option<usize> {
        let i = self.slot(header.seq);
        let s = &mut self.slots[i];
        *s.detections_payload = *d;
        s.detections = Some(*header);
        self.done(i)
    }

    /// Copies tracks in; the slot when its frame is complete.
    pub fn push_tracks(&mut self, header: &FrameHeader, t: &Tracks) -> Option<usize> {
        let i = self.slot(header.seq);
        let s = &mut self.slots[i];
        *s.tracks_payload = *t;
        s.tracks = Some(*header);
        self.done(i)
    }

    /// The complete frame in slot `i` (as a push returned it), with the tracks' header; an error when its point
    /// map does not match its header.
    pub fn frame(&self, i: usize) -> Option<Result<FrameView<'_>, LayoutError>> {
        let s = self.slots.get(i).filter(|s| s.complete())?;
        let (ph, header) = (s.points_header.as_ref()?, s.tracks.as_ref()?);
        Some(point_map(ph, &s.points).map(|points| FrameView {
            header,
            points,
            detections: &s.detections_payload,
            tracks: &s.tracks_payload,
        }))
    }

    /// Frees slot `i` after its frame was used.
    pub fn release(&mut self, i: usize) {
        if let Some(s) = self.slots.get_mut(i) {
            s.clear();
        }
    }
}
