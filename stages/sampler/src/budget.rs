//! The run-time frame budget `B_t` of Section 4.2: a ranked candidate buffer with warm
//! transitions (Eq. 2) and hysteresis.
//!
//! Continuity comes first: a budget change keeps as many current key frames as the new budget
//! allows (all of them on an increase, the best `B_t` on a decrease), and a utility update
//! swaps a key frame out only when a candidate beats it by more than `margin`.

use std::collections::{BTreeMap, BTreeSet};

use sm_messages::KeyFrames;

/// Key frame set under a changing budget.
#[derive(Debug, Clone, PartialEq)]
pub struct KeyFrameSelector {
    budget: usize,
    margin: f64,
    /// Temporal non-maximum suppression radius (0 = rank by utility only).
    nms_radius: usize,
    /// Candidate buffer: position -> accumulated utility.
    candidates: BTreeMap<usize, f64>,
    keys: BTreeSet<usize>,
    revision: u64,
}

impl KeyFrameSelector {
    /// `margin` ≥ 0 is the hysteresis: how much a candidate must beat a key frame by.
    pub fn new(budget: usize, margin: f64) -> Self {
        Self {
            budget,
            margin: if margin.is_finite() {
                margin.max(0.0)
            } else {
                0.0
            },
            nms_radius: 0,
            candidates: BTreeMap::new(),
            keys: BTreeSet::new(),
            revision: 0,
        }
    }

    /// Temporal non-maximum suppression of the budgeted set: a key frame *covers* the
    /// candidates within `radius` positions of it, and the selection maximises the utility
    /// of the candidates covered (greedy max-coverage), then the key frames' own utility. A
    /// second key frame next to the first covers nothing new, so the budget spreads over
    /// separate occurrences. 0 (the default) covers each frame's own utility only: ranking
    /// by utility, Section 4.2's rule, which piles the budget onto the best-scored
    /// occurrence of a target (utilities peak where kernels overlap) and can leave a second
    /// occurrence elsewhere in the video without a key frame.
    pub fn with_nms_radius(mut self, radius: usize) -> Self {
        self.nms_radius = radius;
        self
    }

    pub fn budget(&self) -> usize {
        self.budget
    }

    pub fn nms_radius(&self) -> usize {
        self.nms_radius
    }

    /// Current key frames, ascending.
    pub fn keys(&self) -> Vec<usize> {
        self.keys.iter().copied().collect()
    }

    /// Replaces the candidate buffer's utilities with `candidates` (position, utility)
    /// — e.g. the frames of a [`crate::Selection`] with their `S` — and rebalances.
    /// Positions absent from the new buffer stop being key frames.
    pub fn update(&mut self, candidates: impl IntoIterator<Item = (usize, f64)>) -> Vec<usize> {
        self.candidates = candidates
            .into_iter()
            .filter(|(_, u)| u.is_finite())
            .collect();
        self.keys.retain(|k| self.candidates.contains_key(k));
        self.rebalance(true);
        self.keys()
    }

    /// Warm transition to a new budget (Eq. 2): `|τ_t ∩ τ_{t−1}| = min(|τ_{t−1}|, B_t)`.
    /// Continuity is prioritised: a budget change only prunes or adds, it never swaps.
    pub fn set_budget(&mut self, budget: usize) -> Vec<usize> {
        self.budget = budget;
        self.rebalance(false);
        self.keys()
    }

    /// The selection as a message; `index_of` maps positions to video frame indices (the
    /// filter's kept frames), identity when `None`.
    pub fn key_frames(&self, index_of: Option<&[u64]>, scored: &[usize]) -> KeyFrames {
        let map = |p: usize| match index_of {
            Some(m) => m.get(p).copied().unwrap_or(p as u64),
            None => p as u64,
        };
        KeyFrames {
            revision: self.revision,
            budget: self.budget as u64,
            indices: self.keys.iter().map(|&p| map(p)).collect(),
            scores: self
                .keys
                .iter()
                .map(|k| self.candidates.get(k).copied().unwrap_or(0.0))
                .collect(),
            scored: scored.iter().map(|&p| map(p)).collect(),
        }
    }

    fn utility(&self, p: usize) -> f64 {
        self.candidates
            .get(&p)
            .copied()
            .unwrap_or(f64::NEG_INFINITY)
    }

