//! split (in progress).
