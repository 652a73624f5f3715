//! Request/response ports for `PortKind::Service` wires (e.g. "score frame i"): the stage
//! that declares the service under `outputs` serves it, stages wiring it as an input call it.
//!
//! Requests and responses have the same meta + blob shape as stream messages. Two event
//! services wake the other side: clients notify `<service>/req` after sending, the server
//! notifies `<service>/resp` after answering; neither side polls.

use std::cell::RefCell;
use std::rc::Rc;
use std::time::{Duration, Instant};

use iceoryx2::active_request::ActiveRequest;
use iceoryx2::port::client::Client;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::server::Server;
use iceoryx2::prelude::*;
use iceoryx2::response::Response as IoxResponse;
use iceoryx2::service::port_factory::event::PortFactory as EventFactory;
use iceoryx2::service::port_factory::request_response::PortFactory as RrFactory;
use serde::Serialize;

use crate::answers::{encode_exchange, tap_service, RecordedAnswers};
use crate::error::TransportError;
use crate::iox::{connect_timeout, service_name, Transport};
use crate::pubsub::{uninit_as_bytes, OutputOptions, OutputPort, WAIT_SLICE};
use crate::signal::stop_requested;
use crate::stats::{Meter, PortStats};
use crate::wire::{monotonic_ns, Layout, MsgHeader};

type Ipc = ipc::Service;
type Factory = RrFactory<Ipc, [u8], MsgHeader, [u8], MsgHeader>;
type IoxClient = Client<Ipc, [u8], MsgHeader, [u8], MsgHeader>;
type IoxServer = Server<Ipc, [u8], MsgHeader, [u8], MsgHeader>;
type Pending = iceoryx2::pending_response::PendingResponse<Ipc, [u8], MsgHeader, [u8], MsgHeader>;

/// The answer to `pending` if it has arrived.
fn take_response(pending: &Pending, service: &str) -> Result<Option<Response>, TransportError> {
    let Some(response) = pending
        .receive()
        .map_err(|e| TransportError::iox("receive response", service, e))?
    else {
        return Ok(None);
    };
    let layout = Layout::from_header(response.user_header(), response.payload().len())?;
    Ok(Some(Response { response, layout }))
}

const MAX_ACTIVE_REQUESTS: usize = 4;
/// A server ends when every wired client has said goodbye ([`FLAG_GOODBYE`], sent when a
/// [`ClientPort`] is dropped). A client that left without one (its goodbye could not be
/// sent) is noticed by iceoryx2's connected-client count staying at zero this long. The
/// count alone is not trusted: on a loaded machine it was read as zero while clients were
/// connected and asking.
const NO_CLIENTS_FOR: Duration = Duration::from_secs(3);
/// How often the count is read again meanwhile.
const NO_CLIENTS_POLL: Duration = Duration::from_millis(50);
/// How long a leaving client waits for its goodbye to be taken note of: a server busy with
/// other work (or waiting on this client's process) must not keep it from exiting.
const GOODBYE_WAIT: Duration = Duration::from_secs(2);

fn req_event(service: &str) -> String {
    format!("{service}/req")
}

fn resp_event(service: &str) -> String {
    format!("{service}/resp")
}

/// The serving end of a request/response wire.
pub struct ServerPort {
    port: String,
    service: String,
    factory: Factory,
    server: IoxServer,
    listener: Listener<Ipc>,
    notifier: Rc<Notifier<Ipc>>,
    _events: (EventFactory<Ipc>, EventFactory<Ipc>),
    clients: usize,
    /// Clients that said goodbye.
    gone: std::collections::HashSet<iceoryx2::identifiers::UniqueClientId>,
    /// Clients that asked something.
    asked: std::collections::HashSet<iceoryx2::identifiers::UniqueClientId>,
    seen_clients: bool,
    /// When the connected-client count was first seen at zero since the last client.
    none_since: Option<Instant>,
    stats: Rc<RefCell<PortStats>>,
    meter: Meter,
    /// Every exchange, for the recorder (`OutputWire::tap`).
    tap: Option<Rc<RefCell<OutputPort>>>,
    /// Recorded exchanges answered again without the stage (`OutputWire::answers`).
    answers: Option<RecordedAnswers>,
    /// Requests answered from `answers`.
    replayed: usize,
}

