//! A fixed sparsity pattern for a Clarabel matrix, built once.
//!
//! Clarabel's in-place data updates (`update_P`, `update_A`) take the full `nzval` slice and
//! require the pattern never to change. The pattern therefore has to contain every entry that
//! is non-zero at *some* linearisation point (e.g. `Ts cos θ` vanishes at θ = π/2), and the
//! builder hands out, for each entry, its position in `nzval` so that the per-step code can
//! write values without searching.

use clarabel::algebra::CscMatrix;

/// Collects `(row, col, value)` entries in any order; [`build`](Self::build) sorts them into
/// compressed-column form.
#[derive(Debug, Clone)]
pub(crate) struct PatternBuilder {
    nrows: usize,
    ncols: usize,
    /// (col, row, initial value, entry id)
    entries: Vec<(usize, usize, f64, usize)>,
}

/// Where an added entry lives in the built matrix's `nzval`.
pub(crate) type Slot = usize;

impl PatternBuilder {
    pub(crate) fn new(nrows: usize, ncols: usize) -> Self {
        Self {
            nrows,
            ncols,
            entries: Vec::new(),
        }
    }

    /// Adds an entry and returns its id (an index into the table `build` returns). Adding the
    /// same (row, col) twice gives two ids for one stored entry whose initial values add up;
    /// callers that overwrite an entry per step must add it only once.
    pub(crate) fn add(&mut self, row: usize, col: usize, value: f64) -> usize {
        debug_assert!(
            row < self.nrows && col < self.ncols,
            "entry outside the matrix"
        );
        let id = self.entries.len();
        self.entries.push((col, row, value, id));
        id
    }

    /// The matrix with its initial values, and for every entry id its slot in `nzval`.
    pub(crate) fn build(mut self) -> (CscMatrix<f64>, Vec<Slot>) {
        self.entries.sort_by_key(|&(col, row, _, _)| (col, row));
        let mut colptr = vec![0usize; self.ncols + 1];
        let mut rowval: Vec<usize> = Vec::with_capacity(self.entries.len());
        let mut nzval: Vec<f64> = Vec::with_capacity(self.entries.len());
        let mut slots = vec![0usize; self.entries.len()];
        let mut last: Option<(usize, usize)> = None;
        for &(col, row, value, id) in &self.entries {
            if last == Some((col, row)) {
                if let Some(v) = nzval.last_mut() {
                    *v += value;
                }
            } else {
                rowval.push(row);
                nzval.push(value);
                colptr[col + 1] += 1;
                last = Some((col, row));
            }
            slots[id] = nzval.len() - 1;
        }
        for c in 0..self.ncols {
            colptr[c + 1] += colptr[c];
        }
        (
            CscMatrix::new(self.nrows, self.ncols, colptr, rowval, nzval),
            slots,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builds_sorted_columns_keeps_zeros_and_merges_duplicates() {
        let mut b = PatternBuilder::new(3, 3);
        let e0 = b.add(2, 1, 5.0);
        let e1 = b.add(0, 0, 0.0); // a structural zero stays in the pattern
        let e2 = b.add(1, 1, 2.0);
        let e3 = b.add(2, 1, 1.0); // duplicate of e0
        let (m, slots) = b.build();
        assert_eq!(m.colptr, vec![0, 1, 3, 3]);
        assert_eq!(m.rowval, vec![0, 1, 2]);
        assert_eq!(m.nzval, vec![0.0, 2.0, 6.0]);
        assert_eq!(slots[e1], 0);
        assert_eq!(slots[e2], 1);
        assert_eq!((slots[e0], slots[e3]), (2, 2));
        assert!(m.check_format().is_ok());
    }
}
