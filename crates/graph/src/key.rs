//! Variable keys.

use serde::{Deserialize, Serialize};

/// Identifies a variable in [`Values`](crate::Values) and in factors.
///
/// A plain integer (g2o vertex ids are used as they are), or a GTSAM-style
/// symbol: a character in the top 8 bits and an index in the low 56
/// (`Key::symbol('x', 3)` prints as `x3`).
#[derive(Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Debug, Serialize, Deserialize)]
pub struct Key(pub u64);

const INDEX_BITS: u32 = 56;
const INDEX_MASK: u64 = (1 << INDEX_BITS) - 1;

impl Key {
    /// A symbol key `c` + `index` (index below 2^56).
    pub fn symbol(c: char, index: u64) -> Key {
        Key((u64::from(c as u8) << INDEX_BITS) | (index & INDEX_MASK))
    }

    /// The symbol character, if this is a symbol key.
    pub fn chr(&self) -> Option<char> {
        let c = (self.0 >> INDEX_BITS) as u8;
        (c.is_ascii_alphabetic()).then_some(c as char)
    }

    /// The index part (the whole value for plain keys).
    pub fn index(&self) -> u64 {
        if self.chr().is_some() {
            self.0 & INDEX_MASK
        } else {
            self.0
        }
    }
}

impl From<u64> for Key {
    fn from(v: u64) -> Self {
        Key(v)
    }
}

impl std::fmt::Display for Key {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.chr() {
            Some(c) => write!(f, "{c}{}", self.index()),
            None => write!(f, "{}", self.0),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn symbols_round_trip_and_print() {
        let k = Key::symbol('x', 42);
        assert_eq!(k.chr(), Some('x'));
        assert_eq!(k.index(), 42);
        assert_eq!(k.to_string(), "x42");
        assert_eq!(Key(7).to_string(), "7");
        assert_eq!(Key(7).chr(), None);
        assert_ne!(Key::symbol('x', 1), Key::symbol('l', 1));
    }
}
