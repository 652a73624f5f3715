//! Category-name matching shared by the question generator and the answerers, so that
//! "chairs", "Chair" and "chair(s)" all name the memory's `chair` objects.

/// Lower-case, trim, `_`/`-` to spaces, collapse spaces, strip a trailing `(s)` and articles.
pub fn normalise(label: &str) -> String {
    let lower = label.trim().to_lowercase().replace(['_', '-'], " ");
    let lower = lower.strip_suffix("(s)").unwrap_or(&lower).to_string();
    let words: Vec<&str> = lower
        .split_whitespace()
        .filter(|w| !matches!(*w, "the" | "a" | "an"))
        .collect();
    words.join(" ")
}

/// Singular form of a normalised label by English plural rules common in object names.
pub fn singular(label: &str) -> String {
    let l = normalise(label);
    if let Some(stem) = l.strip_suffix("ies") {
        if !stem.is_empty() {
            return format!("{stem}y");
        }
    }
    for suffix in ["ches", "shes", "sses", "xes"] {
        if let Some(stem) = l.strip_suffix(suffix) {
            return format!("{stem}{}", &suffix[..suffix.len() - 2]);
        }
    }
    if l.ends_with('s') && !l.ends_with("ss") && l.len() > 2 {
        return l[..l.len() - 1].to_string();
    }
    l
}

/// Detector names (COCO and common variants) of VSI-Bench's categories, so that a pipeline
/// memory labelled by a COCO detector answers questions worded in VSI-Bench's vocabulary.
/// A COCO "oven" is the kitchen range that VSI-Bench calls a stove.
const SYNONYMS: &[(&str, &str)] = &[
    ("couch", "sofa"),
    ("dining table", "table"),
    ("television", "tv"),
    ("tv monitor", "tv"),
    ("tvmonitor", "tv"),
    ("fridge", "refrigerator"),
    ("oven", "stove"),
    ("washing machine", "washer"),
    ("bath", "bathtub"),
    ("bath tub", "bathtub"),
    ("tub", "bathtub"),
];

/// The canonical name of a category: normalised, singular, detector synonyms mapped to
/// VSI-Bench's name.
pub fn canonical(label: &str) -> String {
    let s = singular(label);
    SYNONYMS
        .iter()
        .find(|(from, _)| *from == s)
        .map_or(s, |(_, to)| (*to).to_string())
}

/// Whether two names denote the same category (case, plural, spacing and detector-synonym
/// tolerant).
pub fn same_category(a: &str, b: &str) -> bool {
    let (na, nb) = (normalise(a), normalise(b));
    na == nb || canonical(&na) == canonical(&nb)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plurals_and_case() {
        assert!(same_category("chair", "Chairs"));
        assert!(same_category("chair", "chair(s)"));
        assert!(same_category("trash_can", "trash cans"));
        assert!(same_category("bench", "benches"));
        assert!(same_category("shelf", "the shelf"));
        assert!(same_category("bathtub", "bathtubs"));
        assert!(same_category("glass", "glasses"));
        assert!(!same_category("table", "stool"));
        assert!(!same_category("tv", "tvs stand"));
        assert!(same_category("couch", "sofa"));
        assert!(same_category("sofas", "couches"));
        assert!(same_category("dining table", "table"));
        assert!(same_category("oven", "stove"));
        assert!(!same_category("couch", "chair"));
    }
}
