//! Question parsing: VSI-Bench's ten templates (exact wording in `data/PROVENANCE.md`) and
//! free-form requests ("grab the cup beside the laptop") into ranked object phrases.
//!
//! Templates are matched literally because their wording is fixed and the slot positions
//! carry the roles; anything else falls back to a stop-word chunker whose candidate phrases
//! are later kept or dropped by their embedding similarity to the detector vocabulary.

use serde::Serialize;

/// VSI-Bench question type, or free form.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum QuestionKind {
    ObjectCounting,
    ObjectSize,
    RoomSize,
    AbsDistance,
    RelDistance,
    RelDirectionEasy,
    RelDirectionMedium,
    RelDirectionHard,
    AppearanceOrder,
    RoutePlanning,
    FreeForm,
    /// A query holding several questions (one memory built for all of them).
    Multiple,
}

impl QuestionKind {
    /// The `question_type` string VSI-Bench uses.
    pub fn name(self) -> &'static str {
        match self {
            QuestionKind::ObjectCounting => "object_counting",
            QuestionKind::ObjectSize => "object_size_estimation",
            QuestionKind::RoomSize => "room_size_estimation",
            QuestionKind::AbsDistance => "object_abs_distance",
            QuestionKind::RelDistance => "object_rel_distance",
            QuestionKind::RelDirectionEasy => "object_rel_direction_easy",
            QuestionKind::RelDirectionMedium => "object_rel_direction_medium",
            QuestionKind::RelDirectionHard => "object_rel_direction_hard",
            QuestionKind::AppearanceOrder => "obj_appearance_order",
            QuestionKind::RoutePlanning => "route_planning",
            QuestionKind::FreeForm => "free_form",
            QuestionKind::Multiple => "multiple",
        }
    }
}

/// What an object phrase does in the question.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum PhraseRole {
    /// The object the question is about (counted, measured, located, acted on).
    Subject,
    /// An object the subject is related to (distance partner, reference, facing).
    Reference,
    /// A multiple-choice candidate.
    Choice,
    /// Where the observer stands (relative direction, route start).
    Standpoint,
    /// Where a route ends.
    Destination,
}

/// One object phrase, as written in the question.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct ObjectPhrase {
    pub text: String,
    pub role: PhraseRole,
}

/// The parse: the question type and its object phrases, most relevant first.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct ParsedQuestion {
    pub kind: QuestionKind,
    pub phrases: Vec<ObjectPhrase>,
}

/// The questions of a query, one per line: a query that asks several things (one memory
/// built for a batch of questions, as `smrun eval` does per scene) is grounded question by
/// question instead of by the first template that matches. Lines are the separator, not
/// `?`, because templates go on after their question mark ("What is the size of this room
/// (in square meters)? If multiple rooms are shown, ...").
pub fn split_questions(text: &str) -> Vec<&str> {
    text.lines()
        .map(str::trim)
        .filter(|q| q.chars().any(char::is_alphanumeric))
        .collect()
}

/// Parses a question; never fails (unknown wording is free form).
pub fn parse_question(text: &str) -> ParsedQuestion {
    let t = text.trim();
    let parsed = parse_template(t);
    parsed.unwrap_or_else(|| ParsedQuestion {
        kind: QuestionKind::FreeForm,
        phrases: free_form_phrases(t)
            .into_iter()
            .enumerate()
            .map(|(i, text)| ObjectPhrase {
                text,
                role: if i == 0 {
                    PhraseRole::Subject
                } else {
                    PhraseRole::Reference
                },
            })
            .collect(),
    })
}

fn phrase(text: &str, role: PhraseRole) -> ObjectPhrase {
    ObjectPhrase {
        text: clean(text),
        role,
    }
}

/// Lower-case, trim, drop a leading article and the "(s)" plural marker.
fn clean(text: &str) -> String {
    let mut t = text
        .trim()
        .trim_matches(|c: char| c == '.' || c == ',' || c == '?')
        .trim()
        .to_lowercase();
    t = t.replace("(s)", "");
    for article in ["the ", "a ", "an "] {
        if let Some(rest) = t.strip_prefix(article) {
            t = rest.to_string();
        }
    }
    t.trim().to_string()
}

