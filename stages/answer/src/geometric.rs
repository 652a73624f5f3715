//! `answer.geometric`: a deterministic reasoner that answers every VSI-Bench question type
//! straight from a memory, with the conventions of `sm_memory::relations`. It is the upper
//! bound of what a memory holds: on a ground-truth memory it should answer (nearly) every
//! question right.

use std::time::Instant;

use sm_memory::geometry::{box_distance, floor_area_m2};
use sm_memory::labels::same_category;
use sm_memory::relations::{
    position, rel_direction_easy, rel_direction_hard, rel_direction_medium, route_turns, Direction,
    Quadrant, RelationError, RouteStep, Side, Turn,
};
use sm_memory::{Memory, MemoryObject};

use crate::options::{parse_options, Choice};
use crate::question::{parse_question, DirectionLevel, Query, QuestionError, RouteAction};
use crate::{AnswerOutput, Answerer, Ask, Parsed};

/// Backend name in `answer.json`.
pub const BACKEND: &str = "answer.geometric";

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AnswerError {
    #[error(transparent)]
    Question(#[from] QuestionError),
    #[error("no `{category}` in the memory")]
    NotInMemory { category: String },
    #[error("`{category}` has no first-seen frame in the memory")]
    NoAppearanceFrame { category: String },
    #[error("the memory has no room extent or objects to measure the room")]
    NoRoomSize,
    #[error("the computed answer `{computed}` matches none of the options")]
    NoMatchingOption { computed: String },
    #[error("none of the options names an object in the memory")]
    NoCandidateInMemory,
    #[error(transparent)]
    Relation(#[from] RelationError),
}

/// A solved question: the reply text and the parsed answer.
#[derive(Debug, Clone, PartialEq)]
pub struct Solution {
    pub raw: String,
    pub parsed: Parsed,
}

/// The deterministic answerer.
#[derive(Debug, Clone, Copy, Default)]
pub struct GeometricAnswerer;

impl Answerer for GeometricAnswerer {
    fn backend(&self) -> &str {
        BACKEND
    }

    fn answer(&self, memory: &Memory, ask: &Ask) -> AnswerOutput {
        let t0 = Instant::now();
        let attempt = solve(memory, ask).map(|s| (s.raw, s.parsed));
        AnswerOutput::from_attempt(BACKEND, t0, attempt)
    }
}

/// Answer one question from the memory.
pub fn solve(memory: &Memory, ask: &Ask) -> Result<Solution, AnswerError> {
    let query = parse_question(&ask.question)?;
    let choices = parse_options(&ask.options);
    solve_query(memory, &query, &choices)
}

/// Answer an already parsed question.
pub fn solve_query(
    memory: &Memory,
    query: &Query,
    choices: &[Choice],
) -> Result<Solution, AnswerError> {
    match query {
        Query::Counting { category } => Ok(number(memory.count(category) as f64, 0)),
        Query::ObjectSize { category } => Ok(number(
            representative(memory, category)?
                .bbox
                .longest_dimension_cm(),
            1,
        )),
        Query::RoomSize => floor_area_m2(memory)
            .map(|a| number(a, 2))
            .ok_or(AnswerError::NoRoomSize),
        Query::AbsDistance { a, b } => Ok(number(min_distance(memory, a, b)?, 3)),
        Query::RelDistance { target, candidates } => {
            rel_distance(memory, target, candidates, choices)
        }
        Query::RelDirection {
            level,
            standing,
            facing,
            query,
        } => {
            let p = position(representative(memory, standing)?);
            let o = position(representative(memory, facing)?);
            let q = position(representative(memory, query)?);
            let word = match level {
                DirectionLevel::Easy => rel_direction_easy(p, o, q)?.value.as_str(),
                DirectionLevel::Medium => rel_direction_medium(p, o, q)?.value.as_str(),
                DirectionLevel::Hard => rel_direction_hard(p, o, q)?.value.as_str(),
            };
            let level = *level;
            choose(choices, word, |text| {
                match level {
                    DirectionLevel::Easy => Side::parse(text).map(|s| s.as_str() == word),
                    DirectionLevel::Medium => Direction::parse(text).map(|s| s.as_str() == word),
                    DirectionLevel::Hard => Quadrant::parse(text).map(|s| s.as_str() == word),
                }
                .unwrap_or(false)
            })
        }
        Query::AppearanceOrder { categories } => appearance_order(memory, categories, choices),
        Query::RoutePlanning {
            start,
            facing,
            destination,
            actions,
        } => route(memory, start, facing, destination, actions, choices),
    }
}

fn number(v: f64, decimals: usize) -> Solution {
    Solution {
        raw: format!("{v:.decimals$}"),
        parsed: Parsed::Number(v),
    }
}

/// The instance that stands for a category: the one seen in the most views, then the one
/// with the most fused points, then the largest box. Duplicates in pipeline memories are
/// usually fragments seen in a few views; fused points are thinned to a fixed cap, so a
/// fragment's point count says little (a 0.3 m piece of a bathtub had more than the tub).
pub fn representative<'a>(
    memory: &'a Memory,
    category: &'a str,
) -> Result<&'a MemoryObject, AnswerError> {
    memory
        .objects_of(category)
        .max_by(|a, b| {
            a.frames_seen
                .len()
                .cmp(&b.frames_seen.len())
                .then(a.point_count.cmp(&b.point_count))
                .then(a.bbox.volume().total_cmp(&b.bbox.volume()))
                .then(b.id.cmp(&a.id))
        })
        .ok_or_else(|| AnswerError::NotInMemory {
            category: category.to_string(),
        })
}

