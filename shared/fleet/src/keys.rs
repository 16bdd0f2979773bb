//! Key expressions: `pns/<unit-id>/<topic>`, and `pns/<unit-id>/alive` for
//! a unit's liveliness token.

/// The first chunk of every PNS key.
pub const ROOT: &str = "pns";

/// What a bridge publishes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum FleetTopic {
    /// The navigation solution (`nav`).
    Nav,
    /// The supervisor's health of every process (`health`).
    Health,
    /// Heading fusion's output, decimated (`heading`).
    Heading,
}

impl FleetTopic {
    /// Every topic a bridge publishes.
    pub const ALL: [FleetTopic; 3] = [FleetTopic::Nav, FleetTopic::Health, FleetTopic::Heading];

    /// The last chunk of its key, and the name of the iceoryx2 topic it
    /// comes from.
    pub fn name(self) -> &'static str {
        match self {
            FleetTopic::Nav => "nav",
            FleetTopic::Health => "health",
            FleetTopic::Heading => "heading",
        }
    }

    /// The topic a key's last chunk names.
    pub fn parse(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|t| t.name() == name)
    }

    /// `pns/*/<topic>`: this topic of every unit.
    pub fn of_every_unit(self) -> String {
        format!("{ROOT}/*/{}", self.name())
    }
}

/// `pns/*/alive`: every unit's liveliness token.
pub fn every_alive() -> String {
    format!("{ROOT}/*/alive")
}

/// A unit's name on the team's link: 1 to 64 of `A-Z a-z 0-9 - _ .`, so
/// that it is one chunk of a key expression and no wildcard.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct UnitId(String);

/// A unit id that cannot be one.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unit id {0:?} is not 1 to 64 of A-Z a-z 0-9 - _ . (it is one chunk of a Zenoh key)")]
pub struct BadUnitId(pub String);

impl UnitId {
    /// Checks `id`.
    pub fn new(id: &str) -> Result<Self, BadUnitId> {
        let ok = (1..=64).contains(&id.len())
            && id
                .bytes()
                .all(|b| b.is_ascii_alphanumeric() || matches!(b, b'-' | b'_' | b'.'));
        if ok {
            Ok(Self(id.to_owned()))
        } else {
            Err(BadUnitId(id.to_owned()))
        }
    }

    /// A host name made into a unit id (characters it cannot have become
    /// `-`); None when nothing is left.
    pub fn from_host_name(host: &str) -> Option<Self> {
        let cleaned: String = host
            .trim()
            .chars()
            .take(64)
            .map(|c| {
                if c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.') {
                    c
                } else {
                    '-'
                }
            })
            .collect();
        Self::new(&cleaned).ok()
    }

    /// The id.
    pub fn as_str(&self) -> &str {
        &self.0
    }

    /// `pns/<unit>/<topic>`.
    pub fn key(&self, topic: FleetTopic) -> String {
        format!("{ROOT}/{}/{}", self.0, topic.name())
    }

    /// `pns/<unit>/alive`: its liveliness token.
    pub fn alive_key(&self) -> String {
        format!("{ROOT}/{}/alive", self.0)
    }
}

impl std::fmt::Display for UnitId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

/// The unit and the last chunk of a PNS key (`pns/alpha/nav` → `alpha`,
/// `nav`); None for a key of another shape.
pub fn split(key: &str) -> Option<(UnitId, &str)> {
    let mut chunks = key.split('/');
    let (root, unit, last) = (chunks.next()?, chunks.next()?, chunks.next()?);
    if root != ROOT || chunks.next().is_some() {
        return None;
    }
    Some((UnitId::new(unit).ok()?, last))
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn keys_are_three_chunks_and_split_back() {
        let alpha = UnitId::new("alpha").unwrap();
        assert_eq!(alpha.key(FleetTopic::Nav), "pns/alpha/nav");
        assert_eq!(alpha.alive_key(), "pns/alpha/alive");
        assert_eq!(FleetTopic::Health.of_every_unit(), "pns/*/health");
        let (unit, last) = split("pns/alpha/heading").unwrap();
        assert_eq!(
            (unit.as_str(), FleetTopic::parse(last)),
            ("alpha", Some(FleetTopic::Heading))
        );
        assert!(split("pns/alpha").is_none());
        assert!(split("other/alpha/nav").is_none());
        assert!(split("pns/alpha/nav/extra").is_none());
    }

    #[test]
    fn a_unit_id_is_one_chunk_without_wildcards() {
        for bad in ["", "a/b", "*", "a*", "$x", "a b", "é", &"x".repeat(65)] {
            assert!(UnitId::new(bad).is_err(), "{bad:?}");
        }
        for good in ["alpha", "unit-7", "team_a.3", &"x".repeat(64)] {
            assert!(UnitId::new(good).is_ok(), "{good:?}");
        }
        assert_eq!(
            UnitId::from_host_name("belt 7\n").unwrap().as_str(),
            "belt-7"
        );
        assert!(UnitId::from_host_name("  ").is_none());
    }
}
