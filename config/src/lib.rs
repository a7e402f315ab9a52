//! laei-config
