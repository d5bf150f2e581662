//! A fixed ring of outputs.

/// First in, first out, `N` items at most, no allocation.
#[derive(Debug, Clone)]
pub(crate) struct Ring<T: Copy, const N: usize> {
    buf: [Option<T>; N],
    head: usize,
    len: usize,
}

impl<T: Copy, const N: usize> Ring<T, N> {
    pub(crate) const fn new() -> Self {
        Ring {
            buf: [None; N],
            head: 0,
            len: 0,
        }
    }

    #[cfg(test)]
    pub(crate) fn len(&self) -> usize {
        self.len
    }

    pub(crate) fn free(&self) -> usize {
        N - self.len
    }

    /// Appends `item`; hands it back when full.
    pub(crate) fn push(&mut self, item: T) -> Result<(), T> {
        if self.len >= N {
            return Err(item);
        }
        let at = (self.head + self.len) % N;
        match self.buf.get_mut(at) {
            Some(slot) => {
                *slot = Some(item);
                self.len += 1;
                Ok(())
            }
            None => Err(item),
        }
    }

    pub(crate) fn pop(&mut self) -> Option<T> {
        if self.len == 0 {
            return None;
        }
        let item = self.buf.get_mut(self.head).and_then(Option::take);
        self.head = (self.head + 1) % N;
        self.len -= 1;
        item
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fifo_and_full() {
        let mut r: Ring<u8, 3> = Ring::new();
        assert_eq!(r.pop(), None);
        for round in 0..5u8 {
            assert_eq!(r.push(round), Ok(()));
            assert_eq!(r.push(round + 10), Ok(()));
            assert_eq!(r.push(round + 20), Ok(()));
            assert_eq!(r.push(99), Err(99));
            assert_eq!(r.free(), 0);
            assert_eq!(r.pop(), Some(round));
            assert_eq!(r.push(round + 30), Ok(()));
            assert_eq!(r.pop(), Some(round + 10));
            assert_eq!(r.pop(), Some(round + 20));
            assert_eq!(r.pop(), Some(round + 30));
            assert_eq!(r.len(), 0);
        }
    }
}
