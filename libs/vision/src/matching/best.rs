//! What both nearest-neighbour directions of a similarity come to, however computed (the
//! matrix from ONNX Runtime read in row blocks, or tiles in registers), and how the row
//! blocks' partial answers are put together.

/// Nearest neighbours both ways in a row-major `n x m` similarity matrix.
#[derive(Debug, PartialEq)]
pub struct MutualBest {
    /// For each row: the column of its largest value, and that value.
    pub a_to_b: Vec<(usize, f32)>,
    /// For each column: the row of its largest value.
    pub b_to_a: Vec<usize>,
}

/// One row block's arg-maxes: per row, and per column over the block's rows.
pub(crate) struct Block {
    pub(crate) row_best: Vec<(usize, f32)>,
    pub(crate) column_best: Vec<f32>,
    pub(crate) column_row: Vec<usize>,
}

/// The arg-maxes of the whole matrix from its row blocks' (in row order, `m` columns).
pub(crate) fn merge_blocks(blocks: Vec<Block>, m: usize) -> MutualBest {
    let mut a_to_b = Vec::with_capacity(blocks.iter().map(|b| b.row_best.len()).sum());
    let mut column_best = vec![f32::NEG_INFINITY; m];
    let mut b_to_a = vec![0usize; m];
    // Blocks in row order, strictly greater wins: an equal value in a later block keeps the
    // earlier row, as one pass would.
    for (b, block) in blocks.into_iter().enumerate() {
        a_to_b.extend(block.row_best);
        for (j, (&value, &row)) in block.column_best.iter().zip(&block.column_row).enumerate() {
            if b == 0 || value > column_best[j] {
                (column_best[j], b_to_a[j]) = (value, row);
            }
        }
    }
    MutualBest { a_to_b, b_to_a }
}

/// The blocks of scoped worker threads, in order; a worker's panic goes on in the caller.
pub(crate) fn join_blocks(handles: Vec<std::thread::ScopedJoinHandle<'_, Block>>) -> Vec<Block> {
    handles
        .into_iter()
        .map(|h| {
            h.join()
                .unwrap_or_else(|panic| std::panic::resume_unwind(panic))
        })
        .collect()
}