/// Text between `start` and the next `end` after it.
fn between<'a>(text: &'a str, start: &str, end: &str) -> Option<&'a str> {
    let from = text.find(start)? + start.len();
    let rest = &text[from..];
    let to = rest.find(end)?;
    Some(&rest[..to])
}

fn split_list(list: &str) -> Vec<String> {
    list.split(',')
        .map(clean)
        .filter(|s| !s.is_empty())
        .collect()
}

fn parse_template(t: &str) -> Option<ParsedQuestion> {
    use PhraseRole::*;
    use QuestionKind::*;
    let q = |kind, phrases: Vec<ObjectPhrase>| {
        if phrases.iter().any(|p| p.text.is_empty()) {
            None
        } else {
            Some(ParsedQuestion { kind, phrases })
        }
    };
    if let Some(rest) = t.strip_prefix("How many ") {
        let cat = rest
            .split_once(" are in this room")
            .or_else(|| rest.split_once(" is in this room"))?
            .0;
        return q(ObjectCounting, vec![phrase(cat, Subject)]);
    }
    if t.starts_with("What is the length of the longest dimension") {
        let cat = between(t, "(length, width, or height) of the ", ", measured")?;
        return q(ObjectSize, vec![phrase(cat, Subject)]);
    }
    if t.starts_with("What is the size of this room") {
        return Some(ParsedQuestion {
            kind: RoomSize,
            phrases: Vec::new(),
        });
    }
    if t.contains("what is the direct distance between the ") {
        let pair = between(t, "distance between the ", " (in meters)")
            .or_else(|| between(t, "distance between the ", "?"))?;
        let (a, b) = pair.split_once(" and the ")?;
        return q(AbsDistance, vec![phrase(a, Subject), phrase(b, Reference)]);
    }
    if t.contains("which of these objects (") {
        let choices = between(t, "which of these objects (", ")")?;
        let reference =
            between(t, "closest to the ", "?").or_else(|| between(t, "farthest from the ", "?"))?;
        let mut phrases = vec![phrase(reference, Reference)];
        phrases.extend(
            split_list(choices)
                .into_iter()
                .map(|text| ObjectPhrase { text, role: Choice }),
        );
        return q(RelDistance, phrases);
    }
    if t.starts_with("If I am standing by the ") {
        let p = between(t, "standing by the ", " and facing the ")?;
        let o = between(t, " and facing the ", ", is the ")?;
        let queried = between(t, ", is the ", " to ")?;
        let kind = if t.contains("front-left") {
            RelDirectionHard
        } else if t.contains("to my left, right, or back") {
            RelDirectionMedium
        } else {
            RelDirectionEasy
        };
        return q(
            kind,
            vec![
                phrase(queried, Subject),
                phrase(p, Standpoint),
                phrase(o, Reference),
            ],
        );
    }
    if t.contains("first-time appearance order") {
        let list = t.rsplit_once(':')?.1;
        let phrases: Vec<ObjectPhrase> = split_list(list)
            .into_iter()
            .map(|text| ObjectPhrase { text, role: Choice })
            .collect();
        return if phrases.is_empty() {
            None
        } else {
            q(AppearanceOrder, phrases)
        };
    }
    if t.starts_with("You are a robot beginning at the ") {
        let start = between(t, "beginning at the ", " facing the ")?;
        let facing = between(t, " facing the ", ". ")?;
        let dest =
            between(t, "navigate to the ", ". ").or_else(|| between(t, "navigate to the ", "."))?;
        return q(
            RoutePlanning,
            vec![
                phrase(start, Standpoint),
                phrase(facing, Reference),
                phrase(dest, Destination),
            ],
        );
    }
    None
}

