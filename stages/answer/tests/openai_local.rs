//! The `vlm.openai` backend against a tiny HTTP server on 127.0.0.1 that checks the
//! request and replies from a script.

use std::io::{BufRead, BufReader, Read, Write};
use std::net::{TcpListener, TcpStream};
use std::sync::mpsc;
use std::thread;
use std::time::Duration;

use base64::Engine;
use sm_answer::{
    Answerer, Ask, ChatConfig, ChatError, OpenAiAnswerer, OpenAiConfig, Parsed, VlmError,
};
use sm_bev::BevOptions;
use sm_memory::{Memory, MemoryObject, OrientedBox};

struct Request {
    request_line: String,
    headers: Vec<(String, String)>,
    body: String,
}

fn read_request(stream: &mut TcpStream) -> Option<Request> {
    let mut reader = BufReader::new(stream.try_clone().ok()?);
    let mut request_line = String::new();
    reader.read_line(&mut request_line).ok()?;
    let mut headers = Vec::new();
    loop {
        let mut line = String::new();
        reader.read_line(&mut line).ok()?;
        let line = line.trim_end().to_string();
        if line.is_empty() {
            break;
        }
        let (k, v) = line.split_once(':')?;
        headers.push((k.trim().to_lowercase(), v.trim().to_string()));
    }
    let len: usize = headers
        .iter()
        .find(|(k, _)| k == "content-length")
        .and_then(|(_, v)| v.parse().ok())
        .unwrap_or(0);
    let mut body = vec![0u8; len];
    reader.read_exact(&mut body).ok()?;
    Some(Request {
        request_line: request_line.trim_end().to_string(),
        headers,
        body: String::from_utf8(body).ok()?,
    })
}

/// Serve one scripted reply per connection: `(status, body, delay)`.
fn serve(script: Vec<(u16, String, Duration)>) -> (String, mpsc::Receiver<Request>) {
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let url = format!("http://{}", listener.local_addr().unwrap());
    let (tx, rx) = mpsc::channel();
    thread::spawn(move || {
        for (status, body, delay) in script {
            let Ok((mut stream, _)) = listener.accept() else {
                return;
            };
            let Some(req) = read_request(&mut stream) else {
                return;
            };
            let _ = tx.send(req);
            thread::sleep(delay);
            let reason = if status == 200 { "OK" } else { "Error" };
            let resp = format!(
                "HTTP/1.1 {status} {reason}\r\nContent-Type: application/json\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{body}",
                body.len()
            );
            let _ = stream.write_all(resp.as_bytes());
        }
    });
    (url, rx)
}

fn reply(content: &str) -> String {
    serde_json::json!({
        "id": "x", "object": "chat.completion",
        "choices": [{"index": 0, "message": {"role": "assistant", "content": content}, "finish_reason": "stop"}]
    })
    .to_string()
}

fn memory() -> Memory {
    let mut m = Memory::new("ground_truth");
    m.objects.push(MemoryObject {
        id: 0,
        label: "chair".into(),
        colour: [230, 25, 75],
        bbox: OrientedBox {
            centre: [1.0, 2.0, 0.45],
            size: [0.5, 0.5, 0.9],
            yaw: 0.0,
        },
        point_count: 0,
        frames_seen: vec![],
        first_seen_frame: None,
    });
    m
}

fn config(url: String) -> OpenAiConfig {
    OpenAiConfig {
        chat: ChatConfig {
            base_url: url,
            model: "smol-test".into(),
            api_key: Some("sk-test".into()),
            timeout: Duration::from_secs(10),
            retries: 2,
            backoff: Duration::from_millis(10),
            ..ChatConfig::default()
        },
        bev: BevOptions {
            width: 256,
            height: 192,
            ..BevOptions::default()
        },
        ..OpenAiConfig::default()
    }
}

