//! Parsing VSI-Bench questions (the ten templates, plus light free-form wording) into a
//! typed query, so that every answerer agrees on what is asked.

use sm_memory::labels::normalise;

/// Difficulty level of a relative-direction question.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DirectionLevel {
    /// Left or right of the faced object.
    Easy,
    /// Left, right or back (135° rule).
    Medium,
    /// Quadrants with the viewer facing +y.
    Hard,
}

/// One action of a route-planning question, with its waypoint as a category name.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum RouteAction {
    /// "[please fill in]".
    FillIn,
    /// "Go forward until the X".
    GoTo(String),
}

/// What a question asks.
#[derive(Debug, Clone, PartialEq)]
pub enum Query {
    Counting {
        category: String,
    },
    ObjectSize {
        category: String,
    },
    RoomSize,
    AbsDistance {
        a: String,
        b: String,
    },
    RelDistance {
        target: String,
        candidates: Vec<String>,
    },
    RelDirection {
        level: DirectionLevel,
        standing: String,
        facing: String,
        query: String,
    },
    AppearanceOrder {
        categories: Vec<String>,
    },
    RoutePlanning {
        start: String,
        facing: String,
        destination: String,
        actions: Vec<RouteAction>,
    },
}

impl Query {
    /// VSI-Bench's `question_type` name.
    pub fn question_type(&self) -> &'static str {
        match self {
            Query::Counting { .. } => "object_counting",
            Query::ObjectSize { .. } => "object_size_estimation",
            Query::RoomSize => "room_size_estimation",
            Query::AbsDistance { .. } => "object_abs_distance",
            Query::RelDistance { .. } => "object_rel_distance",
            Query::RelDirection { level, .. } => match level {
                DirectionLevel::Easy => "object_rel_direction_easy",
                DirectionLevel::Medium => "object_rel_direction_medium",
                DirectionLevel::Hard => "object_rel_direction_hard",
            },
            Query::AppearanceOrder { .. } => "obj_appearance_order",
            Query::RoutePlanning { .. } => "route_planning",
        }
    }

    /// Whether the answer is a number (else an option).
    pub fn is_numeric(&self) -> bool {
        matches!(
            self,
            Query::Counting { .. }
                | Query::ObjectSize { .. }
                | Query::RoomSize
                | Query::AbsDistance { .. }
        )
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("cannot parse the question {question:?}: {reason}")]
pub struct QuestionError {
    pub question: String,
    pub reason: String,
}

/// Text strictly between the first `start` and the next `end` after it.
fn between<'a>(text: &'a str, start: &str, end: &str) -> Option<&'a str> {
    let i = text.find(start)? + start.len();
    let rest = &text[i..];
    let j = rest.find(end)?;
    Some(&rest[..j])
}

/// Text after the first `start` up to the first of `ends` (or the end).
fn after_until<'a>(text: &'a str, start: &str, ends: &[&str]) -> Option<&'a str> {
    let i = text.find(start)? + start.len();
    let rest = &text[i..];
    let j = ends
        .iter()
        .filter_map(|e| rest.find(e))
        .min()
        .unwrap_or(rest.len());
    Some(&rest[..j])
}

fn category(text: &str) -> Option<String> {
    let c = normalise(text.trim().trim_end_matches(['?', '.', ',']));
    (!c.is_empty()).then_some(c)
}

fn list(text: &str) -> Vec<String> {
    text.split(',')
        .flat_map(|p| p.split(" and "))
        .filter_map(category)
        .collect()
}

