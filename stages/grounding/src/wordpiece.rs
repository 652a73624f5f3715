//! BERT WordPiece tokenizer driven by a Hugging Face `tokenizer.json` (the one shipped with
//! all-MiniLM-L6-v2): clean-up, lower-casing with accent stripping, whitespace / punctuation /
//! CJK pre-splitting, greedy longest-match-first word pieces with `##` continuations, then
//! `[CLS] … [SEP]` and truncation. Enough of the `tokenizers` crate for this model, without it.

use std::collections::HashMap;
use std::path::Path;

use serde::Deserialize;

use crate::GroundingError;

/// One encoded sequence, ready for the model's three int64 inputs.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Encoding {
    pub ids: Vec<i64>,
    pub attention_mask: Vec<i64>,
    pub type_ids: Vec<i64>,
}

/// WordPiece vocabulary and the special tokens around it.
#[derive(Debug, Clone)]
pub struct WordPiece {
    vocab: HashMap<String, i64>,
    unk: i64,
    cls: i64,
    sep: i64,
    pad: i64,
    prefix: String,
    max_chars_per_word: usize,
    /// Longest sequence including `[CLS]` and `[SEP]`.
    pub max_len: usize,
    lowercase: bool,
}

#[derive(Deserialize)]
struct TokenizerJson {
    model: ModelJson,
    #[serde(default)]
    normalizer: Option<NormalizerJson>,
    #[serde(default)]
    truncation: Option<TruncationJson>,
}

#[derive(Deserialize)]
struct ModelJson {
    #[serde(rename = "type")]
    kind: String,
    vocab: HashMap<String, i64>,
    #[serde(default = "default_unk")]
    unk_token: String,
    #[serde(default = "default_prefix")]
    continuing_subword_prefix: String,
    #[serde(default = "default_max_chars")]
    max_input_chars_per_word: usize,
}

#[derive(Deserialize)]
struct NormalizerJson {
    #[serde(default = "default_true")]
    lowercase: bool,
}

#[derive(Deserialize)]
struct TruncationJson {
    max_length: usize,
}

fn default_unk() -> String {
    "[UNK]".into()
}
fn default_prefix() -> String {
    "##".into()
}
fn default_max_chars() -> usize {
    100
}
fn default_true() -> bool {
    true
}

impl WordPiece {
    /// Reads `tokenizer.json`.
    pub fn from_file(path: &Path) -> Result<Self, GroundingError> {
        let text = std::fs::read_to_string(path).map_err(|e| GroundingError::Io {
            path: path.to_path_buf(),
            source: e,
        })?;
        Self::from_json(&text)
    }

    /// Parses the text of a `tokenizer.json` whose model is WordPiece.
    pub fn from_json(text: &str) -> Result<Self, GroundingError> {
        let json: TokenizerJson =
            serde_json::from_str(text).map_err(|e| GroundingError::Tokenizer(e.to_string()))?;
        if json.model.kind != "WordPiece" {
            return Err(GroundingError::Tokenizer(format!(
                "model type {:?}, expected WordPiece",
                json.model.kind
            )));
        }
        let vocab = json.model.vocab;
        let id = |t: &str| {
            vocab
                .get(t)
                .copied()
                .ok_or_else(|| GroundingError::Tokenizer(format!("vocabulary lacks {t}")))
        };
        Ok(Self {
            unk: id(&json.model.unk_token)?,
            cls: id("[CLS]")?,
            sep: id("[SEP]")?,
            pad: id("[PAD]")?,
            prefix: json.model.continuing_subword_prefix,
            max_chars_per_word: json.model.max_input_chars_per_word,
            max_len: json.truncation.map(|t| t.max_length).unwrap_or(512).max(2),
            lowercase: json.normalizer.map(|n| n.lowercase).unwrap_or(true),
            vocab,
        })
    }

    /// Id used for padding.
    pub fn pad_id(&self) -> i64 {
        self.pad
    }

    /// Token id of a vocabulary entry.
    pub fn token_id(&self, token: &str) -> Option<i64> {
        self.vocab.get(token).copied()
    }

    /// `[CLS] pieces… [SEP]`, truncated to `max_len`, no padding.
    pub fn encode(&self, text: &str) -> Encoding {
        let mut ids = vec![self.cls];
        'words: for word in pre_tokenize(&normalise(text, self.lowercase)) {
            for piece in self.word_pieces(&word) {
                if ids.len() + 1 >= self.max_len {
                    break 'words;
                }
                ids.push(piece);
            }
        }
        ids.push(self.sep);
        let n = ids.len();
        Encoding {
            ids,
            attention_mask: vec![1; n],
            type_ids: vec![0; n],
        }
    }

    /// Greedy longest-match-first split of one word; the whole word is `[UNK]` if any part
    /// has no piece (BERT's rule).
    fn word_pieces(&self, word: &str) -> Vec<i64> {
        let chars: Vec<char> = word.chars().collect();
        if chars.len() > self.max_chars_per_word {
            return vec![self.unk];
        }
        let mut out = Vec::new();
        let mut start = 0;
        while start < chars.len() {
            let mut end = chars.len();
            let mut found = None;
            while start < end {
                let mut piece: String = chars[start..end].iter().collect();
                if start > 0 {
                    piece.insert_str(0, &self.prefix);
                }
                if let Some(&id) = self.vocab.get(&piece) {
                    found = Some(id);
                    break;
                }
                end -= 1;
            }
            match found {
                Some(id) => out.push(id),
                None => return vec![self.unk],
            }
            start = end;
        }
        out
    }
}

