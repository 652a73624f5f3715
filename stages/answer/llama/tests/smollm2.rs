//! The llama backend with the real SmolLM2-135M GGUF (tools/fetch-smollm2.sh) over a
//! small hand-built memory: it loads, answers, and the grammar keeps the reply parseable.

use std::path::PathBuf;

use llama_cpp_2::sampling::LlamaSampler;
use llama_cpp_2::token::data::LlamaTokenData;
use llama_cpp_2::token::data_array::LlamaTokenDataArray;
use sm_answer::{Answerer, Ask, Parsed};
use sm_bev::PromptFormat;
use sm_memory::{Memory, MemoryObject, OrientedBox, RoomExtent};
use sm_vlm_llama::grammar::{answer_grammar, ROOT};
use sm_vlm_llama::{LlamaAnswerer, LlamaConfig, LlamaError, SMOLLM2_PATH};

/// The model at its fixed place; a missing model fails the test (it never passes silently).
fn model_path() -> PathBuf {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../..")
        .join(SMOLLM2_PATH);
    assert!(
        p.is_file(),
        "SmolLM2 GGUF missing at {}: run tools/fetch-smollm2.sh",
        p.display()
    );
    p
}

/// Small settings: the memory is four objects, answers are a few tokens. One thread:
/// ggml's workers spin between operations, so tests decoding side by side with several
/// threads each would mostly wait on one another.
fn config() -> LlamaConfig {
    let mut c = LlamaConfig::new(model_path());
    c.n_ctx = 1024;
    c.max_tokens = 8;
    c.threads = 1;
    c.format = PromptFormat::Text;
    c
}

fn obj(id: u32, label: &str, centre: [f64; 3], size: [f64; 3]) -> MemoryObject {
    MemoryObject {
        id,
        label: label.into(),
        colour: sm_memory::colour::palette(8)[id as usize],
        bbox: OrientedBox {
            centre,
            size,
            yaw: 0.0,
        },
        point_count: 50,
        frames_seen: vec![id as u64 * 10],
        first_seen_frame: Some(id as u64 * 10),
    }
}

fn memory() -> Memory {
    let mut m = Memory::new("ground_truth");
    m.objects = vec![
        obj(0, "bed", [0.0, 0.0, 0.3], [2.0, 1.6, 0.6]),
        obj(1, "chair", [3.0, 1.0, 0.45], [0.5, 0.5, 0.9]),
        obj(2, "chair", [3.5, 1.0, 0.45], [0.5, 0.5, 0.9]),
        obj(3, "tv", [0.0, 3.0, 1.2], [1.0, 0.1, 0.6]),
    ];
    m.room = Some(RoomExtent {
        min: [-2.0, -2.0, 0.0],
        max: [5.0, 4.0, 2.5],
        floor_area_m2: Some(42.0),
    });
    m
}

#[test]
fn multiple_choice_answer_is_one_of_the_options_and_repeats() {
    let answerer = LlamaAnswerer::new(config()).unwrap();
    let ask = Ask::new(
        "Which object is closest to the bed?",
        &["A. chair", "B. tv", "C. sofa"],
    );
    let (prompt, png) = answerer.chat_prompt(&memory(), &ask).unwrap();
    assert!(png.is_none(), "no mmproj: text only");
    // SmolLM2's template is ChatML: the user turn, then the open assistant turn.
    assert!(prompt.contains("<|im_start|>user"), "{prompt}");
    assert!(
        prompt.trim_end().ends_with("<|im_start|>assistant"),
        "{prompt}"
    );
    assert!(prompt.contains("closest to the bed") && prompt.contains("C. sofa\n"));

    let out = answerer.answer(&memory(), &ask);
    assert_eq!(out.backend, "vlm.llama");
    assert_eq!(out.error, None, "{out:?}");
    match out.parsed {
        Parsed::Letter(c) => assert!(['A', 'B', 'C'].contains(&c), "{out:?}"),
        ref other => panic!("expected a letter, got {other:?} ({out:?})"),
    }
    // The grammar admits exactly one letter: the raw reply is that letter.
    assert_eq!(out.raw.len(), 1, "{out:?}");
    assert!(out.ms > 0.0);
    assert!(out.to_json()["answer"].is_string());
    // Greedy decoding in a fresh context: the same question gets the same reply.
    let again = answerer.try_answer(&memory(), &ask).unwrap();
    assert_eq!((again.0, again.1), (out.raw, out.parsed));
}

