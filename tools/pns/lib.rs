//! pns
