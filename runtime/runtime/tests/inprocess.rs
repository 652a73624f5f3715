//! Transport behaviour inside one process (ports are process-agnostic; the multi-process
//! tests cover the real topology).

use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};
use sm_runtime::{
    recv_any, InputPort, Meter, OutputOptions, OutputPort, Recv, Transport, TransportError,
};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Msg {
    n: u32,
    text: String,
}

fn transport(tag: &str) -> (Transport, String) {
    let prefix = format!("iox2_smin_{}_{tag}_", std::process::id());
    (
        Transport::new(&prefix, &format!("test/{tag}")).unwrap(),
        prefix,
    )
}

fn cleanup(prefix: &str) {
    let _ = sm_runtime::remove_prefix_files(prefix);
}

#[test]
fn meta_and_f32_blob_round_trip_and_stream_ends_on_drop() {
    let (t, prefix) = transport("rt");
    let meter = Meter::new();
    let mut out =
        OutputPort::create(&t, &meter, "o", "t/rt/o", 1, OutputOptions::default()).unwrap();
    let mut input = InputPort::open(&t, &meter, "i", "t/rt/o").unwrap();
    out.send(&Msg {
        n: 1,
        text: "plain".into(),
    })
    .unwrap();
    out.send_with_f32(
        &Msg {
            n: 2,
            text: "points".into(),
        },
        3,
        |v| v.copy_from_slice(&[1.5, -2.0, 3.25]),
    )
    .unwrap();
    let first = input.recv().unwrap().unwrap();
    assert_eq!(
        first.meta::<Msg>().unwrap(),
        Msg {
            n: 1,
            text: "plain".into()
        }
    );
    assert!(first.blob().is_empty());
    let second = input.recv().unwrap().unwrap();
    assert_eq!(second.meta::<Msg>().unwrap().n, 2);
    assert_eq!(second.blob_f32().unwrap(), &[1.5, -2.0, 3.25]);
    assert_eq!(
        second.blob().as_ptr() as usize % 16,
        0,
        "blob not 16-byte aligned"
    );
    assert_eq!((first.seq(), second.seq()), (1, 2));
    assert!(matches!(
        second.meta::<u64>(),
        Err(TransportError::Decode { .. })
    ));
    drop((first, second));
    drop(out);
    assert!(
        input.recv().unwrap().is_none(),
        "dropping the output must end the stream"
    );
    assert!(input.is_ended());
    let stats = meter.ports();
    assert_eq!(
        stats.iter().map(|p| p.messages).collect::<Vec<_>>(),
        vec![2, 2]
    );
    drop(input);
    drop(t);
    cleanup(&prefix);
}

#[test]
fn recv_any_sleeps_until_a_later_message_wakes_it() {
    let (t, prefix) = transport("wake");
    let meter = Meter::new();
    let mut a =
        OutputPort::create(&t, &meter, "a", "t/wake/a", 1, OutputOptions::default()).unwrap();
    let mut ia = InputPort::open(&t, &meter, "ia", "t/wake/a").unwrap();
    // The second input's producer lives in another thread (ports are not Send) and sends
    // after 300 ms; the first input stays quiet.
    let thread_prefix = prefix.clone();
    let (ready_tx, ready_rx) = std::sync::mpsc::channel();
    let producer = std::thread::spawn(move || {
        let t = Transport::new(&thread_prefix, "test/wake-producer").unwrap();
        let meter = Meter::new();
        let mut b =
            OutputPort::create(&t, &meter, "b", "t/wake/b2", 1, OutputOptions::default()).unwrap();
        ready_tx.send(()).unwrap();
        b.wait_for_consumers().unwrap();
        std::thread::sleep(Duration::from_millis(300));
        b.send(&7u32).unwrap();
        drop(b);
        // Dropping the port ends the stream; the publisher lives on until the consumer let go.
        sm_runtime::linger().unwrap();
    });
    ready_rx.recv().unwrap();
    let mut ib = InputPort::open(&t, &meter, "ib", "t/wake/b2").unwrap();
    let start = Instant::now();
    let cpu_before = meter.transport_cpu_time();
    let mut cursor = 0;
    let (which, m) = recv_any(&mut [&mut ia, &mut ib], &mut cursor)
        .unwrap()
        .expect("a message");
    let waited = start.elapsed();
    assert_eq!((which, m.meta::<u32>().unwrap()), (1, 7));
    assert!(
        waited >= Duration::from_millis(250),
        "woke after {waited:?}"
    );
    assert!(waited < Duration::from_secs(3), "woke after {waited:?}");
    // It slept in poll(2) rather than spinning: a few ms of CPU for a 300 ms wait.
    let cpu = meter.transport_cpu_time() - cpu_before;
    assert!(
        cpu < Duration::from_millis(30),
        "{cpu:?} of CPU while waiting"
    );
    assert!(meter.blocked() >= Duration::from_millis(250));
    drop(m);
    drop(ib);
    producer.join().unwrap();
    a.close().unwrap();
    drop((ia, a, t));
    cleanup(&prefix);
}

