//! Frame-store messages a stage keeps, by the index their producer published them under,
//! in place in shared memory; on a bounded store, a window of them, with any other frame
//! fetched again from the store's source by index.

use std::collections::{BTreeMap, BTreeSet, VecDeque};
use std::rc::Rc;

use crate::error::TransportError;
use crate::frame_store::FetchRequest;
use crate::iox::Transport;
use crate::pubsub::Received;
use crate::reqres::ClientPort;
use crate::stats::Meter;

/// Frames fetched again that a [`Held`] keeps at once (the oldest goes first): each one is
/// a response chunk in the source's shared memory, which sizes its fetch service by it.
pub const FETCHED_AT_ONCE: usize = 8;

/// How a [`Held`] asks a bounded store's source for a frame again.
#[derive(Debug)]
pub(crate) struct Fetcher {
    transport: Rc<Transport>,
    meter: Meter,
    port: String,
    service: String,
    client: Option<ClientPort>,
    /// Frames kept at once; the oldest beyond it are let go.
    window: usize,
}

impl Fetcher {
    pub(crate) fn new(
        transport: Rc<Transport>,
        meter: Meter,
        port: &str,
        service: &str,
        window: usize,
    ) -> Self {
        Fetcher {
            transport,
            meter,
            port: format!("{port}/fetch"),
            service: service.to_string(),
            client: None,
            window,
        }
    }

    fn fetch(&mut self, index: u64) -> Result<Option<Received>, TransportError> {
        if self.client.is_none() {
            let client = ClientPort::open(&self.transport, &self.meter, &self.port, &self.service)?;
            self.client = Some(client);
        }
        let Some(client) = self.client.as_mut() else {
            return Ok(None);
        };
        let response = client.call(&FetchRequest { index })?;
        if response.meta_bytes() == b"null" {
            return Ok(None);
        }
        Ok(Some(response.into_received()))
    }
}

/// Frame-store messages held in place by the index they were published under, and the
/// indices let go of since (so that a stage can tell "released" from "never arrived").
///
/// A `Held` made by [`StageContext::held`] on a bounded store keeps at most its input's
/// window: inserting beyond it lets the oldest frame go, and [`Held::fetch`] brings any
/// frame back from the store's source (into the source's shared memory, never copied).
#[derive(Debug, Default)]
pub struct Held {
    messages: BTreeMap<u64, Received>,
    released: BTreeSet<u64>,
    fetcher: Option<Fetcher>,
    /// Frames seen (inserted), whether still held or not.
    seen: usize,
    /// Frames that came back on request.
    fetched: u64,
    /// A frame said its store is bounded: let-go frames can be fetched again.
    bounded: bool,
    /// Refetchable frames in the order they came (inserted or fetched): the oldest go first.
    order: VecDeque<u64>,
    /// Every index inserted so far.
    arrived: BTreeSet<u64>,
    /// Frames copied out of shared memory by [`Held::pin`].
    pinned: usize,
    /// Fetched frames in the order they came back.
    fetched_order: VecDeque<u64>,
}

impl Held {
    pub(crate) fn fetching(fetcher: Fetcher) -> Self {
        Held {
            fetcher: Some(fetcher),
            ..Held::default()
        }
    }

    /// Keeps `m` under its key; returns the key. On a bounded store the oldest frames beyond
    /// the window are let go first (they can be fetched again).
    pub fn insert(&mut self, m: Received) -> u64 {
        let key = m.key();
        if m.is_refetchable() {
            self.bounded = true;
            self.make_room();
            self.order.push_back(key);
        }
        self.seen += 1;
        self.arrived.insert(key);
        self.released.remove(&key);
        self.messages.insert(key, m);
        key
    }

    /// Lets the oldest refetchable frames go until one more fits the window (copies made by
    /// [`Held::pin`] hold no shared memory and do not count).
    fn make_room(&mut self) {
        let Some(window) = self.fetcher.as_ref().map(|f| f.window) else {
            return;
        };
        let mut in_shm = self
            .messages
            .values()
            .filter(|m| m.is_refetchable())
            .count();
        while in_shm >= window {
            let Some(oldest) = self.order.pop_front() else {
                return;
            };
            if self
                .messages
                .get(&oldest)
                .is_some_and(Received::is_refetchable)
            {
                self.release(oldest);
                in_shm -= 1;
            }
        }
    }

