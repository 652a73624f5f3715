//! Both nearest-neighbour directions of `a · bᵀ` computed tile by tile in registers, the
//! similarity matrix never stored. Through ONNX Runtime a frame pair's 4096 x 4096 matrix
//! (64 MiB) is written out and read back by the ONNX path's row-block pass, and those two
//! passes through memory cost more than the arithmetic: on two cores about 19 ms a pair
//! against 8 ms here, and alignment waits for each pair it asks for. Here each tile's
//! cosines are compared with the running row and column bests while still in registers.
//!
//! The results are bit for bit those of the ONNX path: every cosine is the same chain of
//! fused multiply-adds over the descriptor dimensions in order, from zero, which is how
//! ONNX Runtime's SGEMM kernels accumulate one output (the tests compare the two), and the
//! arg-maxes keep the first index of equal values as the ONNX path's row-block pass does.
//! Descriptors that are not all finite and moderate, or a processor without AVX-512, are
//! left to the ONNX path (`None`).

use super::best::MutualBest;

/// Largest descriptor magnitude taken here: no sum can then overflow or make a NaN, so
/// every comparison orders the same values as the ONNX path's (whose arg-max over NaNs
/// this does not imitate).
const MAX_MAGNITUDE: f32 = 1e15;
/// The most dimensions taken: ONNX Runtime sums longer descriptors in blocks of 128 and
/// adds the blocks' sums, which rounds differently from one chain.
const MAX_DIM: usize = 128;
/// The fewest rows of `a` taken: one row goes through ONNX Runtime's matrix-vector kernel,
/// which sums in another order.
const MIN_ROWS: usize = 2;

/// [`MutualBest`] of the rows of `a` against the rows of `b` (`dim` values each), or `None`
/// where the ONNX path must compute it.
pub fn mutual_best_tiled(a: &[f32], b: &[f32], dim: usize) -> Option<MutualBest> {
    if dim == 0 || dim > MAX_DIM || a.is_empty() || b.is_empty() {
        return None;
    }
    if !a.len().is_multiple_of(dim) || !b.len().is_multiple_of(dim) || a.len() / dim < MIN_ROWS {
        return None;
    }
    let moderate = |x: &f32| x.is_finite() && x.abs() <= MAX_MAGNITUDE;
    if !a.iter().all(moderate) || !b.iter().all(moderate) {
        return None;
    }
    #[cfg(target_arch = "x86_64")]
    {
        let (n, m) = (a.len() / dim, b.len() / dim);
        // Indices travel in 32-bit lanes.
        let fits = n <= i32::MAX as usize && m <= i32::MAX as usize;
        if fits && std::is_x86_feature_detected!("avx512f") {
            return Some(avx512::mutual_best(a, b, n, m, dim));
        }
    }
    None
}

#[cfg(target_arch = "x86_64")]
mod avx512 {
    use std::arch::x86_64::*;

    use super::super::best::{join_blocks, merge_blocks, Block, MutualBest};

    /// Rows of `a` per tile.
    const R: usize = 6;
    /// 16-lane vectors of `b`'s rows per tile: 24 accumulators and 4 loaded vectors fit
    /// the 32 registers.
    const V: usize = 4;
    /// Rows of `b` per tile (a packed panel's width).
    const W: usize = 16 * V;

    /// `b` in panels of `W` rows, dimension-major inside a panel (`panel[k * W + c]` is
    /// dimension `k` of row `c`), so that one load gives 16 rows' values of one dimension.
    /// The last panel repeats `b`'s last row: a copy ties with it and is recorded under
    /// its index, so it changes no arg-max.
    fn pack(b: &[f32], m: usize, dim: usize) -> Vec<f32> {
        let panels = m.div_ceil(W);
        let mut out = vec![0.0f32; panels * dim * W];
        for (p, panel) in out.chunks_exact_mut(dim * W).enumerate() {
            for c in 0..W {
                let row = &b[(p * W + c).min(m - 1) * dim..][..dim];
                for (k, &x) in row.iter().enumerate() {
                    panel[k * W + c] = x;
                }
            }
        }
        out
    }

    pub(super) fn mutual_best(a: &[f32], b: &[f32], n: usize, m: usize, dim: usize) -> MutualBest {
        let packed = pack(b, m, dim);
        let workers = std::thread::available_parallelism().map_or(1, |p| p.get().min(4));
        let rows_per_block = n.div_ceil(workers).max(1);
        let blocks: Vec<Block> = std::thread::scope(|scope| {
            let handles: Vec<_> = (0..n)
                .step_by(rows_per_block)
                .map(|first| {
                    let rows = first..(first + rows_per_block).min(n);
                    let packed = &packed;
                    // SAFETY: the caller checked that the processor has AVX-512F.
                    scope.spawn(move || unsafe { block_best(a, rows, packed, m, dim) })
                })
                .collect();
            join_blocks(handles)
        });
        merge_blocks(blocks, m)
    }

