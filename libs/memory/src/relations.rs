//! VSI-Bench's egocentric relations, computed in the floor plane from object centres.
//!
//! Conventions (shared by the question generator and every answerer):
//! - An object's position is its box centre projected on the floor (x, y).
//! - "Standing by P and facing O": the viewer is at P's position, forward = O − P.
//! - Angles are signed, counter-clockwise seen from above (+z), in (−180°, 180°]:
//!   positive = to the viewer's left, negative = to the right.
//! - Easy (left/right of O): the sign of the angle of Q − P (equivalently the side of the
//!   sight line P→O that Q lies on).
//! - Medium (left/right/back): back when |angle| ≥ 135° ("would have to turn at least 135
//!   degrees in order to face it"), else left/right by sign.
//! - Hard (quadrants): the viewer at the origin facing +y, x to the right; front = y > 0,
//!   left = x < 0.
//! - Route planning: the robot starts at `start` heading towards `facing`; "go forward until
//!   X" moves it to X's position and sets its heading to the direction travelled; a
//!   "[please fill in]" turn is judged like the medium relation for the next waypoint:
//!   back when |angle| ≥ 135°, else left/right by sign.
//!
//! Every judgement comes with `margin_deg`, its angular distance to the nearest decision
//! boundary, so that question generators can skip near-ties as VSI-Bench does.

use crate::geometry::{cross, dot, norm, sub, P2};
use crate::MemoryObject;

/// Below this length (metres) a direction is undefined.
const MIN_LEN: f64 = 1e-9;

/// Angle at which "back" starts for medium relations and turns.
pub const BACK_THRESHOLD_DEG: f64 = 135.0;

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RelationError {
    #[error("the viewer's position coincides with {what}: direction undefined")]
    Degenerate { what: &'static str },
    #[error("route step {step}: a turn is not followed by any 'go forward until' waypoint")]
    TurnWithoutTarget { step: usize },
}

/// A relation's value and its distance to the nearest decision boundary.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Judged<T> {
    pub value: T,
    pub margin_deg: f64,
}

/// Where a query point lies for a viewer.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Egocentric {
    /// Metres to the viewer's right (negative = left).
    pub right: f64,
    /// Metres ahead (negative = behind).
    pub forward: f64,
    /// Signed angle from forward, degrees, counter-clockwise (left) positive.
    pub angle_deg: f64,
}

/// The floor-plane position used for relations: the box centre's (x, y).
pub fn position(object: &MemoryObject) -> P2 {
    object.bbox.centre_xy()
}

/// Query point `q` seen by a viewer at `standing` facing `facing`.
pub fn egocentric(standing: P2, facing: P2, q: P2) -> Result<Egocentric, RelationError> {
    let f = sub(facing, standing);
    let d = sub(q, standing);
    let fl = norm(f);
    if fl < MIN_LEN {
        return Err(RelationError::Degenerate {
            what: "the object it faces",
        });
    }
    if norm(d) < MIN_LEN {
        return Err(RelationError::Degenerate {
            what: "the queried object",
        });
    }
    let fu = [f[0] / fl, f[1] / fl];
    let forward = dot(d, fu);
    let left = cross(fu, d);
    Ok(Egocentric {
        right: -left,
        forward,
        angle_deg: left.atan2(forward).to_degrees(),
    })
}

macro_rules! text_enum {
    ($(#[$m:meta])* $name:ident { $($var:ident => $text:literal),+ $(,)? }) => {
        $(#[$m])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
        pub enum $name { $($var),+ }

        impl $name {
            /// All values, in declaration order.
            pub const ALL: &'static [$name] = &[$($name::$var),+];

            /// The wording VSI-Bench uses in options.
            pub fn as_str(self) -> &'static str {
                match self { $($name::$var => $text),+ }
            }

            /// Parse the wording (case-insensitive; spaces, '-' and '_' equivalent).
            pub fn parse(text: &str) -> Option<Self> {
                let t = squash(text);
                $(if t == squash($text) { return Some($name::$var); })+
                None
            }
        }

        impl std::fmt::Display for $name {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str(self.as_str())
            }
        }
    };
}

/// Lower-case with only letters kept, so "front-left", "Front Left" and "front_left" agree.
fn squash(text: &str) -> String {
    text.chars()
        .filter(|c| c.is_alphabetic())
        .flat_map(char::to_lowercase)
        .collect()
}

