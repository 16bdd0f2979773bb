//! pns-config