    /// The arg-maxes of rows `rows` of `a`: per row over all of `b`, per row of `b` over
    /// these rows (first index of equal values, both ways). Panel by panel, so that the
    /// panel (16 KiB at 64 dimensions) stays in the first-level cache while every tile of
    /// rows passes it. The processor must have AVX-512F; the pointers stay inside `a` (rows
    /// below `rows.end`), the panel and the padded column arrays.
    #[target_feature(enable = "avx512f")]
    unsafe fn block_best(
        a: &[f32],
        rows: std::ops::Range<usize>,
        packed: &[f32],
        m: usize,
        dim: usize,
    ) -> Block {
        let panels = packed.len() / (dim * W);
        let width = panels * W;
        let mut column_best = vec![f32::NEG_INFINITY; width];
        let mut column_row = vec![rows.start as i32; width];
        let tiles = rows.len().div_ceil(R);
        // Per row of the tiles, 16 lanes' best value and its column: lane `l` holds the
        // first column of the largest value among columns `l`, `l + 16`, ...
        let mut best = vec![_mm512_set1_ps(f32::NEG_INFINITY); tiles * R];
        let mut best_at = vec![_mm512_setzero_si512(); tiles * R];
        let lanes = _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15);
        let last_column = _mm512_set1_epi32((m - 1) as i32);
        let last = rows.end - 1;
        for (p, panel) in packed.chunks_exact(dim * W).enumerate() {
            let index: [__m512i; V] = std::array::from_fn(|v| {
                let column = (p * W + 16 * v) as i32;
                _mm512_min_epi32(
                    _mm512_add_epi32(_mm512_set1_epi32(column), lanes),
                    last_column,
                )
            });
            for t in 0..tiles {
                // A short last tile repeats the block's last row (recorded under its index).
                let at: [usize; R] = std::array::from_fn(|r| (rows.start + t * R + r).min(last));
                let a_rows: [*const f32; R] = at.map(|i| a.as_ptr().add(i * dim));
                let mut acc = [[_mm512_setzero_ps(); V]; R];
                for k in 0..dim {
                    let src = panel.as_ptr().add(k * W);
                    let bk: [__m512; V] = std::array::from_fn(|v| _mm512_loadu_ps(src.add(16 * v)));
                    for r in 0..R {
                        let x = _mm512_set1_ps(*a_rows[r].add(k));
                        for v in 0..V {
                            acc[r][v] = _mm512_fmadd_ps(x, bk[v], acc[r][v]);
                        }
                    }
                }
                // Strictly greater: along a lane the columns (and, per column, the rows)
                // come in increasing order, so the first of equals stays.
                for (r, sums) in acc.iter().enumerate() {
                    let slot = t * R + r;
                    let (mut value, mut column) = (best[slot], best_at[slot]);
                    for (&s, &j) in sums.iter().zip(&index) {
                        let gt = _mm512_cmp_ps_mask::<_CMP_GT_OQ>(s, value);
                        value = _mm512_mask_blend_ps(gt, value, s);
                        column = _mm512_mask_blend_epi32(gt, column, j);
                    }
                    (best[slot], best_at[slot]) = (value, column);
                }
                for v in 0..V {
                    let top = column_best.as_mut_ptr().add(p * W + 16 * v);
                    let who = column_row.as_mut_ptr().add(p * W + 16 * v);
                    let mut value = _mm512_loadu_ps(top);
                    let mut row = _mm512_loadu_si512(who.cast());
                    for (sums, &i) in acc.iter().zip(&at) {
                        let gt = _mm512_cmp_ps_mask::<_CMP_GT_OQ>(sums[v], value);
                        value = _mm512_mask_blend_ps(gt, value, sums[v]);
                        row = _mm512_mask_blend_epi32(gt, row, _mm512_set1_epi32(i as i32));
                    }
                    _mm512_storeu_ps(top, value);
                    _mm512_storeu_si512(who.cast(), row);
                }
            }
        }
        let mut row_best = Vec::with_capacity(rows.len());
        for r in 0..rows.len() {
            let (mut values, mut columns) = ([0f32; 16], [0i32; 16]);
            _mm512_storeu_ps(values.as_mut_ptr(), best[r]);
            _mm512_storeu_si512(columns.as_mut_ptr().cast(), best_at[r]);
            // The row's arg-max: the first column among the lanes holding its largest value.
            let (mut value, mut column) = (values[0], columns[0]);
            for (&x, &j) in values.iter().zip(&columns).skip(1) {
                if x > value || (x == value && j < column) {
                    (value, column) = (x, j);
                }
            }
            row_best.push((column as usize, value));
        }
        column_best.truncate(m);
        column_row.truncate(m);
        Block {
            row_best,
            column_best,
            column_row: column_row.into_iter().map(|i| i as usize).collect(),
        }
    }
}
