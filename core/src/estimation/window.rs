//! A fixed-capacity ring of the newest items, oldest first: the estimators keep their
//! recent observations here without allocating after construction.

/// Observations the filter gathers before it starts (and keeps while it is lost).
pub const START_CAPACITY: usize = 32;

/// Observations the batch estimator keeps: over 4 s at 120 Hz.
pub const WINDOW_CAPACITY: usize = 512;

/// Up to `CAP` items of `T`, the newest kept when full: a ring buffer in place.
#[derive(Clone, Debug)]
pub struct Window<T: Copy + Default, const CAP: usize> {
    items: [T; CAP],
    /// Index of the oldest item.
    head: usize,
    len: usize,
}

impl<T: Copy + Default, const CAP: usize> Default for Window<T, CAP> {
    fn default() -> Self {
        Self {
            items: [T::default(); CAP],
            head: 0,
            len: 0,
        }
    }
}

impl<T: Copy + Default, const CAP: usize> Window<T, CAP> {
    /// Items held.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether it holds none.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Forgets every item (keeps the room).
    pub fn clear(&mut self) {
        self.head = 0;
        self.len = 0;
    }

    /// Appends `item`, dropping the oldest when full.
    pub fn push(&mut self, item: T) {
        let slot = (self.head + self.len) % CAP;
        self.items[slot] = item;
        if self.len == CAP {
            self.head = (self.head + 1) % CAP;
        } else {
            self.len += 1;
        }
    }

    /// Drops the oldest item.
    pub fn pop_front(&mut self) -> Option<T> {
        let oldest = self.get(0).copied()?;
        self.head = (self.head + 1) % CAP;
        self.len -= 1;
        Some(oldest)
    }

    /// Drops the oldest items while `stale` says so.
    pub fn drop_front_while(&mut self, mut stale: impl FnMut(&T) -> bool) {
        while self.get(0).is_some_and(&mut stale) {
            self.pop_front();
        }
    }

    /// The `i`-th item, oldest first.
    pub fn get(&self, i: usize) -> Option<&T> {
        if i < self.len {
            Some(&self.items[(self.head + i) % CAP])
        } else {
            None
        }
    }

    /// The `i`-th oldest item, to change it; None past the newest.
    pub fn get_mut(&mut self, i: usize) -> Option<&mut T> {
        if i < self.len {
            Some(&mut self.items[(self.head + i) % CAP])
        } else {
            None
        }
    }

    /// The newest item, if any.
    pub fn newest(&self) -> Option<&T> {
        self.len.checked_sub(1).and_then(|i| self.get(i))
    }

    /// Oldest first; reversible.
    pub fn iter(&self) -> impl DoubleEndedIterator<Item = &T> + ExactSizeIterator {
        (0..self.len).map(move |i| &self.items[(self.head + i) % CAP])
    }
}

impl<const CAP: usize> Window<f64, CAP> {
    /// The median of the items held (None when empty), sorted in a copy on the stack.
    pub fn median(&self) -> Option<f64> {
        let mut sorted = [0.0; CAP];
        for (slot, item) in sorted.iter_mut().zip(self.iter()) {
            *slot = *item;
        }
        (!self.is_empty()).then(|| median(&mut sorted[..self.len]))
    }
}

/// The median of a non-empty slice, sorting it in place (no allocation).
pub fn median(values: &mut [f64]) -> f64 {
    values.sort_unstable_by(f64::total_cmp);
    let n = values.len();
    if n % 2 == 1 {
        values[n / 2]
    } else {
        0.5 * (values[n / 2 - 1] + values[n / 2])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_median_is_of_the_newest_items_held() {
        let mut w = Window::<f64, 4>::default();
        assert_eq!(w.median(), None);
        for x in [9.0, 1.0, 3.0, 2.0, 7.0] {
            w.push(x);
        }
        // 9 has been dropped: the median of 1, 3, 2, 7.
        assert_eq!(w.median(), Some(2.5));
        w.push(5.0);
        assert_eq!(w.median(), Some(4.0));
    }

    #[test]
    fn keeps_the_newest_in_order() {
        let mut w = Window::<u32, 3>::default();
        for i in 0..5 {
            w.push(i);
        }
        assert_eq!(w.iter().copied().collect::<Vec<_>>(), [2, 3, 4]);
        assert_eq!(w.iter().rev().copied().collect::<Vec<_>>(), [4, 3, 2]);
        assert_eq!(w.newest(), Some(&4));
        w.drop_front_while(|&x| x < 4);
        assert_eq!(w.iter().copied().collect::<Vec<_>>(), [4]);
    }
}
