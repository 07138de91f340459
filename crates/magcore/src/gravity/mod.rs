//! gravity (in progress).
