//! `Values`: the current estimate of every variable.

use std::collections::HashMap;

use crate::variable::{Variable, VariableSlot};
use crate::{GraphError, Key};

/// A set of variables by key, in insertion order.
#[derive(Clone, Debug, Default)]
pub struct Values {
    index: HashMap<Key, usize>,
    keys: Vec<Key>,
    slots: Vec<VariableSlot>,
}

impl Values {
    /// An empty set.
    pub fn new() -> Self {
        Self::default()
    }

    /// Inserts or replaces the value of `key`; returns whether it replaced one.
    pub fn insert<V: Variable>(&mut self, key: Key, value: V) -> bool {
        self.insert_slot(key, value.into_slot())
    }

    /// Inserts or replaces a stored slot.
    pub fn insert_slot(&mut self, key: Key, slot: VariableSlot) -> bool {
        if let Some(&i) = self.index.get(&key) {
            self.slots[i] = slot;
            true
        } else {
            self.index.insert(key, self.slots.len());
            self.keys.push(key);
            self.slots.push(slot);
            false
        }
    }

    /// The value of `key` as a `V`.
    pub fn get<V: Variable>(&self, key: Key) -> Result<&V, GraphError> {
        let slot = self.slot(key).ok_or(GraphError::MissingVariable {
            factor: usize::MAX,
            key,
        })?;
        V::from_slot(slot).ok_or(GraphError::WrongType {
            key,
            expected: V::type_name(),
            found: slot.type_name(),
        })
    }

    /// The stored slot of `key`.
    pub fn slot(&self, key: Key) -> Option<&VariableSlot> {
        self.index.get(&key).map(|&i| &self.slots[i])
    }

    /// Position of `key` in insertion order.
    pub fn position(&self, key: Key) -> Option<usize> {
        self.index.get(&key).copied()
    }

    /// Whether `key` has a value.
    pub fn contains(&self, key: Key) -> bool {
        self.index.contains_key(&key)
    }

    /// Number of variables.
    pub fn len(&self) -> usize {
        self.slots.len()
    }

    /// Whether there are no variables.
    pub fn is_empty(&self) -> bool {
        self.slots.is_empty()
    }

    /// Keys in insertion order.
    pub fn keys(&self) -> &[Key] {
        &self.keys
    }

    /// Slots in insertion order.
    pub fn slots(&self) -> &[VariableSlot] {
        &self.slots
    }

    /// Mutable slots in insertion order (the optimiser retracts through this).
    pub fn slots_mut(&mut self) -> &mut [VariableSlot] {
        &mut self.slots
    }

    /// Sum of the tangent dimensions.
    pub fn total_dim(&self) -> usize {
        self.slots.iter().map(VariableSlot::dim).sum()
    }
}