text_enum!(
    /// Easy relation: left or right of the faced object.
    Side { Left => "left", Right => "right" }
);
text_enum!(
    /// Medium relation: to my left, right, or back.
    Direction { Left => "left", Right => "right", Back => "back" }
);
text_enum!(
    /// Hard relation: the quadrant with the viewer facing +y.
    Quadrant {
        FrontLeft => "front-left",
        FrontRight => "front-right",
        BackLeft => "back-left",
        BackRight => "back-right",
    }
);
text_enum!(
    /// A route-planning turn.
    Turn { Left => "turn left", Right => "turn right", Back => "turn back" }
);

/// "Standing by P and facing O, is Q to the left or the right of O?"
pub fn rel_direction_easy(p: P2, o: P2, q: P2) -> Result<Judged<Side>, RelationError> {
    let e = egocentric(p, o, q)?;
    let a = e.angle_deg.abs();
    Ok(Judged {
        value: if e.angle_deg > 0.0 {
            Side::Left
        } else {
            Side::Right
        },
        margin_deg: a.min(180.0 - a),
    })
}

/// "Standing by P and facing O, is Q to my left, right, or back?" (135° rule).
pub fn rel_direction_medium(p: P2, o: P2, q: P2) -> Result<Judged<Direction>, RelationError> {
    let e = egocentric(p, o, q)?;
    Ok(judge_three_way(
        e.angle_deg,
        Direction::Left,
        Direction::Right,
        Direction::Back,
    ))
}

/// "Standing by P and facing O, is Q to my front-left, front-right, back-left or
/// back-right?" with the viewer facing +y.
pub fn rel_direction_hard(p: P2, o: P2, q: P2) -> Result<Judged<Quadrant>, RelationError> {
    let e = egocentric(p, o, q)?;
    let front = e.forward > 0.0;
    let left = e.right < 0.0;
    let value = match (front, left) {
        (true, true) => Quadrant::FrontLeft,
        (true, false) => Quadrant::FrontRight,
        (false, true) => Quadrant::BackLeft,
        (false, false) => Quadrant::BackRight,
    };
    let a = e.angle_deg.abs();
    Ok(Judged {
        value,
        margin_deg: a.min((a - 90.0).abs()).min(180.0 - a),
    })
}

/// Left/right/back judgement of a signed angle with the 135° rule.
fn judge_three_way<T>(angle_deg: f64, left: T, right: T, back: T) -> Judged<T> {
    let a = angle_deg.abs();
    if a >= BACK_THRESHOLD_DEG {
        Judged {
            value: back,
            margin_deg: a - BACK_THRESHOLD_DEG,
        }
    } else {
        Judged {
            value: if angle_deg > 0.0 { left } else { right },
            margin_deg: a.min(BACK_THRESHOLD_DEG - a),
        }
    }
}

/// One action of a route-planning question.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RouteStep {
    /// "[please fill in]": a turn to be determined.
    Turn,
    /// "Go forward until the X": move to X's position.
    GoTo(P2),
}

/// The turn for every `RouteStep::Turn`, in order (see the module doc for the rule).
pub fn route_turns(
    start: P2,
    facing: P2,
    steps: &[RouteStep],
) -> Result<Vec<Judged<Turn>>, RelationError> {
    let mut position = start;
    let mut heading = sub(facing, start);
    if norm(heading) < MIN_LEN {
        return Err(RelationError::Degenerate {
            what: "the object it faces",
        });
    }
    let mut turns = Vec::new();
    for (i, step) in steps.iter().enumerate() {
        match *step {
            RouteStep::GoTo(p) => {
                let d = sub(p, position);
                if norm(d) >= MIN_LEN {
                    heading = d;
                }
                position = p;
            }
            RouteStep::Turn => {
                let target = steps[i + 1..]
                    .iter()
                    .find_map(|s| match s {
                        RouteStep::GoTo(p) => Some(*p),
                        RouteStep::Turn => None,
                    })
                    .ok_or(RelationError::TurnWithoutTarget { step: i })?;
                let facing_now = [position[0] + heading[0], position[1] + heading[1]];
                let e = egocentric(position, facing_now, target)?;
                turns.push(judge_three_way(
                    e.angle_deg,
                    Turn::Left,
                    Turn::Right,
                    Turn::Back,
                ));
            }
        }
    }
    Ok(turns)
}

#[cfg(test)]
mod tests {
    use super::*;

    // Viewer at the origin facing +x: left is +y, right is -y, behind is -x.
    const P: P2 = [0.0, 0.0];
    const O: P2 = [2.0, 0.0];

