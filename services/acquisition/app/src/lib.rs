//! pns-acquisition
