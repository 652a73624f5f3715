//! The fuzz targets on stable: every file of `fuzz/corpus/<target>/` (the inputs libFuzzer
//! kept, and the seeds) and a few thousand deterministic mutations of them. A panic fails
//! the test; the seeds must be accepted, so a reader that starts refusing good input fails
//! too.

use std::path::{Path, PathBuf};

const MUTATIONS_PER_TARGET: usize = 3000;

fn corpus(target: &str) -> Vec<(PathBuf, Vec<u8>)> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../fuzz/corpus")
        .join(target);
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_file())
        .collect();
    files.sort();
    files
        .into_iter()
        .map(|p| {
            let bytes = std::fs::read(&p).unwrap();
            (p, bytes)
        })
        .collect()
}

/// xorshift64*: the same mutations on every run.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

/// One of: flip a byte, insert a byte from the input's own alphabet, delete a run, splice a
/// run from another input, duplicate a run.
fn mutate(rng: &mut Rng, input: &[u8], other: &[u8]) -> Vec<u8> {
    let mut v = input.to_vec();
    for _ in 0..1 + rng.below(4) {
        let at = rng.below(v.len() + 1);
        match rng.below(5) {
            0 if !v.is_empty() => {
                let i = at.min(v.len() - 1);
                v[i] ^= 1 << rng.below(8);
            }
            1 => {
                let b = if v.is_empty() {
                    b'"'
                } else {
                    v[rng.below(v.len())]
                };
                v.insert(at, b);
            }
            2 if !v.is_empty() => {
                let end = (at + 1 + rng.below(16)).min(v.len());
                v.drain(at.min(end)..end);
            }
            3 if !other.is_empty() => {
                let s = rng.below(other.len());
                let e = (s + 1 + rng.below(32)).min(other.len());
                v.splice(at..at, other[s..e].iter().copied());
            }
            _ if !v.is_empty() => {
                let s = rng.below(v.len());
                let e = (s + 1 + rng.below(32)).min(v.len());
                let run: Vec<u8> = v[s..e].to_vec();
                v.splice(at..at, run);
            }
            _ => v.push(b'{'),
        }
    }
    v
}

#[test]
fn every_target_survives_its_corpus_and_mutations_of_it() {
    for target in sm_fuzz_targets::TARGETS {
        let files = corpus(target);
        assert!(!files.is_empty(), "no corpus for {target}");
        let seeds: Vec<&(PathBuf, Vec<u8>)> = files
            .iter()
            .filter(|(p, _)| {
                p.file_name()
                    .and_then(|n| n.to_str())
                    .is_some_and(|n| n.starts_with("seed-"))
            })
            .collect();
        assert!(!seeds.is_empty(), "no seed-* file for {target}");
        for (path, bytes) in &seeds {
            assert_eq!(
                sm_fuzz_targets::run(target, bytes),
                Some(true),
                "{target}: the seed {} is refused",
                path.display()
            );
        }
        for (_, bytes) in &files {
            sm_fuzz_targets::run(target, bytes);
        }
        let mut rng = Rng(0x5EED ^ target.len() as u64);
        for _ in 0..MUTATIONS_PER_TARGET {
            let (_, a) = &files[rng.below(files.len())];
            let (_, b) = &files[rng.below(files.len())];
            sm_fuzz_targets::run(target, &mutate(&mut rng, a, b));
        }
    }
}