    #[test]
    fn egocentric_frame() {
        let e = egocentric(P, O, [1.0, 1.0]).unwrap();
        assert!((e.forward - 1.0).abs() < 1e-12);
        assert!((e.right + 1.0).abs() < 1e-12);
        assert!((e.angle_deg - 45.0).abs() < 1e-12);
        assert!(egocentric(P, P, O).is_err());
        assert!(egocentric(P, O, P).is_err());
    }

    #[test]
    fn easy_left_right() {
        assert_eq!(
            rel_direction_easy(P, O, [3.0, 0.5]).unwrap().value,
            Side::Left
        );
        assert_eq!(
            rel_direction_easy(P, O, [3.0, -0.5]).unwrap().value,
            Side::Right
        );
        // Behind the viewer still uses the side of the sight line.
        assert_eq!(
            rel_direction_easy(P, O, [-1.0, 0.2]).unwrap().value,
            Side::Left
        );
        let j = rel_direction_easy(P, O, [1.0, 1.0]).unwrap();
        assert!((j.margin_deg - 45.0).abs() < 1e-9);
    }

    #[test]
    fn medium_135_rule() {
        let at = |deg: f64| {
            let r = deg.to_radians();
            rel_direction_medium(P, O, [r.cos(), r.sin()])
                .unwrap()
                .value
        };
        assert_eq!(at(10.0), Direction::Left);
        assert_eq!(at(134.0), Direction::Left);
        assert_eq!(at(136.0), Direction::Back);
        assert_eq!(at(-134.0), Direction::Right);
        assert_eq!(at(-136.0), Direction::Back);
        assert_eq!(at(180.0), Direction::Back);
        assert_eq!(at(-60.0), Direction::Right);
        // A rotated viewer: at (1, 1) facing (1, 5) (+y); (-1, 1) is to the left (-x).
        assert_eq!(
            rel_direction_medium([1.0, 1.0], [1.0, 5.0], [-1.0, 1.0])
                .unwrap()
                .value,
            Direction::Left
        );
    }

    #[test]
    fn hard_quadrants_facing_plus_y() {
        // Viewer at origin facing +y, exactly the template's Cartesian frame.
        let p = [0.0, 0.0];
        let o = [0.0, 3.0];
        let q = |x: f64, y: f64| rel_direction_hard(p, o, [x, y]).unwrap().value;
        assert_eq!(q(-1.0, 1.0), Quadrant::FrontLeft);
        assert_eq!(q(1.0, 1.0), Quadrant::FrontRight);
        assert_eq!(q(-1.0, -1.0), Quadrant::BackLeft);
        assert_eq!(q(1.0, -1.0), Quadrant::BackRight);
        // Facing +x: front-left is +x,+y.
        assert_eq!(
            rel_direction_hard(P, O, [1.0, 1.0]).unwrap().value,
            Quadrant::FrontLeft
        );
        assert_eq!(
            rel_direction_hard(P, O, [-1.0, 1.0]).unwrap().value,
            Quadrant::BackLeft
        );
        let j = rel_direction_hard(p, o, [-1.0, 1.0]).unwrap();
        assert!((j.margin_deg - 45.0).abs() < 1e-9);
    }

    #[test]
    fn route_turn_sequence() {
        // Start at origin facing +x; go to (2, 0), then turn to (2, 2): left; then to
        // (4, 2): right; then back to (2, 2): back.
        let steps = [
            RouteStep::GoTo([2.0, 0.0]),
            RouteStep::Turn,
            RouteStep::GoTo([2.0, 2.0]),
            RouteStep::Turn,
            RouteStep::GoTo([4.0, 2.0]),
            RouteStep::Turn,
            RouteStep::GoTo([2.0, 2.1]),
        ];
        let turns: Vec<Turn> = route_turns(P, O, &steps)
            .unwrap()
            .into_iter()
            .map(|t| t.value)
            .collect();
        assert_eq!(turns, vec![Turn::Left, Turn::Right, Turn::Back]);
        assert!(route_turns(P, O, &[RouteStep::Turn]).is_err());
    }

    #[test]
    fn parse_wording() {
        assert_eq!(Quadrant::parse("Front Left"), Some(Quadrant::FrontLeft));
        assert_eq!(Turn::parse("Turn back"), Some(Turn::Back));
        assert_eq!(Direction::parse("BACK"), Some(Direction::Back));
        assert_eq!(Side::parse("up"), None);
    }
}
