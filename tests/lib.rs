//! Cross-crate integration tests live beside this file.
