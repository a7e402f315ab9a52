//! laei-bridge
