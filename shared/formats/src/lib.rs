//! pns-formats