/// What a server does besides serving (from its output wire).
#[derive(Debug, Default)]
pub struct ServerExtras<'a> {
    /// Publish every exchange on the tap service.
    pub tap: bool,
    /// Answer the recorded requests in this file again.
    pub answers: Option<&'a std::path::Path>,
    /// Answers a client may keep at once (0: the default, a handful). A frame store's fetch
    /// service sets its window: its clients hold the frames they fetched.
    pub held_answers: usize,
}

impl std::fmt::Debug for ServerPort {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ServerPort")
            .field("port", &self.port)
            .field("service", &self.service)
            .finish()
    }
}

impl ServerPort {
    /// Creates service `service` for `clients` clients; `options.initial_max_len` sizes the
    /// responses.
    pub fn create(
        transport: &Transport,
        meter: &Meter,
        port: &str,
        service: &str,
        clients: usize,
        options: OutputOptions,
        extras: ServerExtras<'_>,
    ) -> Result<Self, TransportError> {
        let answers = extras.answers.map(RecordedAnswers::load).transpose()?;
        if let (Some(a), Some(path)) = (&answers, extras.answers) {
            tracing::info!(
                "{port}: {} recorded exchanges from {}",
                a.len(),
                path.display()
            );
        }
        let tap = if extras.tap {
            let tap = OutputPort::create(
                transport,
                meter,
                &format!("{port}/tap"),
                &tap_service(service),
                1,
                OutputOptions::default(),
            )?;
            Some(Rc::new(RefCell::new(tap)))
        } else {
            None
        };
        let slots = clients.max(1);
        let factory = transport
            .node()
            .service_builder(&service_name(service)?)
            .request_response::<[u8], [u8]>()
            .request_user_header::<MsgHeader>()
            .response_user_header::<MsgHeader>()
            .max_servers(1)
            .max_clients(slots)
            .max_nodes(slots + 1)
            .max_active_requests_per_client(MAX_ACTIVE_REQUESTS.max(extras.held_answers))
            .max_response_buffer_size(2)
            .max_borrowed_responses_per_pending_response(2.max(extras.held_answers))
            .max_loaned_requests(2)
            .create()
            .map_err(|e| TransportError::iox("request_response create", service, e))?;
        let server = factory
            .server_builder()
            .initial_max_slice_len(options.initial_max_len.max(1))
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            .max_loaned_responses_per_request(2)
            .backpressure_strategy(BackpressureStrategy::RetryUntilDelivered)
            .create()
            .map_err(|e| TransportError::iox("server create", service, e))?;
        let req = event_service(transport, &req_event(service), slots, 1)?;
        let resp = event_service(transport, &resp_event(service), 1, slots)?;
        let listener = req
            .listener_builder()
            .create()
            .map_err(|e| TransportError::iox("listener create", service, e))?;
        let notifier = resp
            .notifier_builder()
            .create()
            .map_err(|e| TransportError::iox("notifier create", service, e))?;
        Ok(ServerPort {
            port: port.to_string(),
            service: service.to_string(),
            factory,
            server,
            listener,
            notifier: Rc::new(notifier),
            _events: (req, resp),
            clients,
            gone: std::collections::HashSet::new(),
            asked: std::collections::HashSet::new(),
            seen_clients: false,
            none_since: None,
            stats: meter.register(port, "server", service),
            meter: meter.clone(),
            tap,
            answers,
            replayed: 0,
        })
    }

    /// Requests answered from the recorded exchanges so far.
    pub fn replayed(&self) -> usize {
        self.replayed
    }

    pub fn name(&self) -> &str {
        &self.port
    }

    /// True when recorded exchanges answer the requests they hold (a replay).
    pub fn replays(&self) -> bool {
        self.answers.is_some()
    }

    /// Blocks until the next request that the recorded exchanges do not answer; `None` once
    /// every wired client has said goodbye (or no client is wired).
    pub fn recv(&mut self) -> Result<Option<Request>, TransportError> {
        while let Some(request) = self.recv_any()? {
            if let Some(request) = self.unless_replayed(request)? {
                return Ok(Some(request));
            }
        }
        Ok(None)
    }

    /// The next request already waiting that the recorded exchanges do not answer, without
    /// blocking (goodbyes are taken note of); `None` when none is queued now. For a stage
    /// that serves between other work.
    pub fn try_recv(&mut self) -> Result<Option<Request>, TransportError> {
        loop {
            let request = {
                let _timer = self.meter.transport();
                self.listener
                    .try_wait(|_| {})
                    .map_err(|e| TransportError::iox("listener try_wait", &self.service, e))?;
                self.receive_one()?
            };
            let Some(request) = request else {
                return Ok(None);
            };
            if let Some(request) = self.unless_replayed(request)? {
                return Ok(Some(request));
            }
        }
    }

