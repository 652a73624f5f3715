//! Several stream inputs received together, each dropped as soon as it ended.
//!
//! Dropping an ended input at once matters: a producer's `close` may wait until its
//! consumers let go of the stream, and the source, for one, closes its camera output
//! before it publishes a single frame.

use sm_messages::Frame;
use sm_runtime::{recv_any, InputPort, Received};

use super::held::Held;

pub(crate) struct Inputs {
    ports: Vec<Option<InputPort>>,
    cursor: usize,
}

impl Inputs {
    /// `ports[slot]`; `None` for an unwired optional input (it counts as ended).
    pub fn new(ports: Vec<Option<InputPort>>) -> Inputs {
        Inputs { ports, cursor: 0 }
    }

    /// The next message from any open input as `(slot, message)`; `None` once all ended.
    /// Blocks in a wait set (no polling).
    pub fn next(&mut self) -> anyhow::Result<Option<(usize, Received)>> {
        let (slots, mut live): (Vec<usize>, Vec<&mut InputPort>) = self
            .ports
            .iter_mut()
            .enumerate()
            .filter_map(|(slot, p)| p.as_mut().map(|p| (slot, p)))
            .unzip();
        if live.is_empty() {
            return Ok(None);
        }
        self.cursor %= live.len();
        let got = recv_any(&mut live, &mut self.cursor)?;
        drop(live);
        self.drop_ended();
        Ok(got.map(|(k, m)| (slots[k], m)))
    }

    /// True while `slot` may still deliver messages.
    pub fn is_open(&self, slot: usize) -> bool {
        self.ports.get(slot).is_some_and(Option::is_some)
    }

    /// Stops listening to `slot` (e.g. a frame store known to be complete).
    pub fn close(&mut self, slot: usize) {
        if let Some(p) = self.ports.get_mut(slot) {
            *p = None;
        }
    }

    fn drop_ended(&mut self) {
        for p in &mut self.ports {
            if p.as_ref().is_some_and(InputPort::is_ended) {
                *p = None;
            }
        }
    }
}

/// Holds a frame-store message; true once the store is complete by the frames' own count
/// (`Frame::total`), so a stage need not wait for the end-of-stream, which a source may
/// send only after other readers let go of its other stores.
pub(crate) fn hold_frame(frames: &mut Held, m: Received) -> bool {
    let total = m.meta::<Frame>().ok().and_then(|f| f.total);
    frames.insert(m);
    total.is_some_and(|t| frames.count() as u64 >= t)
}