#[test]
fn a_send_waiting_for_a_full_consumer_is_blocked_time_not_transport() {
    let (t, prefix) = transport("bp");
    let meter = Meter::new();
    let options = OutputOptions {
        buffer: 1,
        ..OutputOptions::default()
    };
    let mut out = OutputPort::create(&t, &meter, "o", "t/bp/o", 1, options).unwrap();
    // The consumer (its own thread: ports are not Send) connects, then reads nothing for
    // 400 ms, so the producer's second and third sends wait for room in its queue of one.
    let thread_prefix = prefix.clone();
    let consumer = std::thread::spawn(move || {
        let t = Transport::new(&thread_prefix, "test/bp-consumer").unwrap();
        let meter = Meter::new();
        let mut input = InputPort::open(&t, &meter, "i", "t/bp/o").unwrap();
        std::thread::sleep(Duration::from_millis(400));
        let mut got = Vec::new();
        while let Some(m) = input.recv().unwrap() {
            got.push(m.meta::<u32>().unwrap());
        }
        got
    });
    out.wait_for_consumers().unwrap();
    let start = Instant::now();
    for n in 0..3u32 {
        out.send(&n).unwrap();
    }
    let sending = start.elapsed();
    out.close().unwrap();
    drop(out);
    sm_runtime::linger().unwrap();
    assert_eq!(consumer.join().unwrap(), vec![0, 1, 2]);
    assert!(
        sending >= Duration::from_millis(250),
        "sends took {sending:?}"
    );
    let port = meter.ports().into_iter().find(|p| p.port == "o").unwrap();
    assert!(port.backpressure_waits >= 1, "{port:?}");
    assert!(
        meter.blocked() >= Duration::from_millis(250),
        "{:?}",
        meter.blocked()
    );
    assert!(
        meter.transport_time() < Duration::from_millis(150),
        "the wait counted as transport: {:?}",
        meter.transport_time()
    );
    drop(t);
    cleanup(&prefix);
}

#[test]
fn recv_any_merges_inputs_until_all_end() {
    let (t, prefix) = transport("any");
    let meter = Meter::new();
    let mut a =
        OutputPort::create(&t, &meter, "a", "t/any/a", 1, OutputOptions::default()).unwrap();
    let mut b =
        OutputPort::create(&t, &meter, "b", "t/any/b", 1, OutputOptions::default()).unwrap();
    let mut ia = InputPort::open(&t, &meter, "ia", "t/any/a").unwrap();
    let mut ib = InputPort::open(&t, &meter, "ib", "t/any/b").unwrap();
    for n in 0..3 {
        a.send(&n).unwrap();
    }
    b.send(&100u32).unwrap();
    a.close().unwrap();
    b.send(&101u32).unwrap();
    b.close().unwrap();
    let mut cursor = 0;
    let mut got = Vec::new();
    while let Some((which, m)) = recv_any(&mut [&mut ia, &mut ib], &mut cursor).unwrap() {
        got.push((which, m.meta::<u32>().unwrap()));
    }
    let from_a: Vec<u32> = got
        .iter()
        .filter(|(w, _)| *w == 0)
        .map(|(_, v)| *v)
        .collect();
    let from_b: Vec<u32> = got
        .iter()
        .filter(|(w, _)| *w == 1)
        .map(|(_, v)| *v)
        .collect();
    assert_eq!(from_a, vec![0, 1, 2]);
    assert_eq!(from_b, vec![100, 101]);
    // Round-robin: b's first message is not starved behind all of a's.
    let first_b = got.iter().position(|(w, _)| *w == 1).unwrap();
    assert!(first_b <= 1, "{got:?}");
    drop((ia, ib, a, b, t));
    cleanup(&prefix);
}