    /// Answers `request` from the recorded exchanges when they hold it; else hands it back.
    fn unless_replayed(&mut self, request: Request) -> Result<Option<Request>, TransportError> {
        let Some(answers) = &self.answers else {
            return Ok(Some(request));
        };
        let Some((meta, blob)) = answers.get(request.meta_bytes(), request.blob()) else {
            return Ok(Some(request));
        };
        request.respond_encoded(meta, blob)?;
        self.replayed += 1;
        self.stats.borrow_mut().replayed = Some(self.replayed as u64);
        Ok(None)
    }

    /// True once every wired client has said goodbye.
    pub fn all_gone(&self) -> bool {
        self.gone.len() >= self.clients
    }

    /// True when every client that asked something has said goodbye since (for a service
    /// whose clients connect only when they need it), or, for a client whose goodbye could
    /// not be answered in time, when no client has been connected for [`NO_CLIENTS_FOR`].
    pub fn askers_gone(&mut self) -> bool {
        if self.asked.is_subset(&self.gone) {
            return true;
        }
        if self.factory.dynamic_config().number_of_clients() > 0 {
            self.none_since = None;
            return false;
        }
        let since = *self.none_since.get_or_insert_with(Instant::now);
        since.elapsed() >= NO_CLIENTS_FOR
    }

    fn receive_one(&mut self) -> Result<Option<Request>, TransportError> {
        while let Some(active) = self
            .server
            .receive()
            .map_err(|e| TransportError::iox("receive request", &self.service, e))?
        {
            let goodbye = active.user_header().is_goodbye();
            let origin = active.origin();
            let layout = Layout::from_header(active.user_header(), active.payload().len())?;
            let request = Request {
                active,
                layout,
                notifier: self.notifier.clone(),
                service: self.service.clone(),
                // A goodbye is no exchange of the stage's: it is not recorded.
                tap: if goodbye { None } else { self.tap.clone() },
            };
            if goodbye {
                // Answered so that the client lets go only after this arrived (a request
                // whose client has gone is dropped unread).
                request.respond_raw(b"null", 0, |_| {}, None)?;
                self.gone.insert(origin);
                self.stats.borrow_mut().goodbyes = Some(self.gone.len() as u64);
                continue;
            }
            self.asked.insert(origin);
            let mut stats = self.stats.borrow_mut();
            stats.messages += 1;
            stats.bytes += layout.total() as u64;
            return Ok(Some(request));
        }
        Ok(None)
    }

    fn recv_any(&mut self) -> Result<Option<Request>, TransportError> {
        let _timer = self.meter.transport();
        if self.clients == 0 {
            return Ok(None);
        }
        loop {
            self.listener
                .try_wait(|_| {})
                .map_err(|e| TransportError::iox("listener try_wait", &self.service, e))?;
            if let Some(request) = self.receive_one()? {
                return Ok(Some(request));
            }
            if self.all_gone() {
                return Ok(None);
            }
            let connected = self.factory.dynamic_config().number_of_clients();
            if connected > 0 {
                self.seen_clients = true;
                self.none_since = None;
            } else if self.seen_clients {
                let since = *self.none_since.get_or_insert_with(Instant::now);
                if since.elapsed() >= NO_CLIENTS_FOR {
                    return Ok(None);
                }
            }
            if stop_requested() {
                return Err(TransportError::Stopped);
            }
            let waiting = self.meter.waiting();
            let slice = if self.none_since.is_some() {
                NO_CLIENTS_POLL
            } else {
                WAIT_SLICE
            };
            let result = self.listener.timed_wait(|_| {}, slice);
            drop(waiting);
            if let Err(e) = result {
                if !stop_requested() {
                    return Err(TransportError::iox("listener wait", &self.service, e));
                }
            }
        }
    }
}

fn event_service(
    transport: &Transport,
    name: &str,
    notifiers: usize,
    listeners: usize,
) -> Result<EventFactory<Ipc>, TransportError> {
    transport
        .node()
        .service_builder(&service_name(name)?)
        .event()
        .max_notifiers(notifiers)
        .max_listeners(listeners)
        .max_nodes(notifiers.max(listeners) + 1)
        .create()
        .map_err(|e| TransportError::iox("event create", name, e))
}

/// One request being served; answer it with [`Request::respond`].
pub struct Request {
    active: ActiveRequest<Ipc, [u8], MsgHeader, [u8], MsgHeader>,
    layout: Layout,
    notifier: Rc<Notifier<Ipc>>,
    service: String,
    tap: Option<Rc<RefCell<OutputPort>>>,
}

