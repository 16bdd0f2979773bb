//! pns-msgs
