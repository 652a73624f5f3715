//! Multiple-choice options ("A. chair") and reading an answer out of free text.

/// One option: its letter and its text.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Choice {
    pub letter: char,
    pub text: String,
}

/// Parse options such as `"A. chair"`, `"B) sofa"`, `"(C) tv"`, `"D: bed"`; an option
/// without a letter prefix gets the next letter in order.
pub fn parse_options(options: &[String]) -> Vec<Choice> {
    options
        .iter()
        .enumerate()
        .map(|(i, raw)| {
            let fallback = char::from(b'A' + (i % 26) as u8);
            match split_letter(raw) {
                Some((letter, text)) => Choice {
                    letter,
                    text: text.to_string(),
                },
                None => Choice {
                    letter: fallback,
                    text: raw.trim().to_string(),
                },
            }
        })
        .collect()
}

fn split_letter(raw: &str) -> Option<(char, &str)> {
    let t = raw.trim();
    let t = t.strip_prefix('(').unwrap_or(t);
    let mut chars = t.char_indices();
    let (_, c) = chars.next()?;
    if !c.is_ascii_alphabetic() {
        return None;
    }
    let (j, sep) = chars.next()?;
    if !matches!(sep, '.' | ')' | ':') {
        return None;
    }
    Some((c.to_ascii_uppercase(), t[j + sep.len_utf8()..].trim()))
}

/// The first option letter in a reply: a standalone letter among the options' letters,
/// optionally wrapped as `(B)`, `B.`, `B)`, `**B**`, or after "answer:". Letters used as
/// words ("A chair") only count when the reply has no better candidate.
pub fn first_option_letter(reply: &str, letters: &[char]) -> Option<char> {
    let mut weak = None;
    for (k, token) in reply.split_whitespace().enumerate() {
        let core: String = token
            .trim_matches(|c: char| !c.is_ascii_alphanumeric())
            .to_string();
        if core.len() != 1 {
            continue;
        }
        let Some(c) = core.chars().next().map(|c| c.to_ascii_uppercase()) else {
            continue;
        };
        if !letters.contains(&c) {
            continue;
        }
        let decorated = token != core;
        // An unadorned lower-case "a" inside prose is the article.
        let article = core == "a" && !decorated;
        // "A" opening a sentence followed by more words may be the article too.
        let opening_article =
            core == "A" && !decorated && k == 0 && reply.split_whitespace().count() > 1;
        if article || opening_article {
            weak.get_or_insert(c);
            continue;
        }
        return Some(c);
    }
    weak
}

/// The first number in a reply (`-1.5`, `2`, `3.25e1`, `1,234.5`).
pub fn first_number(reply: &str) -> Option<f64> {
    let b = reply.as_bytes();
    let mut i = 0;
    while i < b.len() {
        let starts = b[i].is_ascii_digit()
            || (b[i] == b'-' || b[i] == b'.') && b.get(i + 1).is_some_and(|c| c.is_ascii_digit());
        if !starts {
            i += 1;
            continue;
        }
        let mut j = i + 1;
        let mut seen_dot = b[i] == b'.';
        while j < b.len() {
            let c = b[j];
            let next_digit = b.get(j + 1).is_some_and(|c| c.is_ascii_digit());
            if c.is_ascii_digit() {
                j += 1;
            } else if c == b'.' && !seen_dot && next_digit {
                seen_dot = true;
                j += 1;
            } else if c == b','
                && !seen_dot
                && b.get(j + 1..j + 4)
                    .is_some_and(|d| d.iter().all(u8::is_ascii_digit))
            {
                j += 1;
            } else if (c == b'e' || c == b'E')
                && (next_digit
                    || matches!(b.get(j + 1), Some(b'-') | Some(b'+'))
                        && b.get(j + 2).is_some_and(|c| c.is_ascii_digit()))
            {
                j += 2;
                while j < b.len() && b[j].is_ascii_digit() {
                    j += 1;
                }
                break;
            } else {
                break;
            }
        }
        let text: String = reply[i..j].chars().filter(|c| *c != ',').collect();
        if let Ok(v) = text.parse::<f64>() {
            if v.is_finite() {
                return Some(v);
            }
        }
        i = j;
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn options_with_and_without_letters() {
        let o = parse_options(&[
            "A. chair".into(),
            "B) sofa".into(),
            "(C) tv".into(),
            "bed".into(),
        ]);
        let letters: Vec<char> = o.iter().map(|c| c.letter).collect();
        assert_eq!(letters, vec!['A', 'B', 'C', 'D']);
        assert_eq!(o[1].text, "sofa");
        assert_eq!(o[3].text, "bed");
    }

    #[test]
    fn letters_in_replies() {
        let l = ['A', 'B', 'C', 'D'];
        assert_eq!(first_option_letter("B", &l), Some('B'));
        assert_eq!(first_option_letter("c.", &l), Some('C'));
        assert_eq!(first_option_letter("The answer is (D).", &l), Some('D'));
        assert_eq!(first_option_letter("Answer: **B**", &l), Some('B'));
        assert_eq!(
            first_option_letter("A chair is closest, so C", &l),
            Some('C')
        );
        assert_eq!(first_option_letter("It is E", &l), None);
        assert_eq!(first_option_letter("no idea", &l), None);
    }

    #[test]
    fn numbers_in_replies() {
        assert_eq!(first_number("About 3.5 meters"), Some(3.5));
        assert_eq!(first_number("-2"), Some(-2.0));
        assert_eq!(first_number("1,234.5 cm"), Some(1234.5));
        assert_eq!(first_number(".5"), Some(0.5));
        assert_eq!(first_number("2e1"), Some(20.0));
        assert_eq!(first_number("x = 4."), Some(4.0));
        assert_eq!(first_number("none"), None);
    }
}
