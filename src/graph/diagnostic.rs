//! A problem found in a manifest, located by a span of the combined text of all manifests
//! ([`super::manifest::ManifestSources`] turns the span into `file:line:column`).

use std::ops::Range;

/// A problem found in a manifest, at a span of the combined text of all manifests.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Diagnostic {
    pub span: Option<Range<usize>>,
    pub message: String,
}

impl Diagnostic {
    pub fn at(span: Range<usize>, message: impl Into<String>) -> Self {
        Self { span: Some(span), message: message.into() }
    }

    pub fn general(message: impl Into<String>) -> Self {
        Self { span: None, message: message.into() }
    }
}