/// BertNormalizer: drop control characters, map whitespace to spaces, pad CJK ideographs
/// with spaces, lower-case and strip accents.
fn normalise(text: &str, lowercase: bool) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        if c == '\0' || c == '\u{fffd}' || (c.is_control() && !c.is_whitespace()) {
            continue;
        }
        if c.is_whitespace() {
            out.push(' ');
        } else if is_cjk(c) {
            out.push(' ');
            out.push(c);
            out.push(' ');
        } else if lowercase {
            for l in c.to_lowercase() {
                out.push(strip_accent(l));
            }
        } else {
            out.push(c);
        }
    }
    out
}

/// Splits on whitespace and makes every punctuation character its own token.
fn pre_tokenize(text: &str) -> Vec<String> {
    let mut words = Vec::new();
    let mut cur = String::new();
    for c in text.chars() {
        if c.is_whitespace() {
            if !cur.is_empty() {
                words.push(std::mem::take(&mut cur));
            }
        } else if is_punctuation(c) {
            if !cur.is_empty() {
                words.push(std::mem::take(&mut cur));
            }
            words.push(c.to_string());
        } else {
            cur.push(c);
        }
    }
    if !cur.is_empty() {
        words.push(cur);
    }
    words
}

/// BERT counts all non-alphanumeric ASCII printables as punctuation, plus Unicode P* classes
/// (approximated here by `is_ascii_punctuation` and the general-punctuation block).
fn is_punctuation(c: char) -> bool {
    c.is_ascii_punctuation()
        || ('\u{2000}'..='\u{206f}').contains(&c)
        || ('\u{3000}'..='\u{303f}').contains(&c)
        || matches!(c, '¡' | '¿' | '«' | '»' | '·' | '§' | '¶')
}

fn is_cjk(c: char) -> bool {
    matches!(c as u32,
        0x4E00..=0x9FFF | 0x3400..=0x4DBF | 0x20000..=0x2A6DF | 0x2A700..=0x2B73F |
        0x2B740..=0x2B81F | 0x2B820..=0x2CEAF | 0xF900..=0xFAFF | 0x2F800..=0x2FA1F)
}

/// Accent stripping for the Latin-1 and Latin Extended-A letters (NFD + drop Mn for the
/// characters questions actually contain; no Unicode tables needed).
fn strip_accent(c: char) -> char {
    match c {
        'à'..='å' | 'ā' | 'ă' | 'ą' => 'a',
        'ç' | 'ć' | 'ĉ' | 'ċ' | 'č' => 'c',
        'ď' => 'd',
        'è'..='ë' | 'ē' | 'ĕ' | 'ė' | 'ę' | 'ě' => 'e',
        'ĝ' | 'ğ' | 'ġ' | 'ģ' => 'g',
        'ĥ' => 'h',
        'ì'..='ï' | 'ĩ' | 'ī' | 'ĭ' | 'į' => 'i',
        'ĵ' => 'j',
        'ķ' => 'k',
        'ĺ' | 'ļ' | 'ľ' => 'l',
        'ñ' | 'ń' | 'ņ' | 'ň' => 'n',
        'ò'..='ö' | 'ō' | 'ŏ' | 'ő' => 'o',
        'ŕ' | 'ŗ' | 'ř' => 'r',
        'ś' | 'ŝ' | 'ş' | 'š' => 's',
        'ţ' | 'ť' => 't',
        'ù'..='ü' | 'ũ' | 'ū' | 'ŭ' | 'ů' | 'ű' | 'ų' => 'u',
        'ŵ' => 'w',
        'ý' | 'ÿ' | 'ŷ' => 'y',
        'ź' | 'ż' | 'ž' => 'z',
        other => other,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tokenizer() -> WordPiece {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../models/minilm/tokenizer.json");
        WordPiece::from_file(&path).expect("models/minilm/tokenizer.json")
    }

    // Expected ids from the reference `tokenizers` library on the same tokenizer.json.
    #[test]
    fn matches_reference_ids() {
        let t = tokenizer();
        let cases: [(&str, &[i64]); 5] = [
            (
                "grab the cup beside the laptop",
                &[101, 6723, 1996, 2452, 3875, 1996, 12191, 102],
            ),
            (
                "How many sofa(s) are in this room?",
                &[
                    101, 2129, 2116, 10682, 1006, 1055, 1007, 2024, 1999, 2023, 2282, 1029, 102,
                ],
            ),
            ("TV", &[101, 2694, 102]),
            ("dining table", &[101, 7759, 2795, 102]),
            (
                "unbelievably-tiny héllo teddy_bear 3.5m",
                &[
                    101, 4895, 8671, 2666, 3567, 6321, 1011, 4714, 7592, 11389, 1035, 4562, 1017,
                    1012, 1019, 2213, 102,
                ],
            ),
        ];
        for (text, ids) in cases {
            let e = t.encode(text);
            assert_eq!(e.ids, ids, "{text}");
            assert_eq!(e.attention_mask.len(), ids.len());
            assert!(e.type_ids.iter().all(|&x| x == 0));
        }
        let washer = t.encode("the washer (in meters)?");
        assert_eq!(
            washer.ids,
            vec![101, 1996, 9378, 2121, 1006, 1999, 5563, 1007, 1029, 102]
        );
    }

    #[test]
    fn truncates_to_max_len() {
        let t = tokenizer();
        let long = "chair ".repeat(500);
        let e = t.encode(&long);
        assert_eq!(e.ids.len(), t.max_len);
        assert_eq!(*e.ids.last().unwrap(), 102);
    }

    #[test]
    fn rejects_non_wordpiece() {
        assert!(WordPiece::from_json(r#"{"model":{"type":"BPE","vocab":{}}}"#).is_err());
        assert!(WordPiece::from_json("not json").is_err());
    }
}