/// Closest-point distance between two categories: the minimum over instance pairs.
pub fn min_distance(memory: &Memory, a: &str, b: &str) -> Result<f64, AnswerError> {
    let absent = |c: &str| AnswerError::NotInMemory {
        category: c.to_string(),
    };
    let xs: Vec<&MemoryObject> = memory.objects_of(a).collect();
    let ys: Vec<&MemoryObject> = memory.objects_of(b).collect();
    if xs.is_empty() {
        return Err(absent(a));
    }
    if ys.is_empty() {
        return Err(absent(b));
    }
    xs.iter()
        .flat_map(|x| {
            ys.iter()
                .filter(move |y| y.id != x.id)
                .map(move |y| box_distance(&x.bbox, &y.bbox))
        })
        .reduce(f64::min)
        .ok_or_else(|| absent(b))
}

/// Pick the option that `matches`; without options, answer with the computed text.
fn choose(
    choices: &[Choice],
    computed: &str,
    matches: impl Fn(&str) -> bool,
) -> Result<Solution, AnswerError> {
    if choices.is_empty() {
        return Ok(Solution {
            raw: computed.to_string(),
            parsed: Parsed::Text(computed.to_string()),
        });
    }
    choices
        .iter()
        .find(|c| matches(&c.text))
        .map(letter)
        .ok_or_else(|| AnswerError::NoMatchingOption {
            computed: computed.to_string(),
        })
}

fn letter(c: &Choice) -> Solution {
    Solution {
        raw: format!("{}. {}", c.letter, c.text),
        parsed: Parsed::Letter(c.letter),
    }
}

fn rel_distance(
    memory: &Memory,
    target: &str,
    candidates: &[String],
    choices: &[Choice],
) -> Result<Solution, AnswerError> {
    if memory.count(target) == 0 {
        return Err(AnswerError::NotInMemory {
            category: target.to_string(),
        });
    }
    let names: Vec<(Option<&Choice>, &str)> = if choices.is_empty() {
        candidates.iter().map(|c| (None, c.as_str())).collect()
    } else {
        choices.iter().map(|c| (Some(c), c.text.as_str())).collect()
    };
    let mut best: Option<(f64, Option<&Choice>, &str)> = None;
    for (choice, name) in names {
        // An option absent from the memory cannot be the closest one we know of.
        let Ok(d) = min_distance(memory, name, target) else {
            continue;
        };
        if best.is_none_or(|(bd, _, _)| d < bd) {
            best = Some((d, choice, name));
        }
    }
    match best {
        Some((_, Some(c), _)) => Ok(letter(c)),
        Some((_, None, name)) => Ok(Solution {
            raw: name.to_string(),
            parsed: Parsed::Text(name.to_string()),
        }),
        None => Err(AnswerError::NoCandidateInMemory),
    }
}