/// Parse a question. Templates are matched on lower-cased text; unrecognised wording is an
/// error, never a guess.
pub fn parse_question(question: &str) -> Result<Query, QuestionError> {
    let fail = |reason: &str| QuestionError {
        question: question.to_string(),
        reason: reason.to_string(),
    };
    let q = question.trim().to_lowercase();
    let q = q.split_whitespace().collect::<Vec<_>>().join(" ");

    if q.contains("navigate to") || q.contains("you are a robot") {
        return parse_route(&q)
            .ok_or_else(|| fail("route planning without start, facing, destination or actions"));
    }
    if q.contains("standing by") && q.contains("facing") {
        return parse_direction(&q)
            .ok_or_else(|| fail("relative direction without the three objects"));
    }
    if q.contains("appearance order") {
        let tail = after_until(&q, "in the video:", &["?"])
            .or_else(|| after_until(&q, "categories:", &["?"]))
            .or_else(|| after_until(&q, "following categories", &["?"]))
            .ok_or_else(|| fail("appearance order without a category list"))?;
        let categories = list(tail.trim_start_matches(':'));
        if categories.len() < 2 {
            return Err(fail("appearance order needs at least two categories"));
        }
        return Ok(Query::AppearanceOrder { categories });
    }
    if q.contains("closest to the") || q.contains("nearest to the") {
        let key = if q.contains("closest to the") {
            "closest to the "
        } else {
            "nearest to the "
        };
        let target = after_until(&q, key, &["?"])
            .and_then(category)
            .ok_or_else(|| fail("relative distance without a target"))?;
        let candidates = between(&q, "objects (", ")").map(list).unwrap_or_default();
        return Ok(Query::RelDistance { target, candidates });
    }
    if q.contains("distance between") {
        let body = after_until(&q, "distance between the ", &[" (in", "?", " in meters"])
            .or_else(|| after_until(&q, "distance between ", &[" (in", "?", " in meters"]))
            .ok_or_else(|| fail("distance without two objects"))?;
        let (a, b) = body
            .split_once(" and the ")
            .or_else(|| body.split_once(" and "))
            .ok_or_else(|| fail("distance without two objects"))?;
        return Ok(Query::AbsDistance {
            a: category(a).ok_or_else(|| fail("empty first object"))?,
            b: category(b).ok_or_else(|| fail("empty second object"))?,
        });
    }
    if let Some(body) = after_until(&q, "how far is the ", &["?"]) {
        if let Some((a, b)) = body.split_once(" from the ") {
            return Ok(Query::AbsDistance {
                a: category(a).ok_or_else(|| fail("empty first object"))?,
                b: category(b).ok_or_else(|| fail("empty second object"))?,
            });
        }
    }
    if q.contains("longest dimension") {
        // "... (length, width, or height) of the {category}, measured in centimeters?"
        let i = q
            .rfind(" of the ")
            .ok_or_else(|| fail("object size without an object"))?;
        let rest = &q[i + " of the ".len()..];
        let end = [",", "?", " measured", " in cm", " in centimeters"]
            .iter()
            .filter_map(|e| rest.find(e))
            .min()
            .unwrap_or(rest.len());
        let category = category(&rest[..end]).ok_or_else(|| fail("empty object"))?;
        return Ok(Query::ObjectSize { category });
    }
    if q.contains("size of this room")
        || q.contains("size of the room")
        || q.contains("area of this room")
        || q.contains("area of the room")
        || q.contains("room size")
        || q.contains("floor area")
    {
        return Ok(Query::RoomSize);
    }
    if let Some(body) = after_until(
        &q,
        "how many ",
        &[" are ", " is ", " in ", " do ", " can ", "?"],
    ) {
        let category = category(body).ok_or_else(|| fail("counting without a category"))?;
        return Ok(Query::Counting {
            category: sm_memory::labels::singular(&category),
        });
    }
    Err(fail("no known question template matches"))
}

fn parse_direction(q: &str) -> Option<Query> {
    let standing = category(between(q, "standing by the ", " and facing")?)?;
    let facing_part = after_until(q, "facing the ", &[", is the ", " is the "])?;
    let facing = category(facing_part)?;
    let i = q.find("facing the ")? + "facing the ".len();
    let after_facing = &q[i..];
    let j = after_facing.find("is the ")? + "is the ".len();
    let query_part = after_until(
        &after_facing[j..],
        "",
        &[" to the ", " to my ", " on the ", " on my ", "?"],
    )?;
    let query = category(query_part)?;
    let level = if q.contains("front-left") || q.contains("front left") || q.contains("quadrant") {
        DirectionLevel::Hard
    } else if q.contains("back") {
        DirectionLevel::Medium
    } else {
        DirectionLevel::Easy
    };
    Some(Query::RelDirection {
        level,
        standing,
        facing,
        query,
    })
}

