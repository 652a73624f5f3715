//! GBNF grammars that pin the reply to a parseable answer. A 135M model asked for "the
//! option's letter only" otherwise rambles; constrained decoding makes every reply parse:
//! one of the given letters for multiple choice, a plain decimal number otherwise.

use sm_answer::parse_options;

/// Name of the start rule in every grammar built here.
pub const ROOT: &str = "root";

/// A non-negative decimal: up to 6 integer digits and 3 decimals. VSI-Bench's numeric
/// answers (counts, centimetres, metres, square metres) are all non-negative, and bounded
/// repetition ends generation within a few tokens.
pub const NUMBER_GRAMMAR: &str = "root ::= [0-9]{1,6} (\".\" [0-9]{1,3})?\n";

/// The distinct option letters, in order (options parsed as `sm_answer` parses them).
pub fn option_letters(options: &[String]) -> Vec<char> {
    let mut letters: Vec<char> = Vec::new();
    for c in parse_options(options) {
        if !letters.contains(&c.letter) {
            letters.push(c.letter);
        }
    }
    letters
}

/// The grammar whose language is exactly the given letters, each a one-character string.
/// `None` when there are no letters.
pub fn letters_grammar(letters: &[char]) -> Option<String> {
    let alternatives: Vec<String> = letters
        .iter()
        .filter(|c| c.is_ascii_alphabetic())
        .map(|c| format!("\"{c}\""))
        .collect();
    if alternatives.is_empty() {
        return None;
    }
    Some(format!("{ROOT} ::= {}\n", alternatives.join(" | ")))
}

/// The grammar for a question: its option letters when it has options, else a number.
pub fn answer_grammar(options: &[String]) -> String {
    if options.is_empty() {
        return NUMBER_GRAMMAR.to_string();
    }
    letters_grammar(&option_letters(options)).unwrap_or_else(|| NUMBER_GRAMMAR.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn opts(v: &[&str]) -> Vec<String> {
        v.iter().map(|s| s.to_string()).collect()
    }

    #[test]
    fn multiple_choice_grammar_lists_exactly_the_letters() {
        let g = answer_grammar(&opts(&["A. chair", "B. sofa", "C. tv", "D. bed"]));
        assert_eq!(g, "root ::= \"A\" | \"B\" | \"C\" | \"D\"\n");
        // Letters come from the options, not from their position.
        let g = answer_grammar(&opts(&["(B) left", "D: right"]));
        assert_eq!(g, "root ::= \"B\" | \"D\"\n");
        // Options without a letter prefix get A, B, ... in order; duplicates collapse.
        let g = answer_grammar(&opts(&["left", "right", "A. left"]));
        assert_eq!(g, "root ::= \"A\" | \"B\"\n");
    }

    #[test]
    fn numeric_grammar_without_options() {
        assert_eq!(answer_grammar(&[]), NUMBER_GRAMMAR);
        assert!(NUMBER_GRAMMAR.starts_with("root ::= "));
        assert_eq!(letters_grammar(&[]), None);
        assert_eq!(letters_grammar(&['1', '?']), None);
    }
}