fn appearance_order(
    memory: &Memory,
    categories: &[String],
    choices: &[Choice],
) -> Result<Solution, AnswerError> {
    let mut firsts = Vec::with_capacity(categories.len());
    for c in categories {
        if memory.count(c) == 0 {
            return Err(AnswerError::NotInMemory {
                category: c.clone(),
            });
        }
        let first = memory
            .objects_of(c)
            .filter_map(|o| o.first_seen_frame)
            .min()
            .ok_or_else(|| AnswerError::NoAppearanceFrame {
                category: c.clone(),
            })?;
        firsts.push((first, c.clone()));
    }
    firsts.sort_by_key(|(f, _)| *f);
    let order: Vec<String> = firsts.iter().map(|(_, c)| c.clone()).collect();
    let computed = order.join(", ");
    if choices.is_empty() {
        return choose(choices, &computed, |_| false);
    }
    // Each option is charged, for every pair of categories it orders against the memory's
    // first sightings, the frames between those sightings: the exact order costs 0, and
    // so does any order of categories first seen in the same key frame (the memory cannot
    // tell them apart). A multiple-choice question gets the cheapest option rather than no
    // answer when the memory's order (one early fragment, a key frame missed) is in none.
    let first_of = |name: &str| {
        firsts
            .iter()
            .find(|(_, c)| same_category(c, name))
            .map(|(f, _)| *f)
    };
    let cost = |text: &str| -> Option<u64> {
        let listed: Vec<u64> = text
            .split(',')
            .map(str::trim)
            .filter(|s| !s.is_empty())
            .map(first_of)
            .collect::<Option<_>>()?;
        if listed.len() != order.len() {
            return None;
        }
        let mut total = 0;
        for i in 0..listed.len() {
            for j in i + 1..listed.len() {
                total += listed[i].saturating_sub(listed[j]);
            }
        }
        Some(total)
    };
    choices
        .iter()
        .filter_map(|c| cost(&c.text).map(|k| (k, c)))
        .min_by_key(|(k, c)| (*k, c.letter))
        .map(|(_, c)| letter(c))
        .ok_or(AnswerError::NoMatchingOption { computed })
}

fn route(
    memory: &Memory,
    start: &str,
    facing: &str,
    destination: &str,
    actions: &[RouteAction],
    choices: &[Choice],
) -> Result<Solution, AnswerError> {
    let at = |c: &str| representative(memory, c).map(position);
    let mut steps = Vec::with_capacity(actions.len() + 1);
    let mut last_goto: Option<&str> = None;
    for a in actions {
        match a {
            RouteAction::FillIn => steps.push(RouteStep::Turn),
            RouteAction::GoTo(c) => {
                steps.push(RouteStep::GoTo(at(c)?));
                last_goto = Some(c);
            }
        }
    }
    if !last_goto.is_some_and(|c| same_category(c, destination)) {
        steps.push(RouteStep::GoTo(at(destination)?));
    }
    let turns: Vec<Turn> = route_turns(at(start)?, at(facing)?, &steps)?
        .into_iter()
        .map(|j| j.value)
        .collect();
    let computed = turns
        .iter()
        .map(|t| t.as_str())
        .collect::<Vec<_>>()
        .join(", ");
    if choices.is_empty() {
        return Ok(Solution {
            raw: computed.clone(),
            parsed: Parsed::Text(computed),
        });
    }
    // The option agreeing with most turns (all of them on a consistent memory).
    let score = |c: &Choice| {
        let listed: Vec<Option<Turn>> = c.text.split(',').map(Turn::parse).collect();
        let agree = listed
            .iter()
            .zip(&turns)
            .filter(|(a, b)| **a == Some(**b))
            .count();
        if listed.len() == turns.len() {
            agree
        } else {
            agree.saturating_sub(1)
        }
    };
    let best = choices
        .iter()
        .enumerate()
        .max_by(|(i, a), (j, b)| score(a).cmp(&score(b)).then(j.cmp(i)))
        .map(|(_, c)| c);
    match best {
        Some(c) if score(c) > 0 || turns.is_empty() => Ok(letter(c)),
        _ => Err(AnswerError::NoMatchingOption { computed }),
    }
}