#[test]
fn sends_prompt_and_image_and_parses_the_letter() {
    let (url, rx) = serve(vec![(200, reply("The answer is B."), Duration::ZERO)]);
    let vlm = OpenAiAnswerer::new(config(url));
    let ask = Ask::new(
        "Which of these objects is the closest to the chair?",
        &["A. bed", "B. tv"],
    );
    let out = vlm.answer(&memory(), &ask);
    assert_eq!(out.parsed, Parsed::Letter('B'), "{out:?}");
    assert_eq!(out.raw, "The answer is B.");
    assert_eq!(out.backend, "vlm.openai");
    assert!(out.error.is_none());

    let req = rx.recv_timeout(Duration::from_secs(5)).unwrap();
    assert_eq!(req.request_line, "POST /v1/chat/completions HTTP/1.1");
    let header = |k: &str| {
        req.headers
            .iter()
            .find(|(h, _)| h == k)
            .map(|(_, v)| v.clone())
    };
    assert_eq!(header("authorization").as_deref(), Some("Bearer sk-test"));
    assert!(header("content-type")
        .unwrap_or_default()
        .contains("application/json"));
    let body: serde_json::Value = serde_json::from_str(&req.body).unwrap();
    assert_eq!(body["model"], "smol-test");
    let content = &body["messages"][0]["content"];
    let text = content[0]["text"].as_str().unwrap();
    assert!(text.contains("closest to the chair"));
    assert!(text.contains("A. bed\nB. tv"));
    assert!(
        text.contains("1. chair #e6194b: centre (1.00, 2.00, 0.45)"),
        "{text}"
    );
    let data_url = content[1]["image_url"]["url"].as_str().unwrap();
    let b64 = data_url.strip_prefix("data:image/png;base64,").unwrap();
    let png = base64::engine::general_purpose::STANDARD
        .decode(b64)
        .unwrap();
    let img = image::load_from_memory(&png).unwrap();
    assert_eq!((img.width(), img.height()), (256, 192));
}

#[test]
fn retries_server_errors_then_parses_the_number() {
    let (url, rx) = serve(vec![
        (503, "{\"error\":\"loading model\"}".into(), Duration::ZERO),
        (200, reply("About 2.5 meters."), Duration::ZERO),
    ]);
    let mut cfg = config(url);
    cfg.format = sm_bev::PromptFormat::Text;
    let vlm = OpenAiAnswerer::new(cfg);
    let out = vlm.answer(
        &memory(),
        &Ask::new("How far is the chair from the wall?", &[]),
    );
    assert_eq!(out.parsed, Parsed::Number(2.5), "{out:?}");
    let first = rx.recv_timeout(Duration::from_secs(5)).unwrap();
    let second = rx.recv_timeout(Duration::from_secs(5)).unwrap();
    // Text format: plain string content, no image.
    for r in [first, second] {
        let body: serde_json::Value = serde_json::from_str(&r.body).unwrap();
        assert!(body["messages"][0]["content"].is_string());
    }
}

#[test]
fn client_errors_are_not_retried() {
    let (url, rx) = serve(vec![
        (400, "{\"error\":\"bad model\"}".into(), Duration::ZERO),
        (200, reply("A"), Duration::ZERO),
    ]);
    let vlm = OpenAiAnswerer::new(config(url));
    let err = vlm.chat("hi", None).unwrap_err();
    assert!(
        matches!(err, VlmError::Chat(ChatError::Http { status: 400, .. })),
        "{err}"
    );
    assert!(err.to_string().contains("bad model"));
    assert!(rx.recv_timeout(Duration::from_secs(5)).is_ok());
    assert!(rx.recv_timeout(Duration::from_millis(200)).is_err());
}

#[test]
fn endpoint_down_is_a_clear_error() {
    // A port that was just free: nothing listens there.
    let port = TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let vlm = OpenAiAnswerer::new(config(format!("http://127.0.0.1:{port}")));
    let err = vlm.chat("hi", None).unwrap_err();
    assert!(
        matches!(
            err,
            VlmError::Chat(ChatError::Unreachable { attempts: 3, .. })
        ),
        "{err}"
    );
    assert!(err.to_string().contains("down or unreachable"), "{err}");
    let out = vlm.answer(&memory(), &Ask::new("How many chairs are there?", &[]));
    assert_eq!(out.parsed, Parsed::Unknown);
    assert!(out.error.unwrap().contains("down or unreachable"));
}

#[test]
fn slow_endpoint_times_out() {
    let (url, _rx) = serve(vec![(200, reply("A"), Duration::from_secs(3))]);
    let mut cfg = config(url);
    cfg.chat.timeout = Duration::from_millis(300);
    cfg.chat.retries = 0;
    let vlm = OpenAiAnswerer::new(cfg);
    let err = vlm.chat("hi", None).unwrap_err();
    assert!(
        matches!(err, VlmError::Chat(ChatError::Timeout { .. })),
        "{err}"
    );
}
