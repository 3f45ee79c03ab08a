//! A problem found in a manifest, located by a span of the combined text of all manifests
//! ([`super::manifest::ManifestSources`] turns the span into `file:line:column`), and how such
//! messages name an asset.

use std::fmt;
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

    /// A problem of one asset: `sdf 'terrain': message`.
    pub fn of_asset(span: Range<usize>, asset: AssetLabel<'_>, message: impl fmt::Display) -> Self {
        Self::at(span, format!("{asset}: {message}"))
    }
}

/// How messages name an asset: `sdf 'terrain'`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct AssetLabel<'a> {
    pub kind: &'a str,
    pub name: &'a str,
}

impl fmt::Display for AssetLabel<'_> {
    fn fmt(&self, formatter: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(formatter, "{} '{}'", self.kind, self.name)
    }
}