/// Words that never name an object: function words, spatial relations, request verbs and
/// measurement vocabulary.
const STOP_WORDS: &[&str] = &[
    "a",
    "an",
    "the",
    "this",
    "that",
    "these",
    "those",
    "my",
    "your",
    "our",
    "his",
    "her",
    "its",
    "their",
    "me",
    "you",
    "i",
    "we",
    "it",
    "he",
    "she",
    "they",
    "them",
    "us",
    "some",
    "any",
    "all",
    "each",
    "every",
    "other",
    "another",
    "of",
    "to",
    "in",
    "into",
    "on",
    "onto",
    "at",
    "by",
    "for",
    "from",
    "with",
    "without",
    "and",
    "or",
    "but",
    "so",
    "as",
    "if",
    "then",
    "than",
    "is",
    "are",
    "was",
    "were",
    "be",
    "been",
    "am",
    "do",
    "does",
    "did",
    "can",
    "could",
    "will",
    "would",
    "should",
    "may",
    "might",
    "must",
    "shall",
    "have",
    "has",
    "had",
    "please",
    "what",
    "which",
    "where",
    "who",
    "whom",
    "how",
    "many",
    "much",
    "when",
    "why",
    "there",
    "here",
    "beside",
    "besides",
    "near",
    "nearest",
    "next",
    "behind",
    "front",
    "between",
    "above",
    "below",
    "under",
    "underneath",
    "over",
    "top",
    "bottom",
    "left",
    "right",
    "back",
    "around",
    "across",
    "along",
    "inside",
    "outside",
    "close",
    "closest",
    "closer",
    "far",
    "farthest",
    "further",
    "furthest",
    "nearby",
    "opposite",
    "against",
    "toward",
    "towards",
    "up",
    "down",
    "grab",
    "get",
    "pick",
    "take",
    "bring",
    "give",
    "put",
    "place",
    "find",
    "show",
    "go",
    "move",
    "walk",
    "turn",
    "look",
    "see",
    "fetch",
    "hand",
    "open",
    "close",
    "locate",
    "point",
    "tell",
    "measure",
    "measuring",
    "count",
    "navigate",
    "reach",
    "stand",
    "standing",
    "facing",
    "face",
    "distance",
    "size",
    "length",
    "width",
    "height",
    "meters",
    "metres",
    "meter",
    "metre",
    "centimeters",
    "cm",
    "m",
    "room",
    "object",
    "objects",
    "thing",
    "things",
    "one",
    "two",
    "three",
    "four",
    "five",
    "first",
    "second",
    "last",
    "big",
    "small",
    "large",
    "little",
    "also",
    "just",
    "only",
    "very",
    "not",
    "no",
    "yes",
    "side",
    "corner",
    "end",
    "way",
];

/// Candidate object phrases of free-form text: maximal runs of non-stop-words, at most the
/// last three words of a run (English noun phrases end in their head noun).
pub fn free_form_phrases(text: &str) -> Vec<String> {
    let lower = text.to_lowercase().replace("(s)", "");
    let mut phrases = Vec::new();
    let mut run: Vec<&str> = Vec::new();
    let flush = |run: &mut Vec<&str>, phrases: &mut Vec<String>| {
        if !run.is_empty() {
            let start = run.len().saturating_sub(3);
            let p = run[start..].join(" ");
            if !phrases.contains(&p) {
                phrases.push(p);
            }
            run.clear();
        }
    };
    for word in lower.split(|c: char| !(c.is_alphanumeric() || c == '\'' || c == '-')) {
        let w = word.trim_matches(|c| c == '\'' || c == '-');
        if w.is_empty() || STOP_WORDS.contains(&w) || w.chars().all(|c| c.is_ascii_digit()) {
            flush(&mut run, &mut phrases);
        } else {
            run.push(w);
        }
    }
    flush(&mut run, &mut phrases);
    phrases
}

#[cfg(test)]
mod tests {
    use super::*;

    fn texts(p: &ParsedQuestion) -> Vec<&str> {
        p.phrases.iter().map(|x| x.text.as_str()).collect()
    }

