//! A column-major matrix whose entries a continued condensing moves by one constant
//! distance each sample (`controller/ltv.rs`: `S`, `SᵀQ_y` and `SᵀQ_yS` of the moves one
//! later): stored at a moving start in a longer buffer, so that the move is an index
//! change instead of a copy of the matrix (about 300 KB a sample for the report's
//! scheduled MPC, a memory-bandwidth cost).

/// The entries of a matrix (`nrows × ncols`, column-major) at `start` in `data`.
#[derive(Debug, Clone)]
pub(crate) struct SlidingMatrix {
    data: Vec<f64>,
    start: usize,
    nrows: usize,
    ncols: usize,
}

impl SlidingMatrix {
    /// The zero matrix, with no room to slide yet (the time-invariant controller's never
    /// slides; a scheduled one's local controllers reserve it,
    /// [`SlidingMatrix::reserve_room`]).
    pub(crate) fn zeros(nrows: usize, ncols: usize) -> SlidingMatrix {
        SlidingMatrix {
            data: vec![0.0; nrows * ncols],
            start: 0,
            nrows,
            ncols,
        }
    }

    pub(crate) fn nrows(&self) -> usize {
        self.nrows
    }

    pub(crate) fn as_slice(&self) -> &[f64] {
        &self.data[self.start..self.start + self.nrows * self.ncols]
    }

    pub(crate) fn as_mut_slice(&mut self) -> &mut [f64] {
        let len = self.nrows * self.ncols;
        &mut self.data[self.start..self.start + len]
    }

    /// The matrix as an nalgebra view.
    pub(crate) fn view(&self) -> nalgebra::DMatrixView<'_, f64> {
        nalgebra::DMatrixView::from_slice(self.as_slice(), self.nrows, self.ncols)
    }

    /// Room after the matrix for [`SlidingMatrix::slide`] to move into: a quarter of
    /// the matrix, so that the entries are copied back to the front once every
    /// `len / (4·distance)` slides (10 for the report's `S`). Allocated when the
    /// controller is built (a first allocation and its page faults inside a sample would
    /// be that sample's time).
    pub(crate) fn reserve_room(&mut self) {
        let len = self.nrows * self.ncols;
        self.data.resize(self.data.len().max(len + len / 4), 0.0);
    }

    /// `v[i] ← v[i + distance]` for every entry `i` with `i + distance` inside the
    /// matrix; the last `distance` entries are then unspecified (the caller writes the
    /// ones it reads). Moves the start into the room after the matrix; once that is used
    /// up, the entries that stay are copied back to the front (in pieces no longer than
    /// their distance: each a plain forward copy, where one overlapping `memmove` of the
    /// range costs the C library about ten times the instructions). Without room
    /// reserved, allocates room first.
    pub(crate) fn slide(&mut self, distance: usize) {
        let len = self.nrows * self.ncols;
        let distance = distance.min(len);
        if self.data.len() < len + distance {
            self.data.resize(len + (len / 4).max(distance), 0.0);
        }
        if self.start + distance + len <= self.data.len() {
            self.start += distance;
            return;
        }
        let from = self.start + distance;
        let mut piece = from;
        while piece < self.start + len {
            let end = (piece + from).min(self.start + len);
            let (front, back) = self.data.split_at_mut(piece);
            front[piece - from..end - from].copy_from_slice(&back[..end - piece]);
            piece = end;
        }
        self.start = 0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Slides by several distances (through compactions) agree with moving the entries
    /// of a plain vector, on every entry the slide specifies.
    #[test]
    fn sliding_moves_the_entries_as_a_copy_would() {
        let (nrows, ncols) = (7, 5);
        let len = nrows * ncols;
        let mut sliding = SlidingMatrix::zeros(nrows, ncols);
        sliding.reserve_room();
        let mut plain: Vec<f64> = (0..len).map(|i| i as f64).collect();
        sliding.as_mut_slice().copy_from_slice(&plain);
        for (round, distance) in [3, 8, 1, 9, 9, 2, 12, 4, 8, 8, 8, 1]
            .into_iter()
            .enumerate()
        {
            sliding.slide(distance);
            plain.copy_within(distance.., 0);
            assert_eq!(
                &sliding.as_slice()[..len - distance],
                &plain[..len - distance],
                "slide {round} by {distance}"
            );
            // The caller's part: the unspecified tail written anew.
            for (i, v) in plain[len - distance..].iter_mut().enumerate() {
                *v = (100 * (round + 1) + i) as f64;
            }
            sliding.as_mut_slice()[len - distance..].copy_from_slice(&plain[len - distance..]);
            assert_eq!(sliding.view().nrows(), nrows);
            assert_eq!(sliding.view().ncols(), ncols);
        }
        // Room for the largest slide (allocated by it: more than the reserved quarter).
        assert_eq!(sliding.data.len(), len + 12);
    }
}