fn parse_route(q: &str) -> Option<Query> {
    let start = category(after_until(q, "beginning at the ", &[" facing the ", ","])?)?;
    let facing = category(after_until(q, " facing the ", &[". ", ", ", "."])?)?;
    let destination = category(after_until(q, "navigate to the ", &[". ", ", ", "."])?)?;
    // The actions follow the note "(Note: ... 'turn right.'):"; fall back to the text after
    // "following actions".
    let actions_text = q
        .find("):")
        .map(|i| &q[i + 2..])
        .or_else(|| q.find("following actions").map(|i| &q[i..]))?;
    let mut actions = Vec::new();
    let mut rest = actions_text;
    loop {
        let fill = rest.find("[please fill in]");
        let go = rest.find("go forward until the ");
        match (fill, go) {
            (Some(f), g) if g.is_none_or(|g| f < g) => {
                actions.push(RouteAction::FillIn);
                rest = &rest[f + "[please fill in]".len()..];
            }
            (_, Some(g)) => {
                let tail = &rest[g + "go forward until the ".len()..];
                // The waypoint ends at punctuation, a connective, or the next step's number.
                let numbered = tail
                    .char_indices()
                    .zip(tail.chars().skip(1))
                    .find(|((_, c), next)| *c == ' ' && next.is_ascii_digit())
                    .map(|((i, _), _)| i);
                let end = [".", ",", " and ", " then ", "["]
                    .iter()
                    .filter_map(|e| tail.find(e))
                    .chain(numbered)
                    .min()
                    .unwrap_or(tail.len());
                actions.push(RouteAction::GoTo(category(&tail[..end])?));
                rest = &tail[end..];
            }
            _ => break,
        }
    }
    if actions.is_empty() {
        return None;
    }
    Some(Query::RoutePlanning {
        start,
        facing,
        destination,
        actions,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_ten_templates() {
        let p = |s: &str| parse_question(s).unwrap();
        assert_eq!(
            p("How many chair(s) are in this room?"),
            Query::Counting {
                category: "chair".into()
            }
        );
        assert_eq!(
            p("What is the length of the longest dimension (length, width, or height) of the table, measured in centimeters?"),
            Query::ObjectSize { category: "table".into() }
        );
        assert_eq!(
            p("What is the size of this room (in square meters)? If multiple rooms are shown, estimate the size of the combined space."),
            Query::RoomSize
        );
        assert_eq!(
            p("Measuring from the closest point of each object, what is the direct distance between the sofa and the tv (in meters)?"),
            Query::AbsDistance { a: "sofa".into(), b: "tv".into() }
        );
        assert_eq!(
            p("Measuring from the closest point of each object, which of these objects (bed, sofa, tv, stool) is the closest to the table?"),
            Query::RelDistance {
                target: "table".into(),
                candidates: vec!["bed".into(), "sofa".into(), "tv".into(), "stool".into()]
            }
        );
        let dir = |level| Query::RelDirection {
            level,
            standing: "sofa".into(),
            facing: "tv".into(),
            query: "washer".into(),
        };
        assert_eq!(
            p("If I am standing by the sofa and facing the tv, is the washer to the left or the right of the tv?"),
            dir(DirectionLevel::Easy)
        );
        assert_eq!(
            p("If I am standing by the sofa and facing the tv, is the washer to my left, right, or back? An object is to my back if I would have to turn at least 135 degrees in order to face it."),
            dir(DirectionLevel::Medium)
        );
        assert_eq!(
            p("If I am standing by the sofa and facing the tv, is the washer to my front-left, front-right, back-left, or back-right? The directions refer to the quadrants of a Cartesian plane (if I am standing at the origin and facing along the positive y-axis)."),
            dir(DirectionLevel::Hard)
        );
        assert_eq!(
            p("What will be the first-time appearance order of the following categories in the video: chair, tv, bed, stool?"),
            Query::AppearanceOrder {
                categories: vec!["chair".into(), "tv".into(), "bed".into(), "stool".into()]
            }
        );
        assert_eq!(
            p("You are a robot beginning at the bed facing the tv. You want to navigate to the sofa. You will perform the following actions (Note: for each [please fill in], choose either 'turn back,' 'turn left,' or 'turn right.'): 1. [please fill in] 2. Go forward until the table 3. [please fill in] 4. Go forward until the sofa. You have reached the final destination."),
            Query::RoutePlanning {
                start: "bed".into(),
                facing: "tv".into(),
                destination: "sofa".into(),
                actions: vec![
                    RouteAction::FillIn,
                    RouteAction::GoTo("table".into()),
                    RouteAction::FillIn,
                    RouteAction::GoTo("sofa".into()),
                ]
            }
        );
    }

    #[test]
    fn free_form_and_failures() {
        assert_eq!(
            parse_question("how many tables are there?").unwrap(),
            Query::Counting {
                category: "table".into()
            }
        );
        assert_eq!(
            parse_question("How far is the bed from the toilet?").unwrap(),
            Query::AbsDistance {
                a: "bed".into(),
                b: "toilet".into()
            }
        );
        assert!(parse_question("What colour is the sky?").is_err());
        assert!(parse_question("").is_err());
    }
}