impl std::fmt::Debug for Request {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Request")
            .field("service", &self.service)
            .field("header", self.active.user_header())
            .finish()
    }
}

crate::wire::impl_message_view!(Request, active);

impl Request {
    /// Answers with a message without binary part.
    pub fn respond<M: Serialize>(self, meta: &M) -> Result<(), TransportError> {
        self.respond_with_blob(meta, 0, |_| {})
    }

    /// Answers with `meta` plus `blob_len` bytes that `fill` writes in place.
    pub fn respond_with_blob<M: Serialize, F: FnOnce(&mut [u8])>(
        self,
        meta: &M,
        blob_len: usize,
        fill: F,
    ) -> Result<(), TransportError> {
        let meta = serde_json::to_vec(meta).map_err(TransportError::Encode)?;
        self.respond_raw(&meta, blob_len, fill, None)
    }

    /// Answers with meta bytes and a blob exactly as given (a recorded answer).
    pub fn respond_encoded(self, meta: &[u8], blob: &[u8]) -> Result<(), TransportError> {
        self.respond_raw(meta, blob.len(), |b| b.copy_from_slice(blob), None)
    }

    /// Answers with an answer received from elsewhere (a bridge to another host), its key
    /// and flags kept, so that the asker reads what the serving stage wrote.
    pub fn respond_forwarded(
        self,
        key: u64,
        flags: u32,
        meta: &[u8],
        blob: &[u8],
    ) -> Result<(), TransportError> {
        self.respond_raw(
            meta,
            blob.len(),
            |b| b.copy_from_slice(blob),
            Some((key, flags)),
        )
    }

    /// Answers with a frame-store frame: the response reads as the frame published under
    /// `index` did (its key and [`crate::wire::FLAG_REFETCHABLE`]).
    pub(crate) fn respond_frame(
        self,
        index: u64,
        meta: &[u8],
        blob: &[u8],
    ) -> Result<(), TransportError> {
        let header = (index, crate::wire::FLAG_REFETCHABLE);
        self.respond_raw(meta, blob.len(), |b| b.copy_from_slice(blob), Some(header))
    }

    /// `key_flags`: the response header's key and flags (default: the request's key, none).
    fn respond_raw<F: FnOnce(&mut [u8])>(
        self,
        meta: &[u8],
        blob_len: usize,
        fill: F,
        key_flags: Option<(u64, u32)>,
    ) -> Result<(), TransportError> {
        let mut response = self
            .active
            .loan_slice_uninit(Layout::loan_len(meta.len(), blob_len))
            .map_err(|e| TransportError::iox("loan response", &self.service, e))?;
        let layout = Layout::at(
            response.payload_mut().as_ptr() as usize,
            meta.len(),
            blob_len,
        );
        {
            let header = response.user_header_mut();
            let (key, flags) = key_flags.unwrap_or((self.active.user_header().key, 0));
            *header = MsgHeader {
                seq: self.active.user_header().seq,
                key,
                flags,
                ..MsgHeader::default()
            };
            layout.write_to(header);
        }
        let payload = uninit_as_bytes(response.payload_mut());
        payload[..layout.meta_len].copy_from_slice(meta);
        payload[layout.meta_len..layout.blob_offset].fill(0);
        fill(&mut payload[layout.blob_offset..layout.total()]);
        payload[layout.total()..].fill(0);
        if let Some(tap) = &self.tap {
            let (m, b) = encode_exchange(
                self.meta_bytes(),
                self.blob(),
                meta,
                &payload[layout.blob_offset..layout.total()],
            )?;
            tap.borrow_mut()
                .send_encoded(self.active.user_header().seq, &m, &b)?;
        }
        response.user_header_mut().sent_at_ns = monotonic_ns();
        // SAFETY: meta, padding and blob were all written above.
        let response = unsafe { response.assume_init() };
        response
            .send()
            .map_err(|e| TransportError::iox("send response", &self.service, e))?;
        self.notifier
            .notify()
            .map_err(|e| TransportError::iox("notify", &self.service, e))?;
        Ok(())
    }
}

/// A response, borrowed in place from the server's shared memory.
pub struct Response {
    response: IoxResponse<Ipc, [u8], MsgHeader>,
    layout: Layout,
}

impl std::fmt::Debug for Response {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Response")
            .field("header", self.response.user_header())
            .finish()
    }
}

