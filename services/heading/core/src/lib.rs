//! pns-heading-core