#[test]
fn numeric_answer_is_a_finite_number() {
    let answerer = LlamaAnswerer::new(config()).unwrap();
    let out = answerer.answer(
        &memory(),
        &Ask::new("How many chair(s) are in this room?", &[]),
    );
    assert_eq!(out.error, None, "{out:?}");
    match out.parsed {
        Parsed::Number(v) => assert!(v.is_finite() && v >= 0.0, "{out:?}"),
        ref other => panic!("expected a number, got {other:?} ({out:?})"),
    }
    assert!(
        out.raw.chars().all(|c| c.is_ascii_digit() || c == '.'),
        "{out:?}"
    );
    assert!(out.to_json()["answer"].is_number());
}

#[test]
fn grammar_admits_exactly_the_option_letters() {
    // llama.cpp's own grammar sampler over the whole vocabulary at the first step: the
    // tokens left are exactly those spelling one of the letters.
    let answerer = LlamaAnswerer::new(config()).unwrap();
    let model = answerer.model();
    let options: Vec<String> = ["A. chair", "C. tv", "D. bed"].map(String::from).to_vec();
    let grammar = answer_grammar(&options);
    let mut sampler = LlamaSampler::grammar(model, &grammar, ROOT).unwrap();
    let vocab = model.vocab();
    let mut data = LlamaTokenDataArray::from_iter(
        vocab.tokens().map(|t| LlamaTokenData::new(t, 0.0, 0.0)),
        false,
    );
    data.apply_sampler(&mut sampler);
    let mut allowed: Vec<String> = data
        .data
        .iter()
        .filter(|d| d.logit().is_finite())
        .map(|d| String::from_utf8_lossy(&vocab.token_to_piece(d.id(), false, None)).into_owned())
        .collect();
    allowed.sort();
    allowed.dedup();
    assert_eq!(allowed, ["A", "C", "D"]);
}

#[test]
fn missing_model_is_a_typed_error_naming_the_file() {
    let missing = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("no-such-model.gguf");
    let mut c = config();
    c.model = missing.clone();
    let e = LlamaAnswerer::new(c).unwrap_err();
    assert!(
        matches!(e, LlamaError::ModelMissing { ref path } if path == &missing),
        "{e}"
    );
    assert!(e.to_string().contains("no-such-model.gguf"), "{e}");
}

#[test]
fn mmproj_is_refused_without_mtmd_or_when_not_a_projector() {
    let mut c = config();
    c.mmproj = Some(model_path());
    let r = LlamaAnswerer::new(c);
    if cfg!(feature = "mtmd") {
        // A text model is no projector: loading it as one fails, naming the file.
        let e = r.unwrap_err();
        assert!(matches!(e, LlamaError::MmprojLoad { .. }), "{e}");
        assert!(e.to_string().contains("SmolLM2-135M"), "{e}");
    } else {
        let e = r.unwrap_err();
        assert!(matches!(e, LlamaError::NoImageSupport { .. }), "{e}");
        assert!(e.to_string().contains("--features mtmd"), "{e}");
    }
}

#[test]
fn prompt_too_long_is_reported() {
    let mut c = config();
    c.n_ctx = 64;
    c.max_tokens = 8;
    let answerer = LlamaAnswerer::new(c).unwrap();
    let out = answerer.answer(
        &memory(),
        &Ask::new("How many chair(s) are in this room?", &[]),
    );
    assert_eq!(out.parsed, Parsed::Unknown);
    let err = out.error.unwrap_or_default();
    assert!(err.contains("does not fit n_ctx 64"), "{err}");
}
