//! How a sample travels: the decoded JSON view that `pns echo --json`
//! prints (self-describing, larger), or the message's own `repr(C)` bytes
//! (compact; readable only by a build with the same layout). Either way the
//! Zenoh encoding names the format and the message's versioned type name
//! (`application/json;pns::Nav/v3`), so a receiver knows what it holds and
//! refuses a layout it does not know.

/// The format of a published sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum WireEncoding {
    /// The decoded view, as `pns echo --json` prints it.
    #[default]
    Json,
    /// The message's `repr(C)` bytes, little-endian as the unit's own.
    Raw,
}

impl WireEncoding {
    /// Its MIME type.
    pub fn mime(self) -> &'static str {
        match self {
            WireEncoding::Json => "application/json",
            WireEncoding::Raw => "application/octet-stream",
        }
    }

    /// The Zenoh encoding of a sample of `type_name` (`pns::Nav/v3`).
    pub fn with_type(self, type_name: &str) -> String {
        format!("{};{type_name}", self.mime())
    }

    /// The format and type name of an encoding this writes; None for any
    /// other.
    pub fn parse(encoding: &str) -> Option<(Self, &str)> {
        let (mime, type_name) = encoding.split_once(';')?;
        let format = [WireEncoding::Json, WireEncoding::Raw]
            .into_iter()
            .find(|f| f.mime() == mime)?;
        Some((format, type_name))
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn an_encoding_names_the_format_and_the_type_and_parses_back() {
        let e = WireEncoding::Raw.with_type("pns::Nav/v3");
        assert_eq!(e, "application/octet-stream;pns::Nav/v3");
        assert_eq!(
            WireEncoding::parse(&e),
            Some((WireEncoding::Raw, "pns::Nav/v3"))
        );
        assert_eq!(
            WireEncoding::parse("application/json;pns::Health/v2"),
            Some((WireEncoding::Json, "pns::Health/v2"))
        );
        assert_eq!(WireEncoding::parse("text/plain;x"), None);
        assert_eq!(WireEncoding::parse("application/json"), None);
    }
}