crate::wire::impl_message_view!(Response, response);

impl Response {
    /// The response as a received message (a frame fetched again from its store).
    pub(crate) fn into_received(self) -> crate::pubsub::Received {
        crate::pubsub::Received::new(crate::pubsub::Borrowed::Fetched(self.response), self.layout)
    }
}

/// The calling end of a request/response wire.
pub struct ClientPort {
    port: String,
    service: String,
    client: Option<IoxClient>,
    notifier: Notifier<Ipc>,
    listener: Listener<Ipc>,
    _factory: Factory,
    _events: (EventFactory<Ipc>, EventFactory<Ipc>),
    seq: u64,
    stats: Rc<RefCell<PortStats>>,
    meter: Meter,
}

impl std::fmt::Debug for ClientPort {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ClientPort")
            .field("port", &self.port)
            .field("service", &self.service)
            .finish()
    }
}

impl ClientPort {
    /// Opens service `service`, waiting (bounded) until its server exists.
    pub fn open(
        transport: &Transport,
        meter: &Meter,
        port: &str,
        service: &str,
    ) -> Result<Self, TransportError> {
        let name = service_name(service)?;
        let start = Instant::now();
        let waiting = meter.waiting();
        let timeout = connect_timeout();
        let wait = |what: &str| -> Result<(), TransportError> {
            if stop_requested() {
                return Err(TransportError::Stopped);
            }
            if start.elapsed() > timeout {
                return Err(TransportError::Timeout {
                    service: service.to_string(),
                    what: what.to_string(),
                    waited: start.elapsed(),
                });
            }
            std::thread::sleep(crate::iox::poll_pause(
                start.elapsed(),
                Duration::from_millis(5),
            ));
            Ok(())
        };
        let factory = loop {
            match transport
                .node()
                .service_builder(&name)
                .request_response::<[u8], [u8]>()
                .request_user_header::<MsgHeader>()
                .response_user_header::<MsgHeader>()
                .open()
            {
                Ok(f) if f.dynamic_config().number_of_servers() > 0 => break f,
                Ok(_) => wait("its server")?,
                Err(_) => wait("the server to create the service")?,
            }
        };
        let open_event = |n: String| -> Result<EventFactory<Ipc>, TransportError> {
            let en = service_name(&n)?;
            loop {
                match transport.node().service_builder(&en).event().open() {
                    Ok(e) => return Ok(e),
                    Err(_) => wait("the server's event services")?,
                }
            }
        };
        let req = open_event(req_event(service))?;
        let resp = open_event(resp_event(service))?;
        drop(waiting);
        let client = factory
            .client_builder()
            .initial_max_slice_len(4096)
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            .backpressure_strategy(BackpressureStrategy::RetryUntilDelivered)
            .create()
            .map_err(|e| TransportError::iox("client create", service, e))?;
        let notifier = req
            .notifier_builder()
            .create()
            .map_err(|e| TransportError::iox("notifier create", service, e))?;
        let listener = resp
            .listener_builder()
            .create()
            .map_err(|e| TransportError::iox("listener create", service, e))?;
        Ok(ClientPort {
            port: port.to_string(),
            service: service.to_string(),
            client: Some(client),
            notifier,
            listener,
            _factory: factory,
            _events: (req, resp),
            seq: 0,
            stats: meter.register(port, "client", service),
            meter: meter.clone(),
        })
    }

    pub fn name(&self) -> &str {
        &self.port
    }

    /// Sends a request without binary part and waits for the answer.
    pub fn call<M: Serialize>(&mut self, meta: &M) -> Result<Response, TransportError> {
        self.call_with_blob(meta, 0, |_| {})
    }

    /// Sends `meta` plus `blob_len` bytes written in place by `fill`, waits for the answer.
    pub fn call_with_blob<M: Serialize, F: FnMut(&mut [u8])>(
        &mut self,
        meta: &M,
        blob_len: usize,
        mut fill: F,
    ) -> Result<Response, TransportError> {
        let _timer = self.meter.transport();
        let meta = serde_json::to_vec(meta).map_err(TransportError::Encode)?;
        let response = self.call_raw(&meta, blob_len, &mut fill, 0, None)?;
        let mut stats = self.stats.borrow_mut();
        stats.messages += 1;
        stats.bytes += response.1 as u64;
        Ok(response.0)
    }