    /// Candidates within the radius of `p` (itself included), with their utility ≥ 0.
    fn around(&self, p: usize) -> impl Iterator<Item = (usize, f64)> + '_ {
        let lo = p.saturating_sub(self.nms_radius);
        let hi = p.saturating_add(self.nms_radius);
        self.candidates
            .range(lo..=hi)
            .map(|(&x, &u)| (x, u.max(0.0)))
    }

    /// For every candidate, how many key frames lie within the radius of it.
    fn cover_counts(&self) -> BTreeMap<usize, usize> {
        let mut counts: BTreeMap<usize, usize> = self.candidates.keys().map(|&x| (x, 0)).collect();
        for &k in &self.keys {
            for (x, _) in self.around(k) {
                if let Some(c) = counts.get_mut(&x) {
                    *c += 1;
                }
            }
        }
        counts
    }

    /// Utility the coverage loses when key frame `k` goes.
    fn loss(&self, k: usize, counts: &BTreeMap<usize, usize>) -> f64 {
        self.around(k)
            .filter(|(x, _)| counts.get(x) == Some(&1))
            .map(|(_, u)| u)
            .sum()
    }

    /// Utility the coverage gains when `c` joins, after `removed` (if any) has gone.
    fn gain(&self, c: usize, counts: &BTreeMap<usize, usize>, removed: Option<usize>) -> f64 {
        let r = self.nms_radius;
        self.around(c)
            .filter(|(x, _)| {
                let n = counts.get(x).copied().unwrap_or(0);
                let freed = removed.is_some_and(|k| k.abs_diff(*x) <= r);
                n == usize::from(freed)
            })
            .map(|(_, u)| u)
            .sum()
    }

    /// The key frame to prune first: the least coverage lost, then the lowest utility, then
    /// the later position.
    fn weakest_key(&self) -> Option<usize> {
        let counts = self.cover_counts();
        self.keys
            .iter()
            .map(|&k| (self.loss(k, &counts), self.utility(k), k))
            .min_by(|a, b| {
                a.0.total_cmp(&b.0)
                    .then(a.1.total_cmp(&b.1))
                    .then(b.2.cmp(&a.2))
            })
            .map(|(_, _, k)| k)
    }

    /// The candidate to add first: the most coverage gained, then the best utility, then
    /// the earlier position.
    fn strongest_outside(&self) -> Option<usize> {
        let counts = self.cover_counts();
        self.candidates
            .keys()
            .filter(|p| !self.keys.contains(p))
            .map(|&c| (self.gain(c, &counts, None), self.utility(c), c))
            .max_by(|a, b| {
                a.0.total_cmp(&b.0)
                    .then(a.1.total_cmp(&b.1))
                    .then(b.2.cmp(&a.2))
            })
            .map(|(_, _, c)| c)
    }

    fn rebalance(&mut self, swap: bool) {
        let before = self.keys.clone();
        // Decrease: prune the weakest key frames.
        while self.keys.len() > self.budget {
            match self.weakest_key() {
                Some(k) => self.keys.remove(&k),
                None => break,
            };
        }
        // Increase: add the most informative candidates.
        while self.keys.len() < self.budget {
            match self.strongest_outside() {
                Some(c) => self.keys.insert(c),
                None => break,
            };
        }
        if swap {
            self.swap_with_hysteresis();
        }
        if self.keys != before {
            self.revision += 1;
        }
    }

    /// Hysteresis: the best single swap of a candidate for a key frame is made only when
    /// it raises the covered utility by more than `margin`, or keeps it and the candidate's
    /// own utility beats the key frame's by more than `margin`. Radius 0 covers a frame's
    /// own utility only, so this is "a candidate must beat the weakest key frame by the
    /// margin". The covered utility never falls and every swap raises it or the key frames'
    /// utility by more than the margin (or strictly), so the loop ends.
    fn swap_with_hysteresis(&mut self) {
        const EPS: f64 = 1e-12;
        loop {
            let counts = self.cover_counts();
            let mut best: Option<(usize, usize, f64, f64)> = None;
            for &c in self.candidates.keys().filter(|p| !self.keys.contains(p)) {
                for &k in &self.keys {
                    let delta = self.gain(c, &counts, Some(k)) - self.loss(k, &counts);
                    let lift = self.utility(c) - self.utility(k);
                    let better = match best {
                        None => true,
                        Some((_, _, d, l)) => delta > d + EPS || (delta > d - EPS && lift > l),
                    };
                    if better {
                        best = Some((c, k, delta, lift));
                    }
                }
            }
            match best {
                Some((c, k, delta, lift))
                    if delta > self.margin + EPS || (delta > -EPS && lift > self.margin) =>
                {
                    self.keys.remove(&k);
                    self.keys.insert(c);
                }
                _ => break,
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn buffer(n: usize) -> Vec<(usize, f64)> {
        // Utilities 1.0 + position / 10, so higher positions are better.
        (0..n).map(|p| (p * 3, 1.0 + p as f64 / 10.0)).collect()
    }

    fn overlap(a: &[usize], b: &[usize]) -> usize {
        a.iter().filter(|x| b.contains(x)).count()
    }

    #[test]
    fn budget_decrease_keeps_the_best_old_frames() {
        let mut s = KeyFrameSelector::new(6, 0.1);
        let old = s.update(buffer(10));
        assert_eq!(old, vec![12, 15, 18, 21, 24, 27]);
        let new = s.set_budget(3);
        assert_eq!(new.len(), 3);
        // Eq. 2: the overlap is as large as the new budget allows.
        assert_eq!(overlap(&old, &new), 3);
        assert_eq!(new, vec![21, 24, 27]);
    }

    #[test]
    fn budget_increase_keeps_every_old_frame() {
        let mut s = KeyFrameSelector::new(3, 0.1);
        let old = s.update(buffer(10));
        let new = s.set_budget(7);
        assert_eq!(new.len(), 7);
        assert_eq!(overlap(&old, &new), 3);
        // The added frames are the best remaining candidates.
        assert_eq!(new, vec![9, 12, 15, 18, 21, 24, 27]);
        // Beyond the buffer the selection stops growing (|τ| ≤ B_t).
        assert_eq!(s.set_budget(50).len(), 10);
    }

    #[test]
    fn repeated_budget_changes_keep_min_overlap() {
        let mut s = KeyFrameSelector::new(5, 0.2);
        let mut prev = s.update(buffer(20));
        for b in [2usize, 9, 4, 4, 12, 1, 7] {
            let old_b = prev.len();
            let next = s.set_budget(b);
            assert!(overlap(&prev, &next) >= old_b.min(b));
            prev = next;
        }
    }

    #[test]
    fn hysteresis_prevents_oscillation() {
        // Frame 10 is the key frame; 20 alternates around it by 0.05 < margin 0.1.
        let mut s = KeyFrameSelector::new(1, 0.1);
        assert_eq!(s.update([(10, 1.0), (20, 0.9)]), vec![10]);
        let rev = s.key_frames(None, &[]).revision;
        for round in 0..10 {
            let (a, b) = if round % 2 == 0 {
                (1.0, 1.05)
            } else {
                (1.05, 1.0)
            };
            assert_eq!(s.update([(10, a), (20, b)]), vec![10], "round {round}");
        }
        assert_eq!(s.key_frames(None, &[]).revision, rev);
        // Without a margin the same sequence flips every time.
        let mut z = KeyFrameSelector::new(1, 0.0);
        z.update([(10, 1.0), (20, 0.9)]);
        let mut flips = 0;
        let mut last = z.keys();
        for round in 0..10 {
            let (a, b) = if round % 2 == 0 {
                (1.0, 1.05)
            } else {
                (1.05, 1.0)
            };
            let k = z.update([(10, a), (20, b)]);
            if k != last {
                flips += 1;
            }
            last = k;
        }
        assert_eq!(flips, 10);
        // A clear winner (beyond the margin) does replace the key frame.
        assert_eq!(s.update([(10, 1.0), (20, 1.2)]), vec![20]);
    }

    #[test]
    fn key_frames_message_maps_positions() {
        let mut s = KeyFrameSelector::new(2, 0.0);
        s.update([(0, 2.0), (1, 3.0), (2, 1.0)]);
        let kf = s.key_frames(Some(&[10, 20, 30]), &[0, 1, 2]);
        assert_eq!(kf.indices, vec![10, 20]);
        assert_eq!(kf.scores, vec![2.0, 3.0]);
        assert_eq!(kf.scored, vec![10, 20, 30]);
        assert_eq!(kf.budget, 2);
    }

    /// Two occurrences of a target: a long, well-scored one (10..=20, peak 3.0 at 15) and a
    /// short, weaker one (60..=64, peak 2.0 at 62).
    fn two_occurrences() -> Vec<(usize, f64)> {
        let a = (10..=20).map(|p: usize| (p, 3.0 - 0.1 * p.abs_diff(15) as f64));
        let b = (60..=64).map(|p: usize| (p, 2.0 - 0.1 * p.abs_diff(62) as f64));
        a.chain(b).collect()
    }

    #[test]
    fn nms_covers_a_second_occurrence() {
        // By utility the whole budget goes to the peak of the first occurrence.
        let mut top = KeyFrameSelector::new(3, 0.1);
        assert_eq!(top.update(two_occurrences()), vec![14, 15, 16]);
        // Radius 5: 15 covers all of 10..=20, so the second key frame is the one that
        // covers the second occurrence (its peak, 62); with everything covered, the third
        // slot takes the best remaining utility (14 before 16 on the tie).
        let mut nms = KeyFrameSelector::new(3, 0.1).with_nms_radius(5);
        assert_eq!(nms.update(two_occurrences()), vec![14, 15, 62]);
        // Radius 4: 15 covers 11..=19, 62 the second occurrence, 14 then picks up 10; the
        // swap 15 -> 16 covers 20 as well (gain 2.5 + 2.6 against a loss of 2.6 > margin).
        let mut r4 = KeyFrameSelector::new(3, 0.1).with_nms_radius(4);
        assert_eq!(r4.update(two_occurrences()), vec![14, 16, 62]);
        // Everything is covered: a larger budget adds by utility.
        assert_eq!(r4.set_budget(4), vec![14, 15, 16, 62]);
    }

    #[test]
    fn nms_budget_changes_keep_eq_2_overlap() {
        let mut s = KeyFrameSelector::new(3, 0.1).with_nms_radius(5);
        let old = s.update(two_occurrences());
        // Decrease: the redundant, weaker frame 14 goes first.
        let down = s.set_budget(2);
        assert_eq!(down, vec![15, 62]);
        assert_eq!(overlap(&old, &down), 2);
        // Increase: every old frame stays, the best remaining one joins.
        let up = s.set_budget(3);
        assert_eq!(up, vec![14, 15, 62]);
        assert_eq!(overlap(&down, &up), 2);
        let mut prev = up;
        for b in [1usize, 6, 2, 9, 3, 3, 12] {
            let old_b = prev.len();
            let next = s.set_budget(b);
            assert_eq!(next.len(), b.min(16));
            assert!(
                overlap(&prev, &next) >= old_b.min(b),
                "{prev:?} -> {next:?}"
            );
            prev = next;
        }
    }

    #[test]
    fn nms_swaps_for_a_new_occurrence_and_not_for_noise() {
        let first: Vec<(usize, f64)> = (10..=20)
            .map(|p: usize| (p, 3.0 - 0.1 * p.abs_diff(15) as f64))
            .collect();
        let mut s = KeyFrameSelector::new(2, 0.1).with_nms_radius(5);
        // Only one occurrence: both key frames in it.
        assert_eq!(s.update(first.clone()), vec![14, 15]);
        // A second occurrence appears in the buffer: the redundant key frame makes way for
        // it although its utility is lower.
        assert_eq!(s.update(two_occurrences()), vec![15, 62]);
        let rev = s.key_frames(None, &[]).revision;
        // Utilities of the kept frames wobble by less than the margin: nothing moves.
        for round in 0..6 {
            let d = if round % 2 == 0 { 0.05 } else { -0.05 };
            let wobble: Vec<(usize, f64)> = two_occurrences()
                .into_iter()
                .map(|(p, u)| {
                    if p == 61 || p == 63 {
                        (p, u + 0.1 + d)
                    } else {
                        (p, u)
                    }
                })
                .collect();
            assert_eq!(s.update(wobble), vec![15, 62], "round {round}");
        }
        assert_eq!(s.key_frames(None, &[]).revision, rev);
    }
}