    #[test]
    fn every_template_parses() {
        let cases: [(&str, QuestionKind, &[&str]); 10] = [
            ("How many sofa(s) are in this room?", QuestionKind::ObjectCounting, &["sofa"]),
            (
                "What is the length of the longest dimension (length, width, or height) of the table lamp, measured in centimeters?",
                QuestionKind::ObjectSize,
                &["table lamp"],
            ),
            (
                "What is the size of this room (in square meters)? If multiple rooms are shown, estimate the size of the combined space.",
                QuestionKind::RoomSize,
                &[],
            ),
            (
                "Measuring from the closest point of each object, what is the direct distance between the refrigerator and the washer (in meters)?",
                QuestionKind::AbsDistance,
                &["refrigerator", "washer"],
            ),
            (
                "Measuring from the closest point of each object, which of these objects (bed, tv, chair, stool) is the closest to the sofa?",
                QuestionKind::RelDistance,
                &["sofa", "bed", "tv", "chair", "stool"],
            ),
            (
                "If I am standing by the sofa and facing the tv, is the table to the left or the right of the tv?",
                QuestionKind::RelDirectionEasy,
                &["table", "sofa", "tv"],
            ),
            (
                "If I am standing by the bed and facing the door, is the lamp to my left, right, or back? An object is to my back if I would have to turn at least 135 degrees in order to face it.",
                QuestionKind::RelDirectionMedium,
                &["lamp", "bed", "door"],
            ),
            (
                "If I am standing by the stove and facing the sink, is the refrigerator to my front-left, front-right, back-left, or back-right? The directions refer to the quadrants of a Cartesian plane (if I am standing at the origin and facing along the positive y-axis).",
                QuestionKind::RelDirectionHard,
                &["refrigerator", "stove", "sink"],
            ),
            (
                "What will be the first-time appearance order of the following categories in the video: chair, tv, bed, toilet?",
                QuestionKind::AppearanceOrder,
                &["chair", "tv", "bed", "toilet"],
            ),
            (
                "You are a robot beginning at the bed facing the tv. You want to navigate to the toilet. You will perform the following actions (Note: for each [please fill in], choose either 'turn back,' 'turn left,' or 'turn right.'): 1. [please fill in] 2. Go forward until the toilet.",
                QuestionKind::RoutePlanning,
                &["bed", "tv", "toilet"],
            ),
        ];
        for (text, kind, phrases) in cases {
            let p = parse_question(text);
            assert_eq!(p.kind, kind, "{text}");
            assert_eq!(texts(&p), phrases, "{text}");
        }
    }

    #[test]
    fn a_query_splits_into_its_questions() {
        let q = "What is the size of this room (in square meters)? If multiple rooms are shown, \
                 estimate the size of the combined space.\n  How many chair(s) are in this room?\n\
                 \n ? \nwhere is my cup? and the laptop?";
        let parts = split_questions(q);
        assert_eq!(
            parts,
            vec![
                "What is the size of this room (in square meters)? If multiple rooms are shown, \
                 estimate the size of the combined space.",
                "How many chair(s) are in this room?",
                "where is my cup? and the laptop?",
            ]
        );
        assert_eq!(parse_question(parts[0]).kind, QuestionKind::RoomSize);
        assert_eq!(parse_question(parts[1]).kind, QuestionKind::ObjectCounting);
        assert!(split_questions(" ? \n").is_empty());
        assert_eq!(split_questions("grab the cup"), vec!["grab the cup"]);
    }

    #[test]
    fn free_form_finds_object_phrases() {
        let p = parse_question("Grab the cup beside the laptop");
        assert_eq!(p.kind, QuestionKind::FreeForm);
        assert_eq!(texts(&p), vec!["cup", "laptop"]);
        assert_eq!(p.phrases[0].role, PhraseRole::Subject);
        assert_eq!(
            free_form_phrases("Is the red coffee mug to the left of the dining table?"),
            vec!["red coffee mug", "dining table"]
        );
        assert!(free_form_phrases("").is_empty());
    }
}