    /// Sends a request whose meta is JSON already (one received from elsewhere: a bridge to
    /// another host) and waits for the answer.
    pub fn call_encoded(&mut self, meta: &[u8], blob: &[u8]) -> Result<Response, TransportError> {
        let _timer = self.meter.transport();
        let response =
            self.call_raw(meta, blob.len(), &mut |b| b.copy_from_slice(blob), 0, None)?;
        let mut stats = self.stats.borrow_mut();
        stats.messages += 1;
        stats.bytes += response.1 as u64;
        Ok(response.0)
    }

    /// Sends one request and waits for its answer; returns it with the request's length.
    fn call_raw(
        &mut self,
        meta: &[u8],
        blob_len: usize,
        fill: &mut dyn FnMut(&mut [u8]),
        flags: u32,
        limit: Option<Duration>,
    ) -> Result<(Response, usize), TransportError> {
        let loan_len = Layout::loan_len(meta.len(), blob_len);
        let Some(client) = self.client.as_ref() else {
            return Err(TransportError::ServerGone(self.service.clone()));
        };
        self.seq += 1;
        let start = Instant::now();
        let (pending, sent_len) = loop {
            let mut request = client
                .loan_slice_uninit(loan_len)
                .map_err(|e| TransportError::iox("loan request", &self.service, e))?;
            let layout = Layout::at(
                request.payload_mut().as_ptr() as usize,
                meta.len(),
                blob_len,
            );
            {
                let header = request.user_header_mut();
                *header = MsgHeader {
                    seq: self.seq,
                    key: self.seq,
                    flags,
                    ..MsgHeader::default()
                };
                layout.write_to(header);
            }
            let payload = uninit_as_bytes(request.payload_mut());
            payload[..layout.meta_len].copy_from_slice(meta);
            payload[layout.meta_len..layout.blob_offset].fill(0);
            self.meter
                .stage_write(|| fill(&mut payload[layout.blob_offset..layout.total()]));
            payload[layout.total()..].fill(0);
            request.user_header_mut().sent_at_ns = monotonic_ns();
            // SAFETY: meta, padding and blob were all written above.
            let request = unsafe { request.assume_init() };
            let pending = request
                .send()
                .map_err(|e| TransportError::iox("send request", &self.service, e))?;
            if pending.number_of_server_connections() > 0 {
                break (pending, layout.total());
            }
            // Delivered to no server (the connection was not attached yet): send again.
            self.stats.borrow_mut().retries += 1;
            if stop_requested() {
                return Err(TransportError::Stopped);
            }
            if start.elapsed() > connect_timeout() {
                return Err(TransportError::ServerGone(self.service.clone()));
            }
            std::thread::sleep(Duration::from_micros(200));
        };
        self.notifier
            .notify()
            .map_err(|e| TransportError::iox("notify", &self.service, e))?;
        let asked = Instant::now();
        loop {
            self.listener
                .try_wait(|_| {})
                .map_err(|e| TransportError::iox("listener try_wait", &self.service, e))?;
            if let Some(response) = take_response(&pending, &self.service)? {
                return Ok((response, sent_len));
            }
            if !pending.is_connected() {
                // A server that answers and then lets go of the request disconnects it: the
                // answer may have come between the look above and this one.
                if let Some(response) = take_response(&pending, &self.service)? {
                    return Ok((response, sent_len));
                }
                return Err(TransportError::ServerGone(self.service.clone()));
            }
            if stop_requested() {
                return Err(TransportError::Stopped);
            }
            if let Some(limit) = limit.filter(|l| asked.elapsed() > *l) {
                return Err(TransportError::Timeout {
                    service: self.service.clone(),
                    what: "an answer".into(),
                    waited: limit,
                });
            }
            let waiting = self.meter.waiting();
            let result = self.listener.timed_wait(|_| {}, WAIT_SLICE);
            drop(waiting);
            if let Err(e) = result {
                if !stop_requested() {
                    return Err(TransportError::iox("listener wait", &self.service, e));
                }
            }
        }
    }
}

impl ClientPort {
    /// Tells the server that this client leaves and waits for it to take note (best effort:
    /// a server already gone needs no goodbye).
    fn say_goodbye(&mut self) {
        if self.client.is_some() {
            let limit = Some(GOODBYE_WAIT);
            let _ = self.call_raw(b"null", 0, &mut |_| {}, crate::wire::FLAG_GOODBYE, limit);
        }
    }
}

impl Drop for ClientPort {
    fn drop(&mut self) {
        self.say_goodbye();
        // Disconnect, then wake the server so it reads the count again.
        drop(self.client.take());
        let _ = self.notifier.notify();
    }
}
