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
            candidates: BTreeMap::new(),
            keys: BTreeSet::new(),
            revision: 0,
        }
    }

    pub fn budget(&self) -> usize {
        self.budget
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
        self.rebalance();
        self.keys()
    }

    /// Warm transition to a new budget (Eq. 2): `|τ_t ∩ τ_{t−1}| = min(|τ_{t−1}|, B_t)`.
    pub fn set_budget(&mut self, budget: usize) -> Vec<usize> {
        self.budget = budget;
        self.rebalance();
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

    /// Ranked by utility, ties broken by position so the order is deterministic.
    fn ranked(&self, set: impl Iterator<Item = usize>, best_first: bool) -> Vec<usize> {
        let mut v: Vec<usize> = set.collect();
        v.sort_by(|a, b| {
            let o = self.utility(*a).total_cmp(&self.utility(*b)).then(b.cmp(a));
            if best_first {
                o.reverse()
            } else {
                o
            }
        });
        v
    }

    fn rebalance(&mut self) {
        let before = self.keys.clone();
        // Decrease: prune the lowest-utility key frames.
        if self.keys.len() > self.budget {
            let worst_first = self.ranked(self.keys.iter().copied(), false);
            let excess = self.keys.len() - self.budget;
            for p in worst_first.into_iter().take(excess) {
                self.keys.remove(&p);
            }
        }
        // Increase: add the most informative candidates.
        if self.keys.len() < self.budget {
            let outside = self.ranked(
                self.candidates
                    .keys()
                    .copied()
                    .filter(|p| !self.keys.contains(p)),
                true,
            );
            let room = self.budget - self.keys.len();
            self.keys.extend(outside.into_iter().take(room));
        }
        // Hysteresis: swap only when a candidate beats the weakest key frame by > margin.
        loop {
            let best_out = self
                .ranked(
                    self.candidates
                        .keys()
                        .copied()
                        .filter(|p| !self.keys.contains(p)),
                    true,
                )
                .first()
                .copied();
            let worst_in = self
                .ranked(self.keys.iter().copied(), false)
                .first()
                .copied();
            match (best_out, worst_in) {
                (Some(c), Some(k)) if self.utility(c) > self.utility(k) + self.margin => {
                    self.keys.remove(&k);
                    self.keys.insert(c);
                }
                _ => break,
            }
        }
        if self.keys != before {
            self.revision += 1;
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
}