    /// Lets the oldest fetched frames go until one more fits [`FETCHED_AT_ONCE`].
    fn limit_fetched(&mut self) {
        let fetched = |m: &Received| m.is_fetched();
        let mut held = self.messages.values().filter(|m| fetched(m)).count();
        while held >= FETCHED_AT_ONCE {
            let Some(oldest) = self.fetched_order.pop_front() else {
                return;
            };
            if self.messages.get(&oldest).is_some_and(fetched) {
                self.release(oldest);
                held -= 1;
            }
        }
    }

    /// Frame `index`: held, or fetched again from a bounded store's source (which may let
    /// the oldest held frame go). `None` when it never arrived and cannot be fetched.
    pub fn fetch(&mut self, index: u64) -> Result<Option<&Received>, TransportError> {
        if self.bounded && !self.messages.contains_key(&index) && self.was_released(index) {
            if let Some(m) = self.fetch_again(index)? {
                self.make_room();
                self.limit_fetched();
                self.fetched_order.push_back(index);
                self.order.push_back(index);
                self.released.remove(&index);
                self.messages.insert(index, m);
                self.fetched += 1;
            }
        }
        Ok(self.messages.get(&index))
    }

    /// Makes sure every frame of `indices` that arrived is held outside the window: on a
    /// bounded store each is fetched if needed and copied into this process's memory, so
    /// that a stage can keep all of them at once (its key frames, say). On an unbounded
    /// store the frames are held already and nothing is copied.
    pub fn pin(&mut self, indices: &BTreeSet<u64>) -> Result<(), TransportError> {
        if !self.bounded {
            return Ok(());
        }
        for &i in indices {
            let copy = match self.fetch(i)? {
                Some(m) if m.is_refetchable() => m.to_owned_copy(),
                _ => continue,
            };
            self.messages.insert(i, copy);
            self.pinned += 1;
        }
        Ok(())
    }

    /// Frames copied by [`Held::pin`].
    pub fn pinned(&self) -> usize {
        self.pinned
    }

    /// True once a frame said its store is bounded.
    pub fn is_bounded(&self) -> bool {
        self.bounded
    }

    fn fetch_again(&mut self, index: u64) -> Result<Option<Received>, TransportError> {
        match self.fetcher.as_mut() {
            Some(f) => f.fetch(index),
            None => Ok(None),
        }
    }

    /// Frames brought back by [`Held::fetch`] so far.
    pub fn fetched(&self) -> u64 {
        self.fetched
    }

    /// Frames inserted so far, held or let go since.
    pub fn seen(&self) -> usize {
        self.seen
    }

    /// Indices inserted so far, held or let go since (those [`Held::fetch`] can give),
    /// ascending.
    pub fn arrived(&self) -> impl Iterator<Item = u64> + '_ {
        self.arrived.iter().copied()
    }

    /// Keeps frame-store frame `m`; true once the store is complete by the frames' own
    /// count (`Frame::total`): a source may end its store only after its readers let go,
    /// so a reader that needs the whole store closes the input then
    /// ([`Events::close`]) rather than waiting for the end.
    pub fn insert_frame(&mut self, m: Received) -> bool {
        let total = m.meta::<sm_messages::Frame>().ok().and_then(|f| f.total);
        self.insert(m);
        total.is_some_and(|t| self.seen as u64 >= t)
    }

    pub fn get(&self, index: u64) -> Option<&Received> {
        self.messages.get(&index)
    }

    pub fn contains(&self, index: u64) -> bool {
        self.messages.contains_key(&index)
    }

    /// Messages held now.
    pub fn count(&self) -> usize {
        self.messages.len()
    }

    /// Indices held, ascending.
    pub fn indices(&self) -> impl Iterator<Item = u64> + '_ {
        self.messages.keys().copied()
    }

    /// True when `index` was held once and released since.
    pub fn was_released(&self, index: u64) -> bool {
        self.released.contains(&index)
    }

    /// Gives message `index` back to the producer's pool.
    pub fn release(&mut self, index: u64) {
        if self.messages.remove(&index).is_some() {
            self.released.insert(index);
        }
    }

    /// Gives every message not in `keep` back to the producer's pool.
    pub fn release_all_but(&mut self, keep: &BTreeSet<u64>) {
        let gone: Vec<u64> = self
            .messages
            .keys()
            .copied()
            .filter(|i| !keep.contains(i))
            .collect();
        for i in gone {
            self.release(i);
        }
    }
}
