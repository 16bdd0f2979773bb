//! pns-navigation
