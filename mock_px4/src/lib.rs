//! laei-mock-px4
