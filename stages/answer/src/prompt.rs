//! The prompt shared by every VLM backend: instructions, the memory's text block (the
//! object boxes in metres, Figure 9), the question and its options, and the answer format.

use crate::Ask;

/// Build the user prompt. `memory_text` is the rasteriser's text block; `has_image` says
/// whether the BEV image goes with it (the `bev+text` and `points` formats).
pub fn build_prompt(ask: &Ask, memory_text: &str, has_image: bool) -> String {
    let mut p = String::new();
    p.push_str("You are given the spatial memory of an indoor scene, seen from above.\n");
    if has_image {
        p.push_str(
            "The image is a top-down map: x to the right, y up, a grid line every metre \
             (labelled in metres); each object is drawn as its box footprint in its own \
             colour, named in the legend; the triangle marks the camera and its heading.\n",
        );
    }
    p.push_str(
        "Objects (centre x, y, z; size along the box axes; yaw; metres, degrees; z is up):\n",
    );
    p.push_str(memory_text.trim_end());
    p.push_str("\n\nQuestion: ");
    p.push_str(ask.question.trim());
    p.push('\n');
    if ask.options.is_empty() {
        p.push_str("Answer with a single number only, no units or words.\n");
    } else {
        p.push_str("Options:\n");
        for o in &ask.options {
            p.push_str(o.trim());
            p.push('\n');
        }
        p.push_str("Answer with the option's letter only.\n");
    }
    p
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn prompt_contains_everything() {
        let ask = Ask::new("Which is closest to the bed?", &["A. chair", "B. tv"]);
        let p = build_prompt(&ask, "1 chair: centre (1.00, 2.00, 0.40)", true);
        assert!(p.contains("closest to the bed"));
        assert!(p.contains("A. chair\nB. tv\n"));
        assert!(p.contains("centre (1.00, 2.00, 0.40)"));
        assert!(p.contains("letter only"));
        assert!(p.contains("top-down map"));
        let p = build_prompt(&Ask::new("How many chairs?", &[]), "", false);
        assert!(p.contains("single number"));
        assert!(!p.contains("top-down map"));
    }
}
