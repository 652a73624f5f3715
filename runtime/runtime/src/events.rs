//! One input loop for every stage with several inputs, in the manner of dora's
//! `events.recv()`: the stage names its inputs once and receives `(port, message)` events
//! until every input ended, each end reported as an event of its own.
//!
//! The rules that keep a graph from deadlocking live here, once:
//! - every input, frame stores included, is waited on together (poll(2) over all of them,
//!   round-robin), so a stage never blocks on one input while another fills up and stalls
//!   its producer (a frame-store source stalls every reader with it);
//! - an input is dropped the moment it ends: a producer's `close` may wait until its
//!   consumers let go of the stream, and the source, for one, closes its camera output
//!   before it publishes a single frame;
//! - a stage may stop listening to an input early ([`Events::close`]), e.g. a frame store
//!   that it knows is complete by the frames' own count.
//!
//! Frame-store messages are kept in place (shared memory, no copy) by [`crate::Held`]
//! (held.rs), keyed by the index their producer published them under.

use std::cell::RefCell;
use std::rc::Rc;

use crate::error::TransportError;
use crate::pubsub::{recv_any, InputPort, Received};
use crate::stage::StageContext;

/// What the inputs delivered next.
#[derive(Debug)]
pub enum Event {
    /// A message on input `port`.
    Input {
        port: &'static str,
        message: Received,
    },
    /// Input `port` ended: its producer closed it (or [`Events::close`] stopped it).
    InputEnded { port: &'static str },
}

/// A stage's inputs, received together.
#[derive(Debug)]
pub struct Events {
    ports: Vec<(&'static str, Option<InputPort>)>,
    /// Ends not reported yet, in the order they were seen.
    ended: Vec<&'static str>,
    cursor: usize,
    /// Where ended inputs of bounded stores stay subscribed (the stage context's).
    parked: Rc<RefCell<Vec<InputPort>>>,
}

impl StageContext {
    /// The inputs `ports` as one event stream. A port the graph does not wire (an optional
    /// input left out) takes no part; the graph check has made sure the required ones are.
    pub fn events(&mut self, ports: &[&'static str]) -> Result<Events, TransportError> {
        let mut taken = Vec::with_capacity(ports.len());
        for &port in ports {
            if let Some(input) = self.optional_input(port)? {
                taken.push((port, Some(input)));
            }
        }
        Ok(Events {
            ports: taken,
            ended: Vec::new(),
            cursor: 0,
            parked: self.parking(),
        })
    }
}

impl Events {
    /// The next event; `None` once every input ended and each end was reported. Blocks
    /// (no polling) until a message or an end arrives.
    pub fn recv(&mut self) -> Result<Option<Event>, TransportError> {
        if let Some(port) = self.take_ended() {
            return Ok(Some(Event::InputEnded { port }));
        }
        let (names, mut live): (Vec<&'static str>, Vec<&mut InputPort>) = self
            .ports
            .iter_mut()
            .filter_map(|(name, p)| p.as_mut().map(|p| (*name, p)))
            .unzip();
        if live.is_empty() {
            return Ok(None);
        }
        self.cursor %= live.len();
        let got = recv_any(&mut live, &mut self.cursor)?;
        drop(live);
        self.drop_ended();
        match got {
            Some((k, message)) => Ok(Some(Event::Input {
                port: names[k],
                message,
            })),
            None => Ok(self.take_ended().map(|port| Event::InputEnded { port })),
        }
    }

    /// The next event already waiting, without blocking; `None` when nothing is queued
    /// now (for a stage that also serves requests: it takes what its inputs queued
    /// between two requests, so that their producers never block on a full queue).
    pub fn try_recv(&mut self) -> Result<Option<Event>, TransportError> {
        if let Some(port) = self.take_ended() {
            return Ok(Some(Event::InputEnded { port }));
        }
        let mut got = None;
        for (name, p) in &mut self.ports {
            if let Some(port) = p.as_mut() {
                if let Some(message) = port.try_recv()? {
                    got = Some(Event::Input {
                        port: name,
                        message,
                    });
                    break;
                }
            }
        }
        self.drop_ended();
        Ok(got.or_else(|| self.take_ended().map(|port| Event::InputEnded { port })))
    }

    /// True while `port` may still deliver messages.
    pub fn is_open(&self, port: &str) -> bool {
        self.ports
            .iter()
            .any(|(name, p)| *name == port && p.is_some())
    }

    /// True when the graph wires `port`.
    pub fn is_wired(&self, port: &str) -> bool {
        self.ports.iter().any(|(name, _)| *name == port)
    }

    /// Stops listening to `port`; its end is reported like any other.
    pub fn close(&mut self, port: &str) {
        for (name, p) in &mut self.ports {
            if *name == port {
                if let Some(input) = p.take() {
                    park(&self.parked, input);
                    self.ended.push(name);
                }
            }
        }
    }

    fn drop_ended(&mut self) {
        for (name, p) in &mut self.ports {
            if p.as_ref().is_some_and(InputPort::is_ended) {
                if let Some(input) = p.take() {
                    park(&self.parked, input);
                }
                self.ended.push(name);
            }
        }
    }

    fn take_ended(&mut self) -> Option<&'static str> {
        (!self.ended.is_empty()).then(|| self.ended.remove(0))
    }
}

/// An ended input of a bounded store stays subscribed: its source answers fetches only
/// while some reader is subscribed. Other inputs are dropped at once.
fn park(parked: &RefCell<Vec<InputPort>>, input: InputPort) {
    if input.is_refetchable() {
        parked.borrow_mut().push(input);
    }
}