#[test]
fn recv_timeout_returns_without_message() {
    let (t, prefix) = transport("to");
    let meter = Meter::new();
    let _out = OutputPort::create(&t, &meter, "o", "t/to/o", 1, OutputOptions::default()).unwrap();
    let mut input = InputPort::open(&t, &meter, "i", "t/to/o").unwrap();
    let start = Instant::now();
    assert!(matches!(
        input
            .recv_timeout(Some(Duration::from_millis(150)))
            .unwrap(),
        Recv::Timeout
    ));
    assert!(start.elapsed() >= Duration::from_millis(150));
    // Time blocked in the wait counts as blocked, not busy.
    assert!(meter.blocked() >= Duration::from_millis(140));
    drop(_out);
    drop((input, t));
    cleanup(&prefix);
}

#[test]
fn publisher_waits_for_consumers_then_times_out_clearly() {
    let (t, prefix) = transport("wait");
    let meter = Meter::new();
    let mut out =
        OutputPort::create(&t, &meter, "o", "t/wait/o", 2, OutputOptions::default()).unwrap();
    let _one = InputPort::open(&t, &meter, "i", "t/wait/o").unwrap();
    let err = out
        .wait_for_consumers_timeout(Duration::from_millis(100))
        .unwrap_err();
    let text = err.to_string();
    assert!(text.starts_with("timed out after"), "{text}");
    assert!(
        text.ends_with("waiting for 2 consumer(s) to connect (1 connected) on service 't/wait/o'"),
        "{text}"
    );
    let _two = InputPort::open(&t, &meter, "i2", "t/wait/o").unwrap();
    out.wait_for_consumers_timeout(Duration::from_millis(100))
        .unwrap();
    drop(out);
    drop((_one, _two, t));
    cleanup(&prefix);
}

#[test]
fn segment_is_sized_from_the_graph_not_the_defaults() {
    // chunks = consumers x (buffer + borrowed) + 2 loaned; each chunk = initial_max_len.
    let (t, prefix) = transport("size");
    let meter = Meter::new();
    let len = 100_000;
    let options = OutputOptions {
        initial_max_len: len,
        buffer: 4,
        max_borrowed: 1,
        growable: false,
    };
    let out = OutputPort::create(&t, &meter, "o", "t/size/o", 3, options).unwrap();
    let (apparent, resident) = sm_runtime::shm_usage(&prefix);
    let chunks = 3 * (4 + 1) + 2;
    assert!(apparent >= (chunks * len) as u64, "{apparent}");
    assert!(
        apparent < (chunks * len + (1 << 20)) as u64,
        "segment {apparent} B for {chunks} chunks of {len} B"
    );
    assert!(
        resident < (1 << 20),
        "nothing sent yet, {resident} B resident"
    );
    // Connect the three consumers so that closing the output does not wait for them.
    let inputs: Vec<InputPort> = (0..3)
        .map(|i| InputPort::open(&t, &meter, &format!("i{i}"), "t/size/o").unwrap())
        .collect();
    drop(out);
    drop(inputs);
    drop(t);
    cleanup(&prefix);
}
